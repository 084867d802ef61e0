"""`taskupdate robot`: run one robot node (also `ros2 run taskupdate_ros robot_node` with parameters)."""

from __future__ import annotations

import argparse
from typing import Any

from taskupdate_ros.cli._common import add_middleware_arguments, install_sigterm, open_transport, setup_logging
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport import base
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", help="scenario YAML (ROS parameter: scenario)")
    parser.add_argument("--robot-id", help="robot of the scenario this node runs (ROS parameter: robot_id)")
    parser.add_argument("--step-period", type=float, default=None,
                        help="seconds per simulated execution step (default 0.2; ROS parameter: step_period)")
    parser.add_argument("--mode", choices=("token", "token+optimal"), default=None,
                        help="allocation mode when this robot is the last holder (default token; ROS parameter: mode)")
    parser.add_argument("--wait-at-step", type=int, default=None, metavar="N",
                        help="execute N steps, then hold until a new task arrives (the paper's scenario: "
                             "new_task.after_steps; ROS parameter: wait_at_step, -1 = never)")
    parser.add_argument("--liveness-timeout", type=float, default=None,
                        help="seconds without a heartbeat before a robot counts as gone (default max(3, 10 steps))")
    parser.add_argument("--token-retry", type=float, default=None,
                        help="seconds before a token hand-over nobody passed on is sent again (default 2)")
    parser.add_argument("--stall-timeout", type=float, default=None,
                        help="seconds without token progress before the coordinator recovers a token whose sender is "
                             "lost too (default liveness timeout + 2 token retries; docs/RELIABILITY.md)")
    parser.add_argument("--startup-grace", type=float, default=None,
                        help="seconds a (re)started or reconnected robot listens before it starts a token or "
                             "publishes an allocation (default min(2, liveness timeout))")
    parser.add_argument("--max-queued-per-operator", type=int, default=None, metavar="N",
                        help="as the team's sequencer, admit at most N unallocated tasks per operator (new_task "
                             "sender); the excess is rejected with task_rejected (default 32; ROS parameter: "
                             "max_queued_per_operator)")
    parser.add_argument("--max-queued", type=int, default=None, metavar="N",
                        help="as the sequencer, admit at most N unallocated tasks in total (default 128; ROS "
                             "parameter: max_queued)")
    parser.add_argument("--duration", type=float, default=None, help="exit after this many seconds (tests)")
    parser.add_argument("--log-level", default="INFO")
    add_middleware_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.robot import MODES, RobotNode
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
    from taskupdate_ros.nodes.task_order import DEFAULT_PER_OPERATOR, DEFAULT_TOTAL, AdmissionLimits

    chosen = base.resolve_transport_name(args.transport)  # looked up at run time (tests patch it)
    params: dict[str, Any] = {"robot_id": args.robot_id or "", "scenario": args.scenario or "",
              "namespace": args.namespace or DEFAULT_NAMESPACE,
              "step_period": float(args.step_period if args.step_period is not None else 0.2),
              "mode": args.mode or "token",
              "wait_at_step": int(args.wait_at_step if args.wait_at_step is not None else -1),
              "liveness_timeout": float(args.liveness_timeout if args.liveness_timeout is not None else -1.0),
              "token_retry": float(args.token_retry if args.token_retry is not None else 2.0),
              "stall_timeout": float(args.stall_timeout if args.stall_timeout is not None else -1.0),
              "startup_grace": float(args.startup_grace if args.startup_grace is not None else -1.0),
              "max_queued_per_operator": int(args.max_queued_per_operator if args.max_queued_per_operator is not None
                                             else DEFAULT_PER_OPERATOR),
              "max_queued": int(args.max_queued if args.max_queued is not None else DEFAULT_TOTAL)}
    transport = None
    if chosen == "rclpy":  # parameters (e.g. from a launch file) override the command line
        transport = open_transport("rclpy", f"taskupdate_{params['robot_id'] or 'robot'}", parameters=params)
        params = {k: transport.parameter(k) for k in params}  # type: ignore[attr-defined]
    if not params["scenario"] or not params["robot_id"]:
        raise TaskUpdateError("robot: --scenario and --robot-id (or ROS parameters scenario, robot_id) are required")
    if params["mode"] not in MODES:
        raise TaskUpdateError(f"robot: unknown mode {params['mode']!r}")
    admission = AdmissionLimits(int(params["max_queued_per_operator"]), int(params["max_queued"]))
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
                         token_retry=float(params["token_retry"]),
                         stall_timeout=None if params["stall_timeout"] < 0 else float(params["stall_timeout"]),
                         startup_grace=None if params["startup_grace"] < 0 else float(params["startup_grace"]),
                         admission=admission)
        transport.logger.info("robot %s up (%s transport, namespace %s, step %.3f s, mode %s)", node.robot_id,
                              transport.name, params["namespace"], node.step_period, node.mode)
        transport.spin(timeout=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        transport.shutdown()
    return 0
