"""The robot node's parameters without ROS: their table, validation with reasons, the config they mean,
live re-tuning of a running RobotNode on the local bus, the robot id from ROS arguments, the launch file's
robot list from the scenario, and the five-robot example scenario."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes import ros_params
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.planner import TablePlanner
from taskupdate_ros.nodes.reliability import ReliabilityConfig
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
FIVE = ROOT / "config" / "five_robots.yaml"


def test_every_cli_tunable_is_a_parameter_and_every_parameter_a_flag():
    from taskupdate_ros.cli import robot_cmd

    p = argparse.ArgumentParser()
    robot_cmd.add_arguments(p)
    flags = {a.dest for a in p._actions} - {"help", "duration", "log_level", "transport", "synthesis_in_thread"}
    assert flags == set(ros_params.SPECS)
    for spec in ros_params.ROBOT_PARAMS:
        assert spec.description and isinstance(spec.default, spec.type), spec.name
        assert ros_params.check_value(spec.name, spec.default) is None, spec.name  # every default is valid
    assert {n for n, s in ros_params.SPECS.items() if s.read_only} == {
        "robot_id", "scenario", "namespace", "keys", "key", "team", "insecure", "wait_at_step", "state_dir",
        "max_clock_offset", "executor", "step_timeout_factor", "nav2_action", "max_queued_per_operator",
        "max_queued", "return_factor"}


def test_return_factor_is_a_parameter_with_its_default_and_bounds():
    from taskupdate_ros.nodes.handback import DEFAULT_RETURN_FACTOR

    spec = ros_params.SPECS["return_factor"]
    assert spec.default == DEFAULT_RETURN_FACTOR == 2.0 and spec.read_only
    assert ros_params.body_options({})["return_factor"] == 2.0
    assert ros_params.body_options({"return_factor": 1.5})["return_factor"] == 1.5
    assert ros_params.check_value("return_factor", 1.0) is None
    assert "return_factor" in (ros_params.check_value("return_factor", 0.5) or "")


def test_cli_values_fill_the_defaults():
    from taskupdate_ros.cli import robot_cmd

    p = argparse.ArgumentParser()
    robot_cmd.add_arguments(p)
    v = robot_cmd.cli_values(p.parse_args([]))
    assert v == ros_params.defaults()
    assert (v["step_period"], v["mode"], v["token_retry"], v["liveness_timeout"], v["namespace"]) == (
        0.2, "token+optimal", -1.0, -1.0, "")
    v = robot_cmd.cli_values(p.parse_args(["--forget-after", "40", "--event-rate", "5", "--wait-at-step", "2"]))
    assert (v["forget_after"], v["event_rate"], v["wait_at_step"]) == (40.0, 5.0, 2)


@pytest.mark.parametrize("name, value, reason", [
    ("step_period", "not_a_number", "step_period must be a number (a double), got 'not_a_number'"),
    ("step_period", 0.0, "step_period must be in [0.001, 60], got 0.0"),
    ("step_period", math.nan, "step_period must be finite, got nan"),
    ("step_period", True, "step_period must be a number (a double), got True"),
    ("mode", "bogus", "mode must be one of token, token+optimal, got 'bogus'"),
    ("liveness_timeout", -0.5, "liveness_timeout must be positive (or -1 for the default), got -0.5"),
    ("liveness_timeout", 0.0, "liveness_timeout must be positive (or -1 for the default), got 0.0"),
    ("startup_grace", -0.5, "startup_grace must not be negative (or -1 for the default), got -0.5"),
    ("wait_at_step", 1.5, "wait_at_step must be an integer, got 1.5"),
    ("wait_at_step", -2, "wait_at_step must be in [-1, 1000000], got -2"),
    ("namespace", "team 2", "namespace must be a ROS 2 namespace (names of letters, digits and _, not starting "
                                     "with a digit, separated by single /), got 'team 2'"),
    ("robot_id", 3, "robot_id must be a string, got 3"),
    ("colour", "red", "unknown parameter 'colour' (have robot_id, scenario, namespace, keys, key, team, state_dir, "
                      "insecure, wait_at_step, "
                      "step_period, mode, liveness_timeout, token_retry, stall_timeout, startup_grace, forget_after, "
                      "event_rate, max_clock_offset, max_queued_per_operator, max_queued, max_automaton_states, "
                      "max_automaton_edges, "
                      "max_joint_states, max_memory_mb, "
                      "time_budget, executor, step_timeout_factor, nav2_action, return_factor)"),
])
def test_bad_values_are_refused_with_the_reason(name, value, reason):
    assert ros_params.check_value(name, value) == reason
    assert ros_params.refusal({name: value}, ros_params.defaults(), starting=True) == reason


def test_nav2_action_takes_the_robot_id_placeholder_the_docs_give():
    # docs/EXECUTION.md: "{robot_id} in it is filled in" (one launch argument for a whole team)
    assert ros_params.check_value("nav2_action", "/team2/{robot_id}/navigate_to_pose") is None
    assert ros_params.check_value("nav2_action", "{robot_id}/navigate_to_pose") is None
    assert "must be a ROS 2 name" in ros_params.check_value("nav2_action", "/team 2/{robot_id}/navigate_to_pose")
    assert "must be a ROS 2 name" in ros_params.check_value("nav2_action", "/{robot}/navigate_to_pose")


@pytest.mark.parametrize("name, value", [("startup_grace", 0.0), ("liveness_timeout", -1.0), ("step_period", 1),
                                         ("namespace", "/team2"), ("namespace", "team2/a"), ("mode", "token+optimal")])
def test_good_values_pass(name, value):
    assert ros_params.check_value(name, value) is None


def test_read_only_parameters_are_refused_once_running():
    cur = {**ros_params.defaults(), "robot_id": "robot1", "scenario": "s.yaml"}
    assert ros_params.refusal({"robot_id": "robot9"}, cur) == (
        "robot_id is read-only: it is fixed when the node starts (restart the node to change it)")
    assert ros_params.refusal({"keys": "/k"}, cur).startswith("keys is read-only")
    assert ros_params.refusal({"robot_id": "robot1"}, cur) is None  # setting the same value changes nothing
    assert ros_params.refusal({"robot_id": "robot9"}, cur, starting=True) is None
    assert ros_params.refusal({"step_period": 1.0, "mode": "token+optimal"}, cur) is None


def test_reliability_config_from_values_with_the_derived_defaults():
    assert ros_params.reliability_config({}) == ReliabilityConfig.from_options(0.2)
    c = ros_params.reliability_config({"step_period": 1.0})  # -1: derived from the new step period
    assert (c.liveness_timeout, c.token_retry, c.stall_timeout, c.startup_grace, c.forget_after) == (
        10.0, 5.0, 20.0, 2.0, 100.0)
    c = ros_params.reliability_config({"liveness_timeout": 4.0, "startup_grace": 0.0, "event_rate": 5.0})
    assert (c.liveness_timeout, c.startup_grace, c.event_rate) == (4.0, 0.0, 5.0)
    opts = ros_params.node_options({"wait_at_step": 1, "stall_timeout": 9.0})
    assert opts == {"liveness_timeout": None, "token_retry": None, "stall_timeout": 9.0, "startup_grace": None,
                    "forget_after": None, "event_rate": 20.0, "wait_at_step": 1, "max_clock_offset": 5.0}
    assert ros_params.node_options({})["wait_at_step"] is None


def test_applied_reports_only_what_changes():
    cur = ros_params.defaults()
    assert ros_params.applied({"mode": "token+optimal"}, cur) == (None, None)  # the default: no change
    config, mode = ros_params.applied({"step_period": 0.5, "mode": "token"}, cur)
    assert mode == "token" and config is not None and config.step_period == 0.5
    assert config.liveness_timeout == 5.0  # the derived default follows


def _node(bus, rid="robot1", **kw):
    return RobotNode(LocalTransport(rid, bus), TablePlanner(rid, {"": 1, "0": 2}, team=[rid]), "/taskupdate", 0.2, **kw)


def test_retune_restarts_the_heartbeat_and_changes_the_periods_and_mode():
    bus = LocalBus()
    node = _node(bus)
    bus.run(duration=2.0)
    assert 9 <= node.step <= 12  # 5 steps a second at 0.2 s
    # an unchanged heartbeat every quiet_beat (a quarter of the 3 s liveness timeout; nodes/heartbeat.py)
    assert node.config.quiet_beat == 0.75 and 2 <= len(bus.messages("/robot_state")) <= 5
    config, mode = ros_params.applied({"step_period": 1.0, "liveness_timeout": 1.5, "mode": "token+optimal"},
                                      ros_params.defaults())
    node.retune(config, mode)
    n, steps = len(bus.messages("/robot_state")), node.step
    bus.run(duration=4.0)
    assert 3 <= node.step - steps <= 5  # 1 a second now
    assert node.config.quiet_beat == 1.0 and 3 <= len(bus.messages("/robot_state")) - n <= 5  # (at least a step)
    assert node.step_period == 1.0 and node.mode == node.runner.mode == "token+optimal"
    assert node.members.config.liveness_timeout == node.tokens.config.liveness_timeout == 1.5
    assert node.order.config is node.config  # the task order's fetch and takeover periods follow too
    # one reference: the duties read their shared context's config, which a retune changes (it went stale before)
    assert node.tokens.ctx is node.order.ctx and node.tokens.ctx.config is node.config
    assert node.events.rate == 20.0
    with pytest.raises(TaskUpdateError, match="unknown allocation mode 'bogus'"):
        node.retune(mode="bogus")


def test_queue_bounds_are_read_only_and_part_of_the_team_digest():
    """max_queued_per_operator / max_queued are applied by the ledger every robot runs on the committed log, so
    a running robot refuses to change them (``ros2 param set``), and robots started with other bounds announce
    another team digest: they are reported (team_mismatch) and do not count each other."""
    from taskupdate_ros.security import Security, generate_team

    cur = ros_params.defaults()
    assert ros_params.refusal({"max_queued_per_operator": 2}, cur).startswith("max_queued_per_operator is read-only")
    assert ros_params.check_value("max_queued", 0) == "max_queued must be in [1, 1000000], got 0"
    team, keys = generate_team(["robot1", "robot2", "robot3"], [])
    bus = LocalBus()

    def node(rid, **kw):
        return RobotNode(LocalTransport(rid, bus), TablePlanner(rid, {"": 1, "0": 2}), "/taskupdate", 0.2,
                         security=Security.in_memory(team, keys, rid), **kw)

    a, b = node("robot1"), node("robot2")
    c = node("robot3", admission=ros_params.AdmissionLimits(per_operator=2))
    assert a.heartbeats.team_digest == b.heartbeats.team_digest == team.digest() != c.heartbeats.team_digest
    assert node("robot3", admission=ros_params.AdmissionLimits()).heartbeats.team_digest == team.digest()
    mon = Monitor(LocalTransport("watch", bus), "/taskupdate")
    bus.run(duration=2.0)
    mismatch = {e["sender"] for e in mon.all_events if e["kind"] == "team_mismatch"}
    assert {"robot1", "robot2"} <= mismatch


def test_a_retuned_liveness_timeout_decides_when_a_peer_is_lost():
    bus = LocalBus()
    a, b = _node(bus, "robot1"), _node(bus, "robot2")
    bus.run(duration=1.0)
    b.t.shutdown()
    a.retune(ros_params.reliability_config({"liveness_timeout": 8.0}))
    bus.run(duration=6.0)
    assert "robot2" in a.live_robots()  # 6 s silent: not lost at 8 s
    a.retune(ros_params.reliability_config({"liveness_timeout": 1.0}))
    bus.run(duration=0.5)
    assert "robot2" not in a.live_robots()


def test_robot_id_from_ros_args(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    robot_id: lifter\n    step_period: 0.5\n")
    g = tmp_path / "q.yaml"
    g.write_text("taskupdate_scout:\n  ros__parameters:\n    robot_id: scout\n")
    assert ros_params.robot_id_from_ros_args(None) is None
    assert ros_params.robot_id_from_ros_args(["x", "-p", "robot_id:=a"]) is None  # not ROS arguments
    assert ros_params.robot_id_from_ros_args(["x", "--ros-args", "-p", "robot_id:=robot1"]) == "robot1"
    rid = ros_params.robot_id_from_ros_args(["x", "--ros-args", "--param", "robot_id:='r2'", "-p", "mode:=token"])
    assert rid == "r2"
    assert ros_params.robot_id_from_ros_args(["x", "--ros-args", "--params-file", str(f)]) == "lifter"
    assert ros_params.robot_id_from_ros_args(["x", "--ros-args", "--params-file", str(g)]) == "scout"
    assert ros_params.robot_id_from_ros_args(["x", "--ros-args", "--params-file", str(f), "-p", "robot_id:=z"]) == "z"
    assert ros_params.robot_id_from_ros_args(["x", "--ros-args", "--params-file", str(tmp_path / "none")]) is None
    assert ros_params.node_name("scout") == "taskupdate_scout" and ros_params.node_name("") == "taskupdate_robot"


def test_the_shipped_params_file_is_valid():
    import yaml

    data = yaml.safe_load((ROOT / "config" / "robot_params.yaml").read_text())
    params = data["/**"]["ros__parameters"]
    assert set(params) <= set(ros_params.SPECS) and ros_params.LIVE and "step_period" in params
    assert ros_params.refusal(params, ros_params.defaults(), starting=True) is None
    for name, value in params.items():
        assert type(value) is ros_params.SPECS[name].type, name  # rclpy refuses an int for a double


def test_launch_robots_from_the_scenario():
    assert ros_params.launch_robots(str(PAPER)) == ["robot1", "robot2", "robot3"]
    assert ros_params.launch_robots(str(FIVE)) == ["scout", "lifter", "courier", "inspector", "picker"]
    assert ros_params.launch_robots(str(FIVE), "picker, scout") == ["picker", "scout"]
    assert ros_params.launch_robots(str(FIVE), " ") == ["scout", "lifter", "courier", "inspector", "picker"]
    with pytest.raises(TaskUpdateError, match=r"robots:=scout,robot1: robot1 not in .*five_robots.yaml \(have scout"):
        ros_params.launch_robots(str(FIVE), "scout,robot1")
    with pytest.raises(TaskUpdateError, match="missing.yaml"):
        ros_params.launch_robots(str(ROOT / "missing.yaml"))


def test_five_robot_scenario_loads_and_plans():
    import contextlib
    import io

    from taskupdate_ros.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["plan", str(FIVE), "--algorithm", "token", "--json"]) == 0
    res = json.loads(out.getvalue())
    assert res["alpha"] == ["inspector", "lifter", "courier", "picker"] and res["unassigned"] == []


def test_budget_parameters_default_to_the_library_budget_and_zero_lifts_a_limit():
    from taskupdate_ros.budget import DEFAULT_BUDGET

    assert ros_params.budget({}) == DEFAULT_BUDGET
    assert ros_params.admission({}) == ros_params.AdmissionLimits()  # the sequencer's default queue bounds
    assert ros_params.admission({"max_queued": 5}).total == 5
    b = ros_params.budget({"max_automaton_states": 50, "time_budget": 0.0})
    assert b.automaton_states == 50 and b.time_s == 0.0 and b.joint_states == DEFAULT_BUDGET.joint_states
    assert ros_params.refusal({"max_joint_states": -1}, ros_params.defaults(), starting=True) is not None
    assert ros_params.refusal({"max_joint_states": 5}, ros_params.defaults()) is None  # live
    assert ros_params.budget_applied({"time_budget": float(DEFAULT_BUDGET.time_s or 0)}, ros_params.defaults()) is None
    assert ros_params.budget_applied({"max_joint_states": 5}, ros_params.defaults()).joint_states == 5
