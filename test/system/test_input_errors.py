"""Every file, flag and environment value a user can get wrong (issue 12): one line, exit status 2, no traceback.

The table has a row for every input of the issue and each annoyance that was a bug.  Each row runs the real CLI
as a subprocess (rows in parallel, each with a timeout: the former hangs get a bounded-time assertion) and
checks: exit status 2, exactly one line on stderr, that line naming the file/flag/key (``where``) and the
problem (``what``), no traceback, done within ``ROW_SECONDS``.  A hypothesis test then feeds random bytes and
random YAML documents (aliases, deep nesting) to the scenario loader under a memory limit.
"""

from __future__ import annotations

import copy
import os
import re
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from helpers.cli_errors import error_lines
from helpers.dds_domain import pick_domain

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
ROW_SECONDS = 20.0  # a row's bound (about 0.2 s idle; the machine is shared); the hangs were minutes or forever
DEMO_SECONDS = 40.0  # the demo rows start real robot processes


@dataclass
class Row:
    id: str
    argv: list[str]  # "{d}" is the row directory
    where: str  # the file, flag, key or variable the line must name
    what: str  # the problem it must state
    files: dict[str, bytes | str | dict] = field(default_factory=dict)  # name -> content (dict: YAML of it)
    env: dict[str, str] = field(default_factory=dict)
    seconds: float = ROW_SECONDS
    python: str | None = None  # run `python -c` this instead of the CLI (an entry point)


def paper(**changes) -> dict:
    """The paper example with ``changes`` applied (``"a.b.c": value``; None removes the key)."""
    data = yaml.safe_load(PAPER.read_text())
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        node = data
        for p in parents:
            node = node[p]
        if value is None:
            node.pop(last)
        else:
            node[last] = value
    return data


def renamed_robot(new_id) -> dict:
    data = paper()
    data["robots"] = {(new_id if k == "robot1" else k): v for k, v in data["robots"].items()}
    return data


def region_named(name: str) -> dict:
    """room3 renamed everywhere (regions, moves, positions, formulas)."""

    def sub(x):
        if isinstance(x, str):
            return x.replace("room3", name)
        if isinstance(x, list):
            return [sub(v) for v in x]
        if isinstance(x, dict):
            return {sub(k): sub(v) for k, v in x.items()}
        return x

    return sub(paper())


ALIAS_BOMB = "\n".join(
    [f'a0: &a0 [{", ".join(["lol"] * 9)}]']
    + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]) + "\n"
DEEP_LIST = "[" * 20000 + "]" * 20000
DEEP_MAP = "{a: " * 5000 + "1" + "}" * 5000
BINARY = bytes(range(256)) * 4
LATIN1 = PAPER.read_text().replace("paper_example", "caf\u00e9").encode("latin-1")
NESTED_FORMULA = "F(" * 300 + "room1" + ")" * 300
NO_BEHAVIOUR = paper(**{"robots.robot3.task": ["F room1 & G !room1"]})
SCENARIO = "{d}/s.yaml"

ROWS: list[Row] = []
for cmd in (["synth", SCENARIO, "--robot", "robot1"], ["plan", SCENARIO], ["plot", SCENARIO, "--robot", "robot1",
            "-o", "{d}/x.png"], ["robot", "--transport", "local", "--scenario", SCENARIO, "--robot-id", "robot1"],
            ["demo", SCENARIO], ["inject", "--file", SCENARIO],
            ["dashboard", SCENARIO, "--transport", "local", "--port", "0"]):
    ROWS += [Row(f"binary-{cmd[0]}", cmd, "s.yaml", "not UTF-8", {"s.yaml": BINARY}),
             Row(f"latin1-{cmd[0]}", cmd, "s.yaml: line 10, column 10", "not UTF-8", {"s.yaml": LATIN1})]
for cmd in (["synth", SCENARIO, "--robot", "robot1"],
            ["robot", "--transport", "local", "--scenario", SCENARIO, "--robot-id", "robot1"],
            ["inject", "--file", SCENARIO]):
    ROWS += [Row(f"deep-list-{cmd[0]}", cmd, "s.yaml: line 1", "nested deeper than", {"s.yaml": DEEP_LIST}),
             Row(f"deep-map-{cmd[0]}", cmd, "s.yaml: line 1", "nested deeper than", {"s.yaml": DEEP_MAP}),
             Row(f"alias-bomb-{cmd[0]}", cmd, "s.yaml: line", "aliases repeated too often",
                 {"s.yaml": ALIAS_BOMB})]
