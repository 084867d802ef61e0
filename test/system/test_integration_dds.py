"""Robot processes over Cyclone DDS on loopback: the paper's example, 10 robots, and a plain-DDS reader.

Every test uses its own random ROS_DOMAIN_ID (``$ROS_DOMAIN_ID`` when set: dds_domain.py) and the shipped
loopback Cyclone configuration, and kills its child processes in ``finally``.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from helpers.dds_domain import use_dds_domain

pytest.importorskip("cyclonedds")

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from helpers.plain_dds import Str as String_  # noqa: E402 (std_msgs/String written out once)

from taskupdate_ros.allocation import token_allocate  # noqa: E402
from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes  # noqa: E402
from taskupdate_ros.model import load_scenario  # noqa: E402
from taskupdate_ros.synthesis import synthesize_robot  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"




@pytest.fixture
def dds_env(monkeypatch, tmp_path):
    env = use_dds_domain(monkeypatch)
    return env, int(env["ROS_DOMAIN_ID"])


def inject_cli(env, *args, timeout=90):
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "inject", "--transport", "dds", *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def library_token(scenario):
    """The allocation library's token result on the same snapshot (after new_task.after_steps), in node order."""
    tables = [synthesize_robot(scenario, r)[0] for r in sorted(scenario.robot_ids)]
    return token_allocate(tables)


def wait_ready(mon, transport, ids, step, procs, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        transport.spin(timeout=0.2)
        if all(r in mon.robots and mon.robots[r]["step"] >= step for r in ids):
            return
        dead = [p.args for p in procs if p.poll() is not None]
        assert not dead, f"robot process exited: {dead}"
    raise AssertionError(f"robots not up: {sorted(mon.robots)}")


def logs(tmp_path):
    return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(tmp_path.glob("*.log")))


def run_scenario(scenario_path, env, tmp_path, step_period, expect_alpha=None, inject_extra=()):
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    sc = load_scenario(scenario_path)
    ids = sc.robot_ids
    ref = library_token(sc)
    if expect_alpha is not None:
        assert ref.alpha == expect_alpha
    procs = start_robots(str(scenario_path), ids, env, tmp_path, step_period, "token",
                         wait_at_step=sc.new_task.after_steps)
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t)
        wait_ready(mon, t, ids, sc.new_task.after_steps, procs)
        # mid-execution: every robot has executed after_steps steps of its current behaviour
        out = inject_cli(env, "--file", str(scenario_path), "--task-id", "it-1", "--wait", "--json",
                         "--timeout", "120", *inject_extra, timeout=150)
        assert out.returncode == 0, out.stderr + logs(tmp_path)
        lines = out.stdout.strip().splitlines()
        assert lines[0] == "it-1"
        alloc = json.loads(lines[1])
        assert alloc["alpha"] == ref.alpha, logs(tmp_path)
        assert alloc["assignments"] == ref.assignments
        assert alloc["total_cost"] == pytest.approx(ref.total_cost)
        # the latency goals (2 s / 10 s) are measured by bench/allocation_latency.py; on a shared, loaded
        # machine a test only bounds it loosely
        assert alloc["algorithm"] == "token" and 0 <= alloc["time_from_injection"] < 90
        # every robot switches to its new behaviour and executes it: robot_state shows the assigned
        # sub-tasks satisfied (checked by LTL semantics on the executed word) once the prefix is complete
        deadline = time.monotonic() + 90
        while not mon.all_switched_and_complete("it-1", ids):
            assert time.monotonic() < deadline, json.dumps(mon.robots)[:3000] + logs(tmp_path)
            t.spin(timeout=0.2)
        for r in ids:
            assert mon.robots[r]["satisfied"] == ref.assignments[r]
            assert mon.robots[r]["prefix_complete"] and mon.robots[r]["status"] == "cycling"
        assert len([a for a in mon.allocations]) == 1
        return alloc, mon
    finally:
        t.shutdown()
        stop_processes(procs)


def test_paper_example_three_robot_processes(dds_env, tmp_path):
    env, _ = dds_env
    alloc, mon = run_scenario(PAPER, env, tmp_path, 0.2, expect_alpha=["robot1", "robot1", "robot2"])
    assert alloc["assignments"] == {"robot1": [0, 1], "robot2": [2], "robot3": []}
    kinds = {e["kind"] for e in mon.all_events}
    assert {"task_received", "tables_ready", "token_passed", "allocation_published", "behaviour_switched",
            "prefix_complete"} <= kinds


