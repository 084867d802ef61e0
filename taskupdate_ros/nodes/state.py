"""What a robot keeps on disk between its runs: the ``state_dir`` parameter, one SQLite file per concern.

* ``boot.db``: this robot's last boot epoch.  A new process's epoch is ``max(that + 1, the wall clock in ms
  at start)`` (:func:`~taskupdate_ros.security.envelope.issue_boot`), written before the first message is
  signed: epochs increase across restarts even when the wall clock went back.
* ``peers.db``: for every sender heard, the newest boot and the highest seq accepted from it.  At start the
  verifier refuses anything older (:class:`~taskupdate_ros.security.envelope.Verifier`, ``known``), so a
  recording of an earlier run replayed into a new run of the same team is refused.  Written at most once
  per step (the changed rows, one transaction) and when the node closes; a SIGKILL loses at most the last
  step's progress (documented in docs/RELIABILITY.md).

Without a ``state_dir`` nothing is kept: the epoch comes from the wall clock alone and a new process knows
no sender (it accepts the first boot it hears of each).
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.security.envelope import issue_boot

BOOT_DB = "boot.db"
PEERS_DB = "peers.db"


def _connect(state_dir: str, name: str) -> sqlite3.Connection:
    d = Path(state_dir)
    try:
        d.mkdir(parents=True, exist_ok=True, mode=0o700)
        conn = sqlite3.connect(d / name, isolation_level=None, check_same_thread=False)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
    except (OSError, sqlite3.Error) as exc:
        raise TaskUpdateError(f"state directory {d}: cannot open {name} ({exc})") from None
    return conn


def next_boot(state_dir: str | None, wall_ms: int) -> int:
    """This process's boot epoch (persisted in ``state_dir/boot.db`` before it is returned)."""
    if state_dir is None:
        return issue_boot(wall_ms)
    conn = _connect(state_dir, BOOT_DB)
    try:
        conn.execute("CREATE TABLE IF NOT EXISTS boot (id INTEGER PRIMARY KEY CHECK (id = 0), epoch INTEGER NOT NULL)")
        row = conn.execute("SELECT epoch FROM boot WHERE id = 0").fetchone()
        epoch = issue_boot(wall_ms, floor=(int(row[0]) + 1) if row else 0)
        conn.execute("INSERT INTO boot (id, epoch) VALUES (0, ?) ON CONFLICT(id) DO UPDATE SET epoch = excluded.epoch",
                     (epoch,))
    except sqlite3.Error as exc:
        raise TaskUpdateError(f"state directory {state_dir}: {BOOT_DB} is unusable ({exc})") from None
    finally:
        conn.close()
    return epoch


class PeerBootStore(Protocol):
    """Where a robot keeps sender -> (newest boot, highest seq accepted from it) between its runs."""

    def load(self) -> dict[str, tuple[int, int]]: ...

    def save(self, rows: Mapping[str, tuple[int, int]]) -> None: ...

    def close(self) -> None: ...


class MemoryPeerBoots:
    """A :class:`PeerBootStore` in memory (the team simulator's disk: it outlives the robot's crashes)."""

    def __init__(self) -> None:
        self.rows: dict[str, tuple[int, int]] = {}

    def load(self) -> dict[str, tuple[int, int]]:
        return dict(self.rows)

    def save(self, rows: Mapping[str, tuple[int, int]]) -> None:
        for sender, row in rows.items():
            if sender not in self.rows or row > self.rows[sender]:
                self.rows[sender] = row

    def close(self) -> None:
        pass


class PeerBoots:
    """``state_dir/peers.db``: sender -> (newest boot, highest seq accepted from it)."""

    def __init__(self, state_dir: str) -> None:
        self.path = os.path.join(state_dir, PEERS_DB)
        self._conn = _connect(state_dir, PEERS_DB)
        try:
            self._conn.execute("CREATE TABLE IF NOT EXISTS peers (sender TEXT PRIMARY KEY, boot INTEGER NOT NULL, "
                               "top INTEGER NOT NULL)")
        except sqlite3.Error as exc:
            raise TaskUpdateError(f"{self.path} is unusable ({exc})") from None

    def load(self) -> dict[str, tuple[int, int]]:
        try:
            return {str(s): (int(b), int(t)) for s, b, t in self._conn.execute("SELECT sender, boot, top FROM peers")}
        except sqlite3.Error as exc:
            raise TaskUpdateError(f"{self.path} is unusable ({exc})") from None

    def save(self, rows: Mapping[str, tuple[int, int]]) -> None:
        """Keep the newer of the stored and the given (boot, top) per sender; raises TaskUpdateError."""
        if not rows:
            return
        try:
            self._conn.execute("BEGIN")
            self._conn.executemany(
                "INSERT INTO peers (sender, boot, top) VALUES (?, ?, ?) ON CONFLICT(sender) DO UPDATE SET "
                "boot = excluded.boot, top = excluded.top WHERE excluded.boot > peers.boot OR "
                "(excluded.boot = peers.boot AND excluded.top > peers.top)",
                [(s, b, t) for s, (b, t) in rows.items()])
            self._conn.execute("COMMIT")
        except sqlite3.Error as exc:
            try:
                self._conn.execute("ROLLBACK")
            except sqlite3.Error:
                pass
            raise TaskUpdateError(f"{self.path}: cannot write ({exc})") from None

    def close(self) -> None:
        self._conn.close()
