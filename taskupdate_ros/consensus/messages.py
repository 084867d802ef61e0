"""Log entries, snapshots, hard state and the wire messages of the quorum-committed log (docs/PROTOCOL.md).

Frozen dataclasses with ``to_dict`` for the JSON wire and validating ``from_dict`` (:func:`message_from_dict`):
a malformed or out-of-bounds message raises :class:`ConsensusError` with one line naming the field.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Any, ClassVar

from taskupdate_ros.consensus import validate as v
from taskupdate_ros.consensus.commands import Command, command_from_dict
from taskupdate_ros.consensus.validate import ConsensusError

MAX_ENTRIES_PER_MESSAGE = 64
MAX_CHUNK_CHARS = 200_000  # characters of snapshot text in one message
MAX_SNAPSHOT_CHARS = 16_000_000  # characters of one snapshot's text (the ledger's max_chars keeps under it)


@dataclass(frozen=True)
class Entry:
    index: int
    term: int
    command: Command

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "term": self.term, "command": self.command.to_dict()}

    @classmethod
    def from_dict(cls, d: Any, where: str = "entry") -> Entry:
        d = v.obj(d, where)
        return cls(v.integer(d, "index", where, 1), v.integer(d, "term", where, 1),
                   command_from_dict(d.get("command"), where + ".command"))


@dataclass(frozen=True)
class Snapshot:
    """The ledger at ``index`` (the entry of ``term``); ``data`` is :meth:`TeamLedger.snapshot`'s."""

    index: int
    term: int
    data: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "term": self.term, "data": self.data}

    @classmethod
    def from_dict(cls, d: Any, where: str = "snapshot") -> Snapshot:
        d = v.obj(d, where)
        return cls(v.integer(d, "index", where), v.integer(d, "term", where), v.obj(d.get("data"), where + ".data"))


@dataclass(frozen=True)
class HardState:
    term: int = 0
    vote: str | None = None
    commit: int = 0


def _head(d: Any, where: str, members: Collection[str] | None) -> tuple[int, str, str]:
    d = v.obj(d, where)
    term, src, dst = v.integer(d, "term", where), v.string(d, "src", where), v.string(d, "dst", where)
    if members is not None:
        for k, r in (("src", src), ("dst", dst)):
            if r not in members:
                raise ConsensusError(f"{where}: {k} {r[:40]!r} is not a robot of the team")
    return term, src, dst


@dataclass(frozen=True)
class VoteRequest:
    term: int
    src: str
    dst: str
    pre: bool
    last_index: int
    last_term: int
    commit: int = -1  # the candidate's commit index (-1: not given; then its entries are taken as committed)
    kind: ClassVar[str] = "vote"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "term": self.term, "src": self.src, "dst": self.dst, "pre": self.pre,
                "last_index": self.last_index, "last_term": self.last_term,
                **({"commit": self.commit} if self.commit >= 0 else {})}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str, members: Collection[str] | None) -> VoteRequest:
        term, src, dst = _head(d, where, members)
        return cls(term, src, dst, v.boolean(d, "pre", where), v.integer(d, "last_index", where),
                   v.integer(d, "last_term", where), v.integer(d, "commit", where) if "commit" in d else -1)


@dataclass(frozen=True)
class VoteResponse:
    term: int
    src: str
    dst: str
    pre: bool
    granted: bool
    kind: ClassVar[str] = "vote_resp"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "term": self.term, "src": self.src, "dst": self.dst, "pre": self.pre,
                "granted": self.granted}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str, members: Collection[str] | None) -> VoteResponse:
        term, src, dst = _head(d, where, members)
        return cls(term, src, dst, v.boolean(d, "pre", where), v.boolean(d, "granted", where))