PLAN = ["plan", SCENARIO]
ROWS += [
    Row("recursive-alias", PLAN, "s.yaml: line 1", "recursive alias", {"s.yaml": "a: &x\n  b: *x\n"}),
    Row("stay-cost-nan", PLAN, "workspace.stay_cost", "finite",
        {"s.yaml": paper(**{"workspace.stay_cost": float("nan")})}),
    Row("stay-cost-inf", PLAN, "workspace.stay_cost", "finite",
        {"s.yaml": paper(**{"workspace.stay_cost": float("inf")})}),
    Row("suffix-weight-nan", PLAN, "cost.suffix_weight", "finite",
        {"s.yaml": paper(**{"cost.suffix_weight": float("nan")})}),
    Row("suffix-weight-inf", ["synth", SCENARIO, "--robot", "robot1"], "cost.suffix_weight", "finite",
        {"s.yaml": paper(**{"cost.suffix_weight": float("inf")})}),
    Row("position-nan", PLAN, "workspace.positions.room1[0]", "finite",
        {"s.yaml": paper(**{"workspace.positions.room1": [float("nan"), 1.0]})}),
    Row("after-steps-huge", PLAN, "new_task.after_steps", "<= 100000",
        {"s.yaml": paper(**{"new_task.after_steps": 10**12})}),
    Row("synth-after-steps-huge", ["synth", str(PAPER), "--robot", "robot1", "--after-steps", "1000000000000"],
        "--after-steps", "<= 100000"),
    Row("robot-id-space", PLAN, "robots", "'robot 1' is not a valid id", {"s.yaml": renamed_robot("robot 1")}),
    Row("robot-id-unicode", PLAN, "robots", "is not a valid id", {"s.yaml": renamed_robot("r\u00f6bot")}),
    Row("robot-id-81", PLAN, "robots", "at most 80 characters", {"s.yaml": renamed_robot("r" * 81)}),
    Row("empty-file", PLAN, "s.yaml: (top level)", "got an empty document", {"s.yaml": ""}),
    Row("oversized-file", PLAN, "s.yaml", "larger than 1048576 bytes", {"s.yaml": "#" * (1 << 20) + "\n"}),
    Row("python-tag", PLAN, "s.yaml: line 1", "not valid YAML", {"s.yaml": "name: !!python/object:os.system x\n"}),
    Row("robot-id-integer", ["demo", SCENARIO], "s.yaml: robots", "key 4 must be a string",
        {"s.yaml": renamed_robot(4)}),
    Row("region-X", PLAN, "workspace.regions[2]", "is the LTL operator 'X'", {"s.yaml": region_named("X")}),
    Row("region-F", PLAN, "workspace.regions[2]", "is the LTL operator 'F'", {"s.yaml": region_named("F")}),
    Row("region-G", PLAN, "workspace.regions[2]", "is the LTL operator 'G'", {"s.yaml": region_named("G")}),
    Row("region-U", PLAN, "workspace.regions[2]", "is the LTL operator 'U'", {"s.yaml": region_named("U")}),
    Row("region-true", PLAN, "workspace.regions[2]", "is the LTL constant true", {"s.yaml": region_named("true")}),
    Row("region-GF", PLAN, "workspace.regions[2]", "read as the LTL operators G F", {"s.yaml": region_named("GF")}),
    Row("region-spot-GFa", PLAN, "workspace.regions[2]", "Spot reads GFa as G(F(a))",
        {"s.yaml": region_named("GFa")}),
    Row("action-W", PLAN, "capabilities.arm.states.pull_lever[0]", "is the LTL operator 'W'",
        {"s.yaml": paper(**{"capabilities.arm.states.pull_lever": ["W"]})}),
    Row("formula-nested", PLAN, "robots.robot1.task[0]", "nested too deeply",
        {"s.yaml": paper(**{"robots.robot1.task": [NESTED_FORMULA]})}),
    Row("scenario-2001-chars", ["demo", SCENARIO], "new_task.subtasks[0]", "at most 2000",
        {"s.yaml": paper(**{"new_task.subtasks": ["F room1" + " | room2" * 250]})}),
    Row("scenario-17-subtasks", PLAN, "new_task.subtasks", "at most 16", {"s.yaml": paper(**{"new_task.subtasks":
                                                                          ["F room1"] * 17})}),
    Row("inject-2001-chars", ["inject", "F room1" + " | room2" * 250], "subtasks[0]", "at most 2000"),
    Row("inject-17-subtasks", ["inject", *["F room1"] * 17], "subtasks", "at most 16"),
    Row("inject-file-17-subtasks", ["inject", "--file", "{d}/t.yaml"], "t.yaml", "at most 16",
        {"t.yaml": yaml.safe_dump(["F a"] * 17)}),
    Row("inject-task-id", ["inject", "F a", "--task-id", "a b"], "--task-id", "bad task id"),
    Row("plot-format", ["plot", str(PAPER), "--robot", "robot1", "-o", "{d}/x.xyz"], "-o", "unknown image format"),
    Row("plot-no-dir", ["plot", str(PAPER), "--robot", "robot1", "-o", "/nonexistent/dir/x.png"], "-o",
        "does not exist"),
    Row("plot-subset-range", ["plot", str(PAPER), "--robot", "robot1", "-o", "{d}/x.png", "--subset", "7"],
        "--subset", "no sub-task 7"),
    Row("plot-subset-letters", ["plot", str(PAPER), "--robot", "robot1", "-o", "{d}/x.png", "--subset", "a,b"],
        "--subset", "sub-task indices"),
    Row("experiment-cache-file", ["experiment", "robots", "--quick", "--out", "{d}/out", "--cache", "{d}/f"],
        "--cache", "not a directory", {"f": "x"}),
    Row("experiment-out-file", ["experiment", "robots", "--quick", "--out", "{d}/f"], "--out", "not a directory",
        {"f": "x"}),
    Row("experiment-exhaustive-limit", ["experiment", "robots", "--exhaustive-limit", "-1"], "--exhaustive-limit",
        "must be > 0"),
    Row("robot-rclpy-absent", ["robot", "--transport", "rclpy", "--scenario", str(PAPER), "--robot-id", "robot1"],
        "--transport rclpy", "rclpy is not importable"),
    Row("inject-rclpy-env", ["inject", "F a"], "TASKUPDATE_TRANSPORT=rclpy", "rclpy is not importable",
        env={"TASKUPDATE_TRANSPORT": "rclpy"}),
    Row("transport-env-unknown", ["watch"], "TASKUPDATE_TRANSPORT=zenoh", "unknown transport",
        env={"TASKUPDATE_TRANSPORT": "zenoh"}),
    Row("watch-rclpy-absent", ["watch", "--transport", "rclpy"], "--transport rclpy", "rclpy is not importable"),
    Row("robot-node-ros-args", [], "--ros-args -p", "need the rclpy transport", python=(
        "import sys; from taskupdate_ros.cli.main import robot_node_entry; "
        "sys.argv = ['robot_node', '--ros-args', '-p', 'robot_id:=robot1', '-p', 'scenario:=x.yaml']; "
        "sys.exit(robot_node_entry())")),
    Row("domain-abc", ["demo", str(PAPER)], "ROS_DOMAIN_ID='abc'", "not an integer", env={"ROS_DOMAIN_ID": "abc"}),
    Row("domain-empty", ["demo", str(PAPER)], "ROS_DOMAIN_ID", "empty", env={"ROS_DOMAIN_ID": ""}),
    Row("domain-999", ["demo", str(PAPER)], "ROS_DOMAIN_ID=999", "outside 0..232", env={"ROS_DOMAIN_ID": "999"}),
    Row("domain-999-team", ["team", str(PAPER), "--robots", "robot1", "--transport", "local"], "ROS_DOMAIN_ID=999",
        "outside 0..232", env={"ROS_DOMAIN_ID": "999"}),
    Row("team-step-period-0", ["team", str(PAPER), "--robots", "robot1", "--step-period", "0"], "--step-period",
        "step_period must be in [0.001, 60], got 0.0"),  # the robot's words: the flags are made from one table
    Row("domain-empty-robot", ["robot", "--transport", "local", "--scenario", str(PAPER), "--robot-id", "robot1"],
        "ROS_DOMAIN_ID", "empty", env={"ROS_DOMAIN_ID": ""}),
    Row("robot-step-period-inf", ["robot", "--step-period", "inf"], "--step-period", "finite"),
    Row("robot-step-period-0", ["robot", "--step-period", "0"], "--step-period",
        "step_period must be in [0.001, 60], got 0.0"),  # the words of `ros2 param set` (nodes/ros_params.py)
    Row("robot-liveness-nan", ["robot", "--liveness-timeout", "nan"], "--liveness-timeout", "finite"),
    Row("robot-token-retry-neg", ["robot", "--token-retry", "-2"], "--token-retry",
        "token_retry must be in [-1, 600], got -2.0"),
    Row("robot-wait-at-step-huge", ["robot", "--wait-at-step", "1000000000000"], "--wait-at-step",
        "wait_at_step must be in [-1, 1000000], got 1000000000000"),
    Row("robot-log-level", ["robot", "--log-level", "LOUD"], "--log-level", "invalid choice"),
    Row("inject-timeout-neg", ["inject", "F a", "--timeout", "-5"], "--timeout", "must be > 0"),
    Row("inject-timeout-nan", ["inject", "F a", "--timeout", "nan"], "--timeout", "finite"),
    Row("inject-robots-zero", ["inject", "F a", "--robots", "0"], "--robots", "must be >= 1"),
    Row("watch-interval-neg", ["watch", "--interval", "-1"], "--interval", "must be >= 0.01"),
    Row("watch-namespace-space", ["watch", "--namespace", "a b"], "--namespace", "must be a ROS 2 namespace"),
    Row("robot-namespace-slashes", ["robot", "--namespace", "//x"], "--namespace", "must be a ROS 2 namespace"),
    Row("demo-namespace-digit", ["demo", str(PAPER), "--namespace", "/1team"], "--namespace",
        "must be a ROS 2 namespace"),
    Row("watch-duration-nan", ["watch", "--duration", "nan"], "--duration", "finite"),
    Row("demo-step-period-0", ["demo", str(PAPER), "--step-period", "0"], "--step-period",
        "step_period must be in [0.001, 60], got 0.0"),  # the robot's own check: demo passes it on
    Row("demo-timeout-inf", ["demo", str(PAPER), "--timeout", "inf"], "--timeout", "finite"),
    Row("demo-log-dir-file", ["demo", str(PAPER), "--log-dir", "{d}/f"], "--log-dir", "cannot write",
        {"f": "x"}),
    Row("demo-no-behaviour", ["demo", SCENARIO, "--quiet", "--log-dir", "{d}/logs"], "robot robot3 exited with code 2",
        "its current task has no behaviour", {"s.yaml": NO_BEHAVIOUR}, seconds=DEMO_SECONDS),
    Row("plan-time-limit-nan", ["plan", str(PAPER), "--time-limit", "nan"], "--time-limit", "finite"),
    Row("dashboard-port-big", ["dashboard", "--port", "65536"], "--port", "<= 65535"),
    Row("dashboard-batch-0", ["dashboard", "--batch", "0"], "--batch", "must be >= 0.02"),
    Row("dashboard-lost-after-nan", ["dashboard", "--lost-after", "nan"], "--lost-after", "finite"),
    Row("dashboard-namespace-space", ["dashboard", "--namespace", "a b"], "--namespace", "must be a ROS 2 namespace"),
    Row("experiment-jobs-zero", ["experiment", "robots", "--jobs", "0"], "--jobs", "must be >= 1"),
    Row("ltl2ba-binary-file", ["ltl2ba", "-F", "{d}/f.ltl"], "f.ltl: line 2", "not UTF-8", {"f.ltl": BINARY}),
    Row("ltl2ba-nested", ["ltl2ba", NESTED_FORMULA], "column 201", "nested too deeply"),
    Row("unknown-command", ["bogus"], "COMMAND", "invalid choice"),
]


