"""Every default of the robot node's reliability configuration, as a value and as behaviour on the local bus.

The behaviour tests build the nodes with no period given (the library defaults), so a default computed
once and lost later (as ``token_retry`` once was) shows up as a protocol that stalls.
"""

from __future__ import annotations

import json
import math

import pytest

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes.consensus_node import node_raft
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.planner import TablePlanner
from taskupdate_ros.nodes.reliability import ReliabilityConfig
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.transport.local import LocalBus, LocalTransport

NS = "/taskupdate"
TWO = {"robot1": {"": 1, "0": 2}, "robot2": {"": 1, "0": 3}}


@pytest.mark.parametrize("step", [0.05, 0.2, 0.5, 1.0])
def test_defaults_follow_the_step_period(step):
    c = ReliabilityConfig.from_options(step)
    assert c.step_period == step
    assert c.liveness_timeout == max(3.0, 10 * step)
    assert c.token_retry == max(1.0, 5 * step)
    assert c.stall_timeout == c.liveness_timeout + 2 * c.token_retry
    assert c.startup_grace == min(2.0, c.liveness_timeout)
    assert c.forget_after == max(30.0, 10 * c.liveness_timeout)
    assert c.event_rate == 20.0


def test_derived_defaults_use_the_given_periods():
    c = ReliabilityConfig.from_options(0.2, liveness_timeout=1.0, token_retry=0.25)
    assert (c.stall_timeout, c.startup_grace, c.forget_after) == (1.5, 1.0, 30.0)
    c = ReliabilityConfig.from_options(0.2, liveness_timeout=5.0)
    assert (c.token_retry, c.stall_timeout, c.startup_grace, c.forget_after) == (1.0, 7.0, 2.0, 50.0)


def test_given_values_are_kept_and_the_config_is_frozen():
    c = ReliabilityConfig.from_options(0.2, liveness_timeout=1.5, token_retry=0.3, stall_timeout=4.0,
                                       startup_grace=0.0, forget_after=9.0, event_rate=5.0)
    assert (c.liveness_timeout, c.token_retry, c.stall_timeout, c.startup_grace, c.forget_after, c.event_rate) \
        == (1.5, 0.3, 4.0, 0.0, 9.0, 5.0)
    with pytest.raises(AttributeError):
        c.token_retry = 2.0  # type: ignore[misc]


@pytest.mark.parametrize("kw, word", [
    ({"step_period": 0}, "step period"), ({"step_period": -1}, "step period"),
    ({"step_period": math.nan}, "step period"), ({"token_retry": 0}, "token_retry"),
    ({"liveness_timeout": math.inf}, "liveness_timeout"), ({"startup_grace": -0.5}, "startup_grace"),
    ({"forget_after": "30"}, "forget_after"), ({"stall_timeout": True}, "stall_timeout"),
])
def test_bad_periods_are_one_line_errors(kw, word):
    step = kw.pop("step_period", 0.2)
    with pytest.raises(TaskUpdateError, match=word) as info:
        ReliabilityConfig.from_options(step, **kw)
    assert "\n" not in str(info.value)


def test_node_without_periods_uses_the_defaults():
    bus = LocalBus()
    node = RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1}, team=["robot1"]), NS)
    assert node.config == ReliabilityConfig.from_options(0.2)
    assert node.step_period == 0.2


def _team(local_team, bus, costs=TWO):
    team = local_team(costs, bus=bus, settle=3.0)  # past the default startup grace (2 s); no period given
    return team.nodes, team.mon, team.inj


