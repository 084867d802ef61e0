"""`taskupdate demo --executor topic` as a user runs it: robot processes over DDS with `taskupdate simulate`
playing their bodies (signed as <robot_id>.body), the paper's allocation and every prefix complete."""

import subprocess
import sys
from pathlib import Path

import pytest
from dds_domain import pick_domain

from taskupdate_ros.cli.demo_cmd import robot_env

ROOT = Path(__file__).resolve().parents[1]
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
