"""The simulator's goals to a pose (BodySimulator.navigate: what its NavigateToPose server drives), on the local bus.

A goal moves the body to the goal's pose at the simulator's speed, reports the distance left on the way and
ends once (arrived, failed by a fault, misrouted, cancelled, preempted); the topic interface is not used for it.
The real rclpy server around it is tested in test/system/test_nav2_rclpy.py.
"""

from __future__ import annotations

import math
from pathlib import Path

from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.body_sim import BodySimulator, Faults
from taskupdate_ros.nodes.topic_executor import body_topics
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
NS = "/taskupdate"


class Sink:
    def __init__(self):
        self.remaining: list[float] = []
        self.poses: list[tuple[float, float]] = []
        self.ends: list[tuple[bool, str]] = []

    def progress(self, body, remaining):
        self.remaining.append(remaining)
        self.poses.append((body.x, body.y))

    def end(self, body, ok, reason):
        self.ends.append((ok, reason))


def sim(faults=None, speed=2.0):
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    bus = LocalBus()
    t = LocalTransport("sim", bus)
    topic_msgs: list[str] = []
    watcher = LocalTransport("watch", bus)
    for rid in sc.robots:
        watcher.subscribe(body_topics(NS, rid)[1], topic_msgs.append)
    return sc, bus, BodySimulator(t, sc, NS, speed=speed, faults=faults), topic_msgs


def xy(sc, region):
    p = sc.pose(region)
    return p.x, p.y


def test_a_goal_drives_the_body_to_the_pose_with_the_distance_left_and_ends_once():
    sc, bus, s, topic_msgs = sim()
    b = s.bodies["robot1"]
    target = next(r for r in sc.workspace.regions if r != b.region and sc.pose(r) is not None)
    dist = math.hypot(xy(sc, target)[0] - b.x, xy(sc, target)[1] - b.y)
    sink = Sink()
    s.navigate("robot1", *xy(sc, target), sink)
    bus.run(until=lambda: bool(sink.ends), duration=30)
    assert sink.ends == [(True, "")]
    assert b.region == target and (b.x, b.y) == xy(sc, target) and b.moves == 1
    assert sink.remaining == sorted(sink.remaining, reverse=True) and sink.remaining[0] < dist
    assert len(sink.remaining) >= 3  # progress on the way, not just the end
    assert not topic_msgs  # a goal reports through its sink, never on the feedback topic
    bus.run(duration=1.0)
    assert len(sink.ends) == 1


def test_a_failed_move_ends_the_goal_not_ok_and_the_robot_stays_in_its_region():
    sc, bus, s, _ = sim(Faults(fail_moves={("robot1", 1)}))
    b = s.bodies["robot1"]
    start, start_xy = b.region, (b.x, b.y)
    target = next(r for r in sc.workspace.regions if r != b.region and sc.pose(r) is not None)
    sink = Sink()
    s.navigate("robot1", *xy(sc, target), sink)
    bus.run(until=lambda: bool(sink.ends), duration=30)
    (ok, reason), = sink.ends
    assert not ok and "simulated failure" in reason and b.region == start and (b.x, b.y) == start_xy


def test_a_misrouted_goal_ends_not_ok_in_the_other_region():
    sc, bus, s, _ = sim(Faults(misroute={("robot2", 1): "room1"}))
    b = s.bodies["robot2"]
    target = next(r for r in sc.workspace.regions if r not in (b.region, "room1") and sc.pose(r) is not None)
    sink = Sink()
    s.navigate("robot2", *xy(sc, target), sink)
    bus.run(until=lambda: bool(sink.ends), duration=30)
    (ok, reason), = sink.ends
    assert not ok and "ended in room1" in reason and b.region == "room1"


def test_a_cancelled_goal_stops_the_body_and_a_new_goal_preempts_the_old_one():
    sc, bus, s, _ = sim(speed=0.2)
    b = s.bodies["robot3"]
    start = b.region
    others = [r for r in sc.workspace.regions if r != b.region and sc.pose(r) is not None]
    first, second = Sink(), Sink()
    s.navigate("robot3", *xy(sc, others[0]), first)
    bus.run(duration=0.5)
    s.navigate("robot3", *xy(sc, others[1]), second)
    assert first.ends == [(False, "preempted by a new goal")]
    bus.run(duration=0.5)
    s.cancel_goal("robot3", second)
    n = len(second.remaining)
    bus.run(duration=1.0)
    assert len(second.remaining) == n and not second.ends and b.phase == "idle" and b.region == start
