"""Parameters once: every robot parameter's spec (nodes/ros_params.py) drives its `taskupdate robot` flag, the
refusal a ``ros2 param set`` or a ``-p`` override gets (ros_params.refusal: what the rclpy transport's on-set
callback answers, through LiveParams.refusal) and `taskupdate team`'s flag.  For every spec and each boundary
value (both ends of the range, the value just outside each, the -1 sentinel and 0, each choice and a wrong
one, a value of the wrong type, NaN and infinity) the flag and the parameter accept the same values and refuse
the same ones with the same message."""

from __future__ import annotations

import argparse
import math

import pytest

from taskupdate_ros.cli import robot_cmd, team_cmd
from taskupdate_ros.nodes import ros_params
from taskupdate_ros.nodes.ros_params import DEFAULT, ROBOT_PARAMS, ParamSpec

# the parameters with no flag of their own on `taskupdate robot` (the flags of scenario, robot_id, namespace,
# keys, key, team, insecure are the required and the shared middleware / security flags)
SHARED_FLAGS = {"robot_id", "scenario", "namespace", "keys", "key", "team", "insecure"}
FLAGGED = [s for s in ROBOT_PARAMS if s.name not in SHARED_FLAGS]


def boundary_values(spec: ParamSpec) -> list[object]:
    """Values at and just past every edge of what ``spec`` accepts, and values of the wrong type."""
    out: list[object] = [spec.default, "not_a_value"]
    if spec.choices:
        out += [*spec.choices, "bogus", spec.choices[0].upper()]
    if spec.low is not None and spec.high is not None:
        if spec.type is int:
            out += [int(spec.low), int(spec.high), int(spec.low) - 1, int(spec.high) + 1]
        else:
            lo, hi = float(spec.low), float(spec.high)
            out += [lo, hi, math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf), math.nan, math.inf]
    if spec.default_sentinel:
        out += [DEFAULT, 0.0, -0.5, math.nextafter(0.0, 1.0), -1.5]
    if spec.ros_name:
        out += ["/robot1/navigate_to_pose", "robot1/navigate_to_pose", "bad name", "//x", "/1abc"]
    if spec.path:
        out += ["/tmp/taskupdate-state", "state\ndir", "a\x7fb"]
    if spec.type is int:
        out += [1.5]  # an int parameter's flag refuses "1.5" as the parameter refuses 1.5 (here: as the text)
    return out


def as_text(value: object) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def parser_of(add_arguments) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(exit_on_error=False)
    add_arguments(p)
    return p


ROBOT = parser_of(robot_cmd.add_arguments)
TEAM = parser_of(team_cmd.add_arguments)


def flag_verdict(parser: argparse.ArgumentParser, spec: ParamSpec, text: str, *extra: str) -> tuple[object, str | None]:
    """(the value the flag gives, None) or (None, the message after argparse's "argument --flag: ").
    ``--flag=TEXT``: argparse reads ``--flag -5e-324`` as a missing value (only ``-1``, ``-0.5`` look negative)."""
    try:
        args = parser.parse_args([*extra, f"{spec.flag}={text}"])
    except argparse.ArgumentError as exc:
        prefix = f"argument {spec.flag}: "
        assert str(exc).startswith(prefix), str(exc)
        return None, str(exc)[len(prefix):]
    return getattr(args, spec.name), None


def param_verdict(spec: ParamSpec, value: object) -> str | None:
    """What ``ros2 param set`` / a ``-p`` override of ``value`` gets (None: accepted): the start-up check and the
    running node's on-set callback (LiveParams.refusal, which the rclpy transport calls)."""
    start = ros_params.refusal({spec.name: value}, ros_params.defaults(), starting=True)
    running = ros_params.LiveParams(ros_params.defaults()).refusal({spec.name: value})
    if spec.live:
        assert running == start, (spec.name, value)
    return start


def ros_value(spec: ParamSpec, text: str) -> object:
    """The value a ``ros2 param set`` of ``text`` sends: of the parameter's type where the text is one."""
    for convert in ((int,) if spec.type is int else (float,) if spec.type is float else ()):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


@pytest.mark.parametrize("spec", FLAGGED, ids=[s.name for s in FLAGGED])
def test_flag_and_parameter_accept_and_refuse_the_same_values_in_the_same_words(spec):
    refused = accepted = 0
    for value in boundary_values(spec):
        text = as_text(value)
        got, message = flag_verdict(ROBOT, spec, text)
        reason = param_verdict(spec, ros_value(spec, text))
        assert message == reason, (spec.name, text)
        if reason is None:
            assert got == ros_value(spec, text) and type(got) is spec.type, (spec.name, text, got)
            accepted += 1
        else:
            refused += 1
    assert accepted >= 1 and refused >= 2, spec.name  # every spec has both sides of an edge


@pytest.mark.parametrize("spec", [s for s in FLAGGED if s.name in robot_cmd.TUNING_FLAGS
                                  or s.name in ros_params.BUDGET_PARAMS], ids=lambda s: s.name)
def test_team_refuses_what_robot_refuses(spec):
    for value in boundary_values(spec):
        text = as_text(value)
        assert flag_verdict(TEAM, spec, text, "s.yaml", "--robots", "robot1") == flag_verdict(ROBOT, spec, text), (
            spec.name, text)


def test_every_flag_of_the_table_is_generated_from_it():
    """No hand-written copy: each flagged parameter's flag is typed by its own spec and described by it."""
    actions = {a.dest: a for a in ROBOT._actions}
    for spec in FLAGGED:
        a = actions[spec.name]
        assert a.option_strings == [spec.flag] and a.default is None, spec.name
        assert spec.description.split(";")[0].replace("%", "%%") in a.help, spec.name
    assert (set(robot_cmd.TUNING_FLAGS) | set(robot_cmd.STATE_FLAGS) | set(robot_cmd.EXECUTOR_FLAGS)
            | set(ros_params.BUDGET_PARAMS)
            == {s.name for s in FLAGGED})


def test_the_namespace_flag_and_parameter_say_the_same():
    spec = ros_params.SPECS["namespace"]
    for text in ("/team2", "team 2", "//x", "1abc", "a" * 201):
        got, message = flag_verdict(ROBOT, spec, text)
        assert message == param_verdict(spec, text), text


def test_the_issue_example_one_message():
    """`--step-period 100` and `--step-period 0` (and `ros2 param set ... step_period 0.0`) say the same thing."""
    spec = ros_params.SPECS["step_period"]
    message = "step_period must be in [0.001, 60], got 0.0"
    assert flag_verdict(ROBOT, spec, "0")[1] == message == param_verdict(spec, 0.0)
    assert flag_verdict(ROBOT, spec, "100")[1] == "step_period must be in [0.001, 60], got 100.0"
