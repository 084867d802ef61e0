"""Per-task state with one owner (issue 22, item 3): a typed record whose phase changes only through its methods.

Wired: :class:`RobotStatus` (owned by the TaskRunner, written only through ``TaskRunner.set_status``) and
:class:`Handover` (nodes/tasks.py's ``TokenTrack.sent`` / ``seen``).  Not wired yet: the rest; the robot node
still keeps nodes/tasks.py's ``TaskRecord``/``TokenTrack`` (mutable dataclasses written from robot.py,
task_runner.py, token_protocol.py and recovery.py).  This module is what replaces them; docs/ARCHITECTURE.md
("Per-task state") says what is wired and how the node is to use the rest.

* :class:`TaskPhase`: ``queued -> pricing -> allocated -> executing -> done``, and ``cancelled``.  Every change
  goes through :meth:`TaskRecord.advance` (or the named methods built on it), which refuses a transition
  :data:`TRANSITIONS` does not list with a :class:`TaskStateError` (a bug, never a message's fault: the callers
  check what a message asks before they move a task) and records when each phase began.
* :class:`Handover`: one token hand-over, a frozen value (to, hop, injected_at, the token's wire form, and who
  sent it when it was observed on the wire), instead of the dicts read by key.
* :class:`TokenView`: the task's token as this robot sees it (held, its hop, turn taken, my last hand-over, the
  latest one seen, progress, a finished token waiting for a quorum, the quoted hand-over text); read-only
  attributes, changed only by its methods, each of which keeps its invariant (a held token's hop only grows; a
  hand-over seen replaces the one seen only with a higher hop; ...).
* :class:`TaskTable`: the records, the queue and the task being priced; the one owner of the queue's order and of
  "one task priced at a time".  A token that arrives before its task waits in :meth:`TaskTable.early_token` (there
  is no "unknown" record any more).
* :class:`RobotStatus`: the heartbeat's ``status``, an Enum (its values are robot_state.schema.json's enum).

Pure: no transport, no clock (times are given by the caller, on its monotonic clock).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType
from typing import Any, Generic, TypeVar

from taskupdate_ros.errors import TaskUpdateError

Tok = TypeVar("Tok")  # the token type (allocation.Token in the node; anything in the tests)
Tab = TypeVar("Tab")  # the tables type (tables.RobotTables in the node)


class TaskStateError(TaskUpdateError):
    """A task asked to make a change its state does not allow (a bug in the caller)."""


class TaskPhase(str, Enum):
    QUEUED = "queued"  # received (in the team's order), waiting for the task priced now
    PRICING = "pricing"  # the one task priced now: tables computed in a worker, then the token's turn
    ALLOCATED = "allocated"  # its allocation is adopted (once per task: later copies change nothing)
    EXECUTING = "executing"  # this robot executes its behaviour for the sub-tasks it got
    DONE = "done"  # nothing more to do here: executed and replaced, or nothing assigned to this robot
    CANCELLED = "cancelled"  # unusable here (rejected by the planner), or dropped: takes no turn

    def __str__(self) -> str:
        return self.value


P = TaskPhase
TRANSITIONS: Mapping[TaskPhase, frozenset[TaskPhase]] = MappingProxyType({
    P.QUEUED: frozenset({P.PRICING, P.ALLOCATED, P.CANCELLED}),  # allocated: the team decided before my turn
    P.PRICING: frozenset({P.QUEUED, P.ALLOCATED, P.CANCELLED}),  # queued: set aside for a task whose token runs
    P.ALLOCATED: frozenset({P.EXECUTING, P.DONE}),  # done: nothing for this robot
    P.EXECUTING: frozenset({P.DONE}),  # another task's behaviour replaced it, or all its sub-tasks were revoked
    P.DONE: frozenset(),
    P.CANCELLED: frozenset(),
})
FINAL = frozenset(p for p, nxt in TRANSITIONS.items() if not nxt)


class RobotStatus(str, Enum):
    """The heartbeat's ``status`` (robot_state.schema.json); one owner: the task runner."""

    STARTING = "starting"
    EXECUTING = "executing"
    REPLANNING = "replanning"
    WAITING = "waiting"
    CYCLING = "cycling"
    IDLE = "idle"
    ERROR = "error"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Handover:
    """One hand-over of a task's token: to ``to`` at ``hop``; ``token`` is its wire form (read-only).
    ``injected_at``: None when the message did not carry it (the schema makes it optional).
    ``sender`` and ``stamp``: of the message it was seen in (None for one this robot sends)."""

    task_id: str
    to: str
    hop: int
    injected_at: float | None
    token: Mapping[str, Any]
    sender: str | None = None
    stamp: float | None = None

    def __post_init__(self) -> None:
        if self.hop < 0:
            raise TaskStateError(f"hand-over of {self.task_id}: hop {self.hop} < 0")
        # its own deep copy, read-only at the top: the message it came from may be changed by its handler
        object.__setattr__(self, "token", MappingProxyType(copy.deepcopy(dict(self.token))))

    @classmethod
    def from_message(cls, msg: Mapping[str, Any]) -> Handover:
        """From a decoded (schema-checked) token message."""
        at = msg.get("injected_at")
        return cls(str(msg["task_id"]), str(msg["to"]), int(msg["hop"]), None if at is None else float(at),
                   msg["token"], str(msg["sender"]), float(msg["stamp"]))

    def fields(self) -> dict[str, Any]:
        """The token message's own fields (what ``publish("token", task_id=..., **fields)`` sends)."""
        out: dict[str, Any] = {"to": self.to, "hop": self.hop, "injected_at": self.injected_at,
                               "token": copy.deepcopy(dict(self.token))}
        if self.injected_at is None:
            del out["injected_at"]
        return out