@dataclass(frozen=True)
class Append:
    term: int
    src: str
    dst: str
    prev_index: int
    prev_term: int
    entries: tuple[Entry, ...]
    commit: int
    kind: ClassVar[str] = "append"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "term": self.term, "src": self.src, "dst": self.dst,
                "prev_index": self.prev_index, "prev_term": self.prev_term,
                "entries": [e.to_dict() for e in self.entries], "commit": self.commit}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str, members: Collection[str] | None) -> Append:
        term, src, dst = _head(d, where, members)
        prev_index, prev_term = v.integer(d, "prev_index", where), v.integer(d, "prev_term", where)
        raw = v.array(d, "entries", where, MAX_ENTRIES_PER_MESSAGE)
        entries = tuple(Entry.from_dict(e, f"{where}.entries[{i}]") for i, e in enumerate(raw))
        last_term = prev_term
        for i, e in enumerate(entries):
            if e.index != prev_index + 1 + i:
                raise ConsensusError(f"{where}: entries[{i}] has index {e.index}, expected {prev_index + 1 + i}")
            if not last_term <= e.term <= term:
                raise ConsensusError(f"{where}: entries[{i}] has term {e.term}, outside [{last_term}, {term}]")
            last_term = e.term
        if prev_term > term:
            raise ConsensusError(f"{where}: prev_term {prev_term} is above the message's term {term}")
        return cls(term, src, dst, prev_index, prev_term, entries, v.integer(d, "commit", where))


@dataclass(frozen=True)
class AppendResponse:
    term: int
    src: str
    dst: str
    success: bool
    match: int  # success: the highest index known to match the leader's; reject: the follower's hint
    voter: bool = True  # False: a learner (restarted without its disk), whose acks do not count
    boot: int = 0  # the sender's boot epoch (it grows with each start of the robot): the leader resets what it
    # believes a follower holds when its boot grows, and ignores the answers of an earlier boot
    kind: ClassVar[str] = "append_resp"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "term": self.term, "src": self.src, "dst": self.dst, "success": self.success,
                "match": self.match, "voter": self.voter, "boot": self.boot}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str, members: Collection[str] | None) -> AppendResponse:
        term, src, dst = _head(d, where, members)
        return cls(term, src, dst, v.boolean(d, "success", where), v.integer(d, "match", where),
                   v.boolean(d, "voter", where), v.integer(d, "boot", where) if "boot" in d else 0)


@dataclass(frozen=True)
class InstallSnapshot:
    """One chunk of the leader's snapshot (the canonical JSON text of its data): ``chunk`` is the text from
    ``offset`` on, of ``total`` characters in all."""

    term: int
    src: str
    dst: str
    index: int
    snap_term: int
    offset: int
    total: int
    chunk: str
    kind: ClassVar[str] = "snapshot"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "term": self.term, "src": self.src, "dst": self.dst, "index": self.index,
                "snap_term": self.snap_term, "offset": self.offset, "total": self.total, "chunk": self.chunk}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str, members: Collection[str] | None) -> InstallSnapshot:
        term, src, dst = _head(d, where, members)
        index, snap_term = v.integer(d, "index", where, 1), v.integer(d, "snap_term", where, 1, term)
        total = v.integer(d, "total", where, 1, MAX_SNAPSHOT_CHARS)
        offset = v.integer(d, "offset", where, 0, total - 1)
        chunk = v.string(d, "chunk", where, min(MAX_CHUNK_CHARS, total - offset))
        return cls(term, src, dst, index, snap_term, offset, total, chunk)


@dataclass(frozen=True)
class SnapshotResponse:
    """A follower holds the first ``offset`` characters of the leader's snapshot at ``index``."""

    term: int
    src: str
    dst: str
    index: int
    offset: int
    kind: ClassVar[str] = "snapshot_resp"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "term": self.term, "src": self.src, "dst": self.dst, "index": self.index,
                "offset": self.offset}

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str, members: Collection[str] | None) -> SnapshotResponse:
        term, src, dst = _head(d, where, members)
        return cls(term, src, dst, v.integer(d, "index", where), v.integer(d, "offset", where, 0, MAX_SNAPSHOT_CHARS))


Message = VoteRequest | VoteResponse | Append | AppendResponse | InstallSnapshot | SnapshotResponse
_KINDS: dict[str, Any] = {c.kind: c for c in (VoteRequest, VoteResponse, Append, AppendResponse, InstallSnapshot,
                                              SnapshotResponse)}


def message_from_dict(d: Any, members: Collection[str] | None = None, where: str = "raft message") -> Message:
    """The message ``d`` describes; ``members``: the team's robot ids (src and dst must be among them)."""
    d = v.obj(d, where)
    kind = d.get("kind")
    cls = _KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ConsensusError(f"{where}: unknown kind {str(kind)[:40]!r}")
    msg: Message = cls.from_dict(d, f"{where} ({kind})", members)
    return msg
