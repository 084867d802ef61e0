"""`taskupdate simulate`: every robot's body, over the topic interface (docs/EXECUTION.md).

:class:`BodySimulator` answers each robot's ``step_command`` on its ``step_feedback`` topic like a robot stack
would: a move goes from the pose of the region the robot is in to the pose of the target region
(``execution.poses``, else ``workspace.positions``; a region without either is 1 m away) at ``speed`` metres per
second, with ``progress`` feedback and the pose on the way; the step's actions take ``action_time`` seconds
after it arrives (``reached``, then ``done``); a stay is done at once.  Failures are injected from
:class:`Faults` (flags of ``taskupdate simulate``, or drawn from a seeded schedule): a move that fails (the robot
stays where it was), a robot blocked for a while (it makes no progress), a robot that ends up in another region.

It signs its feedback as each robot's body (member ``<robot_id>.body``) when given the keys.

Moves can also come as goals to a pose (:meth:`BodySimulator.navigate`: the simulator's NavigateToPose server,
``transport/nav2_server.py``, where rclpy and nav2_msgs import): the body drives to the goal's pose with the same
speed and faults, reports through the goal's :class:`GoalSink` (``progress`` with the distance left, ``end``
once) instead of the feedback topic, and counts as a move of the robot (``--fail-move robot1:2`` fails the
second move, whichever way it came).  A new goal or step command preempts the goal in flight (it ends aborted).
"""

from __future__ import annotations

import argparse
import math
import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from taskupdate_ros import validation
from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.topic_executor import body_member, body_topics
from taskupdate_ros.transport.base import Transport

DEFAULT_SPEED = 1.0  # metres per second
DEFAULT_PERIOD = 0.05  # seconds between two simulation steps
UNPLACED_DISTANCE = 1.0  # metres between regions without a pose


@dataclass
class Faults:
    """What goes wrong.  ``fail_moves``: (robot, n): the robot's n-th move (1-based) fails half-way, the robot
    stays in its region; ``misroute``: (robot, n, region): its n-th move ends in ``region``; ``block``:
    (robot, at_s, seconds): from simulated second ``at_s`` on the robot is stuck for ``seconds``; ``block_moves``:
    (robot, n) -> seconds: its n-th move makes no progress for that long (or until the robot cancels it);
    ``failure_rate`` with ``seed``: every move fails with that probability (a reproducible schedule)."""

    fail_moves: set[tuple[str, int]] = field(default_factory=set)
    misroute: dict[tuple[str, int], str] = field(default_factory=dict)
    block: list[tuple[str, float, float]] = field(default_factory=list)
    block_moves: dict[tuple[str, int], float] = field(default_factory=dict)
    failure_rate: float = 0.0
    seed: int = 0

    @staticmethod
    def parse(fail_moves: list[str] | None = None, misroute: list[str] | None = None,
              block: list[str] | None = None, failure_rate: float = 0.0, seed: int = 0,
              block_moves: list[str] | None = None) -> Faults:
        """From the command line: ``robot1:2`` (fail), ``robot1:2:room3`` (misroute), ``robot1:5:10`` (block),
        ``robot1:2:30`` (block-move)."""
        f = Faults(failure_rate=failure_rate, seed=seed)
        for text in fail_moves or []:
            rid, n = _fields(text, "--fail-move ROBOT:N (N counted from 1)", str, MOVE)
            f.fail_moves.add((rid, n))
        for text in misroute or []:
            rid, n, region = _fields(text, "--misroute ROBOT:N:REGION (N counted from 1)", str, MOVE, str)
            f.misroute[(rid, n)] = region
        for text in block or []:
            rid, at, secs = _fields(text, "--block ROBOT:AT_S:SECONDS", str, SECONDS, SECONDS)
            f.block.append((rid, at, secs))
        for text in block_moves or []:
            rid, n, secs = _fields(text, "--block-move ROBOT:N:SECONDS (N counted from 1)", str, MOVE, SECONDS)
            f.block_moves[(rid, n)] = secs
        return f