def test_lost_hand_over_is_resent_after_the_default_token_retry(local_team):
    """Two robots with every period at its default; the first token hand-over is lost.  The sender resends
    it after token_retry = max(1 s, 5 steps) = 1 s and the task is allocated."""
    bus = LocalBus()
    nodes, mon, inj = _team(local_team, bus)
    sent: list[tuple[float, int]] = []

    def fault(topic, data, sender, receiver):
        if topic.endswith("/token") and receiver == "robot2":
            sent.append((bus.time, json.loads(data)["hop"]))
            if len(sent) == 1:
                return []  # lost
        return None

    bus.fault = fault
    inj.publish(["F a"], task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    assert [h for _, h in sent] == [1, 1]
    retry = nodes["robot1"].config.token_retry
    assert retry - 0.21 <= sent[1][0] - sent[0][0] <= retry + 0.21  # resent on the first step after token_retry
    assert mon.allocations["t1"]["alpha"] == ["robot1"]


def test_silent_robot_is_lost_after_the_default_liveness_timeout(local_team):
    bus = LocalBus()
    nodes, mon, inj = _team(local_team, bus)
    last = {}

    def fault(topic, data, sender, receiver):
        if topic.endswith("/robot_state") and sender == "robot2":
            last["t"] = bus.time
        return None

    bus.fault = fault
    bus.run(duration=nodes["robot2"].config.quiet_beat + 0.25)  # (an idle robot beats every quiet_beat: one seen)
    nodes["robot2"].t.shutdown()
    assert bus.run(until=lambda: any(e["kind"] == "robot_lost" for e in mon.all_events), duration=10)
    lost_after = bus.time - last["t"]
    timeout = nodes["robot1"].config.liveness_timeout
    assert timeout == 3.0 and timeout < lost_after <= timeout + 0.25


def test_newcomer_waits_the_default_startup_grace_before_starting_a_token():
    """A robot alone on the bus is its own quorum; it still listens for startup_grace (2 s) first."""
    bus = LocalBus()
    node = RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1, "0": 2}, team=["robot1"]), NS)
    mon = Monitor(LocalTransport("watch", bus), NS)
    Injector(LocalTransport("inject", bus), NS).publish(["F a"], task_id="t1")
    t0 = bus.time
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    started = next(e for e in mon.all_events if e["kind"] == "token_started")
    assert node.config.startup_grace == 2.0
    assert 2.0 <= started["stamp"] - t0 <= 2.0 + 0.25


def test_a_lone_survivor_never_decides_alone_even_after_the_default_forget_after(local_team):
    """Three robots of the team file; two die.  The survivor is 1 of 3: it admits nothing and allocates
    nothing, also once forget_after (30 s) has passed since it last heard them (the majority is of the team
    file, never of the robots heard from), and says so; when one of them is back, the waiting task is
    allocated."""
    costs = {"robot1": {"": 1, "0": 2}, "robot2": {"": 1}, "robot3": {"": 1}}
    bus = LocalBus()
    team = local_team(costs, bus=bus, settle=3.0)
    nodes, mon, inj = team.nodes, team.mon, team.inj
    team.kill("robot2")
    team.kill("robot3")
    inj.publish(["F a"], task_id="t1")
    forget = nodes["robot1"].config.forget_after
    assert forget == 30.0
    assert not bus.run(until=lambda: "t1" in mon.allocations, duration=forget + 10.0)
    assert nodes["robot1"].allocation_of("t1") is None and nodes["robot1"].order.ledger.task("t1") is None
    assert any("no quorum: 1 of 3 robots reachable" in e["message"] for e in team.events("no_quorum"))
    team.start("robot2")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=15)
    assert mon.allocations["t1"]["assignments"] == {"robot1": [0], "robot2": []}


def test_stalled_token_is_recovered_after_the_default_stall_timeout(local_team):
    """robot1 passes the token to robot2 and dies; robot2 dies before passing it on.  The coordinator
    (robot3) recovers from the last hand-over it saw once stall_timeout (liveness + 2 retry = 5 s) passed."""
    costs = {r: {"": 1, "0": 2} for r in ("robot1", "robot2", "robot3", "robot4", "robot5")}
    bus = LocalBus()
    nodes, mon, inj = _team(local_team, bus, costs)
    seen: list[float] = []

    def fault(topic, data, sender, receiver):
        if topic.endswith("/token") and json.loads(data)["to"] == "robot2":
            if not seen:
                seen.append(bus.time)
                for r in ("robot1", "robot2"):  # both die right after the hand-over is on the wire
                    bus.schedule(0.0, nodes[r].t.shutdown)
        return None

    bus.fault = fault
    inj.publish(["F a"], task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=20)
    rec = next(e for e in mon.all_events if e["kind"] == "token_recovered")
    stall = nodes["robot3"].config.stall_timeout
    assert rec["sender"] == "robot3" and stall == 5.0
    assert stall <= rec["stamp"] - seen[0] <= stall + 0.5
    assert set(mon.allocations["t1"]["order"]) <= {"robot1", "robot3", "robot4", "robot5"}


