"""`taskupdate robot`: run one robot node (also `ros2 run taskupdate_ros robot_node` with parameters)."""

from __future__ import annotations

import argparse
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import (
    add_log_level_argument,
    add_middleware_arguments,
    add_security_arguments,
    install_sigterm,
    open_transport,
    require_transport,
    security_from_args,
    setup_logging,
)
from taskupdate_ros.cli.budget_args import add_budget_arguments
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport import base

MAX_PERIOD = 86400.0  # a day: larger periods are a typo
MAX_STEPS = 100_000  # the scenario's new_task.after_steps bound
SECONDS = validation.number(0.0, MAX_PERIOD, exclusive_minimum=True)


def add_period_arguments(parser: argparse.ArgumentParser) -> None:
    """The reliability periods (docs/RELIABILITY.md), shared with `taskupdate team`; None: computed default."""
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
                        help="allocation mode when this robot is the last holder (default token+optimal: "
                             "the team allocation, within 1%% of the optimum; token: Alg. 3; ROS parameter: mode)")
    parser.add_argument("--wait-at-step", type=validation.integer(0, MAX_STEPS, allow_negative_one=True),
                        default=None, metavar="N",
                        help="execute N steps, then hold until a new task arrives (the paper's scenario: "
                             "new_task.after_steps; ROS parameter: wait_at_step; default -1 = never hold)")
    parser.add_argument("--executor", choices=("sim", "topic", "nav2"), default=None,
                        help="who executes the plan's steps: sim (default: one step per step period, no body), topic "
                             "(a robot stack on <ns>/<robot_id>/step_command and step_feedback, e.g. `taskupdate "
                             "simulate`) or nav2 (NavigateToPose goals; docs/EXECUTION.md; ROS parameter: executor)")
    parser.add_argument("--step-timeout-factor", type=validation.number(0.001, 86400.0), default=None, metavar="S",
                        help="with a body: a step's time bound is its model cost times S seconds, at least 2 s "
                             "(default 30; ROS parameter: step_timeout_factor)")
    parser.add_argument("--nav2-action", default=None, metavar="NAME",
                        help="executor nav2: the NavigateToPose action (default /<robot_id>/navigate_to_pose; ROS "
                             "parameter: nav2_action)")
    add_period_arguments(parser)
    parser.add_argument("--forget-after", type=SECONDS, default=None, metavar="S",
                        help="seconds a lost robot stays in the team the quorum is counted in "
                             "(default max(30, 10 liveness timeouts))")
    parser.add_argument("--event-rate", type=validation.number(0.1, 10000.0), default=None, metavar="N",
                        help="invalid_message / error events per second at most (default 20)")
    parser.add_argument("--duration", type=SECONDS, default=None, metavar="S",
                        help="exit after this many seconds (default: run until stopped)")
    parser.add_argument("--max-queued-per-operator", type=validation.integer(1, 1_000_000), default=None, metavar="N",
                        help="as the team's sequencer, admit at most N unallocated tasks per operator (new_task "
                             "sender); the excess is rejected with task_rejected (default 32; ROS parameter: "
                             "max_queued_per_operator)")
    parser.add_argument("--max-queued", type=validation.integer(1, 1_000_000), default=None, metavar="N",
                        help="as the sequencer, admit at most N unallocated tasks in total (default 128; ROS "
                             "parameter: max_queued)")
    parser.add_argument("--synthesis-in-thread", action="store_true",
                        help="compute tables in a thread of this process instead of a worker process (default: a "
                             "worker process, so heartbeats never wait for synthesis)")
    add_budget_arguments(parser)
    add_log_level_argument(parser)
    add_middleware_arguments(parser)
    add_security_arguments(parser)  # ROS parameters: keys, key, team, insecure


