"""Task injector: publishes a new task and (optionally) waits for its allocation.

The new_task topic is reliable + transient-local, so robots that are not yet matched when the task is
published still receive it; the injector stays up until the robots acknowledge it (``task_received``
events) or a timeout passes, because a transient-local sample lives only as long as its writer.

The leader of the team's committed log admits or refuses each task (nodes/team_log.py): the injector learns a
refusal from the leader's ``task_rejected`` event, and who leads (``sequencer``) from the heartbeats'
``consensus`` field.
"""

from __future__ import annotations

import secrets
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.clocks import ClockOffsets
from taskupdate_ros.nodes.commits import Commits, voters
from taskupdate_ros.security import Security
from taskupdate_ros.security.content import task_digest
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, Transport

MAX_CANDIDATES = 10_000


def new_task_id() -> str:
    return time.strftime("task-%Y%m%dT%H%M%S-", time.gmtime()) + secrets.token_hex(3)


class Injector:
    def __init__(self, transport: Transport, namespace: str = DEFAULT_NAMESPACE, sender: str = "injector",
                 security: Security | None = None, track_robots: bool = True) -> None:
        """``security``: the operator's key and the team file (its member id is the sender); None: insecure.
        ``track_robots=False``: no robot_state subscription (``robots`` stays empty; the dashboard has its own
        monitor and would otherwise verify every heartbeat twice)."""
        self.t = transport
        self.codec = messages.Codec(security, transport.monotonic)
        self.sender = security.member if self.codec.signer is not None and security and security.member else sender
        self.new_task_topic = KINDS["new_task"].topic_in(namespace)
        self.cancel_topic = KINDS["cancel"].topic_in(namespace)
        self.t.advertise(self.new_task_topic)
        self.t.advertise(self.cancel_topic)
        self.cancel_acks: dict[str, dict[str, dict[str, Any]]] = {}  # cancel id -> robot -> its ack event
        self.robots: dict[str, float] = {}
        self.clocks = ClockOffsets(transport.wall)  # each robot's wall clock against this host's
        self.published_at: dict[str, float] = {}  # task_id -> when I published it (monotonic)
        self.allocated_after: dict[str, float] = {}  # task_id -> seconds from my publish to its allocation
        self._modes: dict[str, str | None] = {}
        self.acks: dict[str, set[str]] = {}
        self.rejections: dict[str, dict[str, str]] = {}  # task_id -> robot -> reason
        self.allocations: dict[str, dict[str, Any]] = {}  # task_id -> the allocation of what I published
        self.candidates: dict[str, list[dict[str, Any]]] = {}  # task_id -> allocations heard before I published
        self.commits = Commits(voters(security), track_robots)  # which allocations the team decided (nodes/commits.py)
        self.published: dict[str, str] = {}  # task_id -> task_digest of what I published under it
        self.admission_rejected: dict[str, str] = {}  # task_id -> the log leader's reason
        self.sequencer: str | None = None  # the leader of the newest term heard, with a quorum (None: none yet)
        self._term: tuple[int, str] | None = None
        self.events: deque[dict[str, Any]] = deque(maxlen=1000)  # the latest only: a dashboard runs for days
        for kind, cb in messages.bind("injector", {"robot_state": self._on_state, "event": self._on_event,
                                                   "allocation": self._on_allocation}):
            if kind.name != "robot_state" or track_robots:
                self.t.subscribe(kind.topic_in(namespace), cb)

    def _on_state(self, data: str) -> None:
        try:
            msg = self.codec.decode("robot_state", data)
        except MessageError:
            return
        self.robots[msg["robot"]] = self.t.monotonic()
        self.clocks.sample(msg["robot"], msg["stamp"])
        for decided in self.commits.on_state(msg):
            self._decided(decided)
        c = msg.get("consensus")
        if isinstance(c, dict) and c.get("role") == "leader" and c.get("quorum"):
            term = (int(c["term"]), str(msg["robot"]))  # the leader of the team's committed log (nodes/team_log.py)
            if self._term is None or term > self._term:
                self._term, self.sequencer = term, term[1]

    def _on_event(self, data: str) -> None:
        try:
            msg = self.codec.decode("event", data)
        except MessageError:
            return
        self.events.append(msg)
        if msg["sender"] in self.robots and isinstance(msg.get("stamp"), (int, float)):
            # (an idle robot beats every quiet_beat, nodes/heartbeat.py: its events' stamps, its wall clock too,
            # give a short-lived inject the samples for its estimate)
            self.clocks.sample(msg["sender"], msg["stamp"])
        self._decided(self.commits.on_event(msg))
        if msg["kind"] in ("task_cancelled", "cancel_refused"):
            cid = (msg.get("details") or {}).get("cancel_id")
            if isinstance(cid, str) and cid in self.cancel_acks:
                self.cancel_acks[cid][msg["sender"]] = msg
        if msg["kind"] in ("task_received", "task_rejected") and msg.get("task_id"):
            self.acks.setdefault(msg["task_id"], set()).add(msg["sender"])
        details = msg.get("details") or {}
        if details.get("conflict") and details.get("digest") != self.published.get(str(msg.get("task_id"))):
            return  # an id conflict with another injection than mine
        if msg["kind"] == "task_rejected" and details.get("admission"):
            for tid in details.get("task_ids") or []:  # the sequencer's, for the whole team
                if isinstance(tid, str):
                    self.admission_rejected.setdefault(tid, str(details.get("reason") or msg["message"]))
        elif msg["kind"] == "task_rejected" and msg.get("task_id"):
            self.rejections.setdefault(msg["task_id"], {})[msg["sender"]] = msg["message"]

    def rejection(self, task_id: str) -> str | None:
        """Why the team rejected ``task_id``: the log leader's reason, or every robot's (the first), else None."""
        if task_id in self.admission_rejected:
            return self.admission_rejected[task_id]
        if self.rejected_by_all(task_id):
            return next(iter(self.rejections[task_id].values()))
        return None

    def rejected_by_all(self, task_id: str) -> bool:
        """Every robot heard from (at least one) rejected the task (bad propositions, ...)."""
        if task_id in self.admission_rejected:
            return True
        rej = self.rejections.get(task_id, {})
        return bool(rej) and set(self.robots) <= set(rej)

    def _on_allocation(self, data: str) -> None:
        try:
            msg = self.codec.decode("allocation", data)
        except MessageError:
            return
        self._decided(self.commits.on_allocation(msg))

    def _decided(self, msg: dict[str, Any] | None) -> None:
        """An allocation the team decided (nodes/commits.py): mine if it allocates what I published."""
        if msg is None:
            return
        tid = msg["task_id"]
        if tid in self.allocations:
            return
        if tid in self.published:
            if self._matches(tid, msg):
                self.allocations[tid] = msg
                self.allocated_after[tid] = self.t.monotonic() - self.published_at.get(tid, self.t.monotonic())
            return
        kept = self.candidates.setdefault(tid, [])  # (heard before I published: an earlier task of that id?)
        if len(kept) < 4 and len(self.candidates) <= MAX_CANDIDATES:
            kept.append(msg)

    def _matches(self, tid: str, alloc: dict[str, Any]) -> bool:
        """``alloc`` allocates the task I published as ``tid`` (its sub-tasks and mode), not an earlier one of
        that id (the transient-local history of the allocation topic holds old ones)."""
        subs = alloc.get("subtasks")
        if not isinstance(subs, list):
            return False
        mine = self.published[tid]
        return task_digest(subs, self._modes.get(tid)) == mine and (
            self._modes.get(tid) is None or alloc.get("mode") == self._modes[tid])

    def publish(self, subtasks: Sequence[str], task_id: str | None = None, mode: str | None = None,
                names: Sequence[str] | None = None) -> tuple[str, float]:
        """Publish the task; returns (task_id, stamp)."""
        tid = task_id or new_task_id()
        stamp = self.t.wall()
        extra: dict[str, Any] = {}
        if mode:
            extra["mode"] = mode
        if names:
            extra["names"] = list(names)
        msg = messages.make("new_task", self.sender, stamp, task_id=tid, subtasks=list(subtasks), **extra)
        self.published[tid] = task_digest(list(subtasks), mode or None)
        self._modes[tid] = mode or None
        while len(self.published) > MAX_CANDIDATES:
            old = next(iter(self.published))
            del self.published[old]
            self._modes.pop(old, None)
        self.t.publish(self.new_task_topic, self.codec.encode("new_task", msg))
        self.published_at[tid] = self.t.monotonic()
        for alloc in self.candidates.pop(tid, []):
            if tid not in self.allocations and self._matches(tid, alloc):
                self.allocations[tid] = alloc  # the same content injected again: the existing result
        return tid, stamp

    def wait_for_robots(self, count: int = 1, timeout: float = 10.0) -> bool:
        return self.t.spin(until=lambda: len(self.robots) >= count, timeout=timeout)

    def wait_for_sequencer(self, timeout: float = 10.0) -> bool:
        """Until a robot announces that it sequences the team's tasks: the team admits tasks from then on
        (one injected earlier waits in every robot's queue for the sequencer's start-up grace)."""
        return self.t.spin(until=lambda: self.sequencer is not None, timeout=timeout)

    def wait_for_acks(self, task_id: str, timeout: float = 5.0) -> bool:
        """Until every robot heard from so far (at least one) has acknowledged ``task_id``."""
        def done() -> bool:
            if task_id in self.admission_rejected:
                return True
            acks = self.acks.get(task_id, set())
            return bool(acks) and set(self.robots) <= acks
        return self.t.spin(until=done, timeout=timeout)

    def wait_for_allocation(self, task_id: str, timeout: float = 30.0) -> dict[str, Any] | None:
        """The allocation, or None on timeout or when every robot rejected the task."""
        self.t.spin(until=lambda: task_id in self.allocations or self.rejected_by_all(task_id), timeout=timeout)
        return self.allocations.get(task_id)

    # ------------------------------------------------------------------------------------------ cancel
    def cancel(self, task_id: str, subtasks: Sequence[int] | None = None) -> str:
        """Publish a cancel of ``task_id`` (``subtasks``: only those); returns its cancel id."""
        cid = f"cancel-{secrets.token_hex(6)}"
        extra: dict[str, Any] = {"subtasks": sorted(set(subtasks))} if subtasks else {}
        msg = messages.make("cancel", self.sender, self.t.wall(), task_id=task_id, cancel_id=cid, **extra)
        self.cancel_acks[cid] = {}
        while len(self.cancel_acks) > MAX_CANDIDATES:
            del self.cancel_acks[next(iter(self.cancel_acks))]
        self.t.publish(self.cancel_topic, self.codec.encode("cancel", msg))
        return cid

    def wait_for_cancel(self, cancel_id: str, timeout: float = 10.0) -> dict[str, dict[str, Any]]:
        """Until every robot heard from (at least one) acknowledged the cancel: robot -> its ack event."""
        acks = self.cancel_acks.setdefault(cancel_id, {})
        self.t.spin(until=lambda: bool(acks) and set(self.robots) <= set(acks), timeout=timeout)
        return dict(acks)
