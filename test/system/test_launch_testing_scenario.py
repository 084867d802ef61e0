"""launch_testing: taskupdate.launch.py starts every robot of the five-robot scenario, `ros2 param set` refuses
and applies, and when launch_testing shuts the launch down every node exits 0.  Runs under a sourced ROS 2
Jazzy with the package installed (``colcon test``); skipped elsewhere (without launch_testing at import,
without the installed package by every test case)."""

import os
import random
import subprocess
import unittest
from pathlib import Path

import pytest

pytest.importorskip("launch_testing", reason="launch_testing not importable: source ROS 2 Jazzy")

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

import launch  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIVE = ROOT / "config" / "five_robots.yaml"
IDS = ["scout", "lifter", "courier", "inspector", "picker"]
NS = f"/tu_lt_{random.randint(0, 10**6)}"


def _share():
    try:
        from ament_index_python.packages import get_package_share_directory

        return get_package_share_directory("taskupdate_ros")
    except Exception:  # noqa: BLE001 - not installed: the test cases skip
        return None


@pytest.mark.launch_test
def generate_test_description():
    share = _share()
    if share is None:
        return launch.LaunchDescription([launch_testing.actions.ReadyToTest()]), {"installed": False}
    robots = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, "launch", "taskupdate.launch.py")),
        launch_arguments={"scenario": str(FIVE), "step_period": "0.1", "namespace": NS}.items())
    return launch.LaunchDescription([robots, launch_testing.actions.ReadyToTest()]), {"installed": True}


class TestTeam(unittest.TestCase):
    def test_every_robot_of_the_scenario_comes_up(self, proc_output, installed):
        if not installed:
            self.skipTest("taskupdate_ros is not installed (colcon build; source install/setup.bash)")
        for rid in IDS:
            proc_output.assertWaitFor(f"robot {rid} up", timeout=90)

    def test_parameters_refused_with_a_reason_and_applied(self, proc_output, installed):
        if not installed:
            self.skipTest("taskupdate_ros is not installed")
        proc_output.assertWaitFor("robot lifter up", timeout=90)
        node = f"{NS}/taskupdate_lifter"

        def param_set(name, value):
            out = subprocess.run(["ros2", "param", "set", node, name, value], capture_output=True, text=True,
                                 timeout=30)
            return out.stdout + out.stderr

        self.assertIn("mode must be one of token, token+optimal, got 'bogus'", param_set("mode", "bogus"))
        self.assertIn("read-only", param_set("robot_id", "robot9"))
        # out of range: the on-set callback's words, those of `taskupdate robot --step-period 100`
        # (test/unit/test_params_once.py), not rclpy's own range message
        self.assertIn("step_period must be in [0.001, 60], got 100.0", param_set("step_period", "100.0"))
        self.assertIn("Set parameter successful", param_set("step_period", "0.5"))
        proc_output.assertWaitFor("parameters set: step_period=0.5", timeout=10)
        self.assertIn("Set parameter successful", param_set("max_queued", "64"))  # live, as are the budgets
        self.assertIn("Set parameter successful", param_set("time_budget", "60.0"))


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_every_node_exits_0(self, proc_info, installed):
        if not installed:
            self.skipTest("taskupdate_ros is not installed")
        launch_testing.asserts.assertExitCodes(proc_info)
