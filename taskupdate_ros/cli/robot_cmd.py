"""`taskupdate robot`: run one robot node (also `ros2 run taskupdate_ros robot_node` with parameters)."""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Sequence
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import (
    add_node_arguments,
    install_sigterm,
    open_transport,
    require_transport,
    security_from_args,
    setup_logging,
)
from taskupdate_ros.cli.budget_args import add_budget_arguments
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport import base

MAX_PERIOD = 86400.0  # a day: larger durations are a typo
DURATION = validation.number(0.0, MAX_PERIOD, exclusive_minimum=True)

# the flags of `taskupdate robot` made from the parameter table (nodes/ros_params.py), in --help order
NODE_FLAGS = ("step_period", "mode", "wait_at_step")
PERIOD_FLAGS = ("liveness_timeout", "token_retry", "stall_timeout", "startup_grace", "forget_after", "event_rate")
QUEUE_FLAGS = ("max_queued_per_operator", "max_queued")
TUNING_FLAGS = NODE_FLAGS + PERIOD_FLAGS + QUEUE_FLAGS  # shared with `taskupdate team`
EXECUTOR_FLAGS = ("executor", "step_timeout_factor", "nav2_action",  # the plan's steps on a body (docs/EXECUTION.md)
                  "return_factor")
STATE_FLAGS = ("max_clock_offset", "state_dir")  # one robot's own (a team process has no single state directory)


def flag_type(spec: Any) -> Callable[[str], Any]:
    """The argparse ``type=`` of a parameter's flag: the parameter's own check (ParamSpec.from_text), so a
    flag and ``ros2 param set`` refuse the same values in the same words."""
    from taskupdate_ros.nodes.ros_params import ParamError

    def parse(text: str) -> Any:
        try:
            return spec.from_text(text)
        except ParamError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = spec.type.__name__
    return parse


def add_param_arguments(parser: Any, names: Sequence[str], ros: bool = True, fill_defaults: bool = False) -> None:
    """One flag per parameter of ``names`` (``--step-period`` for step_period), typed, checked and described
    by its ParamSpec; absent: ``None`` (the parameter's default; ``fill_defaults``: that default itself).
    ``ros``: a robot's command (the help names the ROS parameter and says which are live)."""
    from taskupdate_ros.nodes.ros_params import SPECS

    for name in names:
        spec = SPECS[name]
        metavar = ("{" + ",".join(spec.choices) + "}" if spec.choices
                   else {float: "X", int: "N"}.get(spec.type, "TEXT"))
        limits = "" if spec.choices else spec.constraints()  # (choices: the metavar lists them)
        about = spec.description if ros else re.sub(r"\s*\((live|read-only)[^)]*\)", "", spec.description)
        text = f"{about}{'; ' + limits if limits else ''} (default {spec.default}" + (
            f"; ROS parameter {name})" if ros else ")")
        parser.add_argument(spec.flag, type=flag_type(spec), default=spec.default if fill_defaults else None,
                            metavar=metavar,
                            help=text.replace("%", "%%"))


def add_period_arguments(parser: argparse.ArgumentParser) -> None:
    """The reliability periods (docs/RELIABILITY.md), shared with `taskupdate team`; None: computed default."""
    add_param_arguments(parser, PERIOD_FLAGS)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.usage = "%(prog)s --scenario FILE --robot-id ID [options]"
    parser.epilog = ("example: taskupdate robot --scenario config/paper_example.yaml --robot-id robot1 "
                     "--wait-at-step 1 (one process per robot; README.md)")
    need = parser.add_argument_group("required (here or as ROS parameters scenario, robot_id)")
    need.add_argument("--scenario", metavar="FILE", help="scenario YAML (ROS parameter: scenario)")
    need.add_argument("--robot-id", metavar="ID", help="robot of the scenario this node runs (ROS parameter: robot_id)")
    add_param_arguments(parser, TUNING_FLAGS)
    add_param_arguments(parser, EXECUTOR_FLAGS)
    parser.add_argument("--duration", type=DURATION, default=None, metavar="S",
                        help="exit after this many seconds (default: run until stopped)")
    add_param_arguments(parser, STATE_FLAGS)
    parser.add_argument("--synthesis-in-thread", action="store_true",
                        help="compute tables in a thread of this process instead of a worker process (default: a "
                             "worker process, so heartbeats never wait for synthesis)")
    add_budget_arguments(parser, ros=True)
    add_node_arguments(parser, log_level="INFO")  # security: the ROS parameters keys, key, team, insecure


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
    live = ros_params.LiveParams(values)
    node: RobotNode | None = None
    transport = None
    if chosen == "rclpy":  # parameters (launch file, -p, --params-file) override the command line
        rid = args.robot_id or ros_params.robot_id_from_ros_args(ros_argv()) or ""
        ros = transport = open_transport("rclpy", ros_params.node_name(rid))

        def apply(changes: dict[str, Any]) -> None:
            live.apply(changes, node)
            if node is not None:
                ros.logger.info("parameters set: %s", ", ".join(f"{k}={v!r}" for k, v in changes.items()))

        specs = [replace(spec, default=values[spec.name]) for spec in ros_params.ROBOT_PARAMS]
        try:
            values = transport.declare_parameters(specs, live.refusal, apply)  # type: ignore[attr-defined]
        except TaskUpdateError:
            transport.shutdown()
            raise
        live.values.update(values)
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
                         state_dir=values["state_dir"] or None, **ros_params.node_options(values),
                         voters=_voters(scenario, security),
                         **ros_params.body_options(values))
        transport.logger.info("robot %s up (%s transport, namespace %s, step %.3f s, mode %s, executor %s, %s)",
                              node.robot_id, transport.name, namespace, node.step_period, node.mode,
                              values["executor"],
                              "INSECURE: no signatures" if node.insecure else f"signed, team {security.team.source}")
        transport.spin(timeout=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None:
            if node.body is not None:
                node.body.close()  # a goal in flight is cancelled
            node.close()
        planner.close()  # stops a computation in the worker process at once (SIGTERM / Ctrl-C exit fast)
        transport.shutdown()
    return 0


def _voters(scenario: Any, security: Any) -> list[str] | None:
    """The robots whose majority decides: the scenario's (the team this robot works in), when the team file
    lists them all; otherwise the team file's (None)."""
    team = getattr(security, "team", None)
    ids = list(scenario.robot_ids)
    if team is None:
        return ids  # insecure: the scenario's robots
    return ids if set(ids) <= set(team.robots()) else None
