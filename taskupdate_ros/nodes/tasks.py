"""What a robot knows about each task: its state, its token as seen from here, its allocation; the queue.

The one owner of per-task state (issue 22, item 3): :class:`TaskRecord`, :class:`TokenTrack` and :class:`TaskBook`
are changed only through their own methods (an AST scan, test/unit/test_task_owner.py, fails when another module
assigns one of their fields); other modules read them.

Tasks run one at a time in the team's order (``seq``, the entry's index in the committed log, nodes/team_log.py;
then injection stamp, task_id).  State of a record (:class:`TaskState`), changed only as :data:`TRANSITIONS`
allows (any other change is refused with a :class:`~taskupdate_ros.nodes.task_state.TaskStateError`: a bug,
which the node reports as an ``error`` event, never a crash):

* ``UNKNOWN``: only a token has been seen (it overtook the new_task message); replaced by the task's record;
* ``QUEUED``: received, waiting for the current task;
* ``COMPUTING``: the current task, ζ and Γ being computed in a worker;
* ``READY``: the current task, tables (or a synthesis failure) known, waiting for the token or the allocation;
* ``DONE``: allocated (and applied, or nothing for this robot), or cancelled;
* ``REJECTED``: unusable for this robot's planner (syntax, propositions); it takes no turn.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import InitVar, dataclass, field
from enum import Enum
from types import MappingProxyType
from typing import Any

from taskupdate_ros.allocation import Token
from taskupdate_ros.nodes.task_state import Handover, TaskStateError
from taskupdate_ros.tables import RobotTables


class TaskState(str, Enum):
    UNKNOWN = "unknown"
    QUEUED = "queued"
    COMPUTING = "computing"
    READY = "ready"
    DONE = "done"
    REJECTED = "rejected"

    def __str__(self) -> str:
        return self.value


S = TaskState
TRANSITIONS: Mapping[TaskState, frozenset[TaskState]] = MappingProxyType({
    S.UNKNOWN: frozenset(),  # (the task's own record replaces it: nodes/task_runner.py)
    # computing: its turn to be priced; ready: a task of sub-tasks I handed back (taken without pricing);
    # done: allocated before its turn, or cancelled; rejected: unusable for my planner
    S.QUEUED: frozenset({S.COMPUTING, S.READY, S.DONE, S.REJECTED}),
    S.COMPUTING: frozenset({S.READY, S.QUEUED, S.DONE}),  # queued: set aside for a task whose token travels
    S.READY: frozenset({S.QUEUED, S.DONE}),
    S.DONE: frozenset(),  # (left only by requeue_resumed: an earlier life's share, re-planned from here)
    S.REJECTED: frozenset(),
})


@dataclass
class TokenTrack:
    """This task's token as this robot sees it (fields read anywhere, changed by the methods below only)."""

    held: Token | None = None  # addressed to me, waiting for my tables (or for the task to arrive)
    hop: int = -1  # hop count of ``held`` (copies with a hop at most this are stale)
    turn_taken: bool = False
    turn_visited: frozenset[str] = frozenset()  # the turns before mine on the chain I took my turn on
    sent: Handover | None = None  # my last hand-over (a frozen value): resent until it progresses
    sent_at: float = 0.0
    seen: Handover | None = None  # the latest hand-over observed for this task (any robot)
    progress_at: float = 0.0  # last time the allocation of this task visibly moved on
    pending_final: Token | None = None  # a finished token waiting for a quorum to be published
    handover_text: str | None = None  # the signed hand-over that gave me my turn (the allocation carries it)

    def in_flight(self) -> bool:
        """A token for this task exists somewhere (seen, sent, held or my turn done)."""
        return self.turn_taken or self.held is not None or self.seen is not None or self.sent is not None

    def hold(self, token: Token, hop: int) -> None:
        """A token addressed to me (started, accepted, recovered) at ``hop``: kept until my turn."""
        self.held, self.hop = token, hop

    def drop_held(self) -> None:
        """The held copy is not continued (superseded, not for me, wrong size, the task cancelled)."""
        self.held = None

    def take_turn(self, at: float) -> Token:
        """My turn on the held token: it is no longer held; returns it."""
        if self.held is None:
            raise TaskStateError("a turn without a held token")
        tok, self.held, self.turn_taken, self.progress_at = self.held, None, True, at
        self.turn_visited = frozenset(tok.visited)
        return tok

    def pass_turn(self) -> Token:
        """The held token goes on without my turn (its task never arrived here); returns it."""
        if self.held is None:
            raise TaskStateError("passing on without a held token")
        tok, self.held, self.turn_taken = self.held, None, True
        return tok

    def turn_superseded(self) -> None:
        """My turn went into a copy the team did not continue: I may take my turn again on the chain that did."""
        self.turn_taken = False

    def handed_over(self, h: Handover, at: float) -> None:
        """I sent ``h`` (I answer for it until someone visibly moves it on)."""
        self.sent, self.sent_at = h, at

    def resent(self, at: float) -> None:
        self.sent_at = at

    def observe(self, h: Handover, at: float) -> bool:
        """A hand-over on the wire: kept (and counted as progress) only when newer than the one seen."""
        if self.seen is not None and h.hop <= self.seen.hop:
            return False
        self.seen, self.progress_at = h, at
        return True

    def forget_seen(self) -> None:
        """The hand-over seen proved inconsistent (its tables arrived since): no token is on its way."""
        self.seen = None

    def progressed(self, at: float) -> None:
        self.progress_at = at

    def quote(self, text: str) -> None:
        """The signed hand-over text that gave me my turn (my allocation quotes it)."""
        self.handover_text = text

    def defer_final(self, token: Token) -> None:
        """A finished token whose allocation waits for a quorum."""
        self.pending_final = token

    def take_final(self) -> Token | None:
        tok, self.pending_final = self.pending_final, None
        return tok

    def dropped(self, at: float) -> None:
        """The task is allocated: nothing is held any more."""
        self.held, self.progress_at = None, at

    def inherit(self, early: TokenTrack, *, held: bool = True) -> None:
        """What a token seen before its task left (the UNKNOWN record this track's record replaces): the hand-over
        seen, and with ``held`` the copy held for me, the hand-over text and what I did with a token I passed on
        without a turn (the turn, my hand-over to answer for, a finished token waiting for a quorum: forgotten,
        that token was lost and the robots before me resent their hand-over, which the hop calls stale, for
        ever; the simulator's seed 3713)."""
        self.seen = early.seen
        if held:
            self.held, self.hop, self.handover_text = early.held, early.hop, early.handover_text
            self.turn_taken, self.turn_visited = early.turn_taken, early.turn_visited
            self.sent, self.sent_at, self.pending_final = early.sent, early.sent_at, early.pending_final


