"""Membership's quorum: the voters count whether heard or not, so a robot that has heard no one (just restarted,
its heartbeat reader behind) is not a team of one (it would start a token whose order is itself alone, and the
log would commit an allocation naming no one else: sub-tasks unassigned)."""

from __future__ import annotations

from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.reliability import ReliabilityConfig


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def beat(robot: str, boot: float = 1.0) -> dict:
    return {"robot": robot, "sender": robot, "status": "executing", "boot": boot, "stamp": 100.0}


def test_a_robot_that_has_heard_no_voter_has_no_quorum():
    clock = Clock()
    cfg = ReliabilityConfig.from_options(0.2)
    alone = Membership("robot1", clock, cfg)
    assert alone.has_quorum()  # without voters: the robots heard are the team (one, here)
    m = Membership("robot1", clock, cfg)
    m.set_voters(["robot1", "robot2", "robot3"])
    assert not m.has_quorum()  # 1 of 3
    m.heard(beat("robot2"))
    assert m.has_quorum()  # 2 of 3
    clock.t += cfg.liveness_timeout + 0.1
    m.heard(beat("robot3"))
    assert m.has_quorum() and not m.is_live("robot2")  # robot1 and robot3
    clock.t += cfg.liveness_timeout + 0.1
    assert not m.has_quorum()  # both silent: 1 of 3 again


def test_voters_and_robots_heard_outside_them_are_counted_together():
    clock = Clock()
    m = Membership("robot1", clock, ReliabilityConfig.from_options(0.2))
    m.set_voters(["robot1", "robot2", "robot3"])
    m.heard(beat("robot4"))  # a robot heard that is not a voter still counts in the team (never fewer)
    assert m.team() == ["robot1", "robot4"]
    assert m.has_quorum()  # 2 live of robot1..robot4: half, with the smallest id
    clock.t += 100.0  # robot4 forgotten (forget_after): robot1 alone of the three voters
    assert not m.has_quorum()


def test_no_quorum_lost_before_the_first_quorum():
    """A robot starting before its peers has never had a quorum: nothing is lost, and the first one is not
    "regained" (a test saw quorum_lost at every robot's start once the voters counted); later changes are."""
    clock = Clock()
    cfg = ReliabilityConfig.from_options(0.2)
    m = Membership("robot1", clock, cfg)
    m.set_voters(["robot1", "robot2", "robot3"])
    assert m.update_quorum() is None and not m.has_quorum()
    m.heard(beat("robot2"))
    assert m.update_quorum() is None and m.has_quorum()  # the first quorum
    clock.t += cfg.liveness_timeout + 0.1
    assert m.update_quorum() == "lost" and m.quorum_team() == ["robot1", "robot2", "robot3"]
    m.heard(beat("robot3"))
    assert m.update_quorum() == "regained"
    alone = Membership("robot1", clock, cfg)  # without voters: its own quorum from the start, as before
    assert alone.update_quorum() is None and alone.has_quorum()


def test_a_heartbeat_checked_late_counts_when_it_came_but_never_moves_liveness_back():
    """nodes/heartbeat.py's check_late: a heartbeat put aside and checked later counts as heard when it arrived
    (no clock sample); after a stall of my own loop moved the peers' last heartbeat forward, a late one from
    before the stall does not move it back (the peer would be counted lost for my stall)."""
    clock = Clock()
    cfg = ReliabilityConfig.from_options(1.0, liveness_timeout=10.0)
    m = Membership("robot1", clock, cfg)
    m.heard(beat("robot2"))
    arrived = clock.t + 2.0
    clock.t += 9.0
    m.heard(beat("robot2"), at=arrived)
    assert m.peers["robot2"].last_seen == arrived
    clock.t = arrived + cfg.liveness_timeout - 0.1
    assert m.is_live("robot2") and not m.detect_lost()
    m.note_tick()
    clock.t += 30.0  # my own loop stalls for 30 s
    assert m.note_tick() > cfg.liveness_timeout
    moved = m.peers["robot2"].last_seen
    assert moved > arrived
    m.heard(beat("robot2"), at=arrived)  # the one put aside before the stall, checked now
    assert m.peers["robot2"].last_seen == moved and not m.detect_lost()
