"""The team's decisions, as log entry payloads (docs/PROTOCOL.md, "The ledger").

Each command is a frozen dataclass with ``to_dict`` and a validating ``from_dict`` (via :func:`command_from_dict`);
the ledger (:mod:`.ledger`) decides what applying one does.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from typing import Any, ClassVar

from taskupdate_ros.consensus import validate as v
from taskupdate_ros.consensus.validate import MAX_SUBTASKS, MAX_TEXT, ConsensusError

_HEX64 = re.compile(r"[0-9a-f]{64}\Z")
MAX_ALLOCATION_TEXT = 400_000  # characters of a signed allocation message carried by Allocate


def task_digest(subtasks: tuple[str, ...] | list[str], mode: str) -> str:
    """The content digest of a task: sha-256 over its sub-tasks' text and its mode (canonical JSON)."""
    text = json.dumps([list(subtasks), mode], ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def _digest(d: dict[str, Any], where: str) -> str:
    s = v.string(d, "digest", where, 64)
    if not _HEX64.match(s):
        raise ConsensusError(f"{where}: digest must be 64 lower-case hex digits")
    return s


@dataclass(frozen=True)
class Noop:
    """A new leader's first entry (commits the entries of earlier terms)."""

    kind: ClassVar[str] = "noop"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> Noop:
        return cls()


@dataclass(frozen=True)
class AdmitTask:
    """An operator's task admitted into the team's order."""

    task_id: str
    digest: str
    operator: str
    subtasks: tuple[str, ...]
    mode: str = "token"  # "": the mode the robots are configured with (the new_task named none)
    injected_at: float = 0.0  # the operator's stamp (its wall clock; shown, never compared)
    kind: ClassVar[str] = "admit"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "task_id": self.task_id, "digest": self.digest, "operator": self.operator,
                "subtasks": list(self.subtasks), "mode": self.mode, "injected_at": self.injected_at}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> AdmitTask:
        subtasks = v.strings(d, "subtasks", where, MAX_SUBTASKS, MAX_TEXT)
        if not subtasks:
            raise ConsensusError(f"{where}: subtasks must not be empty")
        at = d.get("injected_at", 0.0)
        if isinstance(at, bool) or not isinstance(at, (int, float)) or not math.isfinite(at):
            raise ConsensusError(f"{where}: injected_at must be a finite number")
        return cls(v.string(d, "task_id", where), _digest(d, where), v.string(d, "operator", where), subtasks,
                   v.string(d, "mode", where, 32, empty=True), float(at))

    @classmethod
    def of(cls, task_id: str, operator: str, subtasks: tuple[str, ...], mode: str = "token",
           injected_at: float = 0.0) -> AdmitTask:
        return cls(task_id, task_digest(subtasks, mode), operator, tuple(subtasks), mode, float(injected_at))


@dataclass(frozen=True)
class Allocate:
    """The allocation of a task: one robot (or none) per sub-task, made by ``holder`` over the ``turns``."""

    task_id: str
    digest: str
    alpha: tuple[str | None, ...]
    holder: str
    turns: tuple[str, ...]
    text: str = ""  # the holder's signed allocation message (what every robot adopts once this is committed)
    kind: ClassVar[str] = "allocate"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "task_id": self.task_id, "digest": self.digest, "alpha": list(self.alpha),
                "holder": self.holder, "turns": list(self.turns), **({"text": self.text} if self.text else {})}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> Allocate:
        raw = v.array(d, "alpha", where, MAX_SUBTASKS)
        alpha = tuple(None if a is None else v.text(a, f"alpha[{i}]", where) for i, a in enumerate(raw))
        text = v.opt_string(d, "text", where, MAX_ALLOCATION_TEXT) or ""
        return cls(v.string(d, "task_id", where), _digest(d, where), alpha, v.string(d, "holder", where),
                   v.strings(d, "turns", where, 1024), text)


@dataclass(frozen=True)
class DeclareLost:
    """A robot (that boot of it) declared lost by the team."""

    robot: str
    boot: str
    kind: ClassVar[str] = "lost"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "robot": self.robot, "boot": self.boot}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> DeclareLost:
        return cls(v.string(d, "robot", where), v.string(d, "boot", where))


@dataclass(frozen=True)
class Reallocate:
    """A new task made of a lost robot's unfinished sub-tasks (indices into the origin task)."""

    task_id: str
    origin: str
    robot: str
    boot: str
    subtasks: tuple[int, ...]
    kind: ClassVar[str] = "realloc"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "task_id": self.task_id, "origin": self.origin, "robot": self.robot,
                "boot": self.boot, "subtasks": list(self.subtasks)}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> Reallocate:
        raw = _indices(d, where)
        return cls(v.string(d, "task_id", where), v.string(d, "origin", where), v.string(d, "robot", where),
                   v.string(d, "boot", where), tuple(raw))