def _env(row: Row) -> dict[str, str]:
    """The row's environment: this process's, less the transport; ROS_DOMAIN_ID the row's own, else a domain of
    this pytest-xdist worker (helpers/dds_domain.py), never left to the CLI: `demo` draws a random one in 1..200
    without it (demo_cmd), where another worker's robot processes could be (its share, or B + 1)."""
    env = {k: v for k, v in os.environ.items() if k not in ("TASKUPDATE_TRANSPORT", "ROS_DOMAIN_ID")}
    env.update(row.env)
    if "ROS_DOMAIN_ID" not in row.env:
        env["ROS_DOMAIN_ID"] = str(pick_domain())  # (rows run in parallel: unset, each draws one of its own)
    env["PYTHONPATH"] = str(ROOT)
    return env


def _run(row: Row, base: Path) -> tuple[subprocess.CompletedProcess | None, float]:
    d = base / row.id
    d.mkdir()
    for name, content in row.files.items():
        p = d / name
        if isinstance(content, dict):
            text = yaml.safe_dump(content, allow_unicode=True, sort_keys=False)
            p.write_text(text, encoding="utf-8")
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
    env = _env(row)
    cmd = ([sys.executable, "-c", row.python] if row.python else
           [sys.executable, "-m", "taskupdate_ros.cli.main", *(a.replace("{d}", str(d)) for a in row.argv)])
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, cwd=d, env=env, capture_output=True, text=True, timeout=row.seconds,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return None, time.monotonic() - t0
    return proc, time.monotonic() - t0


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[str, tuple[subprocess.CompletedProcess | None, float]]:
    base = tmp_path_factory.mktemp("input_errors")
    with ThreadPoolExecutor(max_workers=max(2, min(6, (os.cpu_count() or 2) * 2))) as pool:
        futures = {row.id: pool.submit(_run, row, base) for row in ROWS}
        return {k: f.result() for k, f in futures.items()}


