"""`taskupdate team` as a process: stopped by SIGTERM while it starts (its pool of synthesis workers up, its robots'
planners being made, its transport not yet up), it stops the pool's workers and exits 0."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from taskupdate_ros.experiments.generator import generate_scenario

ROOT = Path(__file__).resolve().parents[2]


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(d))
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("repeats", [(), ("SIGINT", "SIGTERM")])
def test_sigterm_before_the_transport_is_up_stops_the_synthesis_workers(tmp_path, repeats):
    """And a stop repeated while the team unwinds (a supervisor's SIGINT and SIGTERM after its first) changes
    nothing: exit 0, the workers gone (the default handlers Python restores at exit made that exit -2)."""
    # 300 robots: their current plans take seconds to make (about 30 ms each), after the pool's workers start
    scenario = tmp_path / "team300.yaml"
    scenario.write_text(yaml.safe_dump(generate_scenario(7, 300, 2)))
    log = tmp_path / "team.log"
    env = {k: v for k, v in os.environ.items() if k != "TASKUPDATE_TRANSPORT"}
    with log.open("w") as err:
        team = subprocess.Popen([sys.executable, "-m", "taskupdate_ros.cli.main", "team", str(scenario),
                                 "--robots", "robot1..robot300", "--transport", "local", "--insecure",
                                 "--duration", "120"], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True)
    workers: list[int] = []
    helpers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and time.monotonic() < deadline and team.poll() is None:
            helpers = children(team.pid)  # the forkserver (and multiprocessing's resource tracker)
            workers = [w for h in helpers for w in children(h)]  # the pool's workers: the forkserver's children
            time.sleep(0.02)
        assert len(workers) == 2, f"no 2 synthesis workers seen (rc {team.poll()}): {log.read_text()[-2000:]}"
        assert "robots up" not in log.read_text(), "the team was up before its workers were seen"
        team.send_signal(signal.SIGTERM)
        for name in repeats:
            time.sleep(0.05)
            if team.poll() is None:
                team.send_signal(getattr(signal, name))
        rc = team.wait(timeout=60)
        text = log.read_text()
        assert "robots up" not in text, "the SIGTERM did not come before the transport was up: nothing shown"
        assert rc == 0, f"team exited {rc} on SIGTERM while starting: {text[-2000:]}"
        deadline = time.monotonic() + 15
        while any(alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if alive(w)], "the synthesis workers outlived their team"
    finally:
        if team.poll() is None:
            os.killpg(team.pid, signal.SIGKILL)
            team.wait()
        for pid in workers + helpers:  # (what a failing run left behind: only the processes this test started)
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
