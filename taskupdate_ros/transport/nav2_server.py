"""``NavigateToPose`` action servers on an rclpy transport's node (the simulator's stand-in for Nav2).

With :mod:`taskupdate_ros.transport.nav2_client` the only module importing nav2_msgs.  :func:`serve` creates an
rclpy ``ActionServer`` of ``nav2_msgs/action/NavigateToPose`` on the transport's node; every accepted goal is
handed to the owner as a :class:`Goal` (plain values: x, y, yaw, frame_id), which the owner drives from its own
timer: :meth:`Goal.feedback` while it moves, :meth:`Goal.finish` once (succeeded, aborted or canceled).

Why a goal is executed only when it ends: the transport spins one ``SingleThreadedExecutor`` on one thread, so a
blocking execute callback would stall every other callback of the node, and rclpy Jazzy's executor re-runs a
coroutine task that awaits a pending future on every ``spin_once`` (a busy loop: one core at 100 % for the
whole move).  So the server accepts a goal without executing it (its status stays ACCEPTED while the robot
moves; feedback is published all the same), and :meth:`Goal.finish` executes it with a callback that sets the
final state at once and returns the result.  A cancel request is accepted while the goal is not finished: the
owner's ``on_cancel`` stops the motion and the goal ends canceled on the next spin.

Without rclpy (another transport) or without nav2_msgs, :func:`available` says why in one line and
:func:`serve` raises it (:class:`~taskupdate_ros.errors.TaskUpdateError`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport.base import Transport

OUTCOMES = ("succeeded", "aborted", "canceled")


def available(transport: Transport) -> str | None:
    """Why NavigateToPose cannot be served on ``transport`` (``None``: it can)."""
    if transport.name != "rclpy" or getattr(transport, "node", None) is None:
        return f"NavigateToPose needs the rclpy transport (this is {transport.name})"
    try:
        import nav2_msgs.action  # noqa: F401
        import rclpy.action  # noqa: F401
    except ImportError as exc:
        return f"nav2_msgs does not import ({exc}): install it (rosdep key nav2_msgs) and source ROS 2 Jazzy"
    return None


class Goal:
    """One accepted NavigateToPose goal, in plain values; every method runs on the node's callback thread."""

    def __init__(self, handle: Any, action: Any, node: Any, soon: Callable[[Callable[[], None]], None]) -> None:
        self._handle = handle
        self._action = action
        self._node = node
        self._soon = soon
        self._started = node.get_clock().now()
        ps = handle.request.pose
        q = ps.pose.orientation
        self.x, self.y = float(ps.pose.position.x), float(ps.pose.position.y)
        self.yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        self.frame_id = str(ps.header.frame_id) or "map"
        self.outcome: str | None = None  # set once by finish

    @property
    def finished(self) -> bool:
        return self.outcome is not None

    def feedback(self, x: float, y: float, yaw: float, remaining: float) -> None:
        """Publish the robot's pose on the way and the distance left (metres)."""
        if self.finished:
            return
        fb = self._action.Feedback()
        fb.current_pose.header.frame_id = self.frame_id
        now = self._node.get_clock().now()
        fb.current_pose.header.stamp = now.to_msg()
        fb.current_pose.pose.position.x, fb.current_pose.pose.position.y = float(x), float(y)
        fb.current_pose.pose.orientation.z = math.sin(yaw / 2.0)
        fb.current_pose.pose.orientation.w = math.cos(yaw / 2.0)
        fb.distance_remaining = float(max(0.0, remaining))
        fb.navigation_time = (now - self._started).to_msg()
        self._handle.publish_feedback(fb)

    def finish(self, outcome: str, error_code: int = 0, error_msg: str = "") -> None:
        """End the goal (once): ``succeeded``, ``aborted`` (with the result's ``error_code`` / ``error_msg``) or
        ``canceled`` (when a cancel was requested; aborted otherwise)."""
        if self.finished:
            return
        if outcome not in OUTCOMES:
            raise ValueError(f"goal outcome must be one of {', '.join(OUTCOMES)}, got {outcome!r}")
        self.outcome = outcome

        def execute(gh: Any) -> Any:
            if outcome == "succeeded":
                gh.succeed()
            elif outcome == "canceled" and gh.is_cancel_requested:
                gh.canceled()
            else:
                gh.abort()
            res = self._action.Result()
            res.error_code = int(error_code)
            res.error_msg = str(error_msg)
            return res

        self._handle.execute(execute)


def serve(transport: Transport, action_name: str, on_goal: Callable[[Goal], None],
          on_cancel: Callable[[Goal], None]) -> Any:
    """An rclpy ActionServer of NavigateToPose on ``action_name``: every goal is accepted and handed to
    ``on_goal``; a cancel request of an unfinished goal is accepted, ``on_cancel(goal)`` stops it and the goal
    ends canceled.  Returns the server (``destroy()`` it)."""
    why = available(transport)
    if why is not None:
        raise TaskUpdateError(f"NavigateToPose server {action_name}: {why}")
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionServer, CancelResponse

    node: Any = getattr(transport, "node", None)
    goals: dict[bytes, Goal] = {}

    def accepted(handle: Any) -> None:
        goal = Goal(handle, NavigateToPose, node, transport.call_soon)
        goals[bytes(handle.goal_id.uuid)] = goal
        if len(goals) > 256:  # finished goals are not needed any more
            for k in [k for k, g in goals.items() if g.finished][:128]:
                del goals[k]
        on_goal(goal)

    def cancel(handle: Any) -> Any:
        goal = goals.get(bytes(handle.goal_id.uuid))
        if goal is None or goal.finished:
            return CancelResponse.REJECT
        on_cancel(goal)
        # rclpy moves the goal to CANCELING after this callback returns: end it canceled on the next spin
        transport.call_soon(lambda: goal.finish("canceled"))
        return CancelResponse.ACCEPT

    def never_executed(handle: Any) -> Any:  # every goal is executed by Goal.finish with its own callback
        handle.abort()
        return NavigateToPose.Result()

    return ActionServer(node, NavigateToPose, action_name, never_executed,
                        handle_accepted_callback=accepted, cancel_callback=cancel)
