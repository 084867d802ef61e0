"""Two teams side by side on one DDS domain, separated by namespace only: team A with ``--namespace /teamA``,
team B (the same robot ids) with ROS's ``--ros-args -r __ns:=/teamB``, which the dds transport honours like
rclpy does; inject and watch follow the same remapping.  Each team allocates the paper's task on its own:
α = [robot1, robot1, robot2] twice, no robot of one team in the other's topics, no restarts, no bad samples."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.dds_domain import pick_domain

pytest.importorskip("cyclonedds")

from taskupdate_ros.cli.demo_cmd import robot_env, start_robots, stop_processes  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
CONFIG = ROOT / "config" / "cyclonedds_localhost.xml"
IDS = ["robot1", "robot2", "robot3"]


@pytest.fixture
def env(monkeypatch):
    e = robot_env(pick_domain())
    e["CYCLONEDDS_URI"] = CONFIG.as_uri()
    for k in ("ROS_DOMAIN_ID", "CYCLONEDDS_URI", "TASKUPDATE_TRANSPORT"):
        monkeypatch.setenv(k, e[k])
    return e


def inject(env, task_id, *ns_args):
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "inject", "--transport", "dds", "--file", str(PAPER),
           "--task-id", task_id, "--wait", "--json", "--robots", "3", "--timeout", "120", *ns_args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def logs(tmp_path):
    return "\n".join(f"--- {p.name}\n{p.read_text()[-2000:]}" for p in sorted(tmp_path.rglob("*.log")))


@pytest.mark.timeout(300)
def test_two_teams_with_the_same_robot_ids_on_one_domain(env, tmp_path):
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    procs = start_robots(str(PAPER), IDS, env, tmp_path / "a", 0.2, "token", "/teamA", wait_at_step=1)
    procs += start_robots(str(PAPER), IDS, env, tmp_path / "b", 0.2, "token", "", wait_at_step=1,
                          extra=["--ros-args", "-r", "__ns:=/teamB"])
    t = DdsTransport("test_two_teams")
    lives: dict[str, set[tuple[str, int]]] = {"/teamA": set(), "/teamB": set(), "/taskupdate": set()}
    try:
        mons = {ns: Monitor(t, ns, max_events=500) for ns in ("/teamA", "/teamB")}
        for ns, seen in lives.items():
            t.subscribe(f"{ns}/robot_state",
                        lambda d, seen=seen: seen.add((json.loads(d)["robot"], json.loads(d)["boot"])))

        def ready():
            return all(r in m.robots and m.robots[r]["step"] >= 1 for m in mons.values() for r in IDS)

        deadline = time.monotonic() + 120
        while not ready():
            assert time.monotonic() < deadline, f"robots not up: {[sorted(m.robots) for m in mons.values()]}"
            assert all(p.poll() is None for p in procs), logs(tmp_path)
            t.spin(timeout=0.2)
        injectors = [inject(env, "a-1", "--namespace", "/teamA"),
                     inject(env, "b-1", "--ros-args", "-r", "__ns:=/teamB")]
        outs = []
        for p in injectors:
            while p.poll() is None:
                t.spin(timeout=0.2)
            outs.append((p.returncode, p.stdout.read(), p.stderr.read()))
        for rc, _, err in outs:
            assert rc == 0, err + logs(tmp_path)
        alloc_a, alloc_b = (json.loads(out.splitlines()[1]) for _, out, _ in outs)
        assert alloc_a["task_id"] == "a-1" and alloc_b["task_id"] == "b-1"
        assert alloc_a["alpha"] == alloc_b["alpha"] == ["robot1", "robot1", "robot2"]
        t.spin(timeout=1.0)
        assert set(mons["/teamA"].allocations) == {"a-1"} and set(mons["/teamB"].allocations) == {"b-1"}
        # each namespace has its own three robot processes (a robot id, one boot), none in the default one
        assert len(lives["/teamA"]) == len(lives["/teamB"]) == 3 and not lives["/teamA"] & lives["/teamB"]
        assert {r for r, _ in lives["/teamA"]} == set(IDS) and lives["/taskupdate"] == set()
        for m in mons.values():
            kinds = {e["kind"] for e in m.all_events}
            assert not kinds & {"robot_restarted", "invalid_message", "error", "caught_up"}, kinds
    finally:
        t.shutdown()
        stop_processes(procs)