MOVE = validation.integer(1)  # a move's number (the first is 1)
SECONDS = validation.number(0.0)


def _fields(text: str, form: str, *parsers: Callable[[str], Any]) -> list[Any]:
    """``text`` split at ``:`` into one field per parser, each parsed by it (the CLI's own number checks,
    validation.integer / number); one line naming the flag's form otherwise."""
    parts = text.split(":")
    if len(parts) != len(parsers) or not all(parts):
        raise TaskUpdateError(f"{text!r}: expected {form}")
    try:
        return [parse(part) for parse, part in zip(parsers, parts, strict=True)]
    except argparse.ArgumentTypeError as exc:
        raise TaskUpdateError(f"{text!r}: {exc}; expected {form}") from None


class GoalSink(Protocol):
    """Where a goal's outcome goes (the simulator's NavigateToPose server wraps an rclpy goal handle in one)."""

    def progress(self, body: Body, remaining: float) -> None:
        """The body moved: its pose is ``body.x, body.y, body.yaw``; ``remaining`` metres to the goal."""

    def end(self, body: Body, ok: bool, reason: str) -> None:
        """The goal is over (once): ``ok`` it arrived; else ``reason`` (failed, misrouted, preempted)."""


@dataclass
class Body:
    robot: str
    region: str
    x: float
    y: float
    yaw: float = 0.0
    frame_id: str = "map"
    cmd: dict[str, Any] | None = None
    phase: str = "idle"  # idle | moving | acting
    target: tuple[float, float] = (0.0, 0.0)
    start: tuple[float, float] = (0.0, 0.0)
    left: float = 0.0  # seconds of the phase left (acting) or metres (moving)
    moves: int = 0
    fail_at: float | None = None  # metres left at which this move fails
    stuck_until: float | None = None  # this move makes no progress until then (--block-move)
    end_in: str | None = None
    sink: GoalSink | None = None  # the move in flight is a goal to a pose (navigate), reported through it
    visited: list[str] = field(default_factory=list)  # regions, each step done (tests: the real trajectory)


