"""`taskupdate simulate SCENARIO`: play every robot's body over the topic interface (docs/EXECUTION.md).

Run it beside robots started with ``--executor topic``: each robot's steps arrive on
``<ns>/<robot_id>/step_command``; the simulator moves the robot between region poses at ``--speed`` and answers
on ``<ns>/<robot_id>/step_feedback`` (progress with the pose on the way, done, failed).  Failures from flags
(``--fail-move``, ``--misroute``, ``--block``) or drawn from a seeded schedule (``--failure-rate`` with
``--seed``).  Signed as each robot's body (``<robot_id>.body``: `taskupdate keys init --bodies`); where rclpy is
the transport it also publishes each robot's pose as geometry_msgs/PoseStamped on ``<ns>/<robot_id>/pose``, and
where nav2_msgs imports too it serves ``nav2_msgs/action/NavigateToPose`` per robot on ``--nav2-action`` (default
``/<robot_id>/navigate_to_pose``; robots with ``--executor nav2``): a goal moves that robot's body to the goal's
pose (transport/nav2_server.py, BodySimulator.navigate).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import (
    add_node_arguments,
    open_node,
    require_transport,
    security_from_args,
    setup_logging,
)
from taskupdate_ros.nodes.executor import DEFAULT_NAV2_ACTION


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML (its robots' start regions, region poses)")
    parser.add_argument("--robots", default="", metavar="IDS",
                        help="comma separated robots to play (default: every robot of the scenario)")
    parser.add_argument("--speed", type=validation.number(0.0, 1000.0, exclusive_minimum=True), default=1.0,
                        metavar="M_S", help="metres per second between region poses (default 1.0)")
    parser.add_argument("--action-time", type=validation.number(0.0, 3600.0), default=0.0, metavar="S",
                        help="seconds a step's actions take once the robot is there (default 0: at once)")
    parser.add_argument("--fail-move", action="append", default=None, metavar="ROBOT:N",
                        help="the robot's N-th move fails half-way; it stays where it was (repeatable)")
    parser.add_argument("--misroute", action="append", default=None, metavar="ROBOT:N:REGION",
                        help="the robot's N-th move ends in REGION (repeatable)")
    parser.add_argument("--block", action="append", default=None, metavar="ROBOT:AT_S:SECONDS",
                        help="from AT_S seconds after start the robot makes no progress for SECONDS (repeatable)")
    parser.add_argument("--block-move", action="append", default=None, metavar="ROBOT:N:SECONDS",
                        help="the robot's N-th move makes no progress for SECONDS, or until the robot cancels it "
                        "(its step times out; repeatable)")
    parser.add_argument("--failure-rate", type=validation.number(0.0, 1.0), default=0.0, metavar="P",
                        help="every move fails with probability P (a schedule drawn from --seed)")
    parser.add_argument("--seed", type=validation.integer(0, 2**31), default=0, metavar="N",
                        help="seed of the failure schedule (default 0)")
    parser.add_argument("--nav2-action", default=DEFAULT_NAV2_ACTION, metavar="NAME",
                        help="where rclpy and nav2_msgs import: serve NavigateToPose per robot on this action "
                             "({robot_id} is filled in; default %(default)s)")
    parser.add_argument("--no-nav2", action="store_true",
                        help="do not serve NavigateToPose (only the step_command / step_feedback topics)")
    parser.add_argument("--duration", type=validation.number(0.0, 86400.0, exclusive_minimum=True), default=None,
                        metavar="S", help="exit after this many seconds (default: run until stopped)")
    add_node_arguments(parser, need_key=False, log_level="INFO")  # --keys DIR: DIR/<robot_id>.body.key signs each body


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.body_sim import BodySimulator, Faults
    from taskupdate_ros.nodes.messages import Codec
    from taskupdate_ros.nodes.topic_executor import body_member
    from taskupdate_ros.security import load_security

    chosen = require_transport(args.transport)
    scenario = load_scenario(args.scenario)
    robots = [r for r in args.robots.replace(" ", ",").split(",") if r] or list(scenario.robots)
    unknown = [r for r in robots if r not in scenario.robots]
    if unknown:
        raise TaskUpdateError(f"simulate --robots: {', '.join(unknown)} not in {args.scenario}")
    faults = Faults.parse(args.fail_move, args.misroute, args.block, args.failure_rate, args.seed, args.block_move)
    base = security_from_args(args, None, "simulate", need_key=False)
    setup_logging(args.log_level, "simulate " + ("INSECURE " if base.insecure else ""))
    keys_dir = getattr(args, "keys", None)
    transport, ns = open_node(chosen, "taskupdate_simulate", args.namespace)
    try:
        codecs: dict[str, Codec] = {}
        for rid in robots:
            if base.insecure:
                codecs[rid] = Codec(None, transport.now)
                continue
            sec = load_security(member=body_member(rid), keys_dir=keys_dir,
                                what=f"simulate ({body_member(rid)}: `taskupdate keys init --bodies`)")
            codecs[rid] = Codec(sec, transport.now)
        sim = BodySimulator(transport, scenario, ns, robots, args.speed, args.action_time, faults, codecs,
                            on_pose=_pose_publisher(transport, ns))
        transport.logger.info("simulate: bodies of %s on %s/<robot>/step_command (%s transport, %.2f m/s)",
                              ", ".join(robots), ns, transport.name, args.speed)
        servers = [] if args.no_nav2 else _nav2_servers(transport, sim, robots, args.nav2_action)
        transport.spin(timeout=args.duration)
        if not transport.is_shutdown:  # after SIGINT/SIGTERM the node (timer, action servers) is released already
            sim.close()
            for server in servers:
                server.destroy()
    except KeyboardInterrupt:
        pass
    finally:
        transport.shutdown()
    return 0


def _pose_publisher(transport: Any, ns: str) -> Any:
    """geometry_msgs/PoseStamped per robot on <ns>/<robot>/pose where the transport is rclpy (for RViz)."""
    node = getattr(transport, "node", None)
    if transport.name != "rclpy" or node is None:
        return None
    import math

    from geometry_msgs.msg import PoseStamped

    pubs: dict[str, Any] = {}

    def publish(body: Any) -> None:
        pub = pubs.get(body.robot)
        if pub is None:
            pub = pubs[body.robot] = node.create_publisher(PoseStamped, f"{ns}/{body.robot}/pose", 10)
        msg = PoseStamped()
        msg.header.frame_id = body.frame_id
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(body.x), float(body.y)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(body.yaw / 2), math.cos(body.yaw / 2)
        pub.publish(msg)

    return publish


class _GoalSink:
    """A NavigateToPose goal (transport/nav2_server.Goal) as the simulator's GoalSink; logs each goal's end."""

    def __init__(self, goal: Any, soon: Any, logger: Any, robot: str, region: str) -> None:
        self.goal = goal
        self.soon = soon
        self.logger = logger
        self.robot = robot
        self.region = region

    def progress(self, body: Any, remaining: float) -> None:
        self.goal.feedback(body.x, body.y, body.yaw, remaining)

    def end(self, body: Any, ok: bool, reason: str) -> None:
        if ok:
            self.goal.feedback(body.x, body.y, body.yaw, 0.0)
            self.goal.finish("succeeded")
            self.logger.info("simulate: %s NavigateToPose goal to %s succeeded", self.robot, self.region)
            return
        self.goal.feedback(body.x, body.y, body.yaw, math.hypot(self.goal.x - body.x, self.goal.y - body.y))
        # the last pose first: the client takes the region it re-plans from from the feedback
        self.soon(lambda: self.goal.finish("aborted", 1, reason or "simulated failure"))
        self.logger.info("simulate: %s NavigateToPose goal to %s aborted: %s (in %s)", self.robot, self.region,
                         reason, body.region)


def _nav2_servers(transport: Any, sim: Any, robots: list[str], template: str) -> list[Any]:
    """One NavigateToPose server per robot where rclpy and nav2_msgs import (else one log line, none)."""
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.nodes.executor import nav2_action_name
    from taskupdate_ros.transport import nav2_server

    why = nav2_server.available(transport)
    if why is not None:
        transport.logger.info("simulate: NavigateToPose not served: %s", why)
        return []
    servers = []
    for rid in robots:
        def on_goal(goal: Any, rid: str = rid) -> None:
            region = sim.nearest_region(goal.x, goal.y)
            goal.sink = _GoalSink(goal, transport.call_soon, transport.logger, rid, region)
            transport.logger.info("simulate: %s NavigateToPose goal to (%.2f, %.2f) = %s", rid, goal.x, goal.y,
                                  region)
            sim.navigate(rid, goal.x, goal.y, goal.sink)

        def on_cancel(goal: Any, rid: str = rid) -> None:
            transport.logger.info("simulate: %s NavigateToPose goal to %s cancelled", rid, goal.sink.region)
            sim.cancel_goal(rid, goal.sink)

        name = nav2_action_name(template, rid)
        if validation.namespace_problem(name):
            raise TaskUpdateError(f"simulate --nav2-action: {name!r} is not a ROS 2 name (letters, digits and _, "
                                  "separated by single /)")
        servers.append(nav2_server.serve(transport, name, on_goal, on_cancel))
        transport.logger.info("simulate: NavigateToPose for %s on %s", rid, name)
    return servers
