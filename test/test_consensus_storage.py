"""Storage: what a replica saved is what it reloads, in SQLite as in memory; a process killed mid-write reloads
its last whole save; a store of another team is refused."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time

import pytest

from taskupdate_ros.consensus import (
    AdmitTask,
    ConsensusError,
    Entry,
    HardState,
    MemoryStorage,
    RaftConfig,
    Replica,
    Snapshot,
    SQLiteStorage,
)

TEAM = ("r1", "r2", "r3")


def entries(lo, hi, term):
    return [Entry(i, term, AdmitTask.of(f"t{i}", "op", (f"F(a{i})",))) for i in range(lo, hi + 1)]


@pytest.fixture(params=["memory", "sqlite"])
def make(request, tmp_path):
    if request.param == "memory":
        disk = MemoryStorage()
        return lambda: disk
    return lambda: SQLiteStorage(tmp_path / "r1.db", TEAM)


def test_save_replace_compact_and_reload(make):
    s = make()
    s.save(HardState(2, "r2", 0), entries(1, 5, 2), None)
    s.save(HardState(3, None, 2), entries(4, 6, 3), None)  # replaces 4..5, adds 6
    s.set_applied(2)
    s.compact(Snapshot(2, 2, {"version": 1}))
    s.set_voter(False)
    p = make().load()
    assert p.hard_state == HardState(3, None, 2) and p.applied == 2 and p.voter is False
    assert [(e.index, e.term) for e in p.entries] == [(3, 2), (4, 3), (5, 3), (6, 3)]
    assert p.snapshot == Snapshot(2, 2, {"version": 1})
    s.save(None, (), Snapshot(9, 4, {"version": 1, "x": 1}))  # a snapshot from the leader replaces the log
    p = make().load()
    assert p.entries == [] and p.snapshot.index == 9 and p.hard_state.term == 3


def test_a_store_of_another_team_or_garbage_is_refused(tmp_path):
    SQLiteStorage(tmp_path / "a.db", TEAM).close()
    with pytest.raises(ConsensusError, match="belongs to the team"):
        SQLiteStorage(tmp_path / "a.db", ("r1", "r2"))
    (tmp_path / "junk.db").write_bytes(b"not a database at all" * 100)
    with pytest.raises(ConsensusError, match="junk.db"):
        SQLiteStorage(tmp_path / "junk.db", TEAM)


def test_replica_on_sqlite_restarts_where_it_was(tmp_path):
    rep = Replica("r1", ("r1",), SQLiteStorage(tmp_path / "solo.db"), random.Random(1), RaftConfig(),
                  compact_after=4)
    for _ in range(40):
        rep.tick()
        rep.process()
    for i in range(10):
        assert rep.propose(AdmitTask.of(f"t{i}", "op", ("F(a)",))).accepted
        rep.process()
    again = Replica("r1", ("r1",), SQLiteStorage(tmp_path / "solo.db"), random.Random(2), RaftConfig(),
                    compact_after=4)
    assert again.ledger.fingerprint() == rep.ledger.fingerprint() and again.ledger.applied == rep.ledger.applied
    assert again.node.term == rep.node.term and again.node.log.last_index() == rep.node.log.last_index()
    assert len(again.node.log.entries) <= 5


WRITER = r"""
import sys
from taskupdate_ros.consensus import AdmitTask, Entry, HardState, SQLiteStorage
s = SQLiteStorage(sys.argv[1], ("r1", "r2", "r3"))
p = s.load()
i = (p.entries[-1].index if p.entries else 0) + 1
first = i
while True:
    lo = max(1, i - 3) if i % 7 == 0 else i  # now and then an append that replaces the tail
    es = [Entry(k, i, AdmitTask.of(f"t{k}-{i}", "op", ("F(a)",) * 8)) for k in range(lo, i + 1)]
    s.save(HardState(i, "r2", lo - 1), es, None)  # term i and the entries of term i: one transaction
    if i == first:
        print("started", flush=True)
    i += 1
"""


def test_killed_between_writes_reloads_a_whole_save(tmp_path):
    path = str(tmp_path / "kill.db")
    rng = random.Random(5)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    last = 0
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, path], stdout=subprocess.PIPE, env=env)
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"started"
        time.sleep(rng.uniform(0.05, 0.3))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        p = SQLiteStorage(path, TEAM).load()
        assert p.entries, "nothing was written"
        idx = [e.index for e in p.entries]
        assert idx == list(range(1, idx[-1] + 1))  # contiguous
        assert p.hard_state.term == p.entries[-1].term  # hard state and entries from the same save
        assert all(e.term == p.hard_state.term for e in p.entries if e.index >= p.hard_state.commit + 1)
        assert idx[-1] >= last  # nothing saved before is lost
        last = idx[-1]
