"""The behaviour store (nodes/behaviour_store.py): what a robot keeps of its behaviour between runs."""

from __future__ import annotations

import multiprocessing
import os
import signal
import sqlite3

import pytest

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes.behaviour_store import (
    MAX_SHARES,
    STORE_NAME,
    MemoryBehaviourStore,
    Saved,
    Share,
    SQLiteBehaviourStore,
    open_store,
)


def state(n: int, boot: str = "1.5") -> Saved:
    return Saved(boot, f"t{n}", 0, {f"t{k}": Share(f"t{k}", k, (0, 2), (0,) if k % 2 else ()) for k in range(1, n + 1)})


def test_write_and_reload_in_a_new_connection(tmp_path):
    s = open_store(str(tmp_path / "r1"), "r1")
    assert s is not None and s.load() == Saved()
    s.save(state(3))
    again = SQLiteBehaviourStore(tmp_path / "r1" / STORE_NAME, "r1")
    assert again.load() == state(3)
    # a change writes only the rows that changed; a share gone is deleted
    nxt = state(3)
    nxt.shares.pop("t1")
    nxt.shares["t2"] = Share("t2", 2, (0, 2), (0, 2))
    nxt.done_upto = 1
    s.save(nxt)
    assert SQLiteBehaviourStore(tmp_path / "r1" / STORE_NAME, "r1").load() == nxt
    assert open_store(None, "r1") is None  # no state_dir: nothing kept


def _writer(path: str, ready: multiprocessing.synchronize.Event) -> None:  # type: ignore[name-defined]
    s = SQLiteBehaviourStore(path, "r1")
    k = 0
    while True:
        k += 1
        s.save(state(1 + k % 40, boot=f"boot-{k}"))
        if k == 50:
            ready.set()


def test_a_kill_between_writes_reloads_the_last_whole_write(tmp_path):
    """SIGKILL of a process writing in a loop: the file reloads one whole state (every share of one write, with its
    boot), never a mix of two."""
    path = str(tmp_path / STORE_NAME)
    ctx = multiprocessing.get_context("spawn")
    ready = ctx.Event()
    p = ctx.Process(target=_writer, args=(path, ready))
    p.start()
    try:
        assert ready.wait(60)
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.join()
    got = SQLiteBehaviourStore(path, "r1").load()
    k = int(got.boot.split("-")[1])
    assert got == state(1 + k % 40, boot=f"boot-{k}")


def test_a_foreign_or_corrupt_file_gives_one_clear_line(tmp_path):
    path = tmp_path / STORE_NAME
    SQLiteBehaviourStore(path, "r1").save(state(1))
    with pytest.raises(TaskUpdateError, match=r"belongs to robot 'r1' .*not to 'r2'.*own state_dir") as e:
        SQLiteBehaviourStore(path, "r2")
    assert "\n" not in str(e.value)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database" * 100)
    with pytest.raises(TaskUpdateError, match=r"junk.sqlite is unusable: file is not a database") as e:
        SQLiteBehaviourStore(junk, "r1")
    assert "\n" not in str(e.value)
    db = sqlite3.connect(path)
    db.execute("UPDATE shares SET held = '[\"x\"]'")
    db.commit()
    db.close()
    with pytest.raises(TaskUpdateError, match=r"is unreadable: share 't1' is not a share"):
        SQLiteBehaviourStore(path, "r1")
    other = tmp_path / "other.sqlite"  # another program's file with tables of the same names
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    db.execute("INSERT INTO meta VALUES ('format', '7')")
    db.commit()
    db.close()
    with pytest.raises(TaskUpdateError, match=r"format 7\), not to 'r1' \(format 1\)"):
        SQLiteBehaviourStore(other, "r1")


def test_retention_bound():
    """Shares at or below done_upto are dropped (met); beyond MAX_SHARES the oldest go and done_upto follows them,
    the unfinished ones among them reported."""
    s = Saved("b", None, 2, {f"t{k}": Share(f"t{k}", k, (0,), ()) for k in range(1, MAX_SHARES + 11)})
    kept, dropped = s.bounded()
    assert len(kept.shares) == MAX_SHARES and kept.done_upto == 10
    assert min(x.seq for x in kept.shares.values()) == 11
    assert [x.task_id for x in dropped] == [f"t{k}" for k in range(3, 11)]  # t1, t2: met already
    mem = MemoryBehaviourStore()
    mem.save(kept)
    copy = mem.clone()
    mem.save(Saved())
    assert copy.load() == kept  # the simulator's disk survives what the process does after the crash
