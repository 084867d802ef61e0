"""The launch file, parameters and shutdown under a real ROS 2 Jazzy, as a user drives them (``ros2 launch``,
``ros2 param set``, Ctrl-C to the terminal's process group); skipped, with the reason, where ROS 2 is not
sourced or the package is not installed (``colcon build`` and ``source install/setup.bash``)."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest


def _ros_missing() -> str | None:
    """Why these tests cannot run here (None: they can).  Checked per test, not at import: a module-level
    skip would escape launch_testing's collection hook, which imports every test module."""
    try:
        import launch_ros  # noqa: F401
        import rclpy  # noqa: F401
        from ament_index_python.packages import get_package_share_directory
    except ImportError as exc:
        return f"{exc.name} not importable: source a ROS 2 Jazzy install to run these"
    if shutil.which("ros2") is None:
        return "no ros2 command on PATH"
    try:
        get_package_share_directory("taskupdate_ros")
    except Exception:  # noqa: BLE001 - PackageNotFoundError, or no ament index at all
        return "taskupdate_ros is not installed in the ament index (colcon build; source install/setup.bash)"
    return None


@pytest.fixture(autouse=True)
def _needs_ros():
    reason = _ros_missing()
    if reason is not None:
        pytest.skip(reason)


pytestmark = pytest.mark.rclpy

ROOT = Path(__file__).resolve().parents[2]
FIVE = ROOT / "config" / "five_robots.yaml"
FIVE_IDS = ["scout", "lifter", "courier", "inspector", "picker"]


def ros2(*args, timeout=30):
    return subprocess.run(["ros2", *args], capture_output=True, text=True, timeout=timeout)


def listed(what, names, proc, timeout=60):
    """``ros2 node|topic list`` once it lists every one of ``names`` (Fast DDS: the CLI can list a team's nodes
    seconds before their topics, and both after the robots already hear each other)."""
    deadline = time.monotonic() + timeout
    while True:
        out = ros2(what, "list").stdout.split()
        if set(names) <= set(out):
            return out
        assert time.monotonic() < deadline and proc.poll() is None, (what, sorted(set(names) - set(out)), out)
        time.sleep(0.5)


def ctrl_c(proc, timeout=30):
    """What Ctrl-C in a terminal does: SIGINT to the whole process group (launch and every node)."""
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=timeout)
    return proc.returncode, out