@dataclass(frozen=True)
class Resume:
    """``robot``'s new boot ``new_boot``, restarted with its disk, keeps executing what its boot ``boot`` held (its
    share of the committed allocations): applied before any ``DeclareLost(robot, boot)``, that boot is never
    declared lost, so its sub-tasks are never re-allocated; after one, refused (docs/PROTOCOL.md, "Resume")."""

    robot: str
    boot: str
    new_boot: str
    kind: ClassVar[str] = "resume"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "robot": self.robot, "boot": self.boot, "new_boot": self.new_boot}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> Resume:
        return cls(v.string(d, "robot", where), v.string(d, "boot", where), v.string(d, "new_boot", where))


@dataclass(frozen=True)
class Cancel:
    """An operator withdraws a task: a queued one whole (``subtasks`` empty); an allocated one whole or the
    sub-tasks named (their robots drop them)."""

    task_id: str
    operator: str
    subtasks: tuple[int, ...] = ()
    cancel_id: str = ""  # the operator's request id (the robots' acknowledgements name it)
    kind: ClassVar[str] = "cancel"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "task_id": self.task_id, "operator": self.operator,
                **({"subtasks": list(self.subtasks)} if self.subtasks else {}),
                **({"cancel_id": self.cancel_id} if self.cancel_id else {})}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> Cancel:
        raw = v.array(d, "subtasks", where, MAX_SUBTASKS) if d.get("subtasks") is not None else []
        for i, s in enumerate(raw):
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < MAX_SUBTASKS:
                raise ConsensusError(f"{where}: subtasks[{i}] must be a sub-task index, got {str(s)[:20]!r}")
        if len(set(raw)) != len(raw):
            raise ConsensusError(f"{where}: subtasks must be distinct indices")
        return cls(v.string(d, "task_id", where), v.string(d, "operator", where), tuple(sorted(raw)),
                   v.opt_string(d, "cancel_id", where) or "")


MAX_REASON = 500  # characters of a hand-back's reason


@dataclass(frozen=True)
class ReturnSubtasks:
    """A robot hands sub-tasks of a task back to the team (issue 24: infeasible or much costlier from where it
    really is): a new task ``task_id`` made of them, re-allocated among the team without ``robot``.  The ledger
    believes ``robot`` and ``subtasks`` only as far as the committed allocation of ``origin`` gave them to it."""

    task_id: str
    origin: str
    robot: str
    subtasks: tuple[int, ...]
    reason: str = ""
    kind: ClassVar[str] = "return"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "task_id": self.task_id, "origin": self.origin, "robot": self.robot,
                "subtasks": list(self.subtasks), **({"reason": self.reason} if self.reason else {})}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> ReturnSubtasks:
        raw = _indices(d, where)
        return cls(v.string(d, "task_id", where), v.string(d, "origin", where), v.string(d, "robot", where),
                   tuple(sorted(raw)), v.opt_string(d, "reason", where, MAX_REASON) or "")


def size_hint(c: Command) -> int:
    """About how many characters ``c`` takes on the wire (its texts, plus a fixed share for the rest)."""
    if isinstance(c, AdmitTask):
        return 256 + sum(len(t) for t in c.subtasks)
    return 256 + (len(c.text) if isinstance(c, Allocate) else 0)


Command = Noop | AdmitTask | Allocate | DeclareLost | Reallocate | Cancel | ReturnSubtasks | Resume
_KINDS: dict[str, Any] = {c.kind: c for c in (Noop, AdmitTask, Allocate, DeclareLost, Reallocate, Cancel,
                                              ReturnSubtasks, Resume)}


def command_from_dict(d: Any, where: str = "command") -> Command:
    d = v.obj(d, where)
    kind = d.get("kind")
    cls = _KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ConsensusError(f"{where}: unknown command kind {str(kind)[:40]!r}")
    cmd: Command = cls.from_dict(d, where)
    return cmd


def _indices(d: dict[str, Any], where: str) -> list[int]:
    """A command's ``subtasks``: distinct sub-task indices, at least one."""
    raw = v.array(d, "subtasks", where, MAX_SUBTASKS)
    for i, s in enumerate(raw):
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < MAX_SUBTASKS:
            raise ConsensusError(f"{where}: subtasks[{i}] must be a sub-task index, got {str(s)[:20]!r}")
    if not raw or len(set(raw)) != len(raw):
        raise ConsensusError(f"{where}: subtasks must be distinct indices, at least one")
    return raw
