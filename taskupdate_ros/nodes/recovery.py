"""Recovery decisions as functions that return what to send: catch-up of (re)joining robots, re-allocation
of the sub-tasks of lost or restarted robots, allocations resent to robots that missed them.

They read the task book and the membership and never publish themselves; the robot node sends what they
return (docs/RELIABILITY.md explains each rule).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.tasks import TaskBook, TaskRecord, TaskState

REPUBLISHED_ALLOCATIONS = 20  # the latest allocations a newcomer is helped with (robot_state lists as many)


@dataclass(frozen=True)
class Republish:
    kind: str  # "new_task" | "allocation"
    text: str  # the message as received, byte for byte


@dataclass(frozen=True)
class Reallocation:
    """A new task ``task_id`` for ``robot``'s unfinished sub-tasks ``indices`` of ``origin_task``."""

    task_id: str
    origin_task: str
    robot: str
    indices: list[int]
    subtasks: list[str]
    mode: str

    @property
    def origin(self) -> dict[str, Any]:
        return {"task_id": self.origin_task, "robot": self.robot, "subtasks": list(self.indices)}


@dataclass
class Ledger:
    """What robots reported done and what was re-allocated away from whom."""

    finished: dict[tuple[str, str], set[int]] = field(default_factory=dict)  # (task, robot) -> satisfied
    finished_upto: dict[str, float] = field(default_factory=dict)  # robot -> latest allocation stamp it completed
    revoked: dict[str, dict[str, set[int]]] = field(default_factory=dict)  # task -> robot -> re-allocated away
    reallocated: set[str] = field(default_factory=set)  # re-allocation task ids already published by me

    def completed(self, task_id: str, robot: str, satisfied: list[Any], allocation_stamp: float | None) -> None:
        """``robot`` completed the prefix of its behaviour for ``task_id``.  That behaviour carries every
        earlier obligation of the robot, so the finite parts of all sub-tasks it was given up to that
        allocation are met."""
        self.finished.setdefault((task_id, robot), set()).update(j for j in satisfied if isinstance(j, int))
        if allocation_stamp is not None:
            self.finished_upto[robot] = max(self.finished_upto.get(robot, 0.0), allocation_stamp)

    def revoke(self, origin: dict[str, Any]) -> None:
        self.revoked.setdefault(origin["task_id"], {}).setdefault(origin["robot"], set()).update(origin["subtasks"])

    def revoked_from(self, task_id: str, robot: str) -> set[int]:
        return self.revoked.get(task_id, {}).get(robot, set())


def reallocation_id(task_id: str, robot: str) -> str:
    """The task id of the re-allocation of ``robot``'s unfinished sub-tasks of ``task_id`` (deterministic:
    every survivor that computes it gets the same id, so a second copy is a duplicate of the first)."""
    rid = f"{task_id}/re-{robot}"
    if len(rid) <= 80:
        return rid
    h = hashlib.sha256(rid.encode()).hexdigest()[:12]
    return f"{task_id[:50]}/re-{h}"


def still_held(alloc: dict[str, Any], book: TaskBook, members: Membership, history_depth: int) -> bool:
    """The allocation's publisher is live, has not restarted since and has not published a history depth of
    allocations after it (its transient-local writer still replays it)."""
    sender = str(alloc.get("sender"))
    later = sum(1 for r in book.records.values() if r.allocation is not None
                and r.allocation.get("sender") == sender and r.allocation["stamp"] > alloc["stamp"])
    if later >= history_depth - 2:
        return False
    if sender == members.robot_id:
        return True
    if not members.knows(sender) or not members.is_live(sender):
        return False
    boot = members.info(sender).get("boot")
    return boot is None or boot <= alloc.get("stamp", 0)


def catch_up(newcomer: str, book: TaskBook, members: Membership, history_depth: int) -> list[Republish]:
    """A robot appeared, came back or restarted: what the coordinator republishes for it.

    new_task and allocation are transient-local, but a sample lives only as long as its writer (the
    injector exits, the last holder may be gone or restarted), so the coordinator (the first live robot
    other than the newcomer, itself up for ``startup_grace``) resends the texts it received: the new_task
    of every task not allocated yet, and each allocation whose publisher no longer holds it.  Receivers
    drop copies by task_id; the allocation of a task stays that one message."""
    if not members.up_for_grace() or not members.is_coordinator(excluding=newcomer):
        return []
    records = book.ordered()
    out = [Republish("new_task", r.new_task_text) for r in records
           if r.allocation is None and r.new_task_text and r.state != TaskState.REJECTED]
    out += [Republish("allocation", r.allocation_text) for r in records[-REPUBLISHED_ALLOCATIONS:]
            if r.allocation is not None and r.allocation_text
            and not still_held(r.allocation, book, members, history_depth)]
    return out


def orphans(book: TaskBook, members: Membership, ledger: Ledger) -> list[Reallocation]:
    """Sub-tasks assigned to a lost or restarted robot that it had not reported done, every time until their
    re-allocation task exists (the log's leader proposes them; the ledger decides each once)."""
    out = []
    for rec in book.ordered():
        alloc = rec.allocation
        if alloc is None or not rec.subtasks:
            continue
        stamp = members.local_stamp(alloc.get("sender"), rec.allocation_stamp)  # (on my clock: see Ledger)
        for rid, subs in sorted(alloc["assignments"].items()):
            if not subs or not (rid in members.lost or members.restarted_since(rid, stamp)):
                continue
            if stamp <= ledger.finished_upto.get(rid, -1.0):
                continue  # done: it completed the prefix of a behaviour adopted at or after this allocation
            left = _unfinished(rec, rid, subs, ledger)
            new_id = reallocation_id(rec.task_id, rid)
            if not left or new_id in book:
                continue
            out.append(Reallocation(new_id, rec.task_id, rid, left, [rec.subtasks[j] for j in left], rec.mode))
    return out


def _unfinished(rec: TaskRecord, robot: str, subs: list[Any], ledger: Ledger) -> list[int]:
    left = set(subs) - ledger.finished.get((rec.task_id, robot), set()) - ledger.revoked_from(rec.task_id, robot)
    return sorted(j for j in left if isinstance(j, int) and 0 <= j < len(rec.subtasks))


def due_answers(book: TaskBook, members: Membership, now: float) -> list[Republish]:
    """Allocations to resend to robots that sent a token (or a replanning heartbeat) for a task already
    allocated and, ``token_retry`` later, still do not list it as allocated; each is answered once."""
    out = []
    for rec in book.records.values():
        for sender, due in list(rec.answered.items()):
            if due is None or now < due:
                continue
            rec.answer_later(sender, None)  # answered (or not needed): never again
            if members.knows(sender) and rec.task_id in (members.info(sender).get("allocated") or []):
                continue
            if rec.allocation_text:
                out.append(Republish("allocation", rec.allocation_text))
    return out
