"""`taskupdate cancel TASK_ID [--subtask I ...]`: withdraw a task or some of its sub-tasks (nodes/cancellation.py).

Signed by an operator (the keystore's ``operator`` key, ``--as ID``, or ``--key F --team F``): the task's own, or a
``supervisor``.  Waits until every
robot heard from acknowledged the cancel and prints, per robot, what it dropped and its new cost; exit 0.  A task
no robot knows, one that is finished (every sub-task complete, already cancelled), or one the signer may not cancel
(another operator's task, and the signer is no ``supervisor``: the team's log refuses it) is one line and exit 2; no
acknowledgement within ``--timeout`` is exit 1."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import (
    add_middleware_arguments,
    add_security_arguments,
    install_sigterm,
    open_transport,
    require_transport,
    security_from_args,
    topic_namespace,
)
from taskupdate_ros.errors import TaskUpdateError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task_id", metavar="TASK_ID", help="the task to cancel")
    parser.add_argument("--subtask", type=validation.integer(0, 15), action="append", default=None, metavar="I",
                        help="cancel only sub-task I (0-based; repeat for several; default: the whole task)")
    parser.add_argument("--robots", type=validation.integer(1, 10_000), default=1, metavar="N",
                        help="wait until this many robots are heard from before publishing (default 1)")
    parser.add_argument("--discovery-timeout", type=validation.number(0.0, 86400.0), default=10.0, metavar="S",
                        help="seconds to wait for the robots (default 10)")
    parser.add_argument("--timeout", type=validation.number(0.0, 86400.0, exclusive_minimum=True), default=20.0,
                        metavar="S", help="seconds to wait for every robot's acknowledgement (default 20)")
    add_middleware_arguments(parser)
    add_security_arguments(parser)
    parser.add_argument("--as", dest="member", default=None, metavar="ID",
                        help="the operator whose key signs the cancel: the task's own, or a supervisor, who may cancel "
                             "any operator's task (default: the --key's owner, else operator)")


def _cost(c: Any) -> str:
    return "?" if c is None else f"{float(c):g}"


def describe(acks: dict[str, dict[str, Any]]) -> list[str]:
    """One line per robot's acknowledgement."""
    lines = []
    for rid, ev in sorted(acks.items()):
        d = ev.get("details") or {}
        if ev["kind"] == "cancel_refused":
            lines.append(f"{rid}: refused: {ev['message'].split(': ', 1)[-1]}")
        elif d.get("dropped") and d.get("deferred"):
            lines.append(f"{rid} dropped sub-task(s) {d['dropped']}: re-plans once {d['deferred']}, which it prices "
                         f"now, is allocated (cost now {_cost(d.get('cost_before'))})")
        elif d.get("dropped"):
            how = "re-planned" if d.get("replanned") else "same route"
            lines.append(f"{rid} dropped sub-task(s) {d['dropped']}: cost {_cost(d.get('cost_before'))} -> "
                         f"{_cost(d.get('cost_after'))} ({how})")
        elif d.get("state") in ("queued", "pricing") and d.get("whole") is False:
            lines.append(f"{rid}: withdrew sub-task(s) {d.get('subtasks')} from the task it has "
                         f"{'queued' if d['state'] == 'queued' else 'priced'}: allocated without them")
        elif d.get("state") in ("queued", "pricing"):
            lines.append(f"{rid}: dropped the task from its {'queue' if d['state'] == 'queued' else 'pricing'}")
        else:
            lines.append(f"{rid}: held none of them; behaviour unchanged (cost {_cost(d.get('cost_after'))})")
    return lines


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.cli.status_cmd import document
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.nodes.task_status import FINISHED

    require_transport(args.transport)
    if validation.id_problem(args.task_id):
        raise TaskUpdateError(f"cancel: bad task id {args.task_id!r} ({validation.ID_RULE})")
    member = args.member or (None if getattr(args, "key", None) else "operator")
    security = security_from_args(args, member, "cancel")
    transport = open_transport(args.transport, "taskupdate_cancel")
    install_sigterm(transport)
    try:
        namespace = topic_namespace(args.namespace, transport)
        inj = Injector(transport, namespace, security=security)
        mon = Monitor(transport, namespace, security=security)
        if not transport.spin(until=lambda: len(mon.robots) >= args.robots, timeout=args.discovery_timeout):
            print(f"cancel: warning: heard from {len(mon.robots)} robot(s), publishing anyway", file=sys.stderr)
        transport.spin(timeout=0.5)  # every robot's latest heartbeat, the allocations' replay
        doc = document(mon, args.task_id)
        row = doc["tasks"][0] if doc["tasks"] else None
        if row is not None and row["state"] in FINISHED:
            raise TaskUpdateError(f"cancel: task {args.task_id} is {row['state']}: nothing to cancel")
        if row is not None and args.subtask:
            subs = {s["index"]: s["state"] for s in row["subtasks"]}
            bad = [i for i in args.subtask if i in subs and subs[i] in ("done", "cancelled")]
            if bad and len(bad) == len(set(args.subtask)):
                raise TaskUpdateError(f"cancel: sub-task(s) {sorted(bad)} of {args.task_id} are "
                                      f"{'/'.join(sorted({subs[i] for i in bad}))}: nothing to cancel")
            if subs and any(i not in subs for i in args.subtask):
                raise TaskUpdateError(f"cancel: task {args.task_id} has sub-tasks 0..{len(subs) - 1}")
        inj.robots.update({r: transport.monotonic() for r in mon.robots})
        cid = inj.cancel(args.task_id, args.subtask)
        acks = inj.wait_for_cancel(cid, args.timeout)
        if not acks:
            print(f"cancel: no robot acknowledged the cancel of {args.task_id} within {args.timeout:g} s",
                  file=sys.stderr)
            return 1
        done = [ev for ev in acks.values() if ev["kind"] == "task_cancelled"]
        if not done:
            reasons = {(ev.get("details") or {}).get("reason") for ev in acks.values()}
            first = next(iter(acks.values()))["message"].split(": ", 1)[-1]
            what = "unknown" if reasons == {"unknown"} else "refused"
            raise TaskUpdateError(f"cancel: task {args.task_id} {what}: {first}")
        missing = sorted(set(mon.robots) - set(acks))
        print(f"cancelled {args.task_id}" + (f" sub-task(s) {sorted(set(args.subtask))}" if args.subtask else ""),
              flush=True)
        for line in describe(acks):
            print(f"  {line}", flush=True)
        if missing:
            print(f"cancel: warning: no acknowledgement from {', '.join(missing)}", file=sys.stderr)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        transport.shutdown()
