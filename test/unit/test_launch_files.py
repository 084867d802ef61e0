"""The launch files' logic without ROS: they run against a stand-in for the part of launch / launch_ros
they use (LaunchDescription, DeclareLaunchArgument, OpaqueFunction, IncludeLaunchDescription,
LaunchConfiguration.perform, launch_ros Node recording its arguments).  test_launch_ros.py launches
them for real where ROS 2 is sourced."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch"
FIVE = ROOT / "config" / "five_robots.yaml"


class Rec:
    """An action or description: its positional and keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def fake_launch(monkeypatch):
    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context.values.get(self.name, context.defaults.get(self.name, ""))

    mods = {
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch.launch_description_sources": types.ModuleType("launch.launch_description_sources"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
    }
    mods["launch"].LaunchDescription = type("LaunchDescription", (Rec,), {})
    for name in ("DeclareLaunchArgument", "OpaqueFunction", "IncludeLaunchDescription", "LogInfo"):
        setattr(mods["launch.actions"], name, type(name, (Rec,), {}))
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    mods["launch.launch_description_sources"].PythonLaunchDescriptionSource = type("Src", (Rec,), {})
    mods["launch_ros.actions"].Node = type("Node", (Rec,), {})
    for k, v in mods.items():
        monkeypatch.setitem(sys.modules, k, v)


def load(name):
    spec = importlib.util.spec_from_file_location(name.replace(".", "_"), LAUNCH / name)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_launch(monkeypatch, logs=None, keys_env="/session-keys", **values):
    """Generate the description of taskupdate.launch.py and run its OpaqueFunction with these arguments and
    ``$TASKUPDATE_KEYS`` = ``keys_env`` (None: unset); returns the declared arguments and the Node actions
    (the LogInfo messages go to ``logs``)."""
    if keys_env is None:
        monkeypatch.delenv("TASKUPDATE_KEYS", raising=False)
    else:
        monkeypatch.setenv("TASKUPDATE_KEYS", keys_env)
    fake_launch(monkeypatch)
    mod = load("taskupdate.launch.py")
    ld = mod.generate_launch_description()
    (entities,) = ld.args
    declared = {a.args[0]: a.kwargs["default_value"] for a in entities if type(a).__name__ == "DeclareLaunchArgument"}
    (opaque,) = [a for a in entities if type(a).__name__ == "OpaqueFunction"]
    context = types.SimpleNamespace(values=values, defaults=declared)
    actions = opaque.kwargs["function"](context)
    if logs is not None:
        logs.extend(a.kwargs["msg"] for a in actions if type(a).__name__ == "LogInfo")
    return declared, [a for a in actions if type(a).__name__ == "Node"]


def test_one_node_per_scenario_robot_with_unique_names(monkeypatch):
    declared, nodes = run_launch(monkeypatch, scenario=str(FIVE), step_period="0.1")
    assert set(declared) == {"scenario", "robots", "step_period", "mode", "wait_at_step", "params_file",
                             "namespace", "keys", "executor", "nav2_action", "rviz"}
    assert [n.kwargs["name"] for n in nodes] == ["taskupdate_scout", "taskupdate_lifter", "taskupdate_courier",
                                                 "taskupdate_inspector", "taskupdate_picker"]
    for n, rid in zip(nodes, ["scout", "lifter", "courier", "inspector", "picker"], strict=True):
        assert n.kwargs["package"] == "taskupdate_ros" and n.kwargs["executable"] == "robot_node"
        assert n.kwargs["parameters"] == [{"scenario": str(FIVE), "step_period": 0.1, "keys": "/session-keys",
                                           "robot_id": rid}]
        assert "namespace" not in n.kwargs  # /taskupdate, or an enclosing PushRosNamespace


def test_subset_namespace_params_file_keys_and_typed_arguments(monkeypatch, tmp_path):
    pf = str(tmp_path / "p.yaml")
    _, nodes = run_launch(monkeypatch, scenario=str(FIVE), robots="picker,scout", namespace="/team2",
                          params_file=pf, mode="token+optimal", wait_at_step="1", keys="/keys")
    assert [n.kwargs["name"] for n in nodes] == ["taskupdate_picker", "taskupdate_scout"]
    assert nodes[0].kwargs["namespace"] == "/team2"
    assert nodes[0].kwargs["parameters"] == [pf, {"scenario": str(FIVE), "mode": "token+optimal", "wait_at_step": 1,
                                                  "keys": "/keys", "robot_id": "picker"}]


def test_without_keys_the_launch_makes_a_throw_away_keystore_and_logs_it(monkeypatch, tmp_path):
    import tempfile

    from taskupdate_ros.security.keys import Team

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    logs: list[str] = []
    _, nodes = run_launch(monkeypatch, logs, keys_env=None, scenario=str(FIVE))
    keys = nodes[0].kwargs["parameters"][0]["keys"]
    assert Path(keys).parent == tmp_path and all(n.kwargs["parameters"][0]["keys"] == keys for n in nodes)
    team = Team.load(Path(keys) / "team.yaml")
    assert {"scout", "lifter", "courier", "inspector", "picker", "operator"} <= set(team.members)
    assert all((Path(keys) / f"{m}.key").stat().st_mode & 0o077 == 0 for m in ("scout", "operator"))
    assert logs == [f"taskupdate keystore {keys} (made now): export TASKUPDATE_KEYS={keys} for inject_task and watch"]
    logs.clear()
    _, again = run_launch(monkeypatch, logs, keys_env=None, scenario=str(FIVE))  # the next launch reuses it
    assert again[0].kwargs["parameters"][0]["keys"] == keys and "(made now)" not in logs[0]


def test_default_scenario_is_the_paper_example_and_rviz_adds_viz_and_rviz2(monkeypatch):
    _, nodes = run_launch(monkeypatch, rviz="true")
    names = [n.kwargs["name"] for n in nodes]
    assert names == ["taskupdate_robot1", "taskupdate_robot2", "taskupdate_robot3", "taskupdate_viz", "rviz2"]
    assert nodes[0].kwargs["parameters"][0]["scenario"].endswith("config/paper_example.yaml")
    assert nodes[3].kwargs["executable"] == "viz"
    assert nodes[4].kwargs["arguments"][0] == "-d" and nodes[4].kwargs["arguments"][1].endswith("taskupdate.rviz")
    assert Path(nodes[4].kwargs["arguments"][1]).is_file()


@pytest.mark.parametrize("values, message", [
    ({"robots": "scout,robot9"}, "taskupdate launch: robots:=scout,robot9: robot9 not in"),
    ({"step_period": "fast"}, "taskupdate launch: step_period:=fast: expected a number"),
    ({"wait_at_step": "1.5"}, "taskupdate launch: wait_at_step:=1.5: expected an integer"),
])
def test_bad_arguments_are_one_line(monkeypatch, values, message):
    with pytest.raises(RuntimeError) as err:
        run_launch(monkeypatch, scenario=str(FIVE), **values)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_paper_example_launch_includes_the_scenario_launch_with_the_paper_timing(monkeypatch):
    fake_launch(monkeypatch)
    ld = load("paper_example.launch.py").generate_launch_description()
    (entities,) = ld.args
    declared = {a.args[0]: a.kwargs["default_value"] for a in entities if type(a).__name__ == "DeclareLaunchArgument"}
    assert declared["wait_at_step"] == "1" and declared["step_period"] == "0.2"
    assert declared["scenario"].endswith("config/paper_example.yaml")
    (inc,) = [a for a in entities if type(a).__name__ == "IncludeLaunchDescription"]
    assert Path(inc.args[0].args[0]) == LAUNCH / "taskupdate.launch.py"
