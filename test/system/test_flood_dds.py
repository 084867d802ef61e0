"""Hostile volume over real DDS (issue 21 item 6): cost bounded before trust.

An outsider with no key and no project code (test/helpers/sig_flood_proc.py: plain cyclonedds) on the team's domain:
- republishes copies of the team's own messages with random signatures, 3,400 a second over every topic, while
  `taskupdate demo` runs the paper's example: the demo still allocates alpha [robot1, robot1, robot2], no robot is
  counted lost, and the whole demo takes under 3x the wall time of a quiet demo run in the same test;
- sends eight 64 MiB samples on new_task to running robots: the middleware drops them (the transport's sample size
  limit) before Python builds a string, so a robot's peak RSS grows by under 50 MB and nobody is counted lost.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

from helpers.dds_domain import use_dds_domain  # noqa: E402

# xdist_group: the floods run on one pytest-xdist worker, one after another (each loads the machine; test/conftest.py)
pytestmark = [pytest.mark.dds, pytest.mark.slow, pytest.mark.timeout(400), pytest.mark.xdist_group("flood")]
ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
FLOODER = Path(__file__).resolve().parents[1] / "helpers" / "sig_flood_proc.py"
ALPHA = "alpha=['robot1', 'robot1', 'robot2']"


def _demo(env: dict[str, str], log_dir: Path) -> tuple[float, str]:
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "demo", str(PAPER), "--quiet",
                        "--timeout", "150", "--log-dir", str(log_dir)],
                       env=env, capture_output=True, text=True, timeout=200)
    wall = time.monotonic() - t0
    assert p.returncode == 0, f"demo failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-2000:]}"
    return wall, p.stdout


def _lost(log_dir: Path) -> list[str]:
    return [line for f in sorted(log_dir.glob("robot*.log")) for line in f.read_text().splitlines()
            if "robot_lost" in line]


def _flooders(env: dict[str, str], rate: float, seconds: float, n: int = 2) -> list[subprocess.Popen[str]]:
    return [subprocess.Popen([sys.executable, str(FLOODER), "--rate", str(rate / n), "--seconds", str(seconds),
                              "--seed", str(i + 1)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True) for i in range(n)]


def _sent(procs: list[subprocess.Popen[str]]) -> list[dict[str, float]]:
    out = []
    for p in procs:
        p.terminate()
        stdout, _ = p.communicate(timeout=30)
        out.append([json.loads(line) for line in stdout.splitlines() if line.startswith("{")])
    return out


def _rate(reports: list[list[dict[str, float]]]) -> float:
    """Messages a second the flooders sent together once running (each reports every 1,000 it sent)."""
    total = 0.0
    for rep in reports:
        marks = [r for r in rep if "at" in r]
        assert len(marks) >= 2, f"a flooder hardly ran: {rep}"
        total += (marks[-1]["sent"] - marks[0]["sent"]) / (marks[-1]["at"] - marks[0]["at"])
    return total


@pytest.mark.exclusive  # (measures the flooders' rate, the demo's time against a quiet one: alone under xdist)
def test_bad_signature_flood_during_the_demo(tmp_path, monkeypatch):
    env = use_dds_domain(monkeypatch)
    quiet, out = _demo(env, tmp_path / "quiet")
    assert ALPHA in out
    flood = _flooders(env, rate=3400.0, seconds=200.0)
    try:
        flooded, out = _demo(env, tmp_path / "flood")
    finally:
        reports = _sent(flood)
    assert ALPHA in out
    assert _lost(tmp_path / "flood") == []
    rate = _rate(reports)  # the flood really ran while the team worked
    assert rate > 2500, f"the flooders reached only {rate:.0f} messages/s"
    quarantined = [line for f in (tmp_path / "flood").glob("robot*.log") for line in f.read_text().splitlines()
                   if "its samples are dropped unread" in line]
    assert quarantined, "no robot quarantined a forging writer"
    print(f"quiet demo {quiet:.1f} s, flooded demo {flooded:.1f} s ({flooded / quiet:.2f}x), {rate:.0f} forged/s")
    assert flooded < 3 * quiet, f"flooded demo {flooded:.1f} s against {quiet:.1f} s quiet"


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


@pytest.mark.exclusive  # (measures a robot's share of a core: alone under pytest-xdist)
def test_a_flood_of_forged_signatures_costs_a_robot_a_bounded_share_of_a_core(tmp_path, monkeypatch):
    """Robots held at step 1 (heartbeats only): the CPU a robot spends while 3,400 forged messages a second arrive
    stays within a bounded share of a core above what it spends quiet (no Ed25519 check per forged message)."""
    env = use_dds_domain(monkeypatch)
    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.model import load_scenario

    robots = load_scenario(PAPER).robot_ids
    procs = start_robots(PAPER, robots, env=env, log_dir=tmp_path, wait_at_step=1)
    window = 8.0
    try:
        time.sleep(8.0)
        c0 = {r: _cpu_s(p.pid) for r, p in zip(robots, procs, strict=True)}
        time.sleep(window)
        c1 = {r: _cpu_s(p.pid) for r, p in zip(robots, procs, strict=True)}
        flood = _flooders(env, rate=3400.0, seconds=60.0)
        try:
            time.sleep(4.0)  # the flooders learn the team's messages and start
            c2 = {r: _cpu_s(p.pid) for r, p in zip(robots, procs, strict=True)}
            time.sleep(window)
            c3 = {r: _cpu_s(p.pid) for r, p in zip(robots, procs, strict=True)}
        finally:
            reports = _sent(flood)
        assert all(p.poll() is None for p in procs)
    finally:
        stop_processes(procs)
    quiet = {r: (c1[r] - c0[r]) / window for r in robots}
    flooded = {r: (c3[r] - c2[r]) / window for r in robots}
    rate = _rate(reports)
    print(f"share of a core, quiet {quiet}, flooded {flooded}; {rate:.0f} forged messages/s")
    assert rate > 2500, f"the flooders reached only {rate:.0f} messages/s"
    for r in robots:  # main before the quarantine: +0.17..0.19 of a core at 2,600/s; with it +0.07 at 3,300/s
        # one Ed25519 check per forged message would cost 3,400 x 63-160 us = 0.21-0.54 of a core, and a parse and
        # schema check of each 0.45-0.7 (the quarantine drops them unread): 0.18 keeps that apart.  (0.06-0.08 was
        # measured before the session 12 merges, 0.08-0.125 after, with the heartbeats taken in batches: two of four
        # runs passed 0.12, not investigated; docs/results/flood_signatures.md)
        assert flooded[r] - quiet[r] < 0.18, (r, quiet[r], flooded[r])
    assert _lost(tmp_path) == []


def _rss_hwm_kib(pid: int) -> int:
    text = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"VmHWM:\s+(\d+)", text).group(1))


def test_oversized_samples_are_dropped_by_the_middleware(tmp_path, monkeypatch):
    env = use_dds_domain(monkeypatch)
    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.model import load_scenario

    robots = load_scenario(PAPER).robot_ids
    procs = start_robots(PAPER, robots, env=env, log_dir=tmp_path, wait_at_step=1)
    try:
        time.sleep(8.0)  # up, heartbeats heard, a sequencer in office
        before = {r: _rss_hwm_kib(p.pid) for r, p in zip(robots, procs, strict=True)}
        big = subprocess.run([sys.executable, str(FLOODER), "--big", "8", "--big-mib", "64", "--seconds", "60"],
                             env=env, capture_output=True, text=True, timeout=120)
        assert big.returncode == 0, big.stderr[-2000:]
        report = json.loads(big.stdout.strip().splitlines()[-1])
        assert report["acked"] and report["readers"] >= len(robots), report  # every robot's reader got them
        time.sleep(3.0)
        after = {r: _rss_hwm_kib(p.pid) for r, p in zip(robots, procs, strict=True)}
        assert all(p.poll() is None for p in procs)
    finally:
        stop_processes(procs)
    growth = {r: (after[r] - before[r]) / 1024 for r in robots}
    print(f"peak RSS growth (MiB): {growth}")
    assert all(g < 50 for g in growth.values()), growth
    assert _lost(tmp_path) == []
