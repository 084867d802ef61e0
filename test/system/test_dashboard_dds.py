"""`taskupdate demo --dashboard` over DDS, without a browser: the dashboard beside the demo's robots serves the
allocation of the paper's task, keeps running after the demo, and everything stops cleanly on SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from helpers.dds_domain import pick_domain

pytest.importorskip("cyclonedds")
pytest.importorskip("aiohttp")

pytestmark = [pytest.mark.dds, pytest.mark.timeout(300)]
ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_demo_with_dashboard_serves_the_allocation_and_stops_on_sigterm(tmp_path):
    port = free_port()
    env = dict(os.environ, ROS_DOMAIN_ID=str(pick_domain()))
    env.pop("TASKUPDATE_KEYS", None)  # the demo's own throw-away keystore, with the dashboard's operator key
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "demo", str(PAPER), "--quiet", "--dashboard",
           "--dashboard-port", str(port), "--log-dir", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        deadline = time.monotonic() + 200
        assert proc.stdout is not None
        while not any(ln.startswith("demo: the robots keep running") for ln in lines):
            line = proc.stdout.readline()
            assert line or proc.poll() is None, "".join(lines)
            lines.append(line)
            assert time.monotonic() < deadline, "".join(lines)
        assert any(f"http://127.0.0.1:{port}/" in ln for ln in lines)
        state = None
        while time.monotonic() < deadline:  # the dashboard saw the same allocation
            try:
                state = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=5).read())
            except OSError:
                state = None
            if state and state["allocations"]:
                break
            time.sleep(0.5)
        assert state and state["allocations"][0]["alpha"] == ["robot1", "robot1", "robot2"], state
        assert {r["id"] for r in state["robots"]} == {"robot1", "robot2", "robot3"}
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5).read().decode()
        assert 'name="taskupdate-token"' in page
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0, "".join(lines) + (proc.stdout.read() or "")
        with pytest.raises(OSError):  # the dashboard stopped with the demo
            urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=2)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