class TokenView(Generic[Tok]):
    """This task's token as this robot sees it; every attribute read-only, changed by the methods below."""

    def __init__(self) -> None:
        self._held: Tok | None = None
        self._hop = -1
        self._turn_taken = False
        self._sent: Handover | None = None
        self._sent_at = 0.0
        self._seen: Handover | None = None
        self._progress_at = 0.0
        self._pending_final: Tok | None = None
        self._quoted: str | None = None

    # -- reading
    @property
    def held(self) -> Tok | None:
        """Addressed to me, waiting for my turn (None: none)."""
        return self._held

    @property
    def hop(self) -> int:
        """The hop of the newest copy I accepted (-1: none)."""
        return self._hop

    @property
    def turn_taken(self) -> bool:
        return self._turn_taken

    @property
    def sent(self) -> Handover | None:
        """My last hand-over (resent until it visibly progresses)."""
        return self._sent

    @property
    def sent_at(self) -> float:
        return self._sent_at

    @property
    def seen(self) -> Handover | None:
        """The latest hand-over observed for this task, from any robot."""
        return self._seen

    @property
    def progress_at(self) -> float:
        """When the allocation last visibly moved on."""
        return self._progress_at

    @property
    def pending_final(self) -> Tok | None:
        """A finished token waiting for a quorum."""
        return self._pending_final

    @property
    def quoted(self) -> str | None:
        """The signed hand-over text that gave me my turn."""
        return self._quoted

    def in_flight(self) -> bool:
        """A token for this task exists somewhere (seen, sent, held or my turn done)."""
        return self._turn_taken or self._held is not None or self._seen is not None or self._sent is not None

    def stale(self, hop: int) -> bool:
        """A copy at ``hop`` is no newer than the one I accepted."""
        return hop <= self._hop

    # -- changing
    def hold(self, token: Tok, hop: int, *, quoted: str | None = None) -> None:
        """A token addressed to me (or started or recovered by me) at ``hop``: kept until my turn."""
        if hop < self._hop:
            raise TaskStateError(f"a token at hop {hop} is older than the one held at hop {self._hop}")
        self._held, self._hop = token, hop
        if quoted is not None:
            self._quoted = quoted

    def take_turn(self, at: float) -> Tok:
        """My turn on the held token: it is no longer held; returns it."""
        if self._held is None:
            raise TaskStateError("a turn without a held token")
        tok, self._held, self._turn_taken, self._progress_at = self._held, None, True, at
        return tok

    def turn_superseded(self) -> None:
        """My turn went into a copy the team did not continue: I may take my turn again on the chain that did."""
        self._turn_taken = False

    def drop(self, at: float) -> None:
        """The task is allocated: nothing is held any more."""
        self._held, self._progress_at = None, at

    def handed_over(self, h: Handover, at: float) -> None:
        """I sent ``h`` (I answer for it until someone visibly moves it on)."""
        if self._sent is not None and h.hop < self._sent.hop:
            raise TaskStateError(f"a hand-over at hop {h.hop} after mine at hop {self._sent.hop}")
        self._sent, self._sent_at = h, at

    def resent(self, at: float) -> None:
        if self._sent is None:
            raise TaskStateError("nothing sent to resend")
        self._sent_at = at

    def observe(self, h: Handover, at: float) -> bool:
        """A hand-over on the wire: kept (and counted as progress) only when newer than the one seen."""
        if self._seen is not None and h.hop <= self._seen.hop:
            return False
        self._seen, self._progress_at = h, at
        return True

    def forget_seen(self) -> None:
        """The hand-over seen proved inconsistent (its tables arrived since): no token is on its way."""
        self._seen = None

    def progressed(self, at: float) -> None:
        self._progress_at = at

    def defer_final(self, token: Tok) -> None:
        """A finished token whose allocation waits for a quorum."""
        self._pending_final = token

    def take_final(self) -> Tok | None:
        tok, self._pending_final = self._pending_final, None
        return tok

    def adopt(self, early: TokenView[Tok]) -> None:
        """What a token seen before its task left here (:meth:`TaskTable.early_token`)."""
        if self.in_flight():
            raise TaskStateError("adopting an early token into a token view in use")
        self._held, self._hop, self._seen, self._quoted = early._held, early._hop, early._seen, early._quoted
        self._progress_at = max(self._progress_at, early._progress_at)