@pytest.mark.parametrize("step", [0.05, 0.2, 0.5, 1.0])
@pytest.mark.parametrize("size", [1, 3, 10, 30, 50])
def test_the_quiet_beat_of_a_team_of_up_to_50_robots_is_the_default(step, size):
    """A quarter of the liveness timeout, at most 2 s, at least a step: the same configuration whatever the size
    of a team of up to QUIET_TEAM robots (the default liveness timeout too)."""
    for liveness in (None, 1.0, 10.0, 40.0):
        c = ReliabilityConfig.from_options(step, liveness_timeout=liveness)
        assert c.for_team(size) == c and c.large_team == 0
        assert c.quiet_beat == max(step, min(c.liveness_timeout / 4, 2.0))
    assert ReliabilityConfig.from_options(step).quiet_beat == max(step, min(max(3.0, 10 * step) / 4, 2.0))


def test_the_quiet_beat_of_a_larger_team_grows_with_it_within_the_liveness_timeout():
    """Above 50 robots the quiet beat may grow to 2 s x n / 50 (a robot hears at most 25 unchanged heartbeats a
    second), never to more than a quarter of the liveness timeout: every period, the liveness timeout and so the
    failure detection time, stays as given."""
    c = ReliabilityConfig.from_options(1.0, liveness_timeout=10.0)
    big = c.for_team(100)
    assert big.large_team == 100 and big.quiet_beat == 2.5  # (the n100m10 benchmark: 2 s before)
    assert (big.liveness_timeout, big.token_retry, big.stall_timeout) == (10.0, c.token_retry, c.stall_timeout)
    assert ReliabilityConfig.from_options(1.0, liveness_timeout=16.0).for_team(100).quiet_beat == 4.0
    assert ReliabilityConfig.from_options(1.0, liveness_timeout=40.0).for_team(100).quiet_beat == 4.0
    assert ReliabilityConfig.from_options(1.0, liveness_timeout=40.0).for_team(200).quiet_beat == 8.0
    given = ReliabilityConfig.from_options(0.2, liveness_timeout=3.0).for_team(1000)
    assert given.quiet_beat == 0.75 and given.liveness_timeout == 3.0  # a liveness timeout given: 4 beats in it
    for size in (51, 75, 100, 300):
        for liveness in (3.0, 10.0, 30.0):
            q = ReliabilityConfig.from_options(0.2, liveness_timeout=liveness).for_team(size).quiet_beat
            assert liveness / q >= 4 - 1e-9  # at least four beats per liveness timeout
            assert size / q <= 25.0 + 1e-9 or q == liveness / 4  # at most 25 a second, where the timeout allows


@pytest.mark.parametrize("step", [0.05, 0.2, 1.0])
@pytest.mark.parametrize("size", [51, 60, 100, 300, 1000])
def test_a_larger_team_defaults_its_liveness_timeout_to_four_of_its_quiet_beats(step, size):
    """Above 50 robots the default liveness timeout is four quiet beats of the team (0.16 s per robot: 16 s at
    n = 100), so the quiet beat reaches 2 s x n / 50 and a robot hears at most 25 heartbeats a second whatever n
    (issue 23, item 3); what derives from it by default derives from that; a period given stays as given."""
    c = ReliabilityConfig.from_options(step)
    big = c.for_team(size)
    liveness = max(3.0, 10 * step, 0.16 * size)
    assert big.large_team == size and big.liveness_timeout == pytest.approx(liveness)
    assert big.quiet_beat == pytest.approx(max(step, 0.04 * size)) and size / big.quiet_beat <= 25.0 + 1e-9
    assert big.liveness_timeout / big.quiet_beat >= 4 - 1e-9
    assert big.stall_timeout == pytest.approx(liveness + 2 * c.token_retry)
    assert big.startup_grace == 2.0 and big.forget_after == pytest.approx(max(30.0, 10 * liveness))
    assert big.for_team(size) == big and big.for_team(10) == c  # back to a small team: the small defaults
    kept = ReliabilityConfig.from_options(step, liveness_timeout=10.0, stall_timeout=7.0).for_team(size)
    assert (kept.liveness_timeout, kept.stall_timeout) == (10.0, 7.0)
    assert kept.forget_after == max(30.0, 100.0) and kept.quiet_beat == max(step, min(2.5, 0.04 * size))


