"""Weighted transition systems, the motion model and the robot model (synchronous product)."""

import pytest

from taskupdate_ros.model import WTS, build_robot_model, load_scenario, motion_model


def test_motion_model_moves_and_stays():
    m = motion_model(["a", "b", "c"], [("a", "b", 1.2, False), ("b", "c", 2.0, True)], stay_cost=0.3)
    succ = {m.states[i]: {m.states[j]: c for j, c in row} for i, row in enumerate(m.succ)}
    assert succ["a"] == {"a": 0.3, "b": 1.2}
    assert succ["b"] == {"a": 1.2, "b": 0.3, "c": 2.0}
    assert succ["c"] == {"c": 0.3}  # directed: no way back
    assert m.labels[m.state_index("b")] == frozenset({"b"})


def test_capability_stays_free_and_keeps_cheapest_parallel_edge():
    cam = WTS.build("camera", {"idle": [], "picture": ["use_camera"]}, "idle",
                    [("idle", "picture", 0.5), ("idle", "picture", 0.7), ("picture", "idle", 0.0)])
    assert dict(cam.succ[cam.state_index("idle")]) == {0: 0.0, 1: 0.5}
    assert dict(cam.succ[cam.state_index("picture")]) == {0: 0.0, 1: 0.0}
    assert cam.atoms == frozenset({"use_camera"})
    with pytest.raises(ValueError):
        WTS.build("x", {"s": []}, "s", [("s", "s", -1.0)])


def test_robot_model_is_the_paper_fig1_product():
    mot = motion_model(["room1", "room2"], [("room1", "room2", 1.2, False)])
    cam = WTS.build("camera", {"idle": [], "picture": ["use_camera"]}, "idle",
                    [("idle", "picture", 0.5), ("picture", "idle", 0.0)])
    rm = build_robot_model("r", mot, [cam], "room1")
    assert rm.num_states == 4
    s = rm.state_of("room1")
    t = rm.state_of("room2", {"camera": "picture"})
    assert s == rm.initial
    assert dict(rm.succ[s])[t] == pytest.approx(1.7)  # 1.2 (move) + 0.5 (camera): the paper's example
    assert rm.labels[t] == frozenset({"room2", "use_camera"})
    assert rm.actions(t) == ("use_camera",)
    assert rm.region(t) == "room2"
    assert rm.component_states(t) == {"region": "room2", "camera": "picture"}
    assert rm.state_name(t) == "(room2, picture)"
    # every state can stay put (motion stay 0 + capability stay 0)
    assert all(dict(rm.succ[i]).get(i) == 0.0 for i in range(rm.num_states))
    assert rm.atoms == frozenset({"room1", "room2", "use_camera"})


def test_paper_example_models():
    sc = load_scenario("config/paper_example.yaml")
    r1 = sc.robot_model("robot1")
    assert r1.capability_names == ("arm", "scan")
    assert r1.num_states == 5 * 4 * 2
    assert r1.region(r1.initial) == "room2" and r1.actions(r1.initial) == ()
    assert "use_camera" not in r1.atoms  # robot1 has no camera: use_camera is always false for it
    r2 = sc.robot_model("robot2")
    assert r2.region(r2.initial) == "room1"
    assert sc.robot_model("robot1") is r1  # cached


def test_model_scales_to_the_benchmark_size():
    regions = [f"r{i}" for i in range(10)]
    moves = [(regions[i], regions[(i + 1) % 10], 1.0, False) for i in range(10)]
    moves += [(regions[i], regions[(i + 3) % 10], 1.5, False) for i in range(0, 10, 2)]
    mot = motion_model(regions, moves)
    arm = WTS.build("arm", {"idle": [], "pick_up": ["pick_up"], "drop_off": ["drop_off"]}, "idle",
                    [("idle", "pick_up", 0.5), ("pick_up", "idle", 0), ("idle", "drop_off", 0.5),
                     ("drop_off", "idle", 0)])
    scan = WTS.build("scan", {"idle": [], "on": ["scan"]}, "idle", [("idle", "on", 0.3), ("on", "idle", 0)])
    cam = WTS.build("camera", {"idle": [], "on": ["use_camera"]}, "idle", [("idle", "on", 0.5), ("on", "idle", 0)])
    rm = build_robot_model("big", mot, [arm, scan, cam], "r0")
    assert rm.num_states == 120
    assert 25 <= rm.num_transitions() / rm.num_states <= 50
