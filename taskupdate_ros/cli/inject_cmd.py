"""`taskupdate inject`: publish a new task (LTL sub-tasks) to the running robots; optionally wait for its allocation."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import add_node_arguments, open_node, require_transport, security_from_args
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.modes import MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("subtasks", nargs="*", metavar="LTL", help="one LTL formula per sub-task")
    parser.add_argument("--file", metavar="FILE",
                        help="YAML/JSON: a list of formulas, {subtasks: [...]} or a scenario (its new_task)")
    parser.add_argument("--task-id", metavar="ID", help="task id (default: generated)")
    parser.add_argument("--mode", choices=MODES, default=None,
                        help="allocation mode for this task (default: the robots' own)")
    parser.add_argument("--wait", action="store_true", help="wait for the allocation and print it")
    parser.add_argument("--timeout", type=validation.number(0.0, 86400.0, exclusive_minimum=True), default=60.0,
                        metavar="S", help="seconds to wait for the allocation (default 60)")
    parser.add_argument("--json", action="store_true", help="print the allocation as one JSON line")
    parser.add_argument("--robots", type=validation.integer(1, 10_000), default=1, metavar="N",
                        help="wait until this many robots are heard from before publishing (default 1)")
    parser.add_argument("--when-waiting", action="store_true",
                        help="publish only once the robots heard from all hold (status waiting, from their "
                             "--wait-at-step), as demo does: the paper's timing (waits up to --discovery-timeout)")
    parser.add_argument("--discovery-timeout", type=validation.number(0.0, 86400.0), default=10.0, metavar="S",
                        help="seconds to wait for robots before publishing anyway (default 10)")
    add_node_arguments(parser)
    parser.add_argument("--as", dest="member", default=None, metavar="ID",
                        help="the operator (or robot) whose key signs the task (default: the --key's owner, else "
                             "operator)")


def load_subtasks(args: argparse.Namespace) -> list[str]:
    subtasks = list(args.subtasks)
    if args.file:
        data = validation.load_yaml(validation.read_text(args.file), args.file)
        if isinstance(data, dict) and "workspace" in data:  # a whole scenario: validated as plan/synth/demo do
            from taskupdate_ros.model import scenario_from_dict

            data = list(scenario_from_dict(data, source=args.file).new_task.subtasks)
        if isinstance(data, dict) and isinstance(data.get("new_task"), dict):
            data = data["new_task"]
        if isinstance(data, dict):
            data = data.get("subtasks")
        if not isinstance(data, list) or not data or not all(isinstance(s, str) for s in data):
            raise TaskUpdateError(f"{args.file}: expected a list of LTL formulas (or subtasks: [...])")
        subtasks += data
    if not subtasks:
        raise TaskUpdateError("inject: give at least one LTL sub-task (or --file)")
    validation.check_wire_subtasks(subtasks, f"inject: {args.file or 'sub-tasks'}: subtasks")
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

    require_transport(args.transport)
    subtasks = load_subtasks(args)
    check_syntax(subtasks)  # before anything goes on the wire
    if args.task_id and validation.id_problem(args.task_id):
        raise TaskUpdateError(f"inject: --task-id: bad task id {args.task_id!r} ({validation.ID_RULE})")
    member = args.member or (None if getattr(args, "key", None) else "operator")
    security = security_from_args(args, member, "inject")
    if security.insecure:
        print("inject: INSECURE: the task is sent unsigned (signed robots drop it)", file=sys.stderr)
    transport, namespace = open_node(args.transport, "taskupdate_inject", args.namespace)
    try:
        inj = Injector(transport, namespace, security=security)
        mon = None
        if args.when_waiting:
            from taskupdate_ros.nodes.monitor import Monitor

            mon = Monitor(transport, namespace, security=security)
        t0 = transport.monotonic()
        if not inj.wait_for_robots(max(1, args.robots), args.discovery_timeout):
            print(f"inject: warning: heard from {len(inj.robots)} robot(s), publishing anyway", file=sys.stderr)
        elif mon is not None:
            def held() -> bool:
                return len(mon.robots) >= args.robots and all(st.get("status") == "waiting"
                                                              for st in mon.robots.values())

            left = max(0.0, args.discovery_timeout - (transport.monotonic() - t0))
            if not transport.spin(until=held, timeout=left):
                print("inject: warning: not every robot is waiting (--wait-at-step), publishing anyway",
                      file=sys.stderr)
        report_clocks(inj)
        tid, _ = inj.publish(subtasks, args.task_id, args.mode)
        print(tid, flush=True)
        if not args.wait:
            if not inj.wait_for_acks(tid, timeout=min(args.timeout, 10.0)):
                print("inject: warning: not every robot acknowledged the task yet", file=sys.stderr)
        else:
            alloc = inj.wait_for_allocation(tid, args.timeout)
        if tid in inj.admission_rejected:  # the log leader's admission control (queue bounds)
            raise TaskUpdateError(f"task_rejected: the team did not admit task {tid}: {inj.admission_rejected[tid]}")
        if inj.rejected_by_all(tid):
            reason = next(iter(inj.rejections[tid].values()))
            raise TaskUpdateError(f"every robot rejected task {tid}: {reason}")
        if not args.wait:
            return 0
        if alloc is None:
            print(f"inject: no allocation for {tid} within {args.timeout:g} s", file=sys.stderr)
            return 1
        report_clocks(inj)
        if args.json:
            print(json.dumps(alloc, separators=(",", ":")), flush=True)
        else:
            print(describe_allocation(alloc, inj.allocated_after.get(tid)), flush=True)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        transport.shutdown()


def report_clocks(inj: Any) -> None:
    """One stderr line per robot whose clock is off (this host's estimate, and the robots' clock_skew events
    heard), each once per run of inject."""
    from taskupdate_ros.nodes.clocks import describe

    told: set[str] = getattr(inj, "_clocks_told", set())
    lines = [describe(r, off, "this host's") for r, off in inj.clocks.skewed().items()]
    lines += [str(e["message"]).split(": nothing depends", 1)[0] + f" (reported by {e['sender']})"
              for e in inj.events if e.get("kind") == "clock_skew"]
    for line in lines:
        if line not in told:
            told.add(line)
            print(f"inject: warning: {line}", file=sys.stderr)
    inj._clocks_told = told


def describe_allocation(a: dict, mine: float | None = None) -> str:
    """``mine``: seconds from this injector's publish to the allocation's arrival (its own clock), else the
    publisher's measure from its receipt of the task."""
    from taskupdate_ros.allocation import Allocation

    text = Allocation.from_json(a).describe(a.get("subtasks"))
    when = (f"{mine:.3f} s after injection" if mine is not None
            else f"{a['time_from_injection']:.3f} s after the publisher received it")
    return f"task {a['task_id']} (mode {a['mode']}, published by {a['sender']}, {when})\n{text}"