@pytest.mark.xdist_group("input_errors")  # (every row on one pytest-xdist worker: `results` runs them all once)
@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_bad_input_is_one_line_and_exit_2(row: Row, results) -> None:
    proc, seconds = results[row.id]
    assert proc is not None, f"{row.id}: still running after {row.seconds} s"
    err = proc.stderr
    assert "Traceback" not in err, err
    lines = error_lines(err)  # (a run without libsodium adds its one notice)
    assert proc.returncode == 2, (proc.returncode, err, proc.stdout[-2000:])
    assert len(lines) == 1, err
    assert row.where in lines[0] and row.what in lines[0], lines[0]
    assert len(lines[0]) < 400, lines[0]  # no 10 KB formula repeated
    assert seconds < row.seconds


def test_rows_cover_distinct_inputs() -> None:
    assert len({r.id for r in ROWS}) == len(ROWS)


def test_every_row_runs_on_a_domain_of_this_worker(monkeypatch) -> None:
    """A row that does not set ROS_DOMAIN_ID itself runs on one of this worker's domains (the demo rows start robot
    processes): with ROS_DOMAIN_ID set, the worker's (conftest: B + I); unset, one of its share of 1..200, each row
    its own; a row that sets it (domain-abc, ...) keeps its value."""
    import helpers.dds_domain as dds_domain

    demo = [r for r in ROWS if r.argv[:1] == ["demo"] and "ROS_DOMAIN_ID" not in r.env]
    assert any(r.id == "demo-no-behaviour" for r in demo)
    assert _env(next(r for r in ROWS if r.id == "domain-abc"))["ROS_DOMAIN_ID"] == "abc"
    monkeypatch.setenv("ROS_DOMAIN_ID", "65")
    assert {_env(r)["ROS_DOMAIN_ID"] for r in demo} == {"65"}
    monkeypatch.delenv("ROS_DOMAIN_ID")
    monkeypatch.setattr(dds_domain, "_deck", [])
    index, count = dds_domain.worker()
    got = [int(_env(r)["ROS_DOMAIN_ID"]) for r in demo]
    if index >= count:  # (a worker xdist started in place of a crashed one: one domain of its own)
        assert set(got) == {dds_domain.replacement_domain(None)}
    else:
        assert len(set(got)) == len(got) and all(1 <= d <= 200 and (d - 1) % count == index for d in got), got


