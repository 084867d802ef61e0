"""`taskupdate robot`: run one robot node (also `ros2 run taskupdate_ros robot_node` with parameters)."""

from __future__ import annotations

import argparse
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import (
    add_log_level_argument,
    add_middleware_arguments,
    install_sigterm,
    open_transport,
    require_transport,
    setup_logging,
)
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE

MAX_PERIOD = 86400.0  # a day: larger periods are a typo
MAX_STEPS = 100_000  # the scenario's new_task.after_steps bound
SECONDS = validation.number(0.0, MAX_PERIOD, exclusive_minimum=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.usage = "%(prog)s --scenario FILE --robot-id ID [options]"
    parser.epilog = ("example: taskupdate robot --scenario config/paper_example.yaml --robot-id robot1 "
                     "--wait-at-step 1 (one process per robot; README.md)")
    need = parser.add_argument_group("required (here or as ROS parameters scenario, robot_id)")
    need.add_argument("--scenario", metavar="FILE", help="scenario YAML (ROS parameter: scenario)")
    need.add_argument("--robot-id", metavar="ID", help="robot of the scenario this node runs (ROS parameter: robot_id)")
    parser.add_argument("--step-period", type=SECONDS, default=None, metavar="S",
                        help="seconds per simulated execution step (default 0.2; ROS parameter: step_period)")
    parser.add_argument("--mode", choices=("token", "token+optimal"), default=None,
                        help="allocation mode when this robot is the last holder (default token; ROS parameter: mode)")
    parser.add_argument("--wait-at-step", type=validation.integer(0, MAX_STEPS, allow_negative_one=True),
                        default=None, metavar="N",
                        help="execute N steps, then hold until a new task arrives (the paper's scenario: "
                             "new_task.after_steps; ROS parameter: wait_at_step; default -1 = never hold)")
    parser.add_argument("--liveness-timeout", type=SECONDS, default=None, metavar="S",
                        help="seconds without a heartbeat before a robot counts as gone (default max(3, 10 steps))")
    parser.add_argument("--token-retry", type=SECONDS, default=None, metavar="S",
                        help="seconds before a token hand-over nobody passed on is sent again "
                             "(default max(1, 5 steps))")
    parser.add_argument("--stall-timeout", type=SECONDS, default=None, metavar="S",
                        help="seconds without token progress before the coordinator recovers a token whose sender is "
                             "lost too (default liveness timeout + 2 token retries; docs/RELIABILITY.md)")
    parser.add_argument("--startup-grace", type=validation.number(0.0, MAX_PERIOD), default=None, metavar="S",
                        help="seconds a (re)started or reconnected robot listens before it starts a token or "
                             "publishes an allocation (default min(2, liveness timeout))")
    parser.add_argument("--duration", type=SECONDS, default=None, metavar="S",
                        help="exit after this many seconds (default: run until stopped)")
    add_log_level_argument(parser)
    add_middleware_arguments(parser)


def check_parameters(params: dict[str, Any]) -> dict[str, Any]:
    """ROS parameters (``-p name:=value``, a launch file) get the checks argparse gives the flags: one line."""
    checks = {"step_period": SECONDS, "liveness_timeout": SECONDS, "token_retry": SECONDS, "stall_timeout": SECONDS,
              "startup_grace": validation.number(0.0, MAX_PERIOD)}
    out = dict(params)
    for name, check in checks.items():
        value = params[name]
        if name != "step_period" and value == -1:  # -1: not given, the computed default
            continue
        try:
            if isinstance(value, bool):
                raise argparse.ArgumentTypeError(f"not a number: {value!r}")
            out[name] = check(str(value))
        except argparse.ArgumentTypeError as exc:
            raise TaskUpdateError(f"robot: ROS parameter {name}: {exc}") from None
    try:
        out["wait_at_step"] = validation.integer(0, MAX_STEPS, allow_negative_one=True)(str(params["wait_at_step"]))
    except argparse.ArgumentTypeError as exc:
        raise TaskUpdateError(f"robot: ROS parameter wait_at_step: {exc}") from None
    for name in ("robot_id", "scenario", "namespace", "mode"):
        if not isinstance(params[name], str):
            raise TaskUpdateError(f"robot: ROS parameter {name}: expected a string, got {params[name]!r}")
    return out


def _optional(value: float | None) -> float:
    """A period for the ROS parameter table: -1.0 = not given (the library computes its default)."""
    return -1.0 if value is None else float(value)


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.robot import MODES, RobotNode
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

    chosen = require_transport(args.transport)  # looked up at run time (tests patch it)
    params: dict[str, Any] = {"robot_id": args.robot_id or "", "scenario": args.scenario or "",
              "namespace": args.namespace or DEFAULT_NAMESPACE,
              "step_period": float(args.step_period if args.step_period is not None else 0.2),
              "mode": args.mode or "token",
              "wait_at_step": int(args.wait_at_step if args.wait_at_step is not None else -1),
              "liveness_timeout": _optional(args.liveness_timeout),
              "token_retry": _optional(args.token_retry),  # default: ReliabilityConfig's max(1 s, 5 steps)
              "stall_timeout": _optional(args.stall_timeout),
              "startup_grace": _optional(args.startup_grace)}
    transport = None
    if chosen == "rclpy":  # parameters (e.g. from a launch file) override the command line
        transport = open_transport("rclpy", f"taskupdate_{params['robot_id'] or 'robot'}", parameters=params)
        params = check_parameters({k: transport.parameter(k) for k in params})  # type: ignore[attr-defined]
    if not params["scenario"] or not params["robot_id"]:
        from taskupdate_ros.cli._common import ros_argv

        if chosen != "rclpy" and ros_argv() and "-p" in (ros_argv() or []):
            raise TaskUpdateError(f"robot: --ros-args -p sets ROS parameters, which need the rclpy transport "
                                  f"(this is {chosen}: rclpy is not importable or not chosen); give --scenario "
                                  "and --robot-id instead, or source ROS 2 Jazzy")
        raise TaskUpdateError("robot: --scenario and --robot-id (or ROS parameters scenario, robot_id) are required")
    if params["mode"] not in MODES:
        raise TaskUpdateError(f"robot: unknown mode {params['mode']!r}")
    setup_logging(args.log_level, f"{params['robot_id']} ")
    scenario = load_scenario(params["scenario"])
    planner = ScenarioPlanner(scenario, params["robot_id"])
    if transport is None:
        transport = open_transport(chosen, f"taskupdate_{params['robot_id']}")
    install_sigterm(transport)
    try:
        node = RobotNode(transport, planner, params["namespace"], float(params["step_period"]), params["mode"],
                         liveness_timeout=None if params["liveness_timeout"] < 0 else float(params["liveness_timeout"]),
                         wait_at_step=None if int(params["wait_at_step"]) < 0 else int(params["wait_at_step"]),
                         token_retry=None if params["token_retry"] < 0 else float(params["token_retry"]),
                         stall_timeout=None if params["stall_timeout"] < 0 else float(params["stall_timeout"]),
                         startup_grace=None if params["startup_grace"] < 0 else float(params["startup_grace"]))
        transport.logger.info("robot %s up (%s transport, namespace %s, step %.3f s, mode %s)", node.robot_id,
                              transport.name, params["namespace"], node.step_period, node.mode)
        transport.spin(timeout=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        transport.shutdown()
    return 0
