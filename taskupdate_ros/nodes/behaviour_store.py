"""Where a robot keeps its behaviour state between runs: ``state_dir/behaviour.sqlite`` (docs/PROTOCOL.md, "Resume").

The one place that knows its schema.  Two tables:

* ``meta`` (key, value as JSON): ``format`` (1), ``robot`` (the robot id the file belongs to: a file of another robot
  is refused), ``boot`` (the heartbeat boot of the life that writes it now: the next life resumes *that* boot's
  share), ``current`` (the task whose allocation gave the behaviour executed now), ``done_upto`` (the highest
  ``seq`` of the team's order whose behaviour's prefix this robot completed: every share at or below it is met);
* ``shares`` (task_id, seq, held, satisfied): the sub-tasks of one committed allocation this robot holds now and
  those of them already satisfied on its executed word.

Every :meth:`BehaviourStore.save` is one transaction (stdlib sqlite3, WAL, ``synchronous=FULL``): a robot killed
between two writes reloads the last whole one.  Bounded: at most :data:`MAX_SHARES` rows; shares at or below
``done_upto`` are deleted as it grows; beyond the bound the oldest shares are dropped and ``done_upto`` raised to
them (reported by the caller).  :class:`MemoryBehaviourStore` is the same in memory (the simulator's disk:
:meth:`MemoryBehaviourStore.clone` survives a crash).
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from taskupdate_ros.consensus.storage import Transaction
from taskupdate_ros.errors import TaskUpdateError

STORE_NAME = "behaviour.sqlite"
FORMAT = 1
MAX_SHARES = 1024  # shares kept (unfinished ones in practice: a finished prefix deletes the shares it met)


@dataclass(frozen=True)
class Share:
    task_id: str
    seq: int  # the task's place in the team's order (its AdmitTask's log index)
    held: tuple[int, ...]  # the sub-tasks this robot holds (the committed allocation's, less moved or cancelled)
    satisfied: tuple[int, ...] = ()  # of those, satisfied on its executed word


@dataclass
class Saved:
    boot: str | None = None
    current: str | None = None
    done_upto: int = 0
    shares: dict[str, Share] = field(default_factory=dict)

    def copy(self) -> Saved:
        return Saved(self.boot, self.current, self.done_upto, dict(self.shares))

    def bounded(self) -> tuple[Saved, list[Share]]:
        """This state within the retention bound: shares at or below ``done_upto`` dropped (met), then the oldest
        beyond :data:`MAX_SHARES` (``done_upto`` raised to them); returns what was dropped unfinished."""
        out = self.copy()
        out.shares = {t: s for t, s in out.shares.items() if s.seq > out.done_upto}
        dropped: list[Share] = []
        if len(out.shares) > MAX_SHARES:
            order = sorted(out.shares.values(), key=lambda s: (s.seq, s.task_id))
            dropped = order[:len(order) - MAX_SHARES]
            out.done_upto = max(out.done_upto, dropped[-1].seq)
            out.shares = {t: s for t, s in out.shares.items() if s.seq > out.done_upto}
        return out, [s for s in dropped if set(s.held) - set(s.satisfied)]


class BehaviourStore(Protocol):
    def load(self) -> Saved: ...

    def save(self, state: Saved) -> None:
        """Replace what is stored by ``state`` (one transaction; only the changed rows are written)."""


class MemoryBehaviourStore:
    def __init__(self) -> None:
        self.saved = Saved()
        self.saves = 0

    def load(self) -> Saved:
        return self.saved.copy()

    def save(self, state: Saved) -> None:
        self.saved = state.copy()
        self.saves += 1

    def clone(self) -> MemoryBehaviourStore:
        other = MemoryBehaviourStore()
        other.saved = self.load()
        return other


class SQLiteBehaviourStore:
    """``path``: the robot's file; ``robot``: its id (a file of another robot, or not this format: one line)."""

    def __init__(self, path: str | Path, robot: str) -> None:
        self.path = str(path)
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            with Transaction(self.db):  # (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on an exception)
                self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                self.db.execute("CREATE TABLE IF NOT EXISTS shares (task_id TEXT PRIMARY KEY, seq INTEGER NOT NULL, "
                                "held TEXT NOT NULL, satisfied TEXT NOT NULL)")
                fmt, owner = self._get("format"), self._get("robot")
                if fmt is None and owner is None:
                    self._put("format", FORMAT)
                    self._put("robot", robot)
                elif fmt != FORMAT or owner != robot:
                    raise TaskUpdateError(f"behaviour store {self.path} belongs to robot {str(owner)[:80]!r} (format "
                                          f"{str(fmt)[:20]}), not to {robot!r} (format {FORMAT}): give each robot its "
                                          "own state_dir")
        except sqlite3.Error as exc:
            raise TaskUpdateError(f"behaviour store {self.path} is unusable: {str(exc)[:200]}") from None
        self._last = self.load()

    def _get(self, key: str) -> Any:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def _put(self, key: str, value: Any) -> None:
        self.db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, json.dumps(value)))

    def load(self) -> Saved:
        try:
            boot, current, upto = self._get("boot"), self._get("current"), self._get("done_upto")
            shares = {}
            for tid, seq, held, sat in self.db.execute("SELECT task_id, seq, held, satisfied FROM shares"):
                h, s = json.loads(held), json.loads(sat)
                if not (isinstance(tid, str) and isinstance(seq, int) and _indices(h) and _indices(s)):
                    raise ValueError(f"share {str(tid)[:80]!r} is not a share")
                shares[tid] = Share(tid, seq, tuple(h), tuple(s))
            if not (isinstance(boot, (str, type(None))) and isinstance(current, (str, type(None)))
                    and isinstance(upto, (int, type(None)))):
                raise ValueError("meta boot, current or done_upto has the wrong type")
            return Saved(boot, current, int(upto or 0), shares)
        except (sqlite3.Error, ValueError, TypeError) as exc:
            raise TaskUpdateError(f"behaviour store {self.path} is unreadable: {str(exc)[:200]}") from None

    def save(self, state: Saved) -> None:
        last = self._last
        try:
            with Transaction(self.db):  # (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on an exception)
                for key in ("boot", "current", "done_upto"):
                    if getattr(state, key) != getattr(last, key):
                        self._put(key, getattr(state, key))
                gone = [(t,) for t in last.shares if t not in state.shares]
                if gone:
                    self.db.executemany("DELETE FROM shares WHERE task_id = ?", gone)
                rows = [(s.task_id, s.seq, json.dumps(list(s.held)), json.dumps(list(s.satisfied)))
                        for t, s in state.shares.items() if last.shares.get(t) != s]
                if rows:
                    self.db.executemany("INSERT OR REPLACE INTO shares (task_id, seq, held, satisfied) "
                                        "VALUES (?, ?, ?, ?)", rows)
        except sqlite3.Error as exc:
            raise TaskUpdateError(f"behaviour store {self.path}: cannot write ({str(exc)[:200]})") from None
        self._last = state.copy()

    def close(self) -> None:
        self.db.close()


def _indices(x: Any) -> bool:
    return isinstance(x, list) and all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in x)


def open_store(state_dir: str | None, robot: str) -> SQLiteBehaviourStore | None:
    """``state_dir/behaviour.sqlite`` (None without a state_dir: nothing kept, a restart resumes nothing)."""
    if not state_dir:
        return None
    d = Path(state_dir)
    try:
        d.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as exc:
        raise TaskUpdateError(f"state directory {d}: {exc}") from None
    return SQLiteBehaviourStore(d / STORE_NAME, robot)


__all__ = ["MAX_SHARES", "STORE_NAME", "BehaviourStore", "MemoryBehaviourStore", "SQLiteBehaviourStore", "Saved",
           "Share", "open_store"]