@dataclass
class TaskRecord(Generic[Tok, Tab]):
    """One task on this robot.  Identity fields are set once; the phase, the tables, the allocation and the
    texts change through the methods only (``phase`` is a read-only property)."""

    task_id: str
    subtasks: tuple[str, ...]
    injected_at: float
    sender: str
    mode: str
    received_at: float
    seq: int | None = None  # place in the team's task order (None: not delivered by it)
    origin: Mapping[str, Any] | None = None  # a re-allocation task: {task_id, robot, subtasks}
    token: TokenView[Tok] = field(default_factory=TokenView, init=False)
    _phase: TaskPhase = field(default=TaskPhase.QUEUED, init=False)
    _history: list[tuple[TaskPhase, float, str]] = field(default_factory=list, init=False)
    _gen: int = field(default=0, init=False)
    _tables: Tab | None = field(default=None, init=False)
    _failed: bool = field(default=False, init=False)
    _allocation: Mapping[str, Any] | None = field(default=None, init=False)
    _allocation_text: str | None = field(default=None, init=False)
    _new_task_text: str | None = field(default=None, init=False)
    _assigned: tuple[int, ...] = field(default=(), init=False)

    def __post_init__(self) -> None:
        self.subtasks = tuple(self.subtasks)
        if self.origin is not None:
            self.origin = MappingProxyType(dict(self.origin))
        self._history.append((self._phase, self.received_at, "received"))

    # -- reading
    @property
    def phase(self) -> TaskPhase:
        return self._phase

    @property
    def history(self) -> tuple[tuple[TaskPhase, float, str], ...]:
        """(phase, since, why), in order."""
        return tuple(self._history)

    @property
    def generation(self) -> int:
        """Bumped at every (re)start of pricing: a worker's result carries the one it was started for."""
        return self._gen

    @property
    def tables(self) -> Tab | None:
        return self._tables

    @property
    def failed(self) -> bool:
        """Pricing failed: the robot passes the token and takes nothing."""
        return self._failed

    @property
    def allocation(self) -> Mapping[str, Any] | None:
        return self._allocation

    @property
    def allocation_text(self) -> str | None:
        return self._allocation_text

    @property
    def new_task_text(self) -> str | None:
        return self._new_task_text

    @property
    def assigned(self) -> tuple[int, ...]:
        """The sub-tasks this robot executes (phase executing)."""
        return self._assigned

    @property
    def run_key(self) -> tuple[float, float, str]:
        """Queue order: the team's sequence first, then the injection stamp and the id."""
        return (float(self.seq) if self.seq is not None else float("inf"), self.injected_at, self.task_id)

    @property
    def priced(self) -> bool:
        """Pricing finished (tables known, or failed), in phase pricing."""
        return self._phase is TaskPhase.PRICING and (self._tables is not None or self._failed)

    # -- changing
    def advance(self, to: TaskPhase, at: float, why: str = "") -> None:
        if to not in TRANSITIONS[self._phase]:
            raise TaskStateError(f"task {self.task_id}: {self._phase} -> {to} is not a transition"
                                 + (f" ({why})" if why else ""))
        self._phase = to
        self._history.append((to, at, why))

    def keep_text(self, new_task_text: str | None) -> None:
        """The new_task message as received (republished for late joiners): the first one kept."""
        if self._new_task_text is None:
            self._new_task_text = new_task_text

    def start_pricing(self, at: float) -> int:
        """This robot computes its tables now; returns the generation a worker's result must carry."""
        self.advance(TaskPhase.PRICING, at, "pricing")
        self._gen += 1
        self._tables, self._failed = None, False
        return self._gen

    def priced_with(self, gen: int, tables: Tab | None) -> bool:
        """A worker's result (``tables`` None: it failed): False, and nothing changes, for a stale one (an earlier
        generation, or the task no longer in pricing) or a second result of one generation."""
        if self._phase is not TaskPhase.PRICING or gen != self._gen or self.priced:
            return False
        self._tables, self._failed = tables, tables is None
        return True

    def set_aside(self, at: float) -> None:
        """Back to the queue (a queued task's token is already travelling): its tables are computed again."""
        self.advance(TaskPhase.QUEUED, at, "set aside")
        self._gen += 1
        self._tables, self._failed = None, False

    def allocate(self, msg: Mapping[str, Any], text: str | None, at: float) -> bool:
        """The team's allocation of this task, adopted once: False for a later copy (only its text is kept, when
        the first copy came without one and this is the same message)."""
        if self._allocation is not None:
            if self._allocation_text is None and text is not None and self._allocation.get("stamp") == msg.get(
                    "stamp"):
                self._allocation_text = text
            return False
        if self._phase is not TaskPhase.CANCELLED:  # (a task unusable here keeps the team's allocation, to answer
            self.advance(TaskPhase.ALLOCATED, at, "allocated")  # late joiners, and stays cancelled)
        self._allocation, self._allocation_text = MappingProxyType(dict(msg)), text
        self.token.drop(at)
        return True

    def execute(self, assigned: list[int] | tuple[int, ...], at: float) -> None:
        """This robot switched to its behaviour for ``assigned`` (of the allocation)."""
        if not assigned:
            raise TaskStateError(f"task {self.task_id}: executing nothing")
        bad = [j for j in assigned if not 0 <= j < len(self.subtasks)]
        if bad:
            raise TaskStateError(f"task {self.task_id}: sub-tasks {bad} out of range")
        self.advance(TaskPhase.EXECUTING, at, f"executing {list(assigned)}")
        self._assigned = tuple(sorted(set(assigned)))

    def revoke(self, gone: set[int], at: float) -> tuple[int, ...]:
        """Sub-tasks re-allocated away while this robot was lost: it keeps the rest (done when none is left)."""
        if self._phase is not TaskPhase.EXECUTING:
            raise TaskStateError(f"task {self.task_id}: revoking in phase {self._phase}")
        self._assigned = tuple(j for j in self._assigned if j not in gone)
        if not self._assigned:
            self.advance(TaskPhase.DONE, at, "every sub-task revoked")
        return self._assigned

    def finish(self, at: float, why: str = "done") -> None:
        self.advance(TaskPhase.DONE, at, why)

    def cancel(self, at: float, why: str) -> None:
        self.advance(TaskPhase.CANCELLED, at, why)