# --------------------------------------------------------------------------- the library, not the CLI


def test_the_paper_example_still_loads_and_every_default_is_in_its_range() -> None:
    from taskupdate_ros.model import load_scenario

    s = load_scenario(PAPER)
    assert s.robot_ids == ["robot1", "robot2", "robot3"] and s.new_task.after_steps == 1


def test_wire_limits_come_from_the_message_schema() -> None:
    """The scenario schema's new-task limits are the wire's (new_task.schema.json), not a second copy."""
    from taskupdate_ros import resources, validation

    sub = resources.load_schema("scenario.schema.json")["properties"]["new_task"]["properties"]["subtasks"]
    assert (sub["maxItems"], sub["items"]["maxLength"]) == validation.wire_subtask_limits() == (16, 2000)
    robots = resources.load_schema("scenario.schema.json")["properties"]["robots"]
    assert robots["propertyNames"] == {"$ref": "common.schema.json#/$defs/id"}


def test_robot_token_retry_default_is_the_computed_one(monkeypatch) -> None:
    """`taskupdate robot` leaves --token-retry to ReliabilityConfig.from_options: max(1 s, 5 steps), i.e. 2.5 s at
    a 0.5 s step (it used to pass a fixed 2.0); a given value is passed through."""
    from taskupdate_ros.cli.main import main
    from taskupdate_ros.nodes import robot as robot_mod
    from taskupdate_ros.nodes.reliability import ReliabilityConfig

    seen = []
    real = robot_mod.RobotNode.__init__

    def spy(self, *a, **kw):
        real(self, *a, **kw)
        seen.append(self.config)

    monkeypatch.setattr(robot_mod.RobotNode, "__init__", spy)
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    base = ["robot", "--transport", "local", "--scenario", str(PAPER), "--robot-id", "robot1", "--duration", "0.05"]
    assert main([*base, "--step-period", "0.5"]) == 0
    assert seen[-1].token_retry == ReliabilityConfig.from_options(0.5).token_retry == 2.5
    assert seen[-1].stall_timeout == seen[-1].liveness_timeout + 2 * 2.5
    assert main([*base, "--token-retry", "0.7"]) == 0
    assert seen[-1].token_retry == 0.7


