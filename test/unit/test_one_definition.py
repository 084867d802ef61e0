"""Facts defined once: the allocation modes (taskupdate_ros/modes.py) are what every command, the robot
parameter, the node and the dashboard accept; ROS_DOMAIN_ID has one parser (taskupdate_ros/domain.py) that
the CLI check, `demo` and the dds transport share, so `taskupdate team` refuses what `taskupdate robot` does."""

from __future__ import annotations

import argparse
import json

import pytest

from taskupdate_ros import domain, modes, validation
from taskupdate_ros.errors import TaskUpdateError


def _choices(module: str) -> tuple[str, ...] | None:
    import importlib

    p = argparse.ArgumentParser()
    importlib.import_module(f"taskupdate_ros.cli.{module}").add_arguments(p)
    (mode,) = [a for a in p._actions if a.dest == "mode"]
    return tuple(mode.choices) if mode.choices else None


def test_every_mode_flag_parameter_node_and_dashboard_take_the_same_modes():
    from taskupdate_ros.dashboard import state
    from taskupdate_ros.nodes import robot, ros_params

    assert modes.MODES == ("token", "token+optimal") and modes.DEFAULT_MODE == "token+optimal"
    assert _choices("inject_cmd") == modes.MODES
    assert ros_params.SPECS["mode"].choices == modes.MODES and ros_params.SPECS["mode"].default == modes.DEFAULT_MODE
    # robot, team and demo (which passes it on to its robots): the flag is the parameter's (its check lists them)
    for module in ("robot_cmd", "team_cmd", "demo_cmd"):
        p = argparse.ArgumentParser(exit_on_error=False)
        __import__(f"taskupdate_ros.cli.{module}", fromlist=["x"]).add_arguments(p)
        extra = {"team_cmd": ["s.yaml", "--robots", "r"], "demo_cmd": ["s.yaml"]}.get(module, [])
        for m in modes.MODES:
            assert p.parse_args([*extra, "--mode", m]).mode == m
        with pytest.raises(argparse.ArgumentError, match="mode must be one of token, token"):
            p.parse_args([*extra, "--mode", "optimal"])
    assert robot.MODES is modes.MODES and state.MODES is modes.MODES


def test_the_mode_enum_is_its_value_on_the_wire_and_in_text():
    m = modes.AllocationMode.TOKEN_OPTIMAL
    assert m == "token+optimal" and str(m) == "token+optimal" and f"{m}" == "token+optimal"
    assert json.dumps({"mode": m}) == '{"mode": "token+optimal"}'
    assert modes.AllocationMode("token") is modes.AllocationMode.TOKEN


@pytest.mark.parametrize("raw, problem", [("999", "ROS_DOMAIN_ID=999 is outside 0..232"), ("-1", "outside"),
                                          ("abc", "not an integer"), ("", "set but empty"), (" ", "set but empty")])
def test_one_domain_parser_for_the_cli_and_the_dds_transport(monkeypatch, raw, problem):
    pytest.importorskip("cyclonedds")
    from taskupdate_ros.transport import dds

    assert validation.domain_id_from_env is domain.domain_id_from_env
    with pytest.raises(TaskUpdateError, match=problem):
        domain.domain_id_from_env({"ROS_DOMAIN_ID": raw})
    monkeypatch.setenv("ROS_DOMAIN_ID", raw)
    with pytest.raises(TaskUpdateError, match=problem):
        dds.domain_id_from_env()  # the transport refuses what the CLI refuses (it took "" for 0 before)


def test_a_good_domain_and_none():
    assert domain.domain_id_from_env({"ROS_DOMAIN_ID": " 232 "}) == 232
    assert domain.domain_id_from_env({}) is None


def test_team_is_a_middleware_command_checked_before_it_starts():
    from taskupdate_ros.cli import main

    assert {"robot", "team", "inject", "watch", "dashboard", "demo"} <= set(main.MIDDLEWARE_COMMANDS)
