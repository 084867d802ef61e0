"""A watcher started late (``status``, ``cancel``, a dashboard opened later) counts an allocation as the team's
decision only on what proves a quorum decision (nodes/commits.py): never on one robot's heartbeat plus the lone
proposal it heard, which showed a stolen robot key's forgery once the real allocation had left its holder's history."""

from __future__ import annotations

import json

from test_agree_local import TASK, THREE, Team, _thief

from taskupdate_ros.nodes.commits import Commits
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.transport.local import LocalTransport

NS = "/taskupdate"


def _allocated(team):
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=20)
    real = team.nodes["robot1"].allocation_of("t1")
    assert real is not None and real.get("decided_by") == "log"
    return real


def _forge(team, member, alpha):
    """An allocation of t1 signed with ``member``'s stolen key, without ``decided_by: log``, from its own writer."""
    codec, messages = _thief(team, member)
    evil = LocalTransport("evil", team.bus)
    fields = dict(task_id="t1", mode="token", injected_at=team.bus.time, time_from_injection=0.0, order=list(THREE),
                  turns=list(THREE), digests={}, alpha=alpha,
                  assignments={r: [j for j, a in enumerate(alpha) if a == r] for r in THREE}, unassigned=[],
                  costs={r: 10.0 for r in set(alpha)}, total_cost=10.0 * len(set(alpha)), algorithm="token",
                  subtasks=TASK)
    forged = messages.make("allocation", member, team.bus.time, **fields)
    evil.publish(f"{NS}/allocation", codec.encode("allocation", forged))
    return forged


def _late_watcher(team, seconds=3.0):
    """A monitor started now; ``mon.heard``: the stamps of the allocation messages its transport delivered."""
    t = LocalTransport("late", team.bus)
    heard = []
    t.subscribe(f"{NS}/allocation", lambda data: heard.append(json.loads(data)["stamp"]))
    mon = Monitor(t, NS, security=team.security(None))
    mon.heard = heard
    team.bus.run(duration=seconds)  # the allocations' transient-local history, then heartbeats of every robot
    return mon


def test_a_late_watcher_that_heard_only_a_forgery_shows_no_decision():
    """The real holder dies after the commit (its writer's history, with the real allocation, goes with it); a
    forgery signed with its stolen key stays on the bus.  A watcher started then hears only the forgery, and every
    live robot's heartbeat lists t1 as allocated: it must not show the forgery (before the fix it did)."""
    team = Team(THREE)
    real = _allocated(team)
    holder = real["sender"]
    forged = _forge(team, holder, [holder] * 3)
    assert forged["alpha"] != real["alpha"]
    team.bus.run(duration=0.5)
    team.kill(holder)
    team.bus.run(duration=3.0)
    for r in team.live():  # the robots hold the committed allocation, not the forgery
        assert team.nodes[r].allocation_of("t1")["alpha"] == real["alpha"], r
    late = _late_watcher(team)
    assert late.heard == [forged["stamp"]]  # only the forgery heard
    assert set(late.robots) == set(team.live()) and all("t1" in late.robots[r]["allocated"] for r in team.live())
    assert "t1" not in late.allocations


def test_a_late_watcher_hearing_the_real_allocation_and_a_forgery_shows_the_real_one():
    """The holder alive: a watcher started after a forgery (robot1's stolen key, everything to robot1) hears both
    proposals; the robots' heartbeats confirm the real one's assignment and refute the forgery's (before the fix:
    two proposals, so neither was shown)."""
    team = Team(THREE)
    real = _allocated(team)
    forged = _forge(team, "robot1", ["robot1"] * 3)
    assert forged["alpha"] != real["alpha"]
    late = _late_watcher(team)
    assert sorted(late.heard) == sorted([real["stamp"], forged["stamp"]])  # it heard both
    shown = late.allocations.get("t1")
    assert shown is not None and (shown["sender"], shown["stamp"]) == (real["sender"], real["stamp"])


def test_a_late_watcher_without_a_forgery_still_shows_the_decision():
    """The path the heartbeats are for (a status or a dashboard started after the commit's event): shown."""
    team = Team(THREE)
    real = _allocated(team)
    late = _late_watcher(team)
    assert late.allocations.get("t1") == real


def test_one_robots_heartbeat_is_not_a_quorum():
    """The real allocation heard and confirmed by its holders' reports, but only one of the three voters has
    listed it as allocated so far: not decided; a second voter (a majority of the team file's three) decides it."""
    team = Team(THREE)
    real = _allocated(team)
    team.bus.run(duration=2.0)
    beats = {r: team.mon.robots[r] for r in THREE}
    c = Commits(THREE)
    assert c.on_allocation(real) is None
    first, second, third = sorted(THREE, key=lambda r: r != real["alpha"][0])  # (not in the order that decides)
    strip = {k: v for k, v in beats[second].items() if k != "allocated"}  # its reports, not its adoption
    strip3 = {k: v for k, v in beats[third].items() if k != "allocated"}
    assert c.on_state(strip) == [] and c.on_state(strip3) == []
    assert c.on_state(beats[first]) == []  # one voter's word: no quorum
    assert c.on_state(beats[second]) == [real]


