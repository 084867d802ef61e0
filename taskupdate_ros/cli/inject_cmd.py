"""`taskupdate inject`: publish a new task (LTL sub-tasks) to the running robots; optionally wait for its allocation."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from taskupdate_ros.cli._common import add_middleware_arguments, install_sigterm, open_transport
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("subtasks", nargs="*", metavar="LTL", help="one LTL formula per sub-task")
    parser.add_argument("--file", help="YAML/JSON: a list of formulas, {subtasks: [...]} or a scenario (its new_task)")
    parser.add_argument("--task-id", help="task id (default: generated)")
    parser.add_argument("--mode", choices=("token", "token+optimal"), default=None,
                        help="allocation mode for this task (default: the robots' own)")
    parser.add_argument("--wait", action="store_true", help="wait for the allocation and print it")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for the allocation (default 60)")
    parser.add_argument("--json", action="store_true", help="print the allocation as one JSON line")
    parser.add_argument("--robots", type=int, default=1,
                        help="wait until this many robots are heard from before publishing (default 1)")
    parser.add_argument("--discovery-timeout", type=float, default=10.0,
                        help="seconds to wait for robots before publishing anyway (default 10)")
    add_middleware_arguments(parser)


def load_subtasks(args: argparse.Namespace) -> list[str]:
    subtasks = list(args.subtasks)
    if args.file:
        import yaml

        try:
            data = yaml.safe_load(Path(args.file).read_text(encoding="utf-8"))
        except OSError as exc:
            raise TaskUpdateError(f"{args.file}: cannot read: {exc.strerror or exc}") from None
        except yaml.YAMLError as exc:
            raise TaskUpdateError(f"{args.file}: not YAML: {str(exc).splitlines()[0]}") from None
        if isinstance(data, dict) and isinstance(data.get("new_task"), dict):
            data = data["new_task"]
        if isinstance(data, dict):
            data = data.get("subtasks")
        if not isinstance(data, list) or not data or not all(isinstance(s, str) for s in data):
            raise TaskUpdateError(f"{args.file}: expected a list of LTL formulas (or subtasks: [...])")
        subtasks += data
    if not subtasks:
        raise TaskUpdateError("inject: give at least one LTL sub-task (or --file)")
    return subtasks


def check_syntax(subtasks: list[str]) -> None:
    from taskupdate_ros.ltl import parse

    for j, text in enumerate(subtasks):
        try:
            parse(text)
        except TaskUpdateError as exc:
            raise TaskUpdateError(f"sub-task {j}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.nodes.injector import Injector

    subtasks = load_subtasks(args)
    check_syntax(subtasks)  # before anything goes on the wire
    if args.task_id:
        import re

        if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.:/-]{0,79}", args.task_id):
            raise TaskUpdateError(f"inject: bad task id {args.task_id!r} (letters, digits, _ . : / -; max 80)")
    transport = open_transport(args.transport, "taskupdate_inject")
    install_sigterm(transport)
    try:
        inj = Injector(transport, args.namespace or DEFAULT_NAMESPACE)
        if not inj.wait_for_robots(max(1, args.robots), args.discovery_timeout):
            print(f"inject: warning: heard from {len(inj.robots)} robot(s), publishing anyway", file=sys.stderr)
        tid, _ = inj.publish(subtasks, args.task_id, args.mode)
        print(tid, flush=True)
        if not args.wait:
            if not inj.wait_for_acks(tid, timeout=min(args.timeout, 10.0)):
                print("inject: warning: not every robot acknowledged the task yet", file=sys.stderr)
        else:
            alloc = inj.wait_for_allocation(tid, args.timeout)
        if tid in inj.admission_rejected:  # the sequencer's admission control (queue bounds)
            raise TaskUpdateError(f"task_rejected: the team did not admit task {tid}: {inj.admission_rejected[tid]}")
        if inj.rejected_by_all(tid):
            reason = next(iter(inj.rejections[tid].values()))
            raise TaskUpdateError(f"every robot rejected task {tid}: {reason}")
        if not args.wait:
            return 0
        if alloc is None:
            print(f"inject: no allocation for {tid} within {args.timeout:g} s", file=sys.stderr)
            return 1
        if args.json:
            print(json.dumps(alloc, separators=(",", ":")), flush=True)
        else:
            print(describe_allocation(alloc), flush=True)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        transport.shutdown()


def describe_allocation(a: dict) -> str:
    from taskupdate_ros.allocation import Allocation

    text = Allocation.from_json(a).describe(a.get("subtasks"))
    return (f"task {a['task_id']} (mode {a['mode']}, published by {a['sender']}, "
            f"{a['time_from_injection']:.3f} s after injection)\n{text}")
