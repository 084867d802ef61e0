"""The viz node's markers without ROS: built from the five-robot scenario and robot_state messages as plain
dicts, then converted to MarkerArray against stand-ins with visualization_msgs' fields and constants."""

from __future__ import annotations

import types
from pathlib import Path

import pytest

from taskupdate_ros.cli.viz_node import scenario_drawing, to_marker_array
from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.markers import colour, layout, team_markers

ROOT = Path(__file__).resolve().parents[2]
FIVE = ROOT / "config" / "five_robots.yaml"


def by_ns(markers):
    out: dict[str, list] = {}
    for m in markers:
        out.setdefault(m["ns"], []).append(m)
    return out


def drawing():
    return scenario_drawing(load_scenario(str(FIVE)))


def test_regions_moves_and_robots_at_their_start_before_any_heartbeat():
    d = drawing()
    ms = team_markers(d["regions"], d["positions"], d["moves"], d["robots"], {}, {})
    assert ms[0]["action"] == "DELETEALL"
    g = by_ns(ms)
    assert [m["position"][:2] for m in g["regions"]] == [(0.0, 2.0), (2.0, 2.0), (4.0, 2.0), (6.0, 2.0), (2.0, 0.0),
                                                         (4.0, 0.0)]
    assert [m["text"] for m in g["labels"]] == d["regions"] and all(m["type"] == "SPHERE" for m in g["regions"])
    (moves,) = g["moves"]
    assert moves["type"] == "LINE_LIST" and len(moves["points"]) == 2 * len(d["moves"])
    assert [m["text"] for m in g["robot_labels"]] == ["scout", "lifter", "courier", "inspector", "picker"]
    scout = g["robots"][0]
    assert scout["type"] == "CYLINDER" and scout["color"] == colour(0)
    assert abs(scout["position"][0] - 0.0) <= 0.3 and abs(scout["position"][1] - 2.0) <= 0.3  # at the dock
    assert "prefix" not in g and "cycle" not in g and "assigned" not in g  # nothing planned or assigned yet
    assert len({m["position"] for m in g["robots"]}) == 5  # offsets keep robots apart


def test_plans_in_the_robot_colour_and_assigned_sub_tasks_as_text():
    d = drawing()
    states = {"lifter": {"region": "aisle1", "task_id": "t1", "assigned": [1],
                         "plan": {"prefix": ["aisle1", "aisle2", "shelf"], "cycle": ["shelf"]}},
              "inspector": {"region": "shelf", "task_id": "t1", "assigned": [0, 3],
                            "plan": {"prefix": ["shelf"], "cycle": ["shelf", "aisle2", "office", "aisle2"]}}}
    subs = {"t1": ["F(office & photo)", "F(shelf & lift)", "F(charger & grasp)", "F(dock & scan)"]}
    g = by_ns(team_markers(d["regions"], d["positions"], d["moves"], d["robots"], states, subs))
    (prefix,) = g["prefix"]  # the inspector's one-state prefix draws no line
    assert prefix["id"] == 1 and prefix["type"] == "LINE_STRIP" and prefix["color"] == colour(1)
    dx, dy = prefix["points"][0][0] - 2.0, prefix["points"][0][1] - 2.0  # the lifter's offset from aisle1
    assert [(x - dx, y - dy) for x, y, _ in prefix["points"]] == [
        pytest.approx((2.0, 2.0)), pytest.approx((4.0, 2.0)), pytest.approx((6.0, 2.0))]
    (cycle,) = g["cycle"]  # the lifter's one-state cycle draws no loop
    assert cycle["id"] == 3 and len(cycle["points"]) == 5 and cycle["points"][0] == cycle["points"][-1]
    assert cycle["color"] == colour(3, 0.5)
    texts = {m["id"]: m["text"] for m in g["assigned"]}
    assert texts == {1: "[1] F(shelf & lift)", 3: "[0] F(office & photo)\n[3] F(dock & scan)"}
    lifter = g["robots"][1]
    assert abs(lifter["position"][0] - 2.0) <= 0.3  # drawn where its heartbeat says (aisle1), not at the start


def test_regions_without_positions_are_laid_out_on_a_circle():
    where = layout(["a", "b", "c"], {"a": [1, 1]})
    assert where["a"] == (1.0, 1.0) and len(set(where.values())) == 3
    assert len(layout(["x", "y"], {})) == 2


class V:
    def __init__(self, **kw):
        self.__dict__.update(kw)

class RosMarker:
    SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, TEXT_VIEW_FACING = 2, 3, 4, 5, 9
    ADD, DELETEALL = 0, 3

    def __init__(self):
        self.header = V(frame_id="", stamp=None)
        self.pose = V(position=V(x=0.0, y=0.0, z=0.0), orientation=V(x=0.0, y=0.0, z=0.0, w=0.0))
        self.scale = V(x=0.0, y=0.0, z=0.0)
        self.color = V(r=0.0, g=0.0, b=0.0, a=0.0)
        self.points, self.text, self.ns, self.id, self.type, self.action = [], "", "", 0, 0, 0

class MarkerArray:
    def __init__(self):
        self.markers = []



def test_conversion_to_marker_array():
    msgs = types.SimpleNamespace(Marker=RosMarker, MarkerArray=MarkerArray, Point=lambda: V(x=0.0, y=0.0, z=0.0))
    d = drawing()
    states = {"scout": {"region": "dock", "plan": {"prefix": ["dock", "aisle1"], "cycle": []}}}
    ms = team_markers(d["regions"], d["positions"], d["moves"], d["robots"], states, {})
    arr = to_marker_array(ms, "STAMP", msgs)
    assert len(arr.markers) == len(ms)
    first, moves = arr.markers[0], next(m for m in arr.markers if m.ns == "moves")
    assert first.action == 3 and first.header.frame_id == "map" and first.header.stamp == "STAMP"
    assert moves.type == 5 and len(moves.points) == 12 and moves.points[0].x == 0.0 and moves.points[1].x == 2.0
    prefix = next(m for m in arr.markers if m.ns == "prefix")
    assert prefix.type == 4 and prefix.pose.orientation.w == 1.0 and prefix.color.a == 1.0
    label = next(m for m in arr.markers if m.ns == "labels")
    assert label.type == 9 and label.text == "dock" and label.scale.z == 0.25


def test_viz_without_ros_is_one_line(capsys):
    try:
        import rclpy  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("rclpy is importable here: test_transport_rclpy_fake.py and test_launch_ros.py run the viz node")
    from taskupdate_ros.cli import viz_node

    assert viz_node.main(["viz"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("taskupdate viz: error: the viz node needs ROS 2 (") and err.count("\n") == 1
