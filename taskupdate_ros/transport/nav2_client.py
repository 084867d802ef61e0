"""The one module that imports nav2_msgs: a ``NavigateToPose`` action client on an rclpy transport's node.

:func:`open_client` returns the rclpy ``ActionClient`` and a function that makes a goal from a planar pose;
nodes/nav2_executor.py drives them through the documented rclpy API only.  Without rclpy (another transport) or
without nav2_msgs, it raises a one-line :class:`~taskupdate_ros.errors.TaskUpdateError` saying what to do.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport.base import Transport


def open_client(transport: Transport, action_name: str) -> tuple[Any, Callable[[float, float, float, str], Any]]:
    """(ActionClient of nav2_msgs/action/NavigateToPose on ``action_name``, goal maker(x, y, yaw, frame_id))."""
    node = getattr(transport, "node", None)
    if transport.name != "rclpy" or node is None:
        raise TaskUpdateError(f"executor nav2 needs the rclpy transport (this is {transport.name}): source ROS 2 "
                              "Jazzy and run with --transport rclpy")
    try:
        from geometry_msgs.msg import PoseStamped
        from nav2_msgs.action import NavigateToPose
        from rclpy.action import ActionClient
    except ImportError as exc:
        raise TaskUpdateError(f"executor nav2: nav2_msgs does not import ({exc}); install it (rosdep key "
                              "nav2_msgs, apt ros-jazzy-nav2-msgs) and source ROS 2 Jazzy") from None
    client = ActionClient(node, NavigateToPose, action_name)

    def make_goal(x: float, y: float, yaw: float, frame_id: str) -> Any:
        goal = NavigateToPose.Goal()
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = node.get_clock().now().to_msg()
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.z, ps.pose.orientation.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
        goal.pose = ps
        return goal

    return client, make_goal