@pytest.fixture
def team(tmp_path):
    """`ros2 launch taskupdate_ros taskupdate.launch.py` with the five-robot scenario in its own namespace and
    a keystore of its own robots (the session's, in $TASKUPDATE_KEYS, has robot1..robot40 only: no robot of
    this scenario would find its key), and a monitor on it; yields (namespace, monitor, transport, launch)."""
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security.keys import write_keystore
    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    keys = tmp_path / "keys"
    write_keystore(keys, FIVE_IDS)
    ns = f"/tu_launch_{random.randint(0, 10**6)}"
    proc = subprocess.Popen(["ros2", "launch", "taskupdate_ros", "taskupdate.launch.py", f"scenario:={FIVE}",
                             "step_period:=0.1", f"namespace:={ns}", f"keys:={keys}"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    t = RclpyTransport("tu_launch_test_monitor")
    mon = Monitor(t, ns)
    try:
        t.spin(until=lambda: set(FIVE_IDS) <= set(mon.robots), timeout=90)
        assert set(FIVE_IDS) <= set(mon.robots), f"robots seen: {sorted(mon.robots)}"
        yield ns, mon, t, proc
    finally:
        t.shutdown()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


def test_launch_starts_every_robot_of_the_scenario_params_and_clean_ctrl_c(team):
    ns, mon, t, proc = team
    listed("node", [f"{ns}/taskupdate_{rid}" for rid in FIVE_IDS], proc)  # unique names, in the team's namespace
    topics = listed("topic", [f"{ns}/robot_state"], proc)
    assert "/taskupdate/robot_state" not in topics
    node = f"{ns}/taskupdate_scout"
    for name, value, reason in (("robot_id", "robot9", "read-only"), ("mode", "bogus", "mode must be one of"),
                                ("step_period", "not_a_number", ""), ("liveness_timeout", "-0.5", "positive")):
        out = ros2("param", "set", node, name, value)
        assert "Setting parameter failed" in out.stdout + out.stderr and reason in out.stdout + out.stderr, out
    assert ros2("param", "get", node, "robot_id").stdout.strip().endswith("scout")
    out = ros2("param", "set", node, "step_period", "1.0")
    assert "Set parameter successful" in out.stdout, out
    # the monitor was not spun during the ros2 calls above (about 10 s): take in the heartbeats queued meanwhile
    # before counting, else the steps made at the launch's 0.1 s before the set count as made after it
    t.spin(timeout=2.0)
    steps = mon.robots["scout"]["step"]
    t.spin(timeout=3.0)
    assert mon.robots["scout"]["step"] - steps <= 5  # one step a second now (30 at the launch's 0.1 s)
    assert ros2("param", "describe", node, "step_period").stdout.count("heartbeat") == 1
    _, out = ctrl_c(proc)  # (ros2 launch's own exit status after SIGINT is launch's business)
    assert out.count("process has finished cleanly") == len(FIVE_IDS), out
    assert "Traceback" not in out and "exit code" not in out and "context is invalid" not in out, out


def test_robot_node_with_ns_remap_exits_0_on_sigint_and_sigterm():
    """The executable `ros2 run` and launch start (lib/taskupdate_ros/robot_node), signalled directly (a
    signal to `ros2 run` itself would test ros2cli's handling, not the node's)."""
    ns = f"/tu_run_{random.randint(0, 10**6)}"
    exe = Path(ros2("pkg", "prefix", "taskupdate_ros").stdout.strip()) / "lib" / "taskupdate_ros" / "robot_node"
    proc = subprocess.Popen([str(exe), "--ros-args", "-p", "robot_id:=robot1",
                             "-p", f"scenario:={ROOT / 'config' / 'paper_example.yaml'}", "-r", f"__ns:={ns}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while f"{ns}/taskupdate_robot1" not in ros2("node", "list").stdout.split():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)
        os.killpg(proc.pid, signal.SIGTERM)  # both in quick succession
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0 and "Traceback" not in out, out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


def test_two_launched_teams_side_by_side_allocate_on_their_own():
    """Two paper teams (the same robot ids) on one domain, one namespace each; inject_task follows -r __ns."""
    import json

    paper = ROOT / "config" / "paper_example.yaml"
    tag = random.randint(0, 10**6)
    spaces = [f"/tu_team_a_{tag}", f"/tu_team_b_{tag}"]
    launches = [subprocess.Popen(["ros2", "launch", "taskupdate_ros", "paper_example.launch.py", f"namespace:={ns}"],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
                for ns in spaces]
    try:
        cmd = ["ros2", "run", "taskupdate_ros", "inject_task", "--wait", "--json", "--robots", "3", "--timeout", "90",
               "--file", str(paper)]
        injects = [subprocess.Popen([*cmd, "--task-id", f"t{i}", "--ros-args", "-r", f"__ns:={ns}"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                   for i, ns in enumerate(spaces)]
        for i, p in enumerate(injects):
            out, err = p.communicate(timeout=150)
            assert p.returncode == 0, err
            lines = out.strip().splitlines()
            assert lines[0] == f"t{i}" and json.loads(lines[1])["alpha"] == ["robot1", "robot1", "robot2"]
        for p in launches:
            _, out = ctrl_c(p)
            assert out.count("process has finished cleanly") == 3 and "exit code" not in out, out
            assert "robot_restarted" not in out and "without its turn" not in out, out
    finally:
        for p in launches:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)


def test_push_ros_namespace_moves_the_launched_team(tmp_path):
    """A PushRosNamespace around taskupdate.launch.py moves nodes and topics (the robots' topics are relative)."""
    ns = f"tu_push_{random.randint(0, 10**6)}"
    wrapper = tmp_path / "pushed.launch.py"
    wrapper.write_text(f'''
import os
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import GroupAction, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch_ros.actions import PushRosNamespace


def generate_launch_description():
    share = get_package_share_directory("taskupdate_ros")
    path = os.path.join(share, "launch", "paper_example.launch.py")
    inc = IncludeLaunchDescription(PythonLaunchDescriptionSource(path))
    return LaunchDescription([GroupAction([PushRosNamespace("{ns}"), inc])])
''')
    proc = subprocess.Popen(["ros2", "launch", str(wrapper)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        listed("node", [f"/{ns}/taskupdate_robot{i}" for i in (1, 2, 3)], proc)
        topics = listed("topic", [f"/{ns}/robot_state", f"/{ns}/token"], proc)
        assert "/robot_state" not in topics and "/taskupdate/robot_state" not in topics
        _, out = ctrl_c(proc)
        assert out.count("process has finished cleanly") == 3, out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