def test_a_node_of_a_large_team_beats_at_its_teams_quiet_beat_and_keeps_it_when_retuned():
    bus = LocalBus()
    team = [f"robot{i}" for i in range(1, 61)]
    node = RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1}, team=team), NS, 1.0,
                     liveness_timeout=20.0, voters=team)
    assert node.config.large_team == 60 and node.config.quiet_beat == 2.4
    assert node.members.config is node.config and node.tokens.config is node.config
    sent = []
    bus.fault = lambda topic, data, sender, receiver: sent.append(bus.time) if topic.endswith("/robot_state") \
        and receiver == "robot1" else None
    bus.run(duration=12.5)
    gaps = [b - a for a, b in zip(sent[1:], sent[2:], strict=False)]  # (after the start and the first step)
    assert gaps and all(2.4 - 1e-6 <= g <= 3.0 + 1e-6 for g in gaps), gaps
    node.retune(ReliabilityConfig.from_options(1.0, liveness_timeout=30.0))  # a parameter set: the team stays
    assert node.config.large_team == 60 and node.config.quiet_beat == 2.4 and node.config.liveness_timeout == 30.0
    small = RobotNode(LocalTransport("robot2", LocalBus()), TablePlanner("robot2", {"": 1}, team=team[:50]), NS,
                      1.0, liveness_timeout=20.0, voters=team[:50])
    assert small.config == ReliabilityConfig.from_options(1.0, liveness_timeout=20.0) and small.config.quiet_beat == 2.0


def test_the_leaders_raft_beat_of_a_larger_team_is_no_faster_than_its_quiet_beat():
    """The leader's heartbeat comes no more often than (n - 1) / 25 s (but at least every quarter of the liveness
    timeout), and an election waits at least three of them, so that the leader's n - 1 answers a round stay at
    most 25 a second where the liveness timeout allows it; a small team keeps the timing it had (3 and 10 ticks
    at the default 0.2 s step up to 8 robots, 8 and 25 at a 1 s step up to 21).  Above 50 robots the beat is
    also no more frequent than the team's quiet beat (issue 23, item 3), as each robot's heartbeats are."""
    for voters in (3, 8, 21):
        assert (node_raft(voters, 0.1, 10.0).heartbeat_ticks, node_raft(voters, 0.1, 10.0).election_ticks) == (8, 25)
    for voters in (3, 8):
        assert (node_raft(voters, 0.1, 3.0).heartbeat_ticks, node_raft(voters, 0.1, 3.0).election_ticks) == (3, 10)
    for voters in (2, 3, 9, 10, 21, 22, 30, 50):
        for liveness in (3.0, 10.0):
            cfg = node_raft(voters, 0.1, liveness)
            assert cfg == node_raft(voters, 0.1, liveness, None)
            beat = cfg.heartbeat_ticks * 0.1
            assert cfg.election_ticks >= 3 * cfg.heartbeat_ticks
            assert (voters - 1) / beat <= 25.0 + 1e-9 or cfg.heartbeat_ticks == math.ceil(liveness / 0.4 - 1e-9)
            # and no slower than needed: one tick less would hear more than 25 answers, or it is the old timing
            assert (voters - 1) / (beat - 0.1) > 25.0 or cfg.heartbeat_ticks == max(3, round(liveness / 0.4) // 3)
    assert (node_raft(30, 0.1, 3.0).heartbeat_ticks, node_raft(30, 0.1, 3.0).election_ticks) == (8, 24)
    assert (node_raft(30, 0.1, 10.0).heartbeat_ticks, node_raft(30, 0.1, 10.0).election_ticks) == (12, 36)
    for voters, quiet, liveness in ((60, 2.4, 9.6), (100, 4.0, 16.0), (100, 2.5, 10.0), (300, 12.0, 48.0)):
        cfg = node_raft(voters, 0.1, liveness, quiet)
        beat = cfg.heartbeat_ticks * 0.1
        assert beat == pytest.approx(quiet) and cfg.election_ticks >= 3 * cfg.heartbeat_ticks
        assert (voters - 1) / beat <= 25.0 or quiet == liveness / 4  # the answers a second at the leader
        assert cfg.election_spread == max(cfg.election_ticks, 3 * voters)  # (team_spread, as before)
    node = RobotNode(LocalTransport("robot1", LocalBus()), TablePlanner(
        "robot1", {"": 1}, team=[f"robot{i}" for i in range(1, 101)]), NS, 1.0, voters=[f"robot{i}" for i in
                                                                                          range(1, 101)])
    raft = node.order.node.replica.node.cfg
    assert node.config.liveness_timeout == 16.0 and node.config.quiet_beat == 4.0
    assert node.config.log_tick == 0.4  # ten ticks a beat: 2.5 wakes a second, not 10 (an idle robot's own cost)
    assert (raft.heartbeat_ticks, raft.election_ticks) == (10, 30)  # a 4 s beat, an election after 12 s
    for step in (0.01, 0.05, 0.2, 1.0):
        assert ReliabilityConfig.from_options(step).for_team(50).log_tick == max(0.02, min(0.1, step / 2))