class BodySimulator:
    def __init__(self, transport: Transport, scenario: Any, namespace: str, robots: list[str] | None = None,
                 speed: float = DEFAULT_SPEED, action_time: float = 0.0, faults: Faults | None = None,
                 codecs: Mapping[str, messages.Codec] | None = None, period: float = DEFAULT_PERIOD,
                 on_pose: Callable[[Body], None] | None = None) -> None:
        """``codecs``: per robot, the codec its body signs with (None: insecure)."""
        if speed <= 0:
            raise TaskUpdateError(f"simulate: speed must be positive, got {speed!r}")
        self.t = transport
        self.scenario = scenario
        self.ns = namespace
        self.speed = speed
        self.action_time = action_time
        self.faults = faults or Faults()
        self.rng = random.Random(self.faults.seed)
        self.period = period
        self.on_pose = on_pose
        ids = robots or list(scenario.robots)
        unknown = [r for r in ids if r not in scenario.robots]
        if unknown:
            raise TaskUpdateError(f"simulate: {', '.join(unknown)} not in {scenario.source}")
        self.codecs = dict(codecs or {})
        self.bodies: dict[str, Body] = {}
        self.topics: dict[str, tuple[str, str]] = {}
        self.log: list[dict[str, Any]] = []  # every feedback sent (tests, `--verbose`)
        for rid in ids:
            region = scenario.robots[rid].start_region
            x, y = self._xy(region)
            self.bodies[rid] = Body(rid, region, x, y, visited=[region])
            self.topics[rid] = body_topics(namespace, rid)
            transport.advertise(self.topics[rid][1])
            for _kind, cb in messages.bind("body", {"step_command": self._receiver(rid)}):
                transport.subscribe(self.topics[rid][0], cb)
        self.timer = transport.create_timer(period, self._tick)
        self.last = self.t0 = transport.now()

    def _xy(self, region: str) -> tuple[float, float]:
        p = self.scenario.pose(region)
        if p is not None:
            return p.x, p.y
        i = list(self.scenario.workspace.regions).index(region)
        return float(i) * UNPLACED_DISTANCE, 0.0

    def _codec(self, rid: str) -> messages.Codec:
        c = self.codecs.get(rid)
        if c is None:
            c = self.codecs[rid] = messages.Codec(None, self.t.now)
        return c

    # ------------------------------------------------------------------------------------------ commands
    def _receiver(self, rid: str) -> Callable[[Any], None]:
        def receive(data: Any) -> None:
            try:
                msg = self._codec(rid).decode("step_command", data)
            except MessageError as exc:
                self.t.logger.warning("simulate: dropped a step command for %s: %s", rid, exc)
                return
            if msg["robot"] != rid or (not self._codec(rid).insecure and msg["sender"] != rid):
                self.t.logger.warning("simulate: dropped a step command for %s from %s", rid, msg["sender"])
                return
            self._command(self.bodies[rid], msg)
        return receive

    def _command(self, b: Body, msg: dict[str, Any]) -> None:
        if msg["command"] == "cancel":
            if b.cmd is not None and b.cmd["step"] == msg["step"]:
                b.cmd, b.phase = None, "idle"
            return
        if b.cmd is not None and b.cmd.get("step") == msg.get("step") and b.cmd.get("origin") == msg.get("origin"):
            return  # the robot repeats a step it had no answer to yet: this one runs already
        self._preempt(b, "preempted by a step command")
        b.cmd = msg
        target = msg.get("region") or b.region
        if target == b.region:
            self._arrived(b)
            return
        self._start_move(b, self._xy(target))

    def navigate(self, rid: str, x: float, y: float, sink: GoalSink) -> None:
        """A goal to the pose (x, y) for robot ``rid`` (NavigateToPose): the body drives there, the region it
        ends in is the one whose pose is nearest; ``sink`` gets the progress and the end."""
        b = self.bodies[rid]
        self._preempt(b, "preempted by a new goal")
        if b.cmd is not None and b.sink is None:  # a step command in flight: it is dropped for the goal
            self._send(b, "failed", reason="preempted by a NavigateToPose goal")
        region = self.nearest_region(x, y)
        b.cmd = {"step": None, "origin": b.region, "region": region, "actions": []}
        b.sink = sink
        self._start_move(b, (float(x), float(y)))

    def cancel_goal(self, rid: str, sink: GoalSink) -> None:
        """The goal of ``sink`` is cancelled: the robot stops where it is (still in its region)."""
        b = self.bodies[rid]
        if b.sink is sink:
            b.sink, b.cmd, b.phase = None, None, "idle"

    def nearest_region(self, x: float, y: float) -> str:
        regions = list(self.scenario.workspace.regions)
        return min(regions, key=lambda r: math.hypot(self._xy(r)[0] - x, self._xy(r)[1] - y))

    def _preempt(self, b: Body, reason: str) -> None:
        sink, b.sink = b.sink, None
        if sink is not None:
            b.cmd, b.phase = None, "idle"
            sink.end(b, False, reason)

    def _start_move(self, b: Body, xy: tuple[float, float]) -> None:
        assert b.cmd is not None
        b.moves += 1
        b.start, b.target = (b.x, b.y), xy
        b.left = math.hypot(b.target[0] - b.x, b.target[1] - b.y) or 1e-6
        b.phase = "moving"
        key = (b.robot, b.moves)
        fails = key in self.faults.fail_moves or (self.faults.failure_rate > 0
                                                  and self.rng.random() < self.faults.failure_rate)
        b.fail_at = b.left / 2 if fails else None
        stuck = self.faults.block_moves.get(key)
        b.stuck_until = self.t.now() + stuck if stuck is not None else None
        b.end_in = self.faults.misroute.get(key)
        if b.end_in is not None and b.end_in not in self.scenario.workspace.regions:
            self.t.logger.warning("simulate: --misroute to unknown region %s ignored", b.end_in)
            b.end_in = None

    # ------------------------------------------------------------------------------------------ time
    def _blocked(self, rid: str, now: float) -> bool:
        return any(r == rid and at <= now - self.t0 < at + secs for r, at, secs in self.faults.block)

    def _tick(self) -> None:
        now = self.t.now()
        dt, self.last = max(0.0, now - self.last), now
        for b in self.bodies.values():
            if b.cmd is None or self._blocked(b.robot, now):
                continue
            if b.phase == "moving" and b.stuck_until is not None and now < b.stuck_until:
                continue  # a blocked move (--block-move): no progress until then or until it is cancelled
            if b.phase == "moving":
                self._move(b, dt)
            elif b.phase == "acting":
                b.left -= dt
                if b.left <= 0:
                    self._done(b)

    def _move(self, b: Body, dt: float) -> None:
        assert b.cmd is not None
        b.left = max(0.0, b.left - self.speed * dt)
        total = math.hypot(b.target[0] - b.start[0], b.target[1] - b.start[1]) or 1e-6
        if b.fail_at is not None and b.left <= b.fail_at:
            b.x, b.y = b.start  # it turned back: still in its region
            self._send(b, "failed", reason=f"simulated failure: the move {b.region} -> {b.cmd['region']} failed")
            b.cmd, b.phase = None, "idle"
            return
        f = 1.0 - b.left / total
        b.x = b.start[0] + (b.target[0] - b.start[0]) * f
        b.y = b.start[1] + (b.target[1] - b.start[1]) * f
        b.yaw = math.atan2(b.target[1] - b.start[1], b.target[0] - b.start[0])
        if b.left > 0:
            self._send(b, "progress", progress=round(f, 4))
            return
        if b.end_in is not None:
            b.region = b.end_in
            b.x, b.y = self._xy(b.end_in)
            b.visited.append(b.region)
            self._send(b, "done", reason=f"simulated: ended in {b.end_in}, not {b.cmd['region']}")
            b.cmd, b.phase = None, "idle"
            return
        b.region = b.cmd["region"]
        self._arrived(b)

    def _arrived(self, b: Body) -> None:
        assert b.cmd is not None
        if b.cmd.get("actions") and self.action_time > 0:
            self._send(b, "reached")
            b.phase, b.left = "acting", self.action_time
            return
        self._done(b)

    def _done(self, b: Body) -> None:
        b.visited.append(b.region)
        self._send(b, "done", actions=list((b.cmd or {}).get("actions") or []))
        b.cmd, b.phase = None, "idle"

    def _send(self, b: Body, status: str, **fields: Any) -> None:
        assert b.cmd is not None
        if b.sink is not None:  # a goal (navigate): its sink, not the feedback topic
            sink = b.sink
            if status in ("done", "failed"):
                b.sink = None
                reason = str(fields.get("reason") or "")
                sink.end(b, status == "done" and not reason, reason)  # done with a reason: misrouted
            else:
                sink.progress(b, b.left)
            if self.on_pose is not None:
                self.on_pose(b)
            return
        msg = messages.make("step_feedback", body_member(b.robot), self.t.now(), robot=b.robot, step=b.cmd["step"],
                            status=status, region=b.region,
                            pose={"x": round(b.x, 4), "y": round(b.y, 4), "yaw": round(b.yaw, 4),
                                  "frame_id": b.frame_id}, **fields)
        try:
            text = self._codec(b.robot).encode("step_feedback", msg)
        except MessageError as exc:
            self.t.logger.error("simulate: feedback not sent: %s", exc)
            return
        self.log.append(msg)
        if len(self.log) > 10_000:
            del self.log[:5_000]
        self.t.publish(self.topics[b.robot][1], text)
        if self.on_pose is not None:
            self.on_pose(b)

    def close(self) -> None:
        self.timer.cancel()
