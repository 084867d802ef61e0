"""Nav2 over real rclpy (issue 24): the Nav2 executor against `taskupdate simulate`'s NavigateToPose servers.

Skipped unless rclpy and nav2_msgs import (a sourced ROS 2 Jazzy with nav2_msgs: ../shared/ros2-jazzy/README.md).

* The executor (nodes/nav2_executor.py over transport/nav2_client.py) in this process, the simulator in another
  (``--transport rclpy``, serving ``<ns>/<robot_id>/navigate_to_pose``): a goal that succeeds, one the simulator
  fails (aborted, with its reason, the robot still in its region), one cancelled on the way.
* The paper's team end to end: three robot processes with ``--executor nav2``, the simulator as their Nav2,
  the paper's task injected: alpha [robot1, robot1, robot2], every robot completes its new prefix, the moves
  went through the action (the simulator's goal log), and robot1's failed second move made it re-plan.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="rclpy not importable: source a ROS 2 Jazzy install to run these")
pytest.importorskip("nav2_msgs.action", reason="nav2_msgs not importable: build it (../shared/ros2-jazzy/README.md)")
pytestmark = pytest.mark.rclpy

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
IDS = ["robot1", "robot2", "robot3"]


def simulate(ns: str, env: dict[str, str], log: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "simulate", str(PAPER), "--transport", "rclpy",
           "--namespace", ns, "--nav2-action", f"{ns}/{{robot_id}}/navigate_to_pose", *extra]
    with open(log, "w") as out:
        return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.terminate()
    try:
        return proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def test_the_executor_against_the_simulators_rclpy_server_succeeds_aborts_and_cancels(tmp_path):
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.executor import Pose, Report, Step
    from taskupdate_ros.nodes.nav2_executor import Nav2Executor
    from taskupdate_ros.transport.nav2_client import open_client
    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    sc = load_scenario(PAPER)
    poses = {r: Pose(p.x, p.y, p.yaw, p.frame_id) for r in sc.workspace.regions if (p := sc.pose(r))}
    ns = f"/tu_nav2_{random.randint(0, 10**6)}"
    log = tmp_path / "simulate.log"
    # robot1 starts in room2; its 2nd move fails half-way; speed 1 m/s: room3 -> room1 takes about 1.4 s
    sim = simulate(ns, dict(os.environ), log, "--insecure", "--speed", "1.0", "--fail-move", "robot1:2",
                   "--robots", "robot1")
    t = RclpyTransport("tu_nav2_executor_test")
    try:
        client, goal = open_client(t, f"{ns}/robot1/navigate_to_pose")
        assert t.spin(until=client.server_is_ready, timeout=60), log.read_text()
        ex = Nav2Executor(client, lambda p: goal(p.x, p.y, p.yaw, p.frame_id), t.call_soon, poses, None,
                          action_name=f"{ns}/robot1/navigate_to_pose")

        def run(index: int, origin: str, region: str, until_status=("done", "failed"), timeout=30.0):
            reports: list[Report] = []
            ex.start(Step("robot1", "t", index, origin, region, (), 1.0, 30.0, poses[region]), reports.append)
            t.spin(until=lambda: bool(reports) and reports[-1].status in until_status, timeout=timeout)
            return reports

        ok = run(1, "room2", "room3")  # move 1: succeeds
        assert [r.status for r in ok][-2:] == ["reached", "done"], ok
        progress = [r for r in ok if r.status == "progress"]
        assert progress and all(0.0 <= (r.progress or 0.0) <= 1.0 for r in progress)
        assert ok[-1].region == "room3" and ok[-1].pose == poses["room3"]

        bad = run(2, "room3", "room1")  # move 2: the simulator fails it half-way, the robot turns back
        assert bad[-1].status == "failed", bad
        assert "aborted" in bad[-1].reason and "simulated failure" in bad[-1].reason, bad[-1].reason
        assert bad[-1].region == "room3"  # the last pose the server gave: back in room3

        moving = run(3, "room3", "room1", until_status=("progress",))  # move 3: cancelled on the way
        assert moving[-1].status == "progress"
        ex.cancel("test")
        t.spin(timeout=1.5)
        assert ex.cancels_sent == 1 and moving[-1].status == "progress"  # nothing reported after the cancel

        again = run(4, "room3", "room1")  # move 4: succeeds from where the robot stopped
        assert again[-1].status == "done" and again[-1].region == "room1", again
        assert ex.goals_sent == 4
        ex.close()
    finally:
        t.shutdown()
        assert stop(sim) == 0, log.read_text()
    text = log.read_text()
    assert text.count("NavigateToPose goal to (") == 4, text
    assert text.count("goal to room3 succeeded") == 1 and text.count("goal to room1 succeeded") == 1, text
    assert "goal to room1 aborted: simulated failure" in text and "goal to room1 cancelled" in text, text


def test_the_paper_team_with_executor_nav2_on_the_simulators_action_servers(tmp_path):
    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore
    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    keys = tmp_path / "keys"
    write_keystore(str(keys), IDS, ["operator", "watch"], [f"{r}.body" for r in IDS])
    ns = f"/tu_nav2_team_{random.randint(0, 10**6)}"
    env = dict(os.environ, TASKUPDATE_TRANSPORT="rclpy", TASKUPDATE_KEYS=str(keys), PYTHONUNBUFFERED="1")
    action = f"{ns}/{{robot_id}}/navigate_to_pose"
    procs = start_robots(str(PAPER), IDS, env, tmp_path, 0.2, "token", ns, 1,
                         extra=["--executor", "nav2", "--nav2-action", action], transport="rclpy")
    sim_log = tmp_path / "simulate.log"
    sim = simulate(ns, env, sim_log, "--speed", "4.0", "--fail-move", "robot1:2")
    t = RclpyTransport("tu_nav2_team_monitor")
    try:
        mon = Monitor(t, ns, security=load_security(member="watch", keys_dir=str(keys), what="test"))
        up = t.spin(until=lambda: all(r in mon.robots and mon.robots[r]["step"] >= 1 for r in IDS), timeout=90)
        assert up, {r: (tmp_path / f"{r}.log").read_text()[-2000:] for r in IDS}
        out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "inject", "--transport", "rclpy",
                              "--namespace", ns, "--file", str(PAPER), "--task-id", "nav2", "--wait", "--json",
                              "--robots", "3", "--when-waiting", "--timeout", "60"], env=env,
                             capture_output=True, text=True, timeout=90)
        assert out.returncode == 0, out.stderr
        alloc = json.loads(out.stdout.splitlines()[1])
        assert alloc["alpha"] == ["robot1", "robot1", "robot2"]
        deadline = time.monotonic() + 120
        while not mon.all_switched_and_complete("nav2"):
            assert time.monotonic() < deadline, [(e["sender"], e["kind"], e["message"][:120])
                                                 for e in mon.all_events][-30:]
            t.spin(timeout=0.2)
        assert {mon.robots[r].get("body", {}).get("executor") for r in IDS} == {"nav2"}
        failed = [e for e in mon.all_events if e["kind"] == "step_failed" and e["sender"] == "robot1"]
        assert failed and "aborted" in failed[0]["details"]["reason"], failed
        assert "simulated failure" in failed[0]["details"]["reason"]
        assert any(e["kind"] == "replanned" and e["sender"] == "robot1" for e in mon.all_events)
    finally:
        t.shutdown()
        stop_processes(procs)
        stop(sim)
    text = sim_log.read_text()
    for rid in IDS:  # every robot moved through its action
        assert f"simulate: {rid} NavigateToPose goal to " in text and f"{rid} NavigateToPose goal to room" in text
    assert "robot1 NavigateToPose goal to room" in text and " aborted: simulated failure" in text, text
