"""The deterministic team simulator (taskupdate_ros/sim, docs/SIMULATOR.md) in CI.

SEEDS seeds of the default fault mix (drop, dup, delay, healing partitions, crash/restart), each exactly what
``python -m taskupdate_ros.sim --seed N`` runs (3 robots, faults and tasks within 12 simulated seconds, then
until everything admitted is allocated): every invariant holds, except on the seeds of KNOWN, where the
simulator finds a bug of the current protocol (docs/results/sim.md): those are strict xfails, so a fix (the
quorum log of issue 21) turns them into failures to be removed from the list.  Seeds 7, 57 and 107 run the
paper scenario's real synthesis.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taskupdate_ros.sim import MIXES, parse_faults, render, run, schedule, shrink, workload
from taskupdate_ros.sim.runner import HORIZON

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = MIXES["default"]
SEEDS = [*range(1, 201), 268, 376, 3713]  # found by bench/sim.py: 3713 (a token passed on without a turn by a
# robot whose task had not arrived, its finished copy held for want of a quorum: forgotten when the task arrived,
# tasks.TokenTrack.inherit), 376 (a hand-over re-sent past a robot back from a
# partition), 268 (a chain started again by a restarted coordinator, after the one robot3 took its turn on was
# refused for skipping robot2: its hops restart at 0, and robot3 dropped it as stale for ever)
# seed -> (the invariant it breaks on main today, why): docs/results/sim.md.  Empty since the robots decide
# through the quorum-committed log (nodes/team_log.py): the seven seeds listed here before (3, 32, 40, 78, 124,
# 150, 167: a second allocation, stalls of the entitlement rules, restarted robots waiting for good) all pass;
# seeds 9 and 121 found two stalls of the first wiring (a restarted leader that never asked for its own earlier
# tables, and a held proposal dropped after forget_after while its task was still open), fixed with it.
KNOWN: dict[int, tuple[str, str]] = {}


def _params() -> list:
    out = []
    for s in SEEDS:
        if s in KNOWN:
            out.append(pytest.param(s, marks=pytest.mark.xfail(strict=True, raises=AssertionError,
                                                                reason=f"{KNOWN[s][0]}: {KNOWN[s][1]}")))
        else:
            out.append(s)
    return out


@pytest.mark.parametrize("seed", _params())
def test_default_mix_seed(seed):
    r = run(seed, DEFAULT)
    full = len(schedule(seed, DEFAULT, r.workload, HORIZON))
    assert r.ok, render(r, full)
    assert r.stats["decided"] >= 1 and r.stats["admitted"] >= len(r.workload.tasks) - r.stats["rejected"]


# seeds of a team of 4-5 robots (a 3-robot team with its spare has no robot to spare for a learner) whose
# crash restarts a robot without its disk (found with --robots any; the sim draws disk=lost for 30 % of crashes)
DISK_LOSS_SEEDS = [3, 12, 15, 19, 21, 22, 33, 39]


@pytest.mark.parametrize("seed", DISK_LOSS_SEEDS)
def test_a_robot_restarted_without_its_disk_catches_up_and_every_invariant_holds(seed):
    r = run(seed, DEFAULT, robots=None)
    full = len(schedule(seed, DEFAULT, r.workload, HORIZON))
    assert any("without its disk" in line for line in r.trace), "the seed no longer loses a disk"
    assert r.ok, render(r, full)
    assert r.stats["admitted"] >= len(r.workload.tasks) - r.stats["rejected"]


def _digest(lines: list[str]) -> str:
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


def test_same_seed_same_trace_byte_for_byte():
    """Two runs of one seed give the same trace (every message's digest, every fault action), a different seed
    another; also across processes with other hash seeds (set iteration order does not leak into the run)."""
    a = run(5, DEFAULT)
    b = run(5, DEFAULT)
    assert a.trace == b.trace and len(a.trace) > 100
    assert any(" crash " in ln or "fault " in ln for ln in a.trace)
    assert run(6, DEFAULT).trace != a.trace
    code = ("import hashlib;from taskupdate_ros.sim import run, MIXES;"
            "r = run(5, MIXES['default']);"
            "print(hashlib.sha256(chr(10).join(r.trace).encode()).hexdigest())")
    for hash_seed in ("1", "2"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT,
                             env={"PYTHONHASHSEED": hash_seed, "PATH": "/usr/bin:/bin"})
        assert out.stdout.strip() == _digest(a.trace)


def test_cli_replays_a_seed_exactly_and_exits_with_its_verdict():
    cmd = [sys.executable, "-m", "taskupdate_ros.sim"]
    ok = subprocess.run([*cmd, "--seed", "5", "--trace"], capture_output=True, text=True, cwd=ROOT)
    again = subprocess.run([*cmd, "--seed", "5", "--trace"], capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stdout[-2000:] + ok.stderr[-2000:]
    assert ok.stdout == again.stdout and "seed 5 --mix default: ok" in ok.stdout
    bad = subprocess.run([*cmd, "--seed", "1", "--mix", "nonsense"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "unknown mix 'nonsense'" in bad.stderr


def test_a_failing_seed_is_shrunk_to_fewer_faults_that_fail_the_same_way_and_replay():
    """Seed 40 breaks agreement on main today (KNOWN); ddmin keeps a subset of its faults that still does, and
    `--only` with those indices replays that run exactly."""
    r = run(40, DEFAULT)
    if r.ok:
        pytest.skip("seed 40 no longer fails: pick another failing seed of docs/results/sim.md")
    small, runs = shrink(r, max_runs=30)
    assert not small.ok and small.violations[0][1] == r.violations[0][1]
    assert len(small.faults) < len(r.faults) and runs >= 1
    again = run(40, DEFAULT, only=small.indices)
    assert again.trace == small.trace
    text = render(small, len(r.faults))
    assert "--only " + ",".join(map(str, small.indices)) in text and "VIOLATION" in text


def test_fault_mixes_and_schedules():
    assert parse_faults(None, None) == DEFAULT
    assert set(DEFAULT) == {"drop", "dup", "delay", "partition", "crash"}
    assert parse_faults("net,clock", None) == ("drop", "dup", "delay", "clock")
    for bad in (("drop,warp", None), (None, "nope"), ("drop", "default")):
        with pytest.raises(ValueError):
            parse_faults(*bad)
    wl = workload(3, robots=3, horizon=12.0)
    for mix, kinds in MIXES.items():
        faults = schedule(3, kinds, wl, 12.0)
        assert {f.kind for f in faults} <= set(kinds), mix
        assert schedule(3, kinds, wl, 12.0) == faults  # from the seed alone
    crashes = [f for f in schedule(11, DEFAULT, workload(11, robots=3, horizon=12.0), 12.0)
               if f.kind in ("crash", "partition")]
    for a in crashes:  # one robot impaired at a time: a majority stays up and connected
        for b in crashes:
            if a is not b:
                assert a.at + a.duration < b.at or b.at + b.duration < a.at


def test_paper_scenario_seed_runs_real_synthesis():
    t0 = time.perf_counter()
    r = run(7, DEFAULT)
    assert r.workload.planner == "paper" and r.workload.tasks[0][1] == "paper-alpha"
    assert r.ok, render(r, len(r.faults))
    assert "paper-alpha" in {ln.split()[4] for ln in r.trace if " allocation " in ln}
    assert time.perf_counter() - t0 < 60


def test_a_node_of_limited_speed_takes_messages_and_timers_one_at_a_time_in_order():
    """The flood mix's CPU model (sim/world.py SimTransport): each delivery and timer costs `cpu` simulated
    seconds of one callback thread, so a burst delays what comes after it, in arrival order."""
    from taskupdate_ros.sim.world import SimTransport
    from taskupdate_ros.transport.local import LocalBus

    bus = LocalBus(latency=0.0)
    slow = SimTransport("slow", bus, cpu=0.01)
    fast = SimTransport("fast", bus)
    got: list[tuple[str, float]] = []
    t0 = bus.time
    slow.subscribe("/t/token", lambda d: got.append((d, round(bus.time - t0, 6))))
    fast.subscribe("/t/token", lambda d: got.append(("fast " + d, round(bus.time - t0, 6))))
    slow.create_timer(0.025, lambda: got.append(("tick", round(bus.time - t0, 6))))
    for i in range(5):
        fast.publish("/t/token", f"m{i}")
    bus.run(duration=0.1)
    mine = [g for g in got if not g[0].startswith("fast")]
    assert [d for d, _ in mine][:6] == ["m0", "m1", "m2", "m3", "m4", "tick"]
    assert [t for _, t in mine][:6] == [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]  # the tick waited behind the burst
    assert [t for d, t in got if d.startswith("fast")] == [0.0] * 5  # a node without the model: at once
