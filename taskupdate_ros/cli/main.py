"""The `taskupdate` command: one sub-command per module, imported only when used.

Every sub-command module in this package defines ``add_arguments(parser)`` and
``run(args) -> int``.  User errors (:class:`TaskUpdateError`, and bad flags) print one line and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from taskupdate_ros.errors import TaskUpdateError

# name -> (module under taskupdate_ros.cli, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "ltl2ba": ("ltl2ba_cmd", "translate LTL formulas to Büchi automata (HOA, dot, stats)"),
    "synth": ("synth_cmd", "satisfiability vector, cost table and behaviours of one robot"),
    "plot": ("plot_cmd", "draw a robot's original and updated trajectories"),
    "plan": ("plan_cmd", "offline: execute, synthesize every robot and allocate the new task"),
    "experiment": ("experiment_cmd", "the paper's allocation experiments (robots / tasks sweeps)"),
    "robot": ("robot_cmd", "run one robot node"),
    "team": ("team_cmd", "run many robot nodes in one process (one transport, shared synthesis workers)"),
    "inject": ("inject_cmd", "publish a new task (LTL sub-tasks) to the running robots"),
    "watch": ("watch_cmd", "live view of robots, token and allocations"),
    "status": ("status_cmd", "where every task stands: queued, pricing, allocated, executing, done, cancelled"),
    "cancel": ("cancel_cmd", "withdraw a task or some of its sub-tasks (signed by an operator)"),
    "dashboard": ("dashboard_cmd", "live web page of the team (map, plans, allocations, events; inject as operator)"),
    "demo": ("demo_cmd", "start one process per robot, inject the new task, watch until done"),
    "simulate": ("simulate_cmd", "play every robot's body over the topic interface (robots run --executor topic)"),
    "keys": ("keys_cmd", "make the team's keys: `keys init SCENARIO --out DIR` (Ed25519, team file)"),
}


# the sub-commands that talk to a middleware: ROS_DOMAIN_ID is checked before any of them starts
MIDDLEWARE_COMMANDS = ("robot", "team", "inject", "watch", "status", "cancel", "dashboard", "demo", "simulate")

DESCRIPTION = """\
Automated task updates of LTL specifications for a team of heterogeneous robots: each robot computes
which sub-tasks of a new task it can add to its current one and at what cost, and the team allocates
them by passing a token.  Offline: ltl2ba, synth, plot, plan, experiment.  Distributed (one process
per robot, over DDS or ROS 2): robot, inject, watch, dashboard; demo runs the whole example."""

EPILOG = """\
examples:
  taskupdate demo config/paper_example.yaml                   the paper's example, end to end
  taskupdate plan config/paper_example.yaml                   allocate its new task offline
  taskupdate synth config/paper_example.yaml --robot robot1   one robot's tables and behaviours
  taskupdate COMMAND --help                                   the options of COMMAND
scenario files: docs/SCENARIOS.md; bad input is one line on stderr and exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``<prog>: error: <problem>``) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Shows each option's default unless its help already names it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if ("default" not in text and action.default not in (None, False, "", [], argparse.SUPPRESS)
                and action.option_strings and action.nargs != 0):
            text += " (default: %(default)s)"
        return text


def version() -> str:
    from taskupdate_ros import __version__

    return f"taskupdate {__version__} (taskupdate_ros)"


def build_parser(argv: list[str]) -> tuple[argparse.ArgumentParser, str | None]:
    parser = Parser(prog="taskupdate", description=DESCRIPTION, epilog=EPILOG, formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text, formatter_class=HelpFormatter)
        if name == chosen:  # import only the module that will run
            mod = importlib.import_module(f"taskupdate_ros.cli.{module}")
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser, chosen


# The process argv including ``--ros-args ...``, kept for rclpy.init (parameters, remappings) when the
# command line carried ROS arguments (``ros2 run`` / ``ros2 launch``); argparse never sees them.
ROS_ARGV: list[str] | None = None


def main(argv: list[str] | None = None) -> int:
    global ROS_ARGV
    argv = sys.argv[1:] if argv is None else argv
    if "--ros-args" in argv:
        ROS_ARGV = [sys.argv[0], *argv]
        argv = _strip_ros_args(argv)
    try:
        parser, _ = build_parser(argv)
        args = parser.parse_args(argv)
        if not getattr(args, "_run", None):
            parser.print_help()
            return 2
        if args.command in MIDDLEWARE_COMMANDS:
            from taskupdate_ros.validation import domain_id_from_env

            domain_id_from_env()  # before any process, participant or file is started
        return int(args._run(args) or 0)
    except TaskUpdateError as exc:
        print(f"taskupdate: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except RecursionError:  # a bound missed somewhere: still one line, never a traceback
        print("taskupdate: error: input nested too deeply", file=sys.stderr)
        return 2


def _entry(command: str) -> int:
    """A ROS 2 entry point: ``sys.argv`` (possibly with ``--ros-args``) runs sub-command ``command``."""
    global ROS_ARGV
    if "--ros-args" in sys.argv[1:]:
        ROS_ARGV = list(sys.argv)
    return main([command, *_strip_ros_args(sys.argv[1:])])


def _strip_ros_args(argv: list[str]) -> list[str]:
    """Drop ``--ros-args ...`` (appended by ros2 launch) up to an optional ``--``."""
    if "--ros-args" not in argv:
        return argv
    i = argv.index("--ros-args")
    rest = argv[i + 1:]
    tail = rest[rest.index("--") + 1:] if "--" in rest else []
    return argv[:i] + tail


def robot_node_entry() -> int:
    """`ros2 run taskupdate_ros robot_node`."""
    return _entry("robot")


def inject_entry() -> int:
    """`ros2 run taskupdate_ros inject_task`."""
    return _entry("inject")


def watch_entry() -> int:
    """`ros2 run taskupdate_ros watch`."""
    return _entry("watch")


def simulate_entry() -> int:
    """`ros2 run taskupdate_ros simulate SCENARIO`."""
    return _entry("simulate")


if __name__ == "__main__":
    sys.exit(main())