@dataclass
class TaskRecord:
    """One task on this robot.  Identity fields are set at creation; everything else changes through the methods
    (``state`` is a read-only property, changed as :data:`TRANSITIONS` allows)."""

    task_id: str
    subtasks: list[str]
    injected_at: float
    sender: str
    mode: str
    initial: InitVar[TaskState] = TaskState.QUEUED
    seq: int | None = None  # place in the team's task order (None: not delivered by it, e.g. token first)
    received_at: float | None = None  # when this robot received the task (its monotonic clock)
    new_task_text: str | None = None  # the new_task message as received (republished for late joiners)
    token: TokenTrack = field(default_factory=TokenTrack)
    tables: RobotTables | None = None
    failed: bool = False  # synthesis failed: the robot passes the token without taking anything
    compute_seconds: float = 0.0  # wall time of this robot's synthesis of ζ, Γ
    gen: int = 0  # bumped at every (re)start of the computation: a stale worker result is dropped
    allocation: dict[str, Any] | None = None
    origin: dict[str, Any] | None = None  # a re-allocation task: {task_id, robot, subtasks}
    allocation_text: str | None = None  # the adopted allocation message as received
    answered: dict[str, float | None] = field(default_factory=dict)  # sender of a late token -> when to answer it
    reasons: dict[int, str] = field(default_factory=dict)  # sub-task -> why it is infeasible here (over budget)
    inherited: bool | None = None  # its committed allocation came before this process (True), during its life
    # (False), or is judged by the allocation's stamp (None: no committed log, or a snapshot)
    resumed: list[int] | None = None  # an earlier life's share this process resumed (nodes/resume.py): its sub-tasks
    _state: TaskState = field(default=TaskState.QUEUED, init=False, repr=False)

    def __post_init__(self, initial: TaskState) -> None:
        self._state = TaskState(initial)

    @property
    def state(self) -> TaskState:
        return self._state

    @property
    def key(self) -> tuple[float, str]:
        return (self.injected_at, self.task_id)

    @property
    def run_key(self) -> tuple[float, float, str]:
        """Queue order: the team's sequence first."""
        return (float(self.seq) if self.seq is not None else float("inf"), self.injected_at, self.task_id)

    @property
    def allocation_stamp(self) -> float:
        return float(self.allocation.get("stamp", 0.0)) if self.allocation is not None else 0.0

    # ------------------------------------------------------------------------------------------ changes
    def _move(self, to: TaskState, why: str) -> None:
        if to not in TRANSITIONS[self._state]:
            raise TaskStateError(f"task {self.task_id}: {self._state} -> {to} is not a transition ({why})")
        self._state = to

    def keep_text(self, text: str | None) -> None:
        """The new_task message as received, if none is kept yet (a duplicate's replay)."""
        if self.new_task_text is None and text is not None:
            self.new_task_text = text

    def note_origin(self, origin: Mapping[str, Any]) -> None:
        """A re-allocation task: of ``origin``'s robot's sub-tasks."""
        self.origin = dict(origin)

    def reject(self) -> None:
        """Unusable for this robot's planner: it takes no turn."""
        self._move(TaskState.REJECTED, "rejected by the planner")

    def start_computing(self) -> int:
        """Its turn to be priced; returns the generation a worker's result must carry."""
        self._move(TaskState.COMPUTING, "priced now")
        self.gen += 1
        return self.gen

    def timed(self, seconds: float) -> None:
        """How long the synthesis took (set by the worker's job)."""
        self.compute_seconds = seconds

    def priced(self, tables: RobotTables | None) -> None:
        """The worker's result: tables as used (``None``: synthesis failed)."""
        self._move(TaskState.READY, "priced")
        if tables is None:
            self.failed = True
        else:
            self.tables = tables

    def infeasible(self, j: int, why: str) -> None:
        """Sub-task ``j`` is infeasible here, and why (over budget, handed back, cancelled)."""
        self.reasons[j] = why

    def decline(self, why: str) -> None:
        """A task of sub-tasks I handed back: my turn is taken without pricing them."""
        self._move(TaskState.READY, why)
        self.gen += 1
        for j in range(len(self.subtasks)):
            self.reasons[j] = why

    def set_aside(self) -> None:
        """Back to the queue (another task's token already travels): its tables are computed again."""
        self._move(TaskState.QUEUED, "set aside")
        self.tables, self.failed = None, False
        self.gen += 1

    def adopt_allocation(self, msg: dict[str, Any], text: str | None, at: float) -> bool:
        """The team's allocation, adopted once: False for a later copy (whose text is kept when the first copy
        came without one and this is the same message)."""
        if self.allocation is not None:
            if self.allocation_text is None and text is not None and self.allocation.get("stamp") == msg["stamp"]:
                self.allocation_text = text
            return False
        self.allocation, self.allocation_text = msg, text
        self.token.dropped(at)
        return True

    def note_inherited(self, inherited: bool | None) -> None:
        self.inherited = inherited

    def answer_later(self, robot: str, when: float | None) -> None:
        """Send ``robot`` the allocation at ``when`` if it still lacks it (None: answered)."""
        self.answered[robot] = when

    def resume_share(self, held: list[int]) -> None:
        """An earlier life's share of this task that this process resumes (nodes/resume.py): ``held``, its
        sub-tasks not yet satisfied; it was committed before this process, but this life executes it."""
        self.resumed, self.inherited = list(held), False

    def requeue_resumed(self) -> None:
        """A resumed share of a task already done here: queued again, to be re-planned from where the robot is."""
        if self.resumed is None or self._state is not TaskState.DONE:
            raise TaskStateError(f"task {self.task_id}: {self._state} requeued without a resumed share")
        self._state = TaskState.QUEUED  # the one way out of a final state, not in TRANSITIONS: no other method
        self.tables = None             # may leave DONE

    def give_back_share(self) -> None:
        """The resumed share is handed back to the team (infeasible from here): this life holds none of it."""
        self.resumed = []

    def finish(self, why: str = "done") -> None:
        """Nothing more to decide here: allocated (applied, or nothing for this robot)."""
        self._move(TaskState.DONE, why)

    def withdraw(self, priced_now: bool) -> None:
        """Cancelled before its allocation: done, never republished to a newcomer (recovery.catch_up), nor taken
        back from a copy of its new_task.  ``priced_now``: it was the current task: a worker's result for it is
        dropped, and so is the token held for my turn."""
        self._move(TaskState.DONE, "cancelled")
        if priced_now:
            self.gen += 1
            self.token.drop_held()
        self.new_task_text = ""


