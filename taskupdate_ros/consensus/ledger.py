"""The team's ledger: the deterministic state machine every robot applies the committed log to
(docs/PROTOCOL.md, "The ledger").  The same entries in the same order give every robot the same outcomes and
the same :meth:`TeamLedger.fingerprint`."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.consensus import validate as v
from taskupdate_ros.consensus.commands import (
    AdmitTask,
    Allocate,
    Cancel,
    DeclareLost,
    Noop,
    Reallocate,
    Resume,
    ReturnSubtasks,
    command_from_dict,
    task_digest,
)
from taskupdate_ros.consensus.messages import Entry
from taskupdate_ros.consensus.validate import ConsensusError

OPEN, ALLOCATED, CANCELLED = "open", "allocated", "cancelled"


@dataclass(frozen=True)
class LedgerLimits:
    """Must be the same on every robot (they are part of the state machine)."""

    per_operator: int = 32  # open (admitted, not allocated) tasks per operator
    total: int = 128  # open tasks in all
    max_tasks: int = 10_000  # task ids remembered for the team's life (then: a new team epoch)
    max_chars: int = 8_000_000  # characters of sub-task text in all those tasks (a snapshot stays under 16 M)
    # operators who may cancel any operator's task (the team file's supervisors: security.keys.Team.cancellers);
    # anyone else cancels only the tasks it injected
    cancel_any: frozenset[str] = frozenset()


@dataclass(frozen=True)
class Outcome:
    index: int
    # admitted | duplicate | refused | allocated | lost | resumed | cancelled | noop (a ReturnSubtasks: admitted)
    status: str
    task_id: str | None = None
    reason: str = ""


@dataclass
class Task:
    admit: AdmitTask
    index: int  # the entry that admitted it: its place in the team's order
    status: str = OPEN
    alloc: Allocate | None = None
    alloc_index: int = 0
    origin: Reallocate | ReturnSubtasks | None = None  # a re-allocation: of a lost robot's, or handed back
    moved: set[int] = field(default_factory=set)  # sub-tasks re-allocated away from their robot
    # sub-tasks its operator (or a supervisor) cancelled: while it was queued (never assigned by its allocation: the
    # robots price it without them, and withdraw them from an allocation priced before) or once allocated
    cancelled: set[int] = field(default_factory=set)

    def to_dict(self) -> dict[str, Any]:
        return {"admit": self.admit.to_dict(), "index": self.index, "status": self.status,
                "alloc": self.alloc.to_dict() if self.alloc else None, "alloc_index": self.alloc_index,
                "origin": self.origin.to_dict() if self.origin else None, "moved": sorted(self.moved),
                **({"cancelled": sorted(self.cancelled)} if self.cancelled else {})}

    @classmethod
    def from_dict(cls, d: Any, where: str) -> Task:
        d = v.obj(d, where)
        admit, alloc, origin = (command_from_dict(d[k], f"{where}.{k}") if d.get(k) is not None else None
                                for k in ("admit", "alloc", "origin"))
        status = v.string(d, "status", where, 16)
        if not isinstance(admit, AdmitTask) or not isinstance(alloc, (Allocate, type(None))) \
                or not isinstance(origin, (Reallocate, ReturnSubtasks, type(None))) \
                or status not in (OPEN, ALLOCATED, CANCELLED):
            raise ConsensusError(f"{where}: not a ledger task")
        moved = v.array(d, "moved", where, 64)
        cancelled = v.array(d, "cancelled", where, 64) if d.get("cancelled") is not None else []
        if not all(isinstance(i, int) and not isinstance(i, bool) for i in (*moved, *cancelled)):
            raise ConsensusError(f"{where}: moved and cancelled must be sub-task indices")
        return cls(admit, v.integer(d, "index", where, 1), status, alloc, v.integer(d, "alloc_index", where),
                   origin, set(moved), set(cancelled))


class TeamLedger:
    def __init__(self, team: Sequence[str], limits: LedgerLimits | None = None) -> None:
        self.team = frozenset(team)
        self.limits = limits or LedgerLimits()
        self.tasks: dict[str, Task] = {}  # admission order
        self.lost: dict[tuple[str, str], int] = {}  # (robot, boot) -> the index that declared it lost
        # (robot, boot) -> (the index of its Resume, the new boot that resumed its share): never declared lost then
        self.resumed: dict[tuple[str, str], tuple[int, str]] = {}
        self.open_by: dict[str, int] = {}  # operator -> open tasks
        self.applied = 0
        self.chars = 0  # sub-task text of every task remembered
        self._fp = hashlib.sha256(b"team-ledger").hexdigest()

    # ------------------------------------------------------------------------------------------ queries
    def fingerprint(self) -> str:
        """A digest of every outcome so far (equal on robots that applied the same entries)."""
        return self._fp

    def task(self, task_id: str) -> Task | None:
        return self.tasks.get(task_id)

    def open_tasks(self) -> list[str]:
        return [t for t, r in self.tasks.items() if r.status == OPEN]

    # ------------------------------------------------------------------------------------------ apply
    def apply(self, entry: Entry) -> Outcome:
        if entry.index != self.applied + 1:
            raise ValueError(f"ledger at {self.applied} cannot apply entry {entry.index}")
        c = entry.command
        if isinstance(c, AdmitTask):
            out = self._admit(entry.index, c, None)
        elif isinstance(c, Allocate):
            out = self._allocate(entry.index, c)
        elif isinstance(c, DeclareLost):
            out = self._lost(entry.index, c)
        elif isinstance(c, Reallocate):
            out = self._reallocate(entry.index, c)
        elif isinstance(c, Cancel):
            out = self._cancel(entry.index, c)
        elif isinstance(c, ReturnSubtasks):
            out = self._return(entry.index, c)
        elif isinstance(c, Resume):
            out = self._resume(entry.index, c)
        else:
            assert isinstance(c, Noop)
            out = Outcome(entry.index, "noop")
        self.applied = entry.index
        blob = json.dumps([self._fp, out.index, out.status, out.task_id, out.reason], ensure_ascii=False)
        self._fp = hashlib.sha256(blob.encode("utf-8", "surrogatepass")).hexdigest()
        return out

    def _admit(self, i: int, c: AdmitTask, origin: Reallocate | ReturnSubtasks | None) -> Outcome:
        old = self.tasks.get(c.task_id)
        if old is not None:
            if old.admit.digest == c.digest:
                return Outcome(i, "duplicate", c.task_id, f"task {c.task_id} is already {old.status} "
                               f"(entry {old.index}), same content")
            return Outcome(i, "refused", c.task_id, f"task id {c.task_id} was admitted before with other content "
                           f"(digest {old.admit.digest[:12]}, this one {c.digest[:12]})")
        if task_digest(c.subtasks, c.mode) != c.digest:
            return Outcome(i, "refused", c.task_id, f"task {c.task_id}: digest does not match its content")
        size = sum(len(t) for t in c.subtasks)
        if len(self.tasks) >= self.limits.max_tasks or self.chars + size > self.limits.max_chars:
            return Outcome(i, "refused", c.task_id, f"ledger full ({len(self.tasks)} task ids, {self.chars} "
                           "characters of sub-tasks): start a new team epoch")
        if origin is None:
            mine, total = self.open_by.get(c.operator, 0), sum(self.open_by.values())
            if mine >= self.limits.per_operator:
                return Outcome(i, "refused", c.task_id, f"operator {c.operator} has {mine} tasks queued "
                               f"(limit {self.limits.per_operator} per operator)")
            if total >= self.limits.total:
                return Outcome(i, "refused", c.task_id, f"the team's queue is full ({total} tasks, "
                               f"limit {self.limits.total})")
        self.tasks[c.task_id] = Task(c, i, origin=origin)
        self.chars += size
        self.open_by[c.operator] = self.open_by.get(c.operator, 0) + 1
        return Outcome(i, "admitted", c.task_id)

    def _close(self, t: Task, status: str) -> None:
        t.status = status
        op = t.admit.operator
        self.open_by[op] -= 1
        if not self.open_by[op]:
            del self.open_by[op]

    def _allocate(self, i: int, c: Allocate) -> Outcome:
        t = self.tasks.get(c.task_id)
        if t is None or t.admit.digest != c.digest:
            return Outcome(i, "refused", c.task_id, f"allocation for a task {c.task_id} not admitted with this "
                           "content")
        if t.status == ALLOCATED:
            return Outcome(i, "noop", c.task_id, f"task {c.task_id} already has its committed allocation "
                           f"(entry {t.alloc_index})")
        if t.status == CANCELLED:
            return Outcome(i, "noop", c.task_id, f"task {c.task_id} was cancelled")
        if len(c.alpha) != len(t.admit.subtasks):
            return Outcome(i, "refused", c.task_id, f"allocation has {len(c.alpha)} entries for "
                           f"{len(t.admit.subtasks)} sub-tasks")
        strangers = sorted({r for r in (*c.alpha, c.holder, *c.turns) if r is not None and r not in self.team})
        if strangers:
            return Outcome(i, "refused", c.task_id, f"allocation names robots not in the team: {strangers[:3]}")
        self._close(t, ALLOCATED)
        t.alloc, t.alloc_index = c, i
        if t.cancelled:  # (cancelled while queued: whoever alpha names for them, nobody holds them)
            return Outcome(i, "allocated", c.task_id, f"without the cancelled sub-task(s) "
                           f"{','.join(map(str, sorted(t.cancelled)))}")
        return Outcome(i, "allocated", c.task_id)

    def _lost(self, i: int, c: DeclareLost) -> Outcome:
        if c.robot not in self.team:
            return Outcome(i, "refused", None, f"{c.robot} is not a robot of the team")
        if (c.robot, c.boot) in self.lost:
            return Outcome(i, "noop", None, f"{c.robot} (boot {c.boot}) was declared lost at entry "
                           f"{self.lost[(c.robot, c.boot)]}")
        if (c.robot, c.boot) in self.resumed:
            at, new = self.resumed[(c.robot, c.boot)]
            return Outcome(i, "noop", None, f"{c.robot} (boot {c.boot}) resumed its share as boot {new} at entry {at}")
        self.lost[(c.robot, c.boot)] = i
        return Outcome(i, "lost", None, c.robot)

    def _resume(self, i: int, c: Resume) -> Outcome:
        """The first of ``Resume(robot, boot)`` and ``DeclareLost(robot, boot)`` in the log decides: a boot declared
        lost is not resumed (its sub-tasks are the team's to re-allocate), a resumed one is never declared lost."""
        if c.robot not in self.team:
            return Outcome(i, "refused", None, f"{c.robot} is not a robot of the team")
        key = (c.robot, c.boot)
        if key in self.lost:
            return Outcome(i, "refused", None, f"{c.robot} (boot {c.boot}) was declared lost at entry "
                           f"{self.lost[key]}: its sub-tasks are re-allocated, not resumed")
        if key in self.resumed:
            at, new = self.resumed[key]
            return Outcome(i, "noop", None, f"{c.robot} (boot {c.boot}) resumed its share as boot {new} at entry {at}")
        self.resumed[key] = (i, c.new_boot)
        return Outcome(i, "resumed", None, c.robot)

    def _reallocate(self, i: int, c: Reallocate) -> Outcome:
        o = self.tasks.get(c.origin)
        if o is None or o.status != ALLOCATED or o.alloc is None:
            return Outcome(i, "refused", c.task_id, f"origin {c.origin} has no committed allocation")
        declared = self.lost.get((c.robot, c.boot))
        if declared is None or declared < o.alloc_index:
            return Outcome(i, "refused", c.task_id, f"{c.robot} (boot {c.boot}) was not declared lost after "
                           f"{c.origin} was allocated")
        bad = [s for s in c.subtasks if s >= len(o.alloc.alpha) or o.alloc.alpha[s] != c.robot or s in o.moved
               or s in o.cancelled]
        if bad:
            return Outcome(i, "refused", c.task_id, f"sub-tasks {bad} of {c.origin} are not {c.robot}'s to "
                           "re-allocate")
        return self._move(i, o, c)

    def _return(self, i: int, c: ReturnSubtasks) -> Outcome:
        """A robot hands sub-tasks back (issue 24): admitted as the new task ``c.task_id`` once; a second entry for
        the same hand-back (a retry, a replay, a new leader) is a ``noop``; sub-tasks the origin's committed
        allocation did not give ``c.robot``, or moved or cancelled since: ``refused``."""
        old = self.tasks.get(c.task_id)
        if old is not None:
            was = old.origin
            if isinstance(was, ReturnSubtasks) and (was.origin, was.robot, was.subtasks) == (c.origin, c.robot,
                                                                                             c.subtasks):
                return Outcome(i, "noop", c.task_id, f"{c.robot} handed sub-tasks {list(c.subtasks)} of {c.origin} "
                               f"back at entry {old.index}")
            return Outcome(i, "refused", c.task_id, f"task id {c.task_id} was admitted before for something else")
        if c.robot not in self.team:
            return Outcome(i, "refused", c.task_id, f"{c.robot} is not a robot of the team")
        o = self.tasks.get(c.origin)
        if o is None or o.status != ALLOCATED or o.alloc is None:
            return Outcome(i, "refused", c.task_id, f"origin {c.origin} has no committed allocation")
        bad = [s for s in c.subtasks if s >= len(o.alloc.alpha) or o.alloc.alpha[s] != c.robot or s in o.moved
               or s in o.cancelled]
        if bad:
            return Outcome(i, "refused", c.task_id, f"sub-tasks {bad} of {c.origin} are not {c.robot}'s to hand "
                           "back (the committed allocation gave them to another robot, or they were moved or "
                           "cancelled since)")
        return self._move(i, o, c)

    def _move(self, i: int, o: Task, c: Reallocate | ReturnSubtasks) -> Outcome:
        """Sub-tasks ``c.subtasks`` of ``o`` (checked) become a new task ``c.task_id`` of the same operator; once
        admitted they count as moved (never re-allocated or handed back again)."""
        subtasks = tuple(o.admit.subtasks[s] for s in c.subtasks)
        admit = AdmitTask(c.task_id, task_digest(subtasks, o.admit.mode), o.admit.operator, subtasks, o.admit.mode)
        out = self._admit(i, admit, c)
        if out.status == "admitted":
            o.moved.update(c.subtasks)
        return out

    def _cancel(self, i: int, c: Cancel) -> Outcome:
        """A queued task whole (reason ``queued``) or the sub-tasks named (``queued:0,2``: its allocation assigns
        them to nobody); an allocated one whole or the sub-tasks named (reason: those withdrawn now, ``0,2``).
        Only by the task's operator or a member of ``limits.cancel_any``; what is cancelled already, moved away or
        out of range: noop with the reason."""
        t = self.tasks.get(c.task_id)
        if t is None:
            return Outcome(i, "noop", c.task_id, f"the team has no task {c.task_id}")
        if t.admit.operator != c.operator and c.operator not in self.limits.cancel_any:
            return Outcome(i, "noop", c.task_id, f"{c.operator} may not cancel {c.task_id}: it was injected by "
                           f"{t.admit.operator}, and only its operator or a supervisor may cancel it")
        if t.status == CANCELLED:
            return Outcome(i, "noop", c.task_id, f"task {c.task_id} is already cancelled")
        m = len(t.admit.subtasks)
        bad = [s for s in c.subtasks if s >= m]
        if bad:
            return Outcome(i, "noop", c.task_id, f"task {c.task_id} has no sub-task {bad[0]} (it has {m})")
        want = set(c.subtasks) if c.subtasks else set(range(m))
        if t.status == OPEN:
            if want | t.cancelled >= set(range(m)):
                self._close(t, CANCELLED)
                return Outcome(i, "cancelled", c.task_id, "queued")
            now = sorted(want - t.cancelled)
            if not now:
                return Outcome(i, "noop", c.task_id, f"sub-tasks {sorted(want)} of {c.task_id} are already cancelled")
            t.cancelled.update(now)
            return Outcome(i, "cancelled", c.task_id, "queued:" + ",".join(map(str, now)))
        now = sorted(want - t.cancelled - t.moved)
        if not now:
            return Outcome(i, "noop", c.task_id, f"sub-tasks {sorted(want)} of {c.task_id} are cancelled or "
                           "re-allocated already")
        t.cancelled.update(now)
        return Outcome(i, "cancelled", c.task_id, ",".join(map(str, now)))

    # ------------------------------------------------------------------------------------------ snapshots
    def snapshot(self) -> dict[str, Any]:
        return {"version": 1, "applied": self.applied, "fingerprint": self._fp,
                "tasks": [t.to_dict() for t in self.tasks.values()],
                "lost": [[r, b, i] for (r, b), i in self.lost.items()],
                **({"resumed": [[r, b, i, n] for (r, b), (i, n) in self.resumed.items()]} if self.resumed else {})}

    @classmethod
    def from_snapshot(cls, data: Any, team: Sequence[str], limits: LedgerLimits | None = None) -> TeamLedger:
        """The ledger a snapshot describes; ConsensusError (one line) if it is not one."""
        led = cls(team, limits)
        d = v.obj(data, "snapshot data")
        if d.get("version") != 1:
            raise ConsensusError(f"snapshot data: unknown version {str(d.get('version'))[:20]!r}")
        led.applied = v.integer(d, "applied", "snapshot data")
        led._fp = v.string(d, "fingerprint", "snapshot data", 64)
        for k, raw in enumerate(v.array(d, "tasks", "snapshot data", led.limits.max_tasks)):
            t = Task.from_dict(raw, f"snapshot data.tasks[{k}]")
            led.tasks[t.admit.task_id] = t
            led.chars += sum(len(x) for x in t.admit.subtasks)
            if t.status == OPEN:
                led.open_by[t.admit.operator] = led.open_by.get(t.admit.operator, 0) + 1
        for k, item in enumerate(v.array(d, "lost", "snapshot data", 100_000)):
            if not (isinstance(item, list) and len(item) == 3 and isinstance(item[2], int)):
                raise ConsensusError(f"snapshot data.lost[{k}]: expected [robot, boot, index]")
            led.lost[(v.text(item[0], "robot", "lost"), v.text(item[1], "boot", "lost"))] = item[2]
        raw = v.array(d, "resumed", "snapshot data", 100_000) if d.get("resumed") is not None else []
        for k, item in enumerate(raw):
            if not (isinstance(item, list) and len(item) == 4 and isinstance(item[2], int)):
                raise ConsensusError(f"snapshot data.resumed[{k}]: expected [robot, boot, index, new boot]")
            led.resumed[(v.text(item[0], "robot", "resumed"), v.text(item[1], "boot", "resumed"))] = (
                item[2], v.text(item[3], "new boot", "resumed"))
        return led