def test_watch_shows_whole_task_ids() -> None:
    """Two generated ids of the same second differ only at the end: the view shows them whole."""
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.local import LocalBus, LocalTransport

    mon = Monitor(LocalTransport("w", LocalBus()))
    for rid, tid in (("r1", "paper_example-20261215-130102-1a2b"), ("r2", "paper_example-20261215-130102-9f8e")):
        mon.robots[rid] = {"status": "running", "region": "room1", "step": 1, "task_id": tid}
        mon.seen_at[rid] = mon.t.now()
    text = mon.render()
    assert "paper_example-20261215-130102-1a2b" in text and "paper_example-20261215-130102-9f8e" in text


def test_version_and_help_for_every_flag() -> None:
    """--version; every option of every sub-command has help, and a non-trivial default is shown."""
    import argparse

    from taskupdate_ros import __version__
    from taskupdate_ros.cli.main import SUBCOMMANDS, build_parser

    out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "--version"], capture_output=True,
                         text=True, timeout=30, cwd=ROOT)
    assert out.returncode == 0 and __version__ in out.stdout
    for name in SUBCOMMANDS:
        parser, _ = build_parser([name])
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[name]
        text = sub.format_help()
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.option_strings or action.dest}: no help"
            if action.option_strings and action.default not in (None, False, []) and action.nargs != 0:
                assert "default" in sub._get_formatter()._get_help_string(action), (name, action.dest)
        assert "(default" in text or name in ("ltl2ba", "keys")  # keys: actions only (init, show)


def test_demo_takes_the_robots_own_error_line(tmp_path) -> None:
    """The line a failed demo prints is the robot's own ``taskupdate: error:`` line from its log (the demo-no-behaviour
    row runs it for real; test_integration_cli checks that a demo that succeeded leaves no temporary log directory)."""
    from taskupdate_ros.cli import demo_cmd

    log = tmp_path / "robot1.log"
    log.write_text("[12:00:00] robot1 INFO up\ntaskupdate: error: robot robot1: its current task has no behaviour\n")
    assert demo_cmd.last_error_line(log) == "robot robot1: its current task has no behaviour"
    log.write_text("")
    assert demo_cmd.last_error_line(log) == "(empty log)"


