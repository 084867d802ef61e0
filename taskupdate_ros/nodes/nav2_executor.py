"""``executor: nav2``: moves become Nav2 ``NavigateToPose`` goals; the other actions go over the topic interface.

The action client follows the rclpy ``ActionClient`` API (Jazzy): ``send_goal_async(goal, feedback_callback=...)``
returns a future of a goal handle; ``goal_handle.accepted``; ``goal_handle.get_result_async()`` returns a future
whose result has ``status`` (action_msgs/GoalStatus: 4 succeeded, 5 canceled, 6 aborted) and ``result``
(``error_code``, ``error_msg``); ``goal_handle.cancel_goal_async()`` on cancel and shutdown.  The real client and
the goal messages are made in :mod:`taskupdate_ros.transport.nav2_client` (the one module importing
nav2_msgs); this module is written against that API only, so its logic is tested with a stand-in.

Mapping: a goal accepted -> ``progress`` reports from the feedback (``distance_remaining``, ``current_pose``);
succeeded -> ``reached`` (the region of the goal), then the step's actions: the ones the scenario marks
instantaneous (``execution.instantaneous``) complete at once, any other goes to the topic interface as a step
in the region; nothing left -> ``done``.  Rejected, aborted or canceled -> ``failed`` with the reason, and the
region nearest to the last pose the feedback gave (the robot re-plans from there).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from taskupdate_ros.nodes.executor import Executor, Pose, Report, Reporter, Step

STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6
STATUS_NAMES = {STATUS_SUCCEEDED: "succeeded", STATUS_CANCELED: "canceled", STATUS_ABORTED: "aborted"}


def nearest_region(poses: Mapping[str, Pose], x: float, y: float) -> str | None:
    """The region whose pose is closest to (x, y)."""
    best = min(poses.items(), key=lambda kv: math.hypot(kv[1].x - x, kv[1].y - y), default=None)
    return best[0] if best is not None else None


def pose_of(msg_pose: Any, frame_id: str = "map") -> Pose | None:
    """A :class:`Pose` from a geometry_msgs/Pose(Stamped)-like object (yaw from the quaternion)."""
    try:
        p = getattr(msg_pose, "pose", msg_pose)
        frame = getattr(getattr(msg_pose, "header", None), "frame_id", "") or frame_id
        q = p.orientation
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        return Pose(float(p.position.x), float(p.position.y), yaw, str(frame))
    except (AttributeError, TypeError, ValueError):
        return None


class Nav2Executor:
    name = "nav2"

    def __init__(self, client: Any, make_goal: Callable[[Pose], Any], soon: Callable[[Callable[[], None]], None],
                 poses: Mapping[str, Pose], actions: Executor | None, instantaneous: frozenset[str] = frozenset(),
                 action_name: str = "navigate_to_pose") -> None:
        """``client``: an rclpy ActionClient of NavigateToPose (or a stand-in); ``make_goal(pose)`` its goal;
        ``soon``: run on the node's callback thread; ``actions``: the executor of non-motion actions (the topic
        interface) or None (then every action must be instantaneous)."""
        self.client = client
        self.make_goal = make_goal
        self.soon = soon
        self.poses = dict(poses)
        self.actions = actions
        self.instantaneous = frozenset(instantaneous)
        self.action_name = action_name
        self.gen = 0
        self.step: Step | None = None
        self.report: Reporter | None = None
        self.goal_handle: Any = None
        self.last_pose: Pose | None = None
        self.goals_sent = 0
        self.cancels_sent = 0
        self.waiting_for_server = False  # the step's goal is held back until the action server is discovered

    # ------------------------------------------------------------------------------------------ Executor
    def start(self, step: Step, report: Reporter) -> None:
        self.gen += 1
        self.step, self.report, self.goal_handle = step, report, None
        if not step.moves:
            self._actions(step, self.gen)
            return
        if step.pose is None:
            self._fail(self.gen, f"no pose for region {step.region} (scenario execution.poses or "
                       "workspace.positions)", region=step.origin)
            return
        self._send_goal(self.gen)

    def resend(self) -> None:
        """Called by the node about once a second while the step in flight has had no report: a goal held back
        because the action server was not there yet is sent now if it is."""
        if self.step is not None and self.waiting_for_server:
            self._send_goal(self.gen)

    def _send_goal(self, gen: int) -> None:
        """Send the goal of the step in flight, unless the action server is not discovered yet (a goal request
        sent then is lost and the step would wait for its whole time bound): it waits for :meth:`resend`."""
        step = self.step
        assert step is not None and step.pose is not None
        ready = getattr(self.client, "server_is_ready", None)
        self.waiting_for_server = callable(ready) and not ready()
        if self.waiting_for_server:
            return
        self.goals_sent += 1
        fut = self.client.send_goal_async(self.make_goal(step.pose),
                                          feedback_callback=lambda fb: self.soon(lambda: self._feedback(gen, fb)))
        fut.add_done_callback(lambda f: self.soon(lambda: self._goal_response(gen, f)))

    def cancel(self, reason: str) -> None:
        self.gen += 1
        self.waiting_for_server = False
        handle, self.goal_handle, self.step = self.goal_handle, None, None
        if handle is not None:
            self.cancels_sent += 1
            handle.cancel_goal_async()
        if self.actions is not None:
            self.actions.cancel(reason)

    def close(self) -> None:
        self.cancel("shutdown")
        if self.actions is not None:
            self.actions.close()
        destroy = getattr(self.client, "destroy", None)
        if callable(destroy):
            destroy()

    # ------------------------------------------------------------------------------------------ callbacks
    def _live(self, gen: int) -> bool:
        return gen == self.gen and self.step is not None and self.report is not None

    def _goal_response(self, gen: int, fut: Any) -> None:
        if not self._live(gen):
            handle = _result_of(fut)
            if handle is not None and getattr(handle, "accepted", False):
                handle.cancel_goal_async()  # accepted after we gave up on it: stop the robot
            return
        handle = _result_of(fut)
        if handle is None or not handle.accepted:
            self._fail(gen, f"{self.action_name} rejected the goal to {self.step.region if self.step else '?'}")
            return
        self.goal_handle = handle
        handle.get_result_async().add_done_callback(lambda f: self.soon(lambda: self._result(gen, f)))

    def _feedback(self, gen: int, msg: Any) -> None:
        if not self._live(gen):
            return
        fb = getattr(msg, "feedback", msg)
        pose = pose_of(getattr(fb, "current_pose", None))
        if pose is not None:
            self.last_pose = pose
        assert self.step is not None and self.report is not None
        remaining = getattr(fb, "distance_remaining", None)
        progress = None
        if isinstance(remaining, (int, float)) and self.step.pose is not None:
            o = self.poses.get(self.step.origin)
            total = math.hypot(o.x - self.step.pose.x, o.y - self.step.pose.y) if o is not None else 0.0
            progress = max(0.0, min(1.0, 1.0 - float(remaining) / total)) if total > 0 else None
        region = nearest_region(self.poses, pose.x, pose.y) if pose is not None else None
        self.report(Report(self.step.index, "progress", region, (), pose, "", progress))

    def _result(self, gen: int, fut: Any) -> None:
        if not self._live(gen):
            return
        assert self.step is not None and self.report is not None
        self.goal_handle = None
        res = _result_of(fut)
        status = getattr(res, "status", None)
        if status == STATUS_SUCCEEDED:
            step = self.step
            self.last_pose = step.pose
            self.report(Report(step.index, "reached", step.region, (), step.pose))
            if self._live(gen):
                self._actions(step, gen)
            return
        inner = getattr(res, "result", None)
        code, text = getattr(inner, "error_code", None), getattr(inner, "error_msg", "")
        outcome = STATUS_NAMES.get(status, f"ended ({status})") if isinstance(status, int) else "ended (no result)"
        why = f"{self.action_name}: navigation to {self.step.region} {outcome}"
        if code:
            why += f" (error_code {code}{': ' + str(text) if text else ''})"
        elif text:
            why += f" ({text})"
        where = (nearest_region(self.poses, self.last_pose.x, self.last_pose.y) if self.last_pose is not None
                 else None)
        self._fail(gen, why, region=where)

    def _actions(self, step: Step, gen: int) -> None:
        """The step's actions in its region: instantaneous ones at once, others over the topic interface."""
        rest = tuple(a for a in step.actions if a not in self.instantaneous)
        if not rest:
            assert self.report is not None
            self.step = None
            self.report(Report(step.index, "done", step.region, step.actions, self.last_pose))
            return
        if self.actions is None:
            self._fail(gen, f"actions {', '.join(rest)} need a body (the topic interface): none is configured")
            return
        outer = self.report

        def forward(rep: Report) -> None:
            if gen != self.gen or outer is None:
                return
            if rep.status in ("done", "failed"):
                self.step = None
            outer(replace(rep, actions=step.actions if rep.status == "done" else rep.actions))

        self.actions.start(replace(step, origin=step.region, actions=rest), forward)

    def _fail(self, gen: int, reason: str, region: str | None = None) -> None:
        if not self._live(gen):
            return
        assert self.step is not None and self.report is not None
        step, report = self.step, self.report
        self.step = None
        report(Report(step.index, "failed", region, (), self.last_pose, reason))


def _result_of(fut: Any) -> Any:
    try:
        return fut.result()
    except Exception:  # a future that failed (the server went away): no handle / no result
        return None