def test_heartbeats_heard_before_the_proposal_decide_it_when_it_arrives():
    """A late watcher over DDS may get every robot's heartbeat before the allocations' transient-local replay
    (`taskupdate status` in test_cancel_dds, 3 s steps): the proposal is decided as it arrives."""
    team = Team(THREE)
    real = _allocated(team)
    team.bus.run(duration=2.0)
    c = Commits(THREE)
    assert [c.on_state(team.mon.robots[r]) for r in THREE] == [[], [], []]
    assert c.on_allocation(real) == real


def test_a_thief_heard_alone_claiming_a_team_of_one_decides_nothing():
    """The only heartbeat heard is a stolen robot3 key's: it lists t1 allocated, claims a log of one voter
    (``consensus.team`` 1) and reports holding every sub-task its forgery gives it: no decision (a majority is of
    at least two robots where the team file has two); robot1's true heartbeat then refutes the forgery."""
    team = Team(THREE)
    _allocated(team)
    team.bus.run(duration=2.0)
    forged = _forge(team, "robot3", ["robot3"] * 3)
    beat = team.mon.robots["robot3"]
    lie = {**beat, "consensus": {**beat["consensus"], "team": 1}, "allocated": ["t1"],
           "tasks": [{"task_id": "t1", "state": "allocated", "mine": [0, 1, 2]}]}
    c = Commits(team.team.robots())
    assert c.on_allocation(forged) is None
    assert c.quorum() == 2 and c.on_state(lie) == [] and c.quorum() == 2
    assert c.on_state(team.mon.robots["robot1"]) == []  # (robot1 holds sub-tasks of t1 the forgery gives robot3)


def test_a_stolen_keys_allocation_committed_event_is_not_the_decision():
    """A live watcher: right after the injection, a stolen key of a robot that does not lead the log publishes a
    forged allocation and an ``allocation_committed`` event naming it.  The event counts only once a majority of
    the voters' heartbeats name its sender the log's leader, which they do not: the monitor and the injector show
    the allocation the log committed (before the fix, the forgery: any robot's event counted)."""
    team = Team(THREE)
    leader = team.sequencer()
    thief = next(r for r in THREE if r != leader)
    team.inj.publish(TASK, task_id="t1")
    team.bus.run(duration=0.05)
    forged = _forge(team, thief, [thief] * 3)
    codec, messages = _thief(team, thief)
    codec.signer._seq += 1000  # (past the forged allocation's seq: _forge's codec is another copy of the key)
    event = messages.make("event", thief, team.bus.time, level="info", kind="allocation_committed",
                          message="the team's log committed the allocation of t1", task_id="t1",
                          details={"holder": thief, "stamp": forged["stamp"], "alpha": forged["alpha"], "index": 9})
    LocalTransport("evil2", team.bus).publish(f"{NS}/events", codec.encode("event", event))
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=20)
    team.bus.run(duration=1.0)
    real = team.nodes["robot1"].allocation_of("t1")
    assert (real["sender"], real["stamp"]) != (thief, forged["stamp"])
    heard = [e for e in team.events("allocation_committed") if e["task_id"] == "t1"]
    assert {e["sender"] for e in heard} == {thief, leader}  # the forged event and the leader's were both heard
    for shown in (team.mon.allocations.get("t1"), team.inj.allocations.get("t1")):
        assert shown is not None and (shown["sender"], shown["stamp"]) == (real["sender"], real["stamp"])


def test_the_leaders_event_heard_before_any_heartbeat_counts_once_they_name_it():
    """A watcher that hears the leader's allocation_committed event before any heartbeat keeps it; the heartbeats
    (without their lists of allocated tasks, so only the event can decide) confirm its sender as the log's leader:
    the proposal it names is decided, once."""
    team = Team(THREE)
    real = _allocated(team)
    team.bus.run(duration=2.0)
    event = next(e for e in team.events("allocation_committed") if e["task_id"] == "t1")
    assert event["sender"] == team.sequencer()
    c = Commits(THREE)
    assert c.on_allocation(real) is None and c.on_event(event) is None  # (no heartbeat yet: not confirmed)
    beats = [{k: v for k, v in team.mon.robots[r].items() if k != "allocated"} for r in sorted(THREE)]
    decided = [m for b in beats for m in c.on_state(b)]
    assert decided == [real] and c.decided["t1"] == (real["sender"], real["stamp"]) and not c.events
