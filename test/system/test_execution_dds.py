"""`taskupdate demo --executor topic` as a user runs it: robot processes over DDS with `taskupdate simulate`
playing their bodies (signed as <robot_id>.body), the paper's allocation and every prefix complete."""

import contextlib
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers.dds_domain import pick_domain

from taskupdate_ros.cli.demo_cmd import robot_env

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"


@pytest.mark.dds
@pytest.mark.slow
def test_demo_executor_topic_reaches_the_paper_allocation(tmp_path):
    env = robot_env(pick_domain())
    env["CYCLONEDDS_URI"] = (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()
    logs = tmp_path / "logs"
    out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "demo", str(PAPER), "--executor", "topic",
                          "--quiet", "--timeout", "150", "--log-dir", str(logs)], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "alpha=['robot1', 'robot1', 'robot2']" in out.stdout
    assert "every robot completed the prefix of its new behaviour" in out.stdout
    sim_log = (logs / "simulate.log").read_text()
    assert "bodies of robot1, robot2, robot3" in sim_log and "dropped" not in sim_log
    for rid in ("robot1", "robot2", "robot3"):
        text = (logs / f"{rid}.log").read_text()
        assert "executor topic" in text and "auth_failed" not in text and "invalid_message" not in text


@pytest.mark.dds
def test_the_example_client_of_docs_drives_a_robot(tmp_path):
    """docs/examples/body_client.py (the documented example, signed as robot1.body) answers robot1's steps."""
    import json

    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.security.keys import write_keystore

    env = robot_env(pick_domain())
    env["CYCLONEDDS_URI"] = (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()
    keys = tmp_path / "keys"
    write_keystore(keys, ["robot1"], ["operator"], ["robot1.body"])
    env["TASKUPDATE_KEYS"] = str(keys)
    procs = start_robots(str(PAPER), ["robot1"], env, tmp_path, 0.1, extra=["--executor", "topic"])
    procs.append(subprocess.Popen([sys.executable, str(ROOT / "docs" / "examples" / "body_client.py"), "robot1",
                                   str(keys)], env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
    try:
        import time

        deadline, step = time.monotonic() + 30, 0
        while time.monotonic() < deadline and step < 3:
            out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "watch", "--once", "--json",
                                  "--robots", "1", "--duration", "20", "--transport", "dds"], env=env, cwd=ROOT,
                                 capture_output=True, text=True, timeout=60)
            assert out.returncode == 0, out.stderr
            step = json.loads(out.stdout)["robots"]["robot1"]["step"]
        assert step >= 3, (tmp_path / "robot1.log").read_text()[-2000:]
    finally:
        stop_processes(procs)


@pytest.mark.dds
@pytest.mark.slow
def test_a_move_failed_by_the_simulator_over_dds_makes_the_robot_replan(tmp_path):
    """Robot processes with --executor topic, `taskupdate simulate --fail-move robot1:2` over DDS: the paper's
    allocation, robot1 reports step_failed and replanned from where it is, and still satisfies [0, 1]."""
    import time

    with _topic_team(tmp_path, ["--executor", "topic"], ["--fail-move", "robot1:2"]) as (t, mon, inj, procs):
        ids = ["robot1", "robot2", "robot3"]
        tid, _ = inj.publish(["(!drop_off U (room2 & pick_up)) & (!drop_off U (room3 & drop_off))",
                              "F(room3 & pull_lever)", "GF(room1 & scan & use_camera)"], task_id="dds-fail")
        deadline = time.monotonic() + 120
        while not mon.all_switched_and_complete(tid, ids):
            assert time.monotonic() < deadline, [(e["sender"], e["kind"]) for e in mon.all_events][-30:]
            t.spin(timeout=0.2)
        assert mon.allocations[tid]["alpha"] == ["robot1", "robot1", "robot2"]
        failed = [e for e in mon.all_events if e["kind"] == "step_failed"]
        replanned = [e for e in mon.all_events if e["kind"] == "replanned"]
        assert [e["sender"] for e in failed] == ["robot1"] and "simulated failure" in failed[0]["message"]
        assert [e["sender"] for e in replanned] == ["robot1"]
        assert replanned[0]["details"]["region"] == failed[0]["details"]["origin"]
        assert mon.robots["robot1"]["satisfied"] == [0, 1]


@pytest.mark.dds
@pytest.mark.slow
def test_a_robot_blocked_over_dds_hands_its_sub_task_back_and_the_team_reallocates_it_once(tmp_path):
    """Robot processes (executor topic, return_factor 1.1) and `taskupdate simulate --block-move robot1:2:60` over
    DDS: robot1's first move after the allocation makes no progress, its step times out, the re-plan around that
    move costs over 1.1 times the rest: it hands sub-task 0 back (subtask_return -> the committed log), and the team
    re-allocates it once, to robot3, without robot1."""
    import time

    robots = ["--executor", "topic", "--step-timeout-factor", "2", "--return-factor", "1.1"]
    with _topic_team(tmp_path, robots, ["--block-move", "robot1:2:60"]) as (t, mon, inj, procs):
        ids = ["robot1", "robot2", "robot3"]
        tid, _ = inj.publish(["(!drop_off U (room2 & pick_up)) & (!drop_off U (room3 & drop_off))",
                              "F(room3 & pull_lever)", "GF(room1 & scan & use_camera)"], task_id="dds-block")
        back = f"{tid}/back-robot1-0"
        deadline = time.monotonic() + 150
        while not (mon.all_switched_and_complete(back, ["robot3"])
                   and all(back in (mon.robots[r].get("allocated") or []) for r in ids)):
            assert time.monotonic() < deadline, [(e["sender"], e["kind"]) for e in mon.all_events][-30:]
            t.spin(timeout=0.2)
        t.spin(timeout=1.0)  # (the last robots' events)

        def events(kind):
            return [e for e in mon.all_events if e["kind"] == kind]

        assert mon.allocations[tid]["alpha"] == ["robot1", "robot1", "robot2"]
        assert mon.allocations[back]["alpha"] == ["robot3"]
        returned = events("subtask_returned")
        assert [e["sender"] for e in returned] == ["robot1"] and returned[0]["details"]["subtasks"] == [0]
        assert "timeout" in returned[0]["details"]["reason"]
        assert len([e for e in events("allocation_committed") if e["task_id"] == back]) == 1
        assert sorted(e["sender"] for e in events("return_committed")) == ids
        assert [e["sender"] for e in events("return_declined")] == ["robot1"]
        assert mon.robots["robot1"]["assigned"] == [1]  # it dropped sub-task 0 from its behaviour
        assert not events("error") and not events("return_refused")


@contextlib.contextmanager
def _topic_team(tmp_path: Path, robot_extra: list[str],
                sim_extra: list[str]) -> Iterator[tuple[Any, Any, Any, list[Any]]]:
    """The paper's three robot processes with ``robot_extra`` (the topic executor), ``taskupdate simulate`` with
    ``sim_extra`` as their bodies, and this process's monitor and operator, once every robot executed a step and the
    team's log has a leader: yields (transport, monitor, injector, processes)."""
    import time

    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore
    from taskupdate_ros.transport.dds import DdsTransport

    domain = pick_domain()
    env = robot_env(domain)
    env["CYCLONEDDS_URI"] = (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()
    keys = tmp_path / "keys"
    ids = ["robot1", "robot2", "robot3"]
    write_keystore(keys, ids, ["operator"], [f"{r}.body" for r in ids])
    env["TASKUPDATE_KEYS"] = str(keys)
    procs = start_robots(str(PAPER), ids, env, tmp_path, 0.2, wait_at_step=1, extra=robot_extra)
    sim_log = open(tmp_path / "simulate.log", "w")  # noqa: SIM115
    procs.append(subprocess.Popen([sys.executable, "-m", "taskupdate_ros.cli.main", "simulate", str(PAPER),
                                   "--transport", "dds", "--speed", "4", *sim_extra], env=env,
                                  cwd=ROOT, stdout=sim_log, stderr=subprocess.STDOUT))
    t = DdsTransport("test_monitor", domain_id=domain)
    try:
        sec = load_security(member="operator", keys_dir=str(keys))
        mon = Monitor(t, security=sec)
        inj = Injector(t, sender="operator", security=sec)
        deadline = time.monotonic() + 90
        while not (all(r in mon.robots and mon.robots[r]["step"] >= 1 for r in ids) and inj.sequencer):
            assert time.monotonic() < deadline and all(p.poll() is None for p in procs), sorted(mon.robots)
            t.spin(timeout=0.2)
        yield t, mon, inj, procs
    finally:
        t.shutdown()
        stop_processes(procs)
        sim_log.close()
