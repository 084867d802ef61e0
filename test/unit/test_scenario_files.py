"""Scenario files: the shipped paper example, and one clear error line for each kind of bad file."""

import copy
from pathlib import Path

import pytest
import yaml

from taskupdate_ros.cli.main import main
from taskupdate_ros.errors import ScenarioError
from taskupdate_ros.model import load_scenario, scenario_from_dict

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"
BASE = yaml.safe_load(PAPER.read_text())


def test_paper_example_loads():
    sc = load_scenario(PAPER)
    assert sc.name == "paper_example"
    assert sc.workspace.regions == ("room1", "room2", "room3", "room4", "room5")
    assert sc.robot_ids == ["robot1", "robot2", "robot3"]
    assert sc.robots["robot1"].capabilities == ("arm", "scan")
    assert sc.robots["robot2"].capabilities == ("scan", "camera")
    assert sc.robots["robot3"].capabilities == ("arm", "camera")
    assert all(sc.robots[r].start_region == reg for r, reg in
               [("robot1", "room2"), ("robot2", "room1"), ("robot3", "room2")])
    assert "pick_up" in sc.robots["robot3"].task[0] and "pickup" not in sc.robots["robot3"].task[0]
    assert len(sc.new_task.subtasks) == 3 and sc.new_task.after_steps >= 1
    assert sc.suffix_weight == 0.0
    cost12 = [m.cost for m in sc.workspace.moves if {m.a, m.b} == {"room1", "room2"}]
    assert cost12 == [1.2]
    cam = sc.capabilities["camera"]
    assert dict(cam.succ[cam.state_index("idle")])[cam.state_index("picture")] == 0.5
    assert set(sc.capabilities["arm"].atoms) == {"pick_up", "drop_off", "pull_lever"}


def _mut(path, value=None, delete=False):
    d = copy.deepcopy(BASE)
    node = d
    for k in path[:-1]:
        node = node[k]
    if delete:
        del node[path[-1]]
    elif callable(value):
        value(node[path[-1]])
    else:
        node[path[-1]] = value
    return d


BAD = {
    "missing_robots": (_mut(["robots"], delete=True), "(top level): missing key 'robots'"),
    "missing_regions": (_mut(["workspace", "regions"], delete=True), "workspace: missing key 'regions'"),
    "missing_task": (_mut(["robots", "robot1", "task"], delete=True), "robots.robot1: missing key 'task'"),
    "unknown_capability": (_mut(["robots", "robot1", "capabilities"], lambda c: c.append("laser")),
                           "robots.robot1.capabilities[2]: unknown capability 'laser'"),
    "unknown_region_in_move": (_mut(["workspace", "moves"], lambda m: m.append(["room1", "room9", 1.0])),
                               "workspace.moves[6][1]: unknown region 'room9'"),
    "negative_move_cost": (_mut(["workspace", "moves"], lambda m: m.append(["room1", "room4", -2])),
                           "workspace.moves[6][2]: must be >= 0"),
    "negative_capability_cost": (_mut(["capabilities", "camera", "transitions"],
                                      lambda t: t.append(["idle", "picture", -0.5])),
                                 "capabilities.camera.transitions[2][2]: must be >= 0"),
    "negative_stay_cost": (_mut(["workspace", "stay_cost"], -1), "workspace.stay_cost: must be >= 0"),
    "unparsable_subtask": (_mut(["new_task", "subtasks"], lambda s: s.append("F(room1 & ")),
                           "new_task.subtasks[3]: LTL syntax error"),
    "unparsable_task": (_mut(["robots", "robot2", "task"], lambda t: t.append("G(room1 U")),
                        "robots.robot2.task[1]: LTL syntax error"),
    "undefined_proposition": (_mut(["new_task", "subtasks"], lambda s: s.append("F(room7 & scan)")),
                              "new_task.subtasks[3]: proposition 'room7' is defined by no region or capability"),
    "duplicate_region": (_mut(["workspace", "regions"], lambda r: r.append("room3")),
                         "workspace.regions[5]: duplicate region 'room3'"),
    "unknown_start_region": (_mut(["robots", "robot1", "start", "region"], "attic"),
                             "robots.robot1.start.region: unknown region 'attic'"),
    "unknown_initial_state": (_mut(["capabilities", "scan", "initial"], "off"),
                              "capabilities.scan.initial: unknown state 'off'"),
    "unknown_key": (_mut(["workspace", "doors"], []), "workspace: unknown key 'doors'"),
    "wrong_type": (_mut(["new_task", "after_steps"], "three"), "new_task.after_steps: expected integer"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_gives_one_clear_line(case):
    data, expected = BAD[case]
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="bad.yaml")
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("bad.yaml: ")
    assert expected in msg, msg


def test_yaml_level_errors(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text("name: x\nname: y\n")
    with pytest.raises(ScenarioError, match=r"dup.yaml: line 2: duplicate key 'name'"):
        load_scenario(p)
    p = tmp_path / "broken.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match=r"broken.yaml: line \d+, column \d+: not valid YAML"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "absent.yaml")
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match=r"\(top level\): expected a mapping"):
        load_scenario(p)


def test_optional_forms():
    d = copy.deepcopy(BASE)
    d.pop("cost")
    d["workspace"].pop("positions")
    d["workspace"]["moves"].append({"from": "room4", "to": "room3", "cost": 3.0, "directed": True})
    d["workspace"]["moves"].append(["room5", "room3", 2.5, {"directed": True}])
    d["robots"]["robot2"]["start"]["camera"] = "picture"
    d["robots"]["robot3"]["task"] = "F(room1 & use_camera)"
    sc = scenario_from_dict(d)
    assert sc.suffix_weight == 0.0
    assert sc.workspace.moves[-1].directed and sc.workspace.moves[-2].directed
    r2 = sc.robot_model("robot2")
    assert r2.actions(r2.initial) == ("use_camera",)
    assert sc.robots["robot3"].task == ("F(room1 & use_camera)",)
    d["robots"]["robot2"]["start"]["arm"] = "idle"
    with pytest.raises(ScenarioError, match="robots.robot2.start.arm: robot 'robot2' has no capability 'arm'"):
        scenario_from_dict(d)


@pytest.mark.parametrize("case", ["missing_robots", "unknown_capability", "unknown_region_in_move",
                                  "negative_move_cost", "unparsable_subtask"])
def test_cli_exit_2_without_traceback(case, tmp_path, capsys):
    p = tmp_path / f"{case}.yaml"
    p.write_text(yaml.safe_dump(BAD[case][0]))
    rc = main(["synth", str(p), "--robot", "robot1"])
    out, err = capsys.readouterr()
    assert rc == 2
    assert "Traceback" not in err and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"taskupdate: error: {p}: ")
    assert BAD[case][1] in lines[0]


def test_cli_unknown_robot(capsys):
    assert main(["synth", str(PAPER), "--robot", "robot9"]) == 2
    assert "no robot 'robot9'" in capsys.readouterr().err