@pytest.mark.parametrize("name, value, problem", [
    ("step_period", "abc", "a number"), ("step_period", float("nan"), "finite"), ("step_period", -1.0, "in \\["),
    ("token_retry", float("inf"), "finite"), ("startup_grace", -0.5, "must not be negative"),
    ("wait_at_step", 10**12, "in \\["), ("wait_at_step", 1.5, "an integer"), ("robot_id", 7, "a string"),
    ("liveness_timeout", True, "a number"),
])
def test_ros_parameters_get_the_flags_checks(name, value, problem) -> None:
    """`robot_node --ros-args -p step_period:=abc` (or a launch file) is one line naming the parameter
    (nodes/ros_params.py checks what rclpy passes, at start-up and on every `ros2 param set`)."""
    from taskupdate_ros.nodes import ros_params

    params = ros_params.defaults()
    assert ros_params.refusal(params, ros_params.defaults(), starting=True) is None  # the defaults pass
    reason = ros_params.refusal({**params, name: value}, ros_params.defaults(), starting=True)
    assert reason is not None and reason.startswith(name) and re.search(problem, reason), reason


# --------------------------------------------------------------------------- hypothesis: the loader is bounded

FUZZ = textwrap.dedent(r'''
    import resource, sys, tempfile, time
    from pathlib import Path
    resource.setrlimit(resource.RLIMIT_AS, (1536 << 20, 1536 << 20))  # the alias bomb took 7.6 GB
    import yaml
    from hypothesis import HealthCheck, given, settings, strategies as st
    from taskupdate_ros.errors import ScenarioError
    from taskupdate_ros.model import load_scenario

    PAPER = yaml.safe_load(Path(sys.argv[1]).read_text())
    tmp = Path(tempfile.mkdtemp())
    worst = [0.0]

    def check(data: bytes) -> None:
        p = tmp / "s.yaml"
        p.write_bytes(data)
        t0 = time.perf_counter()
        try:
            load_scenario(p)
        except ScenarioError as exc:
            assert "\n" not in str(exc) and len(str(exc)) < 1000, str(exc)[:300]
        worst[0] = max(worst[0], time.perf_counter() - t0)
        assert time.perf_counter() - t0 < 5.0

    def bomb(width, depth, deep_list, deep_map, tail):
        lines = [f"a0: &a0 [{', '.join(['x'] * width)}]"]
        lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, depth)]
        lines.append("n: " + "[" * deep_list + "]" * deep_list)
        lines.append("m: " + "{k: " * deep_map + "1" + "}" * deep_map)
        return ("\n".join(lines) + "\n" + tail).encode()

    leaf = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                     st.text(max_size=20))
    values = st.recursive(leaf, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c,
                                                                                   max_size=4), max_leaves=20)

    def mutate(key_path, value):
        data = __import__("copy").deepcopy(PAPER)
        node = data
        for k in key_path[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
            if not isinstance(node, dict):
                return data
        node[key_path[-1]] = value
        return data

    paths = st.sampled_from([("name",), ("cost", "suffix_weight"), ("workspace", "stay_cost"), ("workspace", "regions"),
                             ("workspace", "moves"), ("robots", "robot1"), ("robots", 4), ("new_task", "after_steps"),
                             ("new_task", "subtasks"), ("capabilities", "arm", "states"), ("robots", "r\u00f6bot")])

    @settings(max_examples=int(sys.argv[2]), deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.one_of(
        st.binary(max_size=3000),
        st.builds(bomb, st.integers(1, 12), st.integers(1, 10), st.integers(0, 3000), st.integers(0, 3000),
                  st.sampled_from(["", "name: x\n", "{"])),
        st.builds(lambda p, v: yaml.safe_dump(mutate(p, v), allow_unicode=True).encode(), paths, values),
    ))
    def fuzz(data):
        check(data)

    fuzz()
    print(f"worst {worst[0]:.3f} s")
''')


def test_loader_on_random_bytes_and_yaml_is_bounded_in_time_and_memory(tmp_path) -> None:
    """Random bytes, alias bombs with random width/depth, deep nesting, and the paper example with a random value
    at a random key: each ends in a Scenario or a one-line ScenarioError within 5 s, under a 1.5 GB address-space
    limit (resource.setrlimit in a subprocess)."""
    script = tmp_path / "fuzz.py"
    script.write_text(FUZZ)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(script), str(PAPER), "120"], capture_output=True, text=True,
                          timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "worst" in proc.stdout


def test_a_copy_of_the_paper_dict_is_untouched_by_validation() -> None:
    from taskupdate_ros.model import scenario_from_dict

    data = paper()
    before = copy.deepcopy(data)
    scenario_from_dict(data, "<paper>")
    assert data == before
