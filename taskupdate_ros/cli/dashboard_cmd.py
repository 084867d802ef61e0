"""`taskupdate dashboard`: a live web page of the team (map, robots, plans, token, allocations, events, inject).

The same monitor as `watch`, over any transport; the web library (aiohttp) is imported only here.  With an
operator key (the keystore's ``operator`` member, ``--as``, or ``--key``/``--team``) the page can inject
tasks, signed with that key; without one it is read-only and says so.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from typing import TYPE_CHECKING, Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import add_node_arguments, open_node, require_transport, security_from_args
from taskupdate_ros.errors import TaskUpdateError

if TYPE_CHECKING:
    from taskupdate_ros.security import Security


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?", default=None, metavar="SCENARIO",
                        help="scenario YAML: the map (positions, moves, costs) and the propositions a new task "
                             "may use (without it, regions appear as robots report them, propositions unchecked)")
    parser.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                        help="address to listen on (default 127.0.0.1; anything else warns: the page signs "
                             "tasks as the operator)")
    parser.add_argument("--port", type=validation.integer(0, 65535), default=8080, metavar="N",
                        help="TCP port (default 8080; 0: any free port, printed)")
    parser.add_argument("--batch", type=validation.number(0.02, 5.0), default=0.1, metavar="S",
                        help="seconds between two updates of the page at most (default 0.1)")
    parser.add_argument("--lost-after", type=validation.number(0.1, 3600.0), default=3.0, metavar="S",
                        help="show a robot lost after this many seconds without a heartbeat (default 3)")
    parser.add_argument("--read-only", action="store_true", help="no inject form, even with an operator key")
    add_node_arguments(parser)
    parser.add_argument("--as", dest="member", default=None, metavar="ID",
                        help="the operator whose key signs injected tasks (default: the --key's owner, else "
                             "operator)")


def operator_security(args: argparse.Namespace) -> tuple[Security | None, str | None]:
    """(the Security that signs injected tasks, or None) and why the page is read-only."""
    from taskupdate_ros.security import KeyError_

    if args.read_only:
        return None, "read-only: started with --read-only"
    member = args.member or (None if args.key else "operator")
    try:
        sec = security_from_args(args, member, "dashboard")
    except KeyError_ as exc:
        if args.key or args.member:  # asked for a key explicitly: its problem is an error
            raise
        return None, f"read-only: no operator key ({exc})"
    return sec, None


def run(args: argparse.Namespace) -> int:
    try:
        import aiohttp  # noqa: F401
    except ImportError:
        raise TaskUpdateError("dashboard: the aiohttp package is not installed (pip install aiohttp)") from None
    from taskupdate_ros.dashboard.hub import Hub
    from taskupdate_ros.dashboard.pump import Pump
    from taskupdate_ros.dashboard.server import is_loopback, serve
    from taskupdate_ros.dashboard.state import map_model

    require_transport(args.transport)
    scenario = None
    if args.scenario:
        from taskupdate_ros.model import load_scenario

        scenario = load_scenario(args.scenario)
    reader = security_from_args(args, None, "dashboard", need_key=False)
    operator, why = operator_security(args)
    if not is_loopback(args.bind):
        print(f"dashboard: WARNING: listening on {args.bind}, not loopback: anyone who can reach this port sees the "
              "team" + ("" if operator is None else " and can inject tasks signed with the operator's key")
              + "; prefer --bind 127.0.0.1 and an SSH tunnel", file=sys.stderr, flush=True)
    if why:
        print(f"dashboard: {why}", file=sys.stderr, flush=True)
    if reader.insecure:
        print("dashboard: INSECURE: messages are not verified" + ("" if operator is None else
              ", injected tasks are sent unsigned"), file=sys.stderr, flush=True)
    model = map_model(scenario)
    transport, namespace = open_node(args.transport, "taskupdate_dashboard", args.namespace)
    try:
        op_name = None if operator is None else (getattr(operator, "member", None) or "operator")
        hello = {"map": model.to_json(), "namespace": namespace, "operator": op_name, "read_only_reason": why,
                 "insecure": bool(reader.insecure), "batch": args.batch, "lost_after": args.lost_after}
        hub = Hub(hello)
        loop = asyncio.new_event_loop()

        def on_frame(version: int, text: str, events: list[dict[str, Any]]) -> None:  # on the pump thread
            loop.call_soon_threadsafe(hub.post, version, text, events)

        pump = Pump(transport, namespace, model, reader, operator, on_frame, batch=args.batch,
                    lost_after=args.lost_after)
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, stop.set)
            except (NotImplementedError, RuntimeError, ValueError):
                pass
        pump.start()

        def ready(url: str) -> None:
            print(f"dashboard: {url} ({'operator ' + op_name if op_name else 'read-only'}; namespace {namespace}, "
                  f"transport {transport.name})", flush=True)

        try:
            loop.run_until_complete(serve(pump, hub, args.bind, args.port, op_name, model, stop, ready))
        except OSError as exc:
            raise TaskUpdateError(f"dashboard: cannot listen on {args.bind}:{args.port}: "
                                  f"{exc.strerror or exc}") from None
        finally:
            pump.stop()
            loop.close()
        if pump.error is not None:
            raise TaskUpdateError(f"dashboard: the transport loop failed: {pump.error}")
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        transport.shutdown()