class TaskTable(Generic[Tok, Tab]):
    """Every task record by id, the queue (in run order) and the one task priced now: the one owner of both.

    Invariants (checked by :meth:`check`): every queued id is a record in phase queued, once, in run order (but for
    a task set first by :meth:`set_aside_for`, at the head); the current task is the one record in phase pricing,
    and not queued."""

    def __init__(self) -> None:
        self._records: dict[str, TaskRecord[Tok, Tab]] = {}
        self._queue: list[str] = []
        self._current: str | None = None
        self._first: str | None = None  # a queued task whose token already travels: it runs next
        self._early: dict[str, TokenView[Tok]] = {}

    def _sort(self) -> None:
        self._queue.sort(key=lambda t: self._records[t].run_key)
        if self._first in self._queue:
            self._queue.remove(self._first)
            self._queue.insert(0, self._first)
        else:
            self._first = None

    # -- reading
    @property
    def records(self) -> Mapping[str, TaskRecord[Tok, Tab]]:
        return MappingProxyType(self._records)

    @property
    def queue(self) -> tuple[str, ...]:
        return tuple(self._queue)

    @property
    def current(self) -> TaskRecord[Tok, Tab] | None:
        return None if self._current is None else self._records[self._current]

    def get(self, task_id: str) -> TaskRecord[Tok, Tab] | None:
        return self._records.get(task_id)

    def __contains__(self, task_id: object) -> bool:
        return task_id in self._records

    def __iter__(self) -> Iterator[TaskRecord[Tok, Tab]]:
        return iter(sorted(self._records.values(), key=lambda r: (r.injected_at, r.task_id)))

    def in_phase(self, *phases: TaskPhase) -> list[TaskRecord[Tok, Tab]]:
        return [r for r in self if r.phase in phases]

    # -- changing
    def early_token(self, task_id: str) -> TokenView[Tok]:
        """The token view of a task not received yet (a token overtook its new_task); adopted by :meth:`add`."""
        if task_id in self._records:
            return self._records[task_id].token
        return self._early.setdefault(task_id, TokenView())

    def add(self, rec: TaskRecord[Tok, Tab]) -> TaskRecord[Tok, Tab]:
        """A new task (queued): what a token seen before it left is adopted; queued in run order."""
        if rec.task_id in self._records:
            raise TaskStateError(f"task {rec.task_id} is known already")
        if rec.phase is not TaskPhase.QUEUED:
            raise TaskStateError(f"task {rec.task_id} added in phase {rec.phase}")
        early = self._early.pop(rec.task_id, None)
        if early is not None:
            rec.token.adopt(early)
        self._records[rec.task_id] = rec
        self._queue.append(rec.task_id)
        self._sort()
        return rec

    def start_next(self, at: float, ready: Any = None) -> TaskRecord[Tok, Tab] | None:
        """With no task priced now: the head of the queue starts pricing (returned), unless ``ready(head)`` says
        it must wait (a replay older than this process: its allocation's replay may come first)."""
        if self._current is not None or not self._queue:
            return None
        head = self._records[self._queue[0]]
        if ready is not None and not ready(head):
            return None
        self._queue.pop(0)
        self._sort()
        head.start_pricing(at)
        self._current = head.task_id
        return head

    def set_aside_for(self, first: str, at: float) -> None:
        """The current task back to the queue, ``first`` (queued: its token already travels) to run next."""
        cur = self.current
        if cur is None or first not in self._queue:
            raise TaskStateError(f"setting aside for {first}: nothing priced now, or {first} is not queued")
        cur.set_aside(at)
        self._current, self._first = None, first
        self._queue.append(cur.task_id)
        self._sort()

    def allocate(self, task_id: str, msg: Mapping[str, Any], text: str | None, at: float) -> bool:
        """The allocation of a known task (see :meth:`TaskRecord.allocate`): it leaves the queue, or stops being
        the current task."""
        rec = self._records[task_id]
        if not rec.allocate(msg, text, at):
            return False
        self._leave(task_id)
        return True

    def _leave(self, task_id: str) -> None:
        if task_id in self._queue:
            self._queue.remove(task_id)
            self._sort()
        if self._current == task_id:
            self._current = None

    def cancel(self, task_id: str, at: float, why: str) -> None:
        rec = self._records[task_id]
        rec.cancel(at, why)
        self._leave(task_id)

    def check(self) -> None:
        """Raise :class:`TaskStateError` where an invariant of the table does not hold (tests; cheap)."""
        if len(set(self._queue)) != len(self._queue):
            raise TaskStateError(f"a task queued twice: {self._queue}")
        for t in self._queue:
            if self._records[t].phase is not TaskPhase.QUEUED:
                raise TaskStateError(f"queued task {t} is in phase {self._records[t].phase}")
        keys = [self._records[t].run_key for t in self._queue if t != self._first]
        if keys != sorted(keys) or (self._first is not None and self._queue[:1] != [self._first]):
            raise TaskStateError(f"the queue is out of run order: {self._queue}")
        pricing = [r.task_id for r in self._records.values() if r.phase is TaskPhase.PRICING]
        if pricing != ([self._current] if self._current is not None else []):
            raise TaskStateError(f"tasks in pricing {pricing}, current {self._current}")