class TaskBook:
    """Every task record by id, the queue of tasks to run and the one being allocated now (read anywhere; changed
    by the methods below only: one task priced at a time)."""

    def __init__(self) -> None:
        self.records: dict[str, TaskRecord] = {}
        self.queue: list[str] = []
        self.current: str | None = None

    def get(self, task_id: str) -> TaskRecord | None:
        return self.records.get(task_id)

    def add(self, rec: TaskRecord) -> None:
        self.records[rec.task_id] = rec

    def __contains__(self, task_id: object) -> bool:
        return task_id in self.records

    def ordered(self) -> list[TaskRecord]:
        return sorted(self.records.values(), key=lambda r: r.key)

    def current_record(self) -> TaskRecord | None:
        return self.records[self.current] if self.current is not None else None

    def enqueue(self, task_id: str) -> None:
        self.queue.append(task_id)
        self.queue.sort(key=lambda t: self.records[t].run_key)

    def pop_head(self) -> TaskRecord:
        """The next task to run, out of the queue."""
        return self.records[self.queue.pop(0)]

    def price(self, task_id: str) -> None:
        """``task_id`` is the task priced now (the only one)."""
        if self.current not in (None, task_id):
            raise TaskStateError(f"task {task_id} priced while {self.current} is")
        self.current = task_id

    def release(self, task_id: str) -> None:
        """``task_id`` is no longer priced here (allocated, set aside, cancelled), if it was."""
        if self.current == task_id:
            self.current = None

    def dequeue(self, task_id: str) -> bool:
        if task_id in self.queue:
            self.queue.remove(task_id)
            return True
        return False

    def put_first(self, task_id: str, requeued: str) -> None:
        """``task_id`` runs next; ``requeued`` (the current task, set aside) goes back in key order."""
        rest = sorted((t for t in [*self.queue, requeued] if t != task_id), key=lambda t: self.records[t].run_key)
        self.queue = [task_id, *rest]

    def allocated_ids(self, last: int = 20) -> list[str]:
        return [r.task_id for r in self.ordered() if r.allocation is not None][-last:]
