"""Each node subscribes to exactly the kinds the registry (taskupdate_ros/kinds.py) names it a handler of, and a
kind declared in the registry alone reaches the nodes and the bus (a scratch entry, removed after the test)."""

from pathlib import Path

import pytest

from taskupdate_ros.consensus import MemoryStorage
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.kinds import KINDS, MessageKind, QosProfile
from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.body_sim import BodySimulator
from taskupdate_ros.nodes.consensus_node import ConsensusNode
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.planner import TablePlanner
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
NS = "/tk"


class Recording(LocalTransport):
    """A local transport that records what its node advertises and subscribes to."""

    def __init__(self, name: str, bus: LocalBus) -> None:
        super().__init__(name, bus)
        self.advertised: set[str] = set()
        self.subscribed: list[str] = []

    def advertise(self, topic, qos=None):
        self.advertised.add(topic)

    def subscribe(self, topic, callback, qos=None):
        self.subscribed.append(topic)
        super().subscribe(topic, callback, qos)


def topics(handler: str, robot: str | None = None) -> set[str]:
    return {k.topic_in(NS, robot if k.per_robot else None) for k in KINDS.handled_by(handler)}


def inboxes(handler: str, robot: str) -> set[str]:
    """``robot``'s inbox topics of the kinds ``handler`` reads (kinds.MessageKind.inbox: raft)."""
    return {k.inbox_in(NS, robot) for k in KINDS.handled_by(handler) if k.inbox}


def test_each_node_subscribes_to_exactly_its_kinds():
    bus = LocalBus()
    t = {n: Recording(n, bus) for n in ("robot1", "watch", "inject", "dash", "raft1", "sim")}
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    RobotNode(t["robot1"], ScenarioPlanner(sc, "robot1"), NS, 0.2, executor="topic")
    Monitor(t["watch"], NS)
    Injector(t["inject"], NS)
    Injector(t["dash"], NS, track_robots=False)  # the dashboard's: robot_state comes from its monitor
    ConsensusNode(t["raft1"], messages.Codec(None, t["raft1"].now), "raft1", ["raft1"], MemoryStorage(), namespace=NS)
    BodySimulator(t["sim"], sc, NS, robots=["robot1"])
    for tr in t.values():
        assert len(tr.subscribed) == len(set(tr.subscribed)), tr.node_name  # each topic once
    # the robot node with the executor topic: its own kinds and its body's feedback; with or without a team file
    # (this one has none) the committed log (raft)
    assert set(t["robot1"].subscribed) == topics("robot") | topics("executor", "robot1") | inboxes("robot", "robot1")
    assert inboxes("robot", "robot1") == {NS + "/robot1/raft"}
    team = [x for x in t["robot1"].subscribed if x in topics("robot")]
    assert team == [k.topic_in(NS) for k in KINDS.handled_by("robot")]  # in order:
    assert team[0] == KINDS["allocation"].topic_in(NS)  # allocations first (kinds.py)
    assert {k.topic_in(NS) for k in KINDS.team()} <= t["robot1"].advertised
    assert set(t["watch"].subscribed) == topics("monitor")
    assert set(t["inject"].subscribed) == topics("injector")
    assert set(t["dash"].subscribed) == topics("injector") - {KINDS["robot_state"].topic_in(NS)}
    assert set(t["raft1"].subscribed) == topics("consensus") | inboxes("consensus", "raft1")
    assert set(t["sim"].subscribed) == topics("body", "robot1")
    from taskupdate_ros.security import Security, generate_team

    team_file, keys = generate_team(["robot2"], [])
    signed = Recording("robot2", bus)
    RobotNode(signed, ScenarioPlanner(sc, "robot2"), NS, 0.2, security=Security.in_memory(team_file, keys, "robot2"))
    assert set(signed.subscribed) == topics("robot") | inboxes("robot", "robot2")


@pytest.fixture
def probe():
    kind = MessageKind("probe", "probes", QosProfile("reliable", "transient_local", 7), frozenset({"robot"}),
                       ("monitor",), "a scratch kind of test_kinds_nodes.py")
    with KINDS.scratch(kind):
        yield kind
    assert "probe" not in KINDS


def test_a_kind_declared_once_is_advertised_and_given_its_history_on_the_bus(probe):
    bus = LocalBus()
    robot = Recording("robot1", bus)
    RobotNode(robot, TablePlanner("robot1", {"": 1, "0": 2}, team=["robot1"]), NS, 0.2)
    assert probe.topic_in(NS) in robot.advertised  # a team kind: every robot advertises it
    for i in range(10):
        robot.publish(probe.topic_in(NS), f"sample {i}")
    late = Recording("late", bus)
    got: list[str] = []
    late.subscribe(probe.topic_in(NS), got.append)
    bus.run(duration=0.1)
    assert got == [f"sample {i}" for i in range(3, 10)]  # transient-local, the last 7 (its declared depth)
    # the node the registry names its handler must take it: the monitor's callbacks lack it
    with pytest.raises(TaskUpdateError, match=r"missing \['probe'\]"):
        Monitor(Recording("watch", bus), NS)
