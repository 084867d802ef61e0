"""What a robot knows about each task: its state, its token as seen from here, its allocation; the queue.

Tasks run one at a time in the team's order (``seq``, the entry's index in the committed log, nodes/team_log.py;
then injection stamp, task_id).  State of a record:

* ``UNKNOWN``: only a token has been seen (it overtook the new_task message);
* ``QUEUED``: received, waiting for the current task;
* ``COMPUTING``: the current task, ζ and Γ being computed in a worker;
* ``READY``: the current task, tables (or a synthesis failure) known, waiting for the token or the allocation;
* ``DONE``: allocated (and applied, or nothing for this robot);
* ``REJECTED``: unusable for this robot's planner (syntax, propositions); it takes no turn.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from taskupdate_ros.allocation import Token
from taskupdate_ros.nodes.task_state import Handover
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


@dataclass
class TokenTrack:
    """This task's token as this robot sees it."""

    held: Token | None = None  # addressed to me, waiting for my tables (or for the task to arrive)
    hop: int = -1  # hop count of ``held`` (copies with a hop at most this are stale)
    turn_taken: bool = False
    sent: Handover | None = None  # my last hand-over (a frozen value): resent until it progresses
    sent_at: float = 0.0
    seen: Handover | None = None  # the latest hand-over observed for this task (any robot)
    progress_at: float = 0.0  # last time the allocation of this task visibly moved on
    pending_final: Token | None = None  # a finished token waiting for a quorum to be published
    handover_text: str | None = None  # the signed hand-over that gave me my turn (the allocation carries it)

    def in_flight(self) -> bool:
        """A token for this task exists somewhere (seen, sent, held or my turn done)."""
        return self.turn_taken or self.held is not None or self.seen is not None or self.sent is not None


@dataclass
class TaskRecord:
    task_id: str
    subtasks: list[str]
    injected_at: float
    sender: str
    mode: str
    state: TaskState = TaskState.QUEUED
    token: TokenTrack = field(default_factory=TokenTrack)
    tables: RobotTables | None = None
    failed: bool = False  # synthesis failed: the robot passes the token without taking anything
    compute_seconds: float = 0.0  # wall time of this robot's synthesis of ζ, Γ
    gen: int = 0  # bumped at every (re)start of the computation: a stale worker result is dropped
    allocation: dict[str, Any] | None = None
    origin: dict[str, Any] | None = None  # a re-allocation task: {task_id, robot, subtasks}
    new_task_text: str | None = None  # the new_task message as received (republished for late joiners)
    allocation_text: str | None = None  # the adopted allocation message as received
    answered: dict[str, float | None] = field(default_factory=dict)  # sender of a late token -> when to answer it
    reasons: dict[int, str] = field(default_factory=dict)  # sub-task -> why it is infeasible here (over budget)
    seq: int | None = None  # place in the team's task order (None: not delivered by it, e.g. token first)
    received_at: float | None = None  # when this robot received the task (its monotonic clock)
    inherited: bool | None = None  # its committed allocation came before this process (True), during its life
    # (False), or is judged by the allocation's stamp (None: no committed log, or a snapshot)
    resumed: list[int] | None = None  # an earlier life's share this process resumed (nodes/resume.py): its sub-tasks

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


class TaskBook:
    """Every task record by id, the queue of tasks to run and the one being allocated now."""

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
