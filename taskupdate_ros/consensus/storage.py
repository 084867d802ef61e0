"""Where a robot keeps its part of the log: hard state, entries, snapshot, applied index, voter flag.

:class:`SQLiteStorage` (stdlib sqlite3, WAL, ``synchronous=FULL``) writes each :meth:`~Storage.save` in one
transaction, which the replica runs before it sends the messages of the same Ready (Raft's rule); a robot
killed between two saves reloads the last whole one.  :class:`MemoryStorage` is the same in memory (tests and
the simulator, where :meth:`MemoryStorage.clone` is the "disk" that survives a crash).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from taskupdate_ros.consensus.commands import command_from_dict
from taskupdate_ros.consensus.messages import Entry, HardState, Snapshot
from taskupdate_ros.consensus.validate import ConsensusError


@dataclass
class Persisted:
    hard_state: HardState = field(default_factory=HardState)
    snapshot: Snapshot | None = None
    entries: list[Entry] = field(default_factory=list)
    applied: int = 0
    voter: bool = True  # False: a learner (this store was started after the robot's earlier store was lost)


class Storage(Protocol):
    def load(self) -> Persisted: ...

    def save(self, hard_state: HardState | None, entries: Sequence[Entry], snapshot: Snapshot | None) -> None:
        """In one transaction: the snapshot (replacing the whole log), then the entries (replacing the stored
        ones from ``entries[0].index`` on), then the hard state."""

    def set_applied(self, index: int) -> None: ...

    def compact(self, snapshot: Snapshot) -> None:
        """Keep ``snapshot`` and drop the entries up to its index (one transaction)."""

    def set_voter(self, voter: bool) -> None: ...


class MemoryStorage:
    def __init__(self) -> None:
        self.state = Persisted()
        self.saves = 0

    def load(self) -> Persisted:
        s = self.state
        return Persisted(s.hard_state, s.snapshot, list(s.entries), s.applied, s.voter)

    def clone(self) -> MemoryStorage:
        """What is on this "disk" now (entries and snapshots are immutable: a shallow copy is a copy)."""
        other = MemoryStorage()
        other.state = self.load()
        return other

    def save(self, hard_state: HardState | None, entries: Sequence[Entry], snapshot: Snapshot | None) -> None:
        s = self.state
        if snapshot is not None:
            s.snapshot, s.entries = snapshot, []
        if entries:
            first = entries[0].index
            s.entries = [e for e in s.entries if e.index < first] + list(entries)
        if hard_state is not None:
            s.hard_state = hard_state
        self.saves += 1

    def set_applied(self, index: int) -> None:
        self.state.applied = index

    def compact(self, snapshot: Snapshot) -> None:
        self.state.snapshot = snapshot
        self.state.entries = [e for e in self.state.entries if e.index > snapshot.index]

    def set_voter(self, voter: bool) -> None:
        self.state.voter = voter


class SQLiteStorage:
    """``path``: the robot's store; ``team``: its robot ids (a store of another team is refused)."""

    def __init__(self, path: str | Path, team: Sequence[str] | None = None) -> None:
        self.path = str(path)
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            with self._tx():
                self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                self.db.execute("CREATE TABLE IF NOT EXISTS entries (idx INTEGER PRIMARY KEY, term INTEGER NOT NULL,"
                                " command TEXT NOT NULL)")
        except sqlite3.Error as exc:
            raise ConsensusError(f"consensus store {self.path}: {exc}") from None
        if team is not None:
            stored = self._get("team")
            if stored is None:
                self._put_tx("team", sorted(team))
            elif stored != sorted(team):
                raise ConsensusError(f"consensus store {self.path} belongs to the team {stored}, not {sorted(team)}")

    def _tx(self) -> Any:
        return Transaction(self.db)

    def _get(self, key: str) -> Any:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def _put(self, key: str, value: Any) -> None:
        self.db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                        (key, json.dumps(value, ensure_ascii=False, separators=(",", ":"))))

    def _put_tx(self, key: str, value: Any) -> None:
        with self._tx():
            self._put(key, value)

    def load(self) -> Persisted:
        try:
            hs = self._get("hard_state") or {}
            snap = self._get("snapshot")
            rows = self.db.execute("SELECT idx, term, command FROM entries ORDER BY idx").fetchall()
            entries = [Entry(i, t, command_from_dict(json.loads(c), f"stored entry {i}")) for i, t, c in rows]
            voter = self._get("voter")
            return Persisted(HardState(int(hs.get("term", 0)), hs.get("vote"), int(hs.get("commit", 0))),
                             Snapshot.from_dict(snap, "stored snapshot") if snap is not None else None, entries,
                             int(self._get("applied") or 0), True if voter is None else bool(voter))
        except (sqlite3.Error, ValueError, TypeError, AttributeError) as exc:
            raise ConsensusError(f"consensus store {self.path} is unreadable: {str(exc)[:200]}") from None

    def save(self, hard_state: HardState | None, entries: Sequence[Entry], snapshot: Snapshot | None) -> None:
        with self._tx():
            if snapshot is not None:
                self._put("snapshot", snapshot.to_dict())
                self.db.execute("DELETE FROM entries")
            if entries:
                self.db.execute("DELETE FROM entries WHERE idx >= ?", (entries[0].index,))
                self.db.executemany("INSERT INTO entries (idx, term, command) VALUES (?, ?, ?)",
                                    [(e.index, e.term, json.dumps(e.command.to_dict(), ensure_ascii=False,
                                                                  separators=(",", ":"))) for e in entries])
            if hard_state is not None:
                self._put("hard_state", {"term": hard_state.term, "vote": hard_state.vote,
                                         "commit": hard_state.commit})

    def set_applied(self, index: int) -> None:
        self._put_tx("applied", index)

    def compact(self, snapshot: Snapshot) -> None:
        with self._tx():
            self._put("snapshot", snapshot.to_dict())
            self.db.execute("DELETE FROM entries WHERE idx <= ?", (snapshot.index,))

    def set_voter(self, voter: bool) -> None:
        self._put_tx("voter", voter)

    def close(self) -> None:
        self.db.close()


class Transaction:
    """BEGIN IMMEDIATE ... COMMIT, or ROLLBACK on an exception (the connection is in autocommit mode)."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> None:
        self.db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.db.execute("ROLLBACK" if exc_type is not None else "COMMIT")