def cli_values(args: argparse.Namespace) -> dict[str, Any]:
    """The parameter values the command line gives (ros_params defaults where a flag is absent)."""
    from taskupdate_ros.nodes import ros_params

    values = ros_params.defaults()
    for spec in ros_params.ROBOT_PARAMS:
        given = getattr(args, spec.name, None)
        if given is not None:
            values[spec.name] = spec.type(given)
    return values


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from taskupdate_ros.cli._common import ros_argv
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes import ros_params
    from taskupdate_ros.nodes.robot import RobotNode
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

    chosen = require_transport(args.transport)  # looked up at run time (tests patch it)
    values = cli_values(args)
    current = dict(values)
    node: RobotNode | None = None
    transport = None
    if chosen == "rclpy":  # parameters (launch file, -p, --params-file) override the command line
        rid = args.robot_id or ros_params.robot_id_from_ros_args(ros_argv()) or ""
        ros = transport = open_transport("rclpy", ros_params.node_name(rid))

        def validate(changes: dict[str, Any]) -> str | None:
            return ros_params.refusal(changes, current)

        def apply(changes: dict[str, Any]) -> None:
            config, mode = ros_params.applied(changes, current)
            limits = ros_params.admission_applied(changes, current)
            budget = ros_params.budget_applied(changes, current)
            current.update(changes)
            if node is not None:
                node.retune(config, mode, limits)
                if budget is not None and isinstance(node.planner, ScenarioPlanner):
                    node.planner.budget = budget  # the next tables computed (each job carries its budget)
                ros.logger.info("parameters set: %s", ", ".join(f"{k}={v!r}" for k, v in changes.items()))

        specs = [replace(spec, default=values[spec.name]) for spec in ros_params.ROBOT_PARAMS]
        try:
            values = transport.declare_parameters(specs, validate, apply)  # type: ignore[attr-defined]
        except TaskUpdateError:
            transport.shutdown()
            raise
        current.update(values)
    try:
        reason = ros_params.refusal(values, ros_params.defaults(), starting=True)
        if reason is not None:
            raise TaskUpdateError(f"robot: {reason}")
        if not values["scenario"] or not values["robot_id"]:
            argv = ros_argv() or []
            if chosen != "rclpy" and "-p" in argv:
                raise TaskUpdateError(f"robot: --ros-args -p sets ROS parameters, which need the rclpy transport "
                                      f"(this is {chosen}: rclpy is not importable or not chosen); give "
                                      "--scenario and --robot-id instead, or source ROS 2 Jazzy")
            raise TaskUpdateError("robot: --scenario and --robot-id (or ROS parameters scenario, robot_id) "
                                  "are required")
        scenario = load_scenario(values["scenario"])
        security = security_from_args(args, values["robot_id"], f"robot {values['robot_id']}", params=values)
        setup_logging(args.log_level, f"{values['robot_id']} " + ("INSECURE " if security.insecure else ""))
        planner = ScenarioPlanner(scenario, values["robot_id"], budget=ros_params.budget(values),
                                  isolate=not args.synthesis_in_thread)
    except BaseException:
        if transport is not None:
            transport.shutdown()
        raise
    if transport is None:
        transport = open_transport(chosen, ros_params.node_name(values["robot_id"]))
    install_sigterm(transport)
    namespace = base.choose_namespace(values["namespace"], transport, ros_argv())
    try:
        node = RobotNode(transport, planner, namespace, float(values["step_period"]), values["mode"],
                         security=security, admission=ros_params.admission(values),
                         **ros_params.node_options(values), **ros_params.body_options(values))
        transport.logger.info("robot %s up (%s transport, namespace %s, step %.3f s, mode %s, executor %s, %s)",
                              node.robot_id, transport.name, namespace, node.step_period, node.mode,
                              values["executor"],
                              "INSECURE: no signatures" if node.insecure else f"signed, team {security.team.source}")
        transport.spin(timeout=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None and node.body is not None:
            node.body.close()  # a goal in flight is cancelled
        planner.close()  # stops a computation in the worker process at once (SIGTERM / Ctrl-C exit fast)
        transport.shutdown()
    return 0