def test_ten_robot_processes_generated_scenario(dds_env, tmp_path):
    from taskupdate_ros.experiments.generator import generate_scenario

    env, _ = dds_env
    path = tmp_path / "gen10.yaml"
    path.write_text(yaml.safe_dump(generate_scenario(2, 10, 5)))
    alloc, _ = run_scenario(path, env, tmp_path, 0.1)
    assert len(alloc["alpha"]) == 5 and len(alloc["assignments"]) == 10


def test_plain_cyclonedds_reader_receives_allocation(dds_env, tmp_path):
    """What `ros2 topic echo /taskupdate/allocation` sees: std_msgs/String on rt/taskupdate/allocation."""
    env, domain = dds_env
    sc = load_scenario(PAPER)
    procs = start_robots(str(PAPER), sc.robot_ids, env, tmp_path, 0.2, "token", wait_at_step=1)
    dp = DomainParticipant(domain)
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.TransientLocal,
              Policy.History.KeepLast(10))
    reader = DataReader(dp, Topic(dp, "rt/taskupdate/allocation", String_), qos=qos)
    states = DataReader(dp, Topic(dp, "rt/taskupdate/robot_state", String_),
                        qos=Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(50)))
    try:
        seen = set()
        deadline = time.monotonic() + 60
        while len(seen) < 3:
            assert time.monotonic() < deadline, logs(tmp_path)
            seen |= {json.loads(s.data)["robot"] for s in states.take(N=100)}
            time.sleep(0.1)
        out = inject_cli(env, *sc.new_task.subtasks, "--task-id", "interop-1", "--robots", "3")
        assert out.returncode == 0 and out.stdout.strip() == "interop-1", out.stderr
        got = []
        deadline = time.monotonic() + 60
        while not got:
            assert time.monotonic() < deadline, logs(tmp_path)
            got = [s.data for s in reader.take(N=10)]
            time.sleep(0.1)
        assert len(got) == 1 and "\n" not in got[0]  # one compact JSON object per message
        msg = json.loads(got[0])
        assert msg["type"] == "allocation" and msg["task_id"] == "interop-1"
        assert msg["alpha"] == ["robot1", "robot1", "robot2"] and msg["schema_version"] == 2
        # a late joiner (transient local, like `ros2 topic echo --qos-durability transient_local`) catches up
        dp2 = DomainParticipant(domain)
        late = DataReader(dp2, Topic(dp2, "rt/taskupdate/allocation", String_), qos=qos)
        deadline = time.monotonic() + 10
        replay = []
        while not replay and time.monotonic() < deadline:
            replay = [s.data for s in late.take(N=10)]
            time.sleep(0.1)
        assert replay == got
    finally:
        stop_processes(procs)


def test_inject_cli_rejects_bad_syntax_before_publishing(dds_env):
    env, _ = dds_env
    out = inject_cli(env, "F (room1 &", timeout=30)
    assert out.returncode == 2 and "LTL syntax error" in out.stderr and out.stdout == ""
    out = inject_cli(env, timeout=30)
    assert out.returncode == 2 and "at least one" in out.stderr
    assert os.environ["ROS_DOMAIN_ID"] == env["ROS_DOMAIN_ID"]


def test_robot_killed_during_allocation_survivors_finish(dds_env, tmp_path):
    """SIGKILL robot2 as the task is injected: robot1 re-routes the token once robot2's heartbeats stop."""
    import signal

    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    env, _ = dds_env
    sc = load_scenario(PAPER)
    procs = start_robots(str(PAPER), sc.robot_ids, env, tmp_path, 0.2, "token", wait_at_step=1,
                         extra=["--liveness-timeout", "2"])
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t)
        wait_ready(mon, t, sc.robot_ids, 1, procs)
        procs[1].send_signal(signal.SIGKILL)
        procs[1].wait()
        out = inject_cli(env, *sc.new_task.subtasks, "--task-id", "kill-1", "--wait", "--json", "--timeout", "60")
        assert out.returncode == 0, out.stderr + logs(tmp_path)
        alloc = json.loads(out.stdout.splitlines()[1])
        assert "robot2" not in alloc["assignments"] and alloc["alpha"][:2] == ["robot1", "robot1"]
        deadline = time.monotonic() + 10
        while len(mon.allocations) < 1 and time.monotonic() < deadline:
            t.spin(timeout=0.2)
        t.spin(timeout=1.0)
        assert list(mon.allocations) == ["kill-1"]
    finally:
        t.shutdown()
        stop_processes(procs)
