"""`taskupdate watch`: live terminal view of robots, token and allocations."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import TYPE_CHECKING

from taskupdate_ros import validation
from taskupdate_ros.cli._common import add_node_arguments, open_node, security_from_args

if TYPE_CHECKING:
    from taskupdate_ros.nodes.monitor import Monitor


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--once", action="store_true",
                        help="print one view once robots are heard from (or after --duration) and exit")
    parser.add_argument("--duration", type=validation.number(0.0, 86400.0), default=None, metavar="S",
                        help="exit after this many seconds (default: run until stopped; with --once 10)")
    parser.add_argument("--interval", type=validation.number(0.01, 3600.0), default=0.5, metavar="S",
                        help="seconds between refreshes (default 0.5)")
    parser.add_argument("--robots", type=validation.integer(1, 10_000), default=1, metavar="N",
                        help="with --once: wait for this many robots (default 1)")
    parser.add_argument("--json", action="store_true", help="print the state as JSON instead of the text view")
    add_node_arguments(parser, need_key=False)


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.nodes.monitor import Monitor

    security = security_from_args(args, None, "watch", need_key=False)
    transport, namespace = open_node(args.transport, "taskupdate_watch", args.namespace)
    tty = sys.stdout.isatty()
    try:
        mon = Monitor(transport, namespace, security=security)
        if args.once:
            transport.spin(until=lambda: len(mon.robots) >= args.robots,
                           timeout=args.duration if args.duration is not None else 10.0)
            transport.spin(timeout=args.interval)  # let the other latest messages arrive
            print(frame(mon, args.json), flush=True)
            return 0
        end = None if args.duration is None else time.monotonic() + args.duration
        while not transport.is_shutdown:
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                break
            transport.spin(timeout=args.interval if left is None else min(args.interval, left))
            text = frame(mon, args.json)
            print(("\x1b[H\x1b[2J" if tty and not args.json else "") + text + ("" if tty else "\n"), flush=True)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        transport.shutdown()


def frame(mon: Monitor, as_json: bool) -> str:
    if as_json:
        return json.dumps({"robots": mon.robots, "token": mon.token, "last_allocation": mon.last_allocation},
                          separators=(",", ":"))
    return mon.render()
