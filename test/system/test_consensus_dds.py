"""The consensus adapter over Cyclone DDS, robot processes on loopback: three replicas admit a stream of
tasks; every robot is SIGKILLed at once in the middle of it and started again from its SQLite store; in the
end every task is admitted exactly once in one order on every robot, and no robot applies an entry twice
across its boots (nothing re-run)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.consensus_procs import LIMITS
from helpers.reliability_procs import dds_env

from taskupdate_ros.consensus import SQLiteStorage, TeamLedger

pytestmark = pytest.mark.dds

HELPERS = Path(__file__).resolve().parents[1] / "helpers"
TEAM = ("robot1", "robot2", "robot3")


def start(env, d):
    return {r: subprocess.Popen([sys.executable, str(HELPERS / "consensus_procs.py"), "--id", r, "--dir", str(d)],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for r in TEAM}


def applied(d, r):
    path = d / f"applied-{r}.log"
    lines = path.read_text(encoding="utf-8").splitlines() if path.exists() else []
    return [tuple(x.split(" ", 3)) for x in lines if x.count(" ") == 3]


def admitted(d, r):
    return [tid for _, _, status, tid in applied(d, r) if status == "admitted"]


def ledger(d, r):
    """The robot's ledger as its store holds it (snapshot, then the entries it applied; the robots' limits)."""
    store = SQLiteStorage(d / f"{r}.db", TEAM)
    try:
        p = store.load()
    finally:
        store.close()
    led = TeamLedger.from_snapshot(p.snapshot.data, TEAM, LIMITS) if p.snapshot else TeamLedger(TEAM, LIMITS)
    for e in p.entries:
        if led.applied < e.index <= min(p.applied, p.hard_state.commit):
            led.apply(e)
    return led


def order(d, r):
    return [t.admit.task_id for t in sorted(ledger(d, r).tasks.values(), key=lambda t: t.index)]


def wait(cond, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


def test_whole_team_killed_mid_stream_loses_and_reruns_nothing(tmp_path):
    env = dds_env()
    procs = start(env, tmp_path)
    try:
        tasks = tmp_path / "tasks.txt"
        with tasks.open("a", encoding="utf-8") as f:
            for i in range(60):
                f.write(f"task-{i}\n")
                f.flush()
                time.sleep(0.02)
        assert wait(lambda: len(admitted(tmp_path, "robot1")) >= 10, 60), "nothing admitted before the cut"
        for p in procs.values():
            p.send_signal(signal.SIGKILL)
        for p in procs.values():
            p.wait()
        with tasks.open("a", encoding="utf-8") as f:
            f.write("".join(f"task-{i}\n" for i in range(60, 80)))
        procs = start(env, tmp_path)
        assert wait(lambda: all(len(order(tmp_path, r)) == 80 for r in TEAM), 90), \
            {r: len(order(tmp_path, r)) for r in TEAM}
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
    orders = {r: order(tmp_path, r) for r in TEAM}
    assert orders["robot1"] == orders["robot2"] == orders["robot3"]  # one order on every robot
    assert sorted(orders["robot1"]) == sorted(f"task-{i}" for i in range(80))  # each once: none lost, none twice
    for r in TEAM:
        idx = [int(i) for _, i, _, _ in applied(tmp_path, r)]
        assert idx == sorted(set(idx)), f"{r} applied an entry twice across its boots"
        assert set(admitted(tmp_path, r)) <= set(orders[r])
        assert len({boot for boot, _, _, _ in applied(tmp_path, r)}) == 2  # it did apply in both lives
