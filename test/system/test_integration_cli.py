"""The middleware sub-commands as a user runs them: errors exit 2, watch, and the demo (main job)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.cli_errors import error_lines
from helpers.dds_domain import pick_domain

from taskupdate_ros.cli.demo_cmd import robot_env, start_robots, stop_processes

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"


def cli(*args, env=None, timeout=60):
    return subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", *args], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def env(tmp_path):
    e = robot_env(pick_domain())
    e["CYCLONEDDS_URI"] = (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()
    return e


def test_robot_errors_exit_2(env, tmp_path):
    out = cli("robot", "--scenario", str(tmp_path / "missing.yaml"), "--robot-id", "robot1", env=env)
    assert out.returncode == 2 and "cannot read" in out.stderr
    out = cli("robot", "--scenario", str(PAPER), "--robot-id", "robot9", env=env)
    assert out.returncode == 2 and "robot9" in out.stderr
    out = cli("robot", "--transport", "dds", env=env)
    assert out.returncode == 2 and "--scenario and --robot-id" in out.stderr
    out = cli("inject", "--file", str(tmp_path / "none.yaml"), env=env)
    assert out.returncode == 2 and "cannot read" in out.stderr


def test_inject_file_forms(env, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("subtasks: ['F(room1 & scan', 'GF room2']\n")
    out = cli("inject", "--file", str(bad), "--transport", "local", env=env)
    assert out.returncode == 2 and "sub-task 0" in out.stderr and "LTL syntax error" in out.stderr


@pytest.mark.dds
def test_watch_once_shows_the_robots(env, tmp_path):
    procs = start_robots(str(PAPER), ["robot1", "robot2"], env, tmp_path, 0.1, "token")
    try:
        out = cli("watch", "--once", "--robots", "2", "--duration", "30", "--transport", "dds", env=env)
        assert out.returncode == 0, out.stderr
        assert "robot1" in out.stdout and "robot2" in out.stdout and "last allocation: -" in out.stdout
        out = cli("watch", "--once", "--json", "--robots", "2", "--duration", "30", "--transport", "dds", env=env)
        state = json.loads(out.stdout)
        assert set(state["robots"]) == {"robot1", "robot2"}
    finally:
        stop_processes(procs)


@pytest.mark.dds
@pytest.mark.slow
def test_demo_paper_example_exits_0(env, tmp_path):
    env["TMPDIR"] = str(tmp_path)  # the demo's temporary log directory goes here
    out = cli("demo", str(PAPER), "--quiet", "--timeout", "120", env=env, timeout=150)
    assert out.returncode == 0, out.stdout + out.stderr
    assert not list(tmp_path.glob("taskupdate-demo-*"))  # removed after a demo that succeeded
    assert "alpha=['robot1', 'robot1', 'robot2']" in out.stdout
    assert "every robot completed the prefix of its new behaviour" in out.stdout


@pytest.mark.dds
@pytest.mark.slow
def test_demo_with_a_keys_init_keystore_exits_0(env, tmp_path):
    """`taskupdate keys init` then `taskupdate demo --keys DIR`: the demo injects as the keystore's operator
    (it failed: "private key file DIR/demo.key: cannot be read")."""
    keys = tmp_path / "keys"
    out = cli("keys", "init", str(PAPER), "--out", str(keys), env=env)
    assert out.returncode == 0, out.stderr
    env.pop("TASKUPDATE_KEYS", None)
    env["TMPDIR"] = str(tmp_path)
    out = cli("demo", str(PAPER), "--keys", str(keys), "--quiet", "--timeout", "120", env=env, timeout=150)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "alpha=['robot1', 'robot1', 'robot2']" in out.stdout
    # with the dashboard (which signs as operator) the demo needs its own key: one line saying how
    out = cli("demo", str(PAPER), "--keys", str(keys), "--dashboard", "--quiet", env=env, timeout=60)
    assert out.returncode == 2 and len(error_lines(out.stderr)) == 1, out.stderr
    assert "--operator demo --operator operator" in out.stderr


@pytest.mark.dds
def test_inject_reports_a_task_every_robot_rejects(env, tmp_path):
    procs = start_robots(str(PAPER), ["robot1", "robot2"], env, tmp_path, 0.1, "token")
    try:
        out = cli("inject", "F(room9 & scan)", "--robots", "2", "--wait", "--timeout", "30", "--transport", "dds",
                  env=env)
        assert out.returncode == 2, out.stderr
        assert "every robot rejected" in out.stderr and "room9" in out.stderr
    finally:
        stop_processes(procs)
