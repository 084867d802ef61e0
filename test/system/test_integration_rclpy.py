"""The paper example with robot nodes over rclpy (a sourced ROS 2 Jazzy); skipped where rclpy is absent."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="rclpy not importable: source a ROS 2 Jazzy install to run these")
pytestmark = pytest.mark.rclpy

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"


def test_paper_example_over_rclpy(tmp_path, monkeypatch):
    import os
    import random

    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    ns = f"/tu_test_{random.randint(0, 10**6)}"  # no crosstalk with anything else on the ROS graph
    env = dict(os.environ, TASKUPDATE_TRANSPORT="rclpy")
    procs = start_robots(str(PAPER), ["robot1", "robot2", "robot3"], env, tmp_path, 0.2, "token", ns, 1,
                         transport="rclpy")
    t = RclpyTransport("tu_test_monitor")
    try:
        mon = Monitor(t, ns)
        t.spin(until=lambda: all(r in mon.robots and mon.robots[r]["step"] >= 1 for r in ("robot1", "robot2",
                                                                                          "robot3")), timeout=60)
        out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "inject", "--transport", "rclpy",
                              "--namespace", ns, "--file", str(PAPER), "--task-id", "r1", "--wait", "--json",
                              "--robots", "3", "--timeout", "60"], env=env, capture_output=True, text=True,
                             timeout=90)
        assert out.returncode == 0, out.stderr
        alloc = json.loads(out.stdout.splitlines()[1])
        assert alloc["alpha"] == ["robot1", "robot1", "robot2"]
        deadline = time.monotonic() + 60
        while not mon.all_switched_and_complete("r1"):
            assert time.monotonic() < deadline
            t.spin(timeout=0.2)
    finally:
        t.shutdown()
        stop_processes(procs)
