"""Options and helpers shared by the middleware sub-commands (robot, team, inject, watch, dashboard, simulate, demo)."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from pathlib import Path
from typing import Any

from taskupdate_ros import resources
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, TRANSPORTS, Transport, make_transport


def add_middleware_arguments(parser: argparse.ArgumentParser) -> None:
    from taskupdate_ros.validation import namespace

    parser.add_argument("--namespace", type=namespace, default=None,
                        help=f"topic namespace (default {DEFAULT_NAMESPACE})")
    parser.add_argument("--transport", choices=TRANSPORTS, default=None,
                        help="auto (rclpy if it imports, else dds), rclpy, dds or local; "
                             "default $TASKUPDATE_TRANSPORT or auto")


LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def add_log_level_argument(parser: argparse.ArgumentParser, default: str = "INFO") -> None:
    parser.add_argument("--log-level", type=str.upper, choices=LOG_LEVELS, default=default,
                        help=f"log messages of this level and above go to stderr (default {default})")


def add_node_arguments(parser: argparse.ArgumentParser, need_key: bool = True, log_level: str | None = None) -> None:
    """The options of a command that joins the team: ``--log-level`` (where ``log_level`` gives its default),
    ``--namespace`` and ``--transport``, the keys (``need_key``: this member's own private key too)."""
    if log_level is not None:
        add_log_level_argument(parser, log_level)
    add_middleware_arguments(parser)
    add_security_arguments(parser, need_key)


def require_transport(name: str | None) -> str:
    """The transport that ``name`` (or ``$TASKUPDATE_TRANSPORT``) picks, checked to be usable before anything
    starts: rclpy asked for where it does not import is one clear line, not a ModuleNotFoundError."""
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.transport.base import resolve_transport_name

    where = f"--transport {name}" if name else f"TASKUPDATE_TRANSPORT={os.environ.get('TASKUPDATE_TRANSPORT', '')}"
    try:
        chosen = resolve_transport_name(name)
    except TaskUpdateError as exc:
        raise TaskUpdateError(f"{where}: {exc}") from None
    if chosen == "rclpy":
        try:
            import rclpy  # noqa: F401
        except ImportError:
            raise TaskUpdateError(f"{where}: rclpy is not importable (source a ROS 2 Jazzy setup.bash first, "
                                  "or use --transport dds)") from None
    return chosen
def add_security_arguments(parser: argparse.ArgumentParser, need_key: bool = True) -> None:
    """--keys / --key / --team / --insecure (docs/RELIABILITY.md, "Threat model")."""
    g = parser.add_argument_group("keys (default: the keystore in $TASKUPDATE_KEYS)")
    g.add_argument("--keys", default=None, metavar="DIR",
                   help="keystore made by `taskupdate keys init`: DIR/team.yaml" + (" and DIR/<id>.key" if need_key
                                                                                     else ""))
    if need_key:
        g.add_argument("--key", default=None, metavar="FILE", help="this member's private key file (with --team)")
    g.add_argument("--team", default=None, metavar="FILE", help="the team file (public keys and roles)")
    g.add_argument("--insecure", action="store_true",
                   help="no signatures: send unsigned, believe everything (interop experiments only; "
                        "also TASKUPDATE_INSECURE=1)")


def security_from_args(args: argparse.Namespace, member: str | None, what: str, need_key: bool = True,
                       params: dict[str, Any] | None = None) -> Any:
    """The :class:`~taskupdate_ros.security.Security` of a command: flags (or ROS parameters ``keys``,
    ``key``, ``team``, ``insecure``), then ``$TASKUPDATE_KEYS`` / ``$TASKUPDATE_INSECURE``."""
    from taskupdate_ros.security import load_security

    p = params or {}
    insecure = bool(getattr(args, "insecure", False) or p.get("insecure")
                    or os.environ.get("TASKUPDATE_INSECURE", "") not in ("", "0"))
    return load_security(member=member, keys_dir=getattr(args, "keys", None) or p.get("keys") or None,
                         key_file=getattr(args, "key", None) or p.get("key") or None,
                         team_file=getattr(args, "team", None) or p.get("team") or None,
                         insecure=insecure, need_key=need_key, what=what)


def setup_logging(level: str = "INFO", prefix: str = "") -> None:
    logging.basicConfig(level=getattr(logging, level.upper(), logging.INFO), stream=sys.stderr,
                        format=f"[%(asctime)s] {prefix}%(levelname)s %(message)s", datefmt="%H:%M:%S")


def ros_argv() -> list[str] | None:
    """The full argv (with ``--ros-args``) for rclpy.init, as recorded by the CLI entry."""
    from taskupdate_ros.cli import main as cli_main

    if cli_main.ROS_ARGV is not None:
        return cli_main.ROS_ARGV
    # `python -m taskupdate_ros.cli.main ... --ros-args ...` ran main() as __main__, another module object
    return list(sys.argv) if "--ros-args" in sys.argv[1:] else None


def open_transport(name: str | None, node_name: str, **kwargs: Any) -> Transport:
    require_transport(name)
    if name is None or name == "auto" or name == "rclpy":
        from taskupdate_ros.transport.base import resolve_transport_name

        if resolve_transport_name(name) == "rclpy":
            kwargs.setdefault("ros_args", ros_argv())
    return make_transport(name, node_name, **kwargs)


def topic_namespace(explicit: str | None, transport: Transport) -> str:
    """``--namespace`` if given, else the node's (rclpy: ``-r __ns:=``) or the ROS arguments' ``__ns``,
    else /taskupdate: robot, inject and watch agree on it (``transport.base.choose_namespace``)."""
    from taskupdate_ros.transport.base import choose_namespace

    return choose_namespace(explicit, transport, ros_argv())


def open_node(name: str | None, node_name: str, namespace: str | None = None,
              **kwargs: Any) -> tuple[Transport, str]:
    """A command's transport (``name``: ``--transport``, checked usable first) with SIGTERM ending its spin, and
    the topic namespace its nodes use (:func:`topic_namespace` of ``--namespace``).  The caller shuts it down."""
    transport = open_transport(name, node_name, **kwargs)
    install_sigterm(transport)
    try:
        return transport, topic_namespace(namespace, transport)
    except BaseException:
        transport.shutdown()
        raise


def install_sigterm(transport: Transport) -> None:
    """SIGTERM stops spinning cleanly (SIGINT raises KeyboardInterrupt, handled by the callers).

    Not where the middleware handles signals itself (rclpy: its SIGTERM handler shuts the context down and
    ``spin`` returns False); ``signal.signal`` would replace that handler and take SIGTERM away from rclpy."""
    if transport.handles_signals:
        return
    try:
        signal.signal(signal.SIGTERM, lambda *_: transport.shutdown())
    except ValueError:  # not the main thread
        pass


LARGE_HOST = 50  # DDS participants on one host above which config/cyclonedds_large_team.xml is added (robot_env)


def localhost_config() -> Path | None:
    """config/cyclonedds_localhost.xml from the source tree or the install share/ (None if absent)."""
    return resources.config_path("cyclonedds_localhost.xml")


def localhost_uri(participants: int = 0) -> str | None:
    """The CYCLONEDDS_URI for ``participants`` DDS participants on this host: the loopback configuration, and above
    LARGE_HOST of them config/cyclonedds_large_team.xml after it (a 1 s RTPS heartbeat interval: 75-100 idle
    participants left Cyclone's 100 ms one saturated for good after a busy start, bench/dds_idle.py).  None if the
    loopback configuration is not installed."""
    base = localhost_config()
    if base is None:
        return None
    large = resources.config_path("cyclonedds_large_team.xml") if participants > LARGE_HOST else None
    return base.as_uri() + ("," + large.as_uri() if large is not None else "")


def node_suffix() -> str:
    return str(os.getpid())
