"""The executor interface: the robot node sends each step of its behaviour to a body and advances on its reports.

A :class:`Step` is one step of the plan: move to a region (``region`` differs from ``origin``), perform the
step's actions there, or stay.  An :class:`Executor` takes one step at a time (:meth:`Executor.start`) and
reports on it through the callback it was given, on the node's callback thread: ``progress`` (still on its
way), ``reached`` (in the region, actions not done yet), ``done`` (the step is complete) or ``failed`` (with a
reason).  Every report may say which region (and pose) the robot is really in; the node trusts that over the
plan (nodes/body.py re-plans when they differ).

The executors (docs/EXECUTION.md):

* ``sim`` (the default): no body; the node advances one step of its plan every ``step_period`` as it always
  did (:class:`~taskupdate_ros.nodes.robot.RobotNode` keeps its timer stepping; nothing here runs).
* ``topic``: :class:`~taskupdate_ros.nodes.topic_executor.TopicExecutor`, per robot a ``step_command`` topic
  and a ``step_feedback`` topic any robot stack can speak (signed JSON on std_msgs/String).
* ``nav2``: :class:`~taskupdate_ros.nodes.nav2_executor.Nav2Executor`, moves as Nav2 ``NavigateToPose``
  goals, the other actions over the topic interface (or at once where the scenario marks them instantaneous).

The time bound of a step is its cost in the robot model times ``step_timeout_factor`` seconds (at least
:data:`MIN_STEP_TIMEOUT`); a step not done by then is failed with the reason ``timeout`` (nodes/body.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from taskupdate_ros.model.scenario import Pose  # (one pose type: the model's; re-exported for the executors)

EXECUTORS = ("sim", "topic", "nav2")
DEFAULT_EXECUTOR = "sim"
DEFAULT_STEP_TIMEOUT_FACTOR = 30.0  # seconds per unit of model cost (room1 -> room2, cost 1.2: 36 s)
MIN_STEP_TIMEOUT = 2.0  # seconds: a stay (cost 0.1) still gets time for the round trip to the body
STATUSES = ("progress", "reached", "done", "failed")
DEFAULT_NAV2_ACTION = "/{robot_id}/navigate_to_pose"


@dataclass(frozen=True)
class Step:
    """One step of the behaviour: from ``origin`` to ``region`` (the same region: perform actions or stay)."""

    robot: str
    task_id: str | None  # the task whose allocation gave the behaviour (None: the robot's initial task)
    index: int  # the robot's step counter once this step is done (robot_state.step)
    origin: str
    region: str
    actions: tuple[str, ...]
    cost: float  # model cost of the step
    timeout: float  # seconds
    pose: Pose | None = None  # of ``region``, where the scenario gives one

    @property
    def moves(self) -> bool:
        return self.region != self.origin

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"robot": self.robot, "task_id": self.task_id, "step": self.index,
                               "origin": self.origin, "region": self.region, "actions": list(self.actions),
                               "cost": self.cost, "timeout": self.timeout}
        if self.pose is not None:
            out["pose"] = self.pose.to_json()
        return out


@dataclass(frozen=True)
class Report:
    """What the body says about step ``index``."""

    index: int
    status: str  # one of STATUSES
    region: str | None = None  # where the robot really is (None: not said)
    actions: tuple[str, ...] = ()
    pose: Pose | None = None
    reason: str = ""
    progress: float | None = None  # 0..1, for status progress
    extra: dict[str, Any] = field(default_factory=dict)


Reporter = Callable[[Report], None]


class Executor(Protocol):
    """A robot's body.  Every method runs on the node's callback thread; reports too."""

    name: str

    def start(self, step: Step, report: Reporter) -> None:
        """Begin ``step``; report on it (possibly at once) through ``report``."""

    def cancel(self, reason: str) -> None:
        """Stop the step in flight, if any (its late reports are ignored by the node)."""

    def close(self) -> None:
        """Release what the executor holds (cancel a goal in flight: on shutdown)."""


def step_timeout(cost: float, factor: float, floor: float = MIN_STEP_TIMEOUT) -> float:
    """The time bound of a step of model cost ``cost``: ``cost * factor`` seconds, at least ``floor``."""
    if not math.isfinite(cost) or cost < 0:
        cost = 0.0
    return max(floor, cost * factor)


def nav2_action_name(template: str, robot_id: str) -> str:
    """The Nav2 action of a robot: ``template`` with ``{robot_id}`` filled in (default
    :data:`DEFAULT_NAV2_ACTION`)."""
    return (template or DEFAULT_NAV2_ACTION).replace("{robot_id}", robot_id)
