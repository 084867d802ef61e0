"""`taskupdate status [TASK_ID] [--json]`: where every task the team knows stands (nodes/task_status.py)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import (
    add_middleware_arguments,
    add_security_arguments,
    install_sigterm,
    open_transport,
    security_from_args,
    topic_namespace,
)
from taskupdate_ros.errors import TaskUpdateError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task_id", nargs="?", metavar="TASK_ID", help="only this task (unknown: exit 2)")
    parser.add_argument("--json", action="store_true",
                        help="one JSON document (msg_schemas/status.schema.json, checked before printing)")
    parser.add_argument("--robots", type=validation.integer(1, 10_000), default=1, metavar="N",
                        help="wait until this many robots are heard from (default 1)")
    parser.add_argument("--timeout", type=validation.number(0.0, 86400.0), default=10.0, metavar="S",
                        help="seconds to wait for the robots (default 10)")
    parser.add_argument("--settle", type=validation.number(0.0, 60.0), default=1.0, metavar="S",
                        help="seconds to listen once they are heard, for every robot's latest heartbeat and the "
                             "allocations' replay (default 1)")
    add_middleware_arguments(parser)
    add_security_arguments(parser, need_key=False)


def collect(transport: Any, namespace: str, security: Any, robots: int, timeout: float, settle: float) -> Any:
    """A monitor that heard ``robots`` robots (or ``timeout`` passed) and then ``settle`` seconds more."""
    from taskupdate_ros.nodes.monitor import Monitor

    mon = Monitor(transport, namespace, security=security)
    transport.spin(until=lambda: len(mon.robots) >= robots, timeout=timeout)
    transport.spin(timeout=settle)
    return mon


def document(mon: Any, task_id: str | None = None) -> dict[str, Any]:
    from taskupdate_ros.nodes import task_status

    doc = task_status.status(mon.robots, mon.allocations, mon.tasks, task_id)
    task_status.check(doc)
    return doc


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.nodes import task_status

    if args.task_id and validation.id_problem(args.task_id):
        raise TaskUpdateError(f"status: bad task id {args.task_id!r} ({validation.ID_RULE})")
    security = security_from_args(args, None, "status", need_key=False)
    transport = open_transport(args.transport, "taskupdate_status")
    install_sigterm(transport)
    try:
        mon = collect(transport, topic_namespace(args.namespace, transport), security, args.robots, args.timeout,
                      args.settle)
        doc = document(mon, args.task_id)
        if args.task_id and not doc["tasks"]:
            raise TaskUpdateError(f"status: no robot of the {len(mon.robots)} heard from knows task {args.task_id}")
        print(json.dumps(doc, separators=(",", ":")) if args.json else task_status.render(doc), flush=True)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        transport.shutdown()
