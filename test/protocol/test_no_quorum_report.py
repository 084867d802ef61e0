"""``no_quorum`` says what is wrong (nodes/team_log.TeamLog._report_no_quorum).

A follower hears only its leader on the raft topic, so when the leader dies each follower's view of the log is
"1 of n robots reachable" until the next leader is heard.  A soak (2026-12-21) had all nine followers report
"no quorum: 1 of 10 robots reachable" at once when the leader was killed, with nine robots live.  With a live
majority (by heartbeats) a missing leader is an election: reported only if none is heard within twice the
liveness timeout, as "no leader"; a lost majority is reported at once, as before
(test_reliability_faults.py, test_nodes_reliability_config.py)."""

from __future__ import annotations

from helpers.local_team import LocalTeam

ROBOTS = [f"robot{i}" for i in range(1, 6)]


def test_the_leaders_death_is_an_election_not_a_quorum_lost():
    team = LocalTeam({r: {} for r in ROBOTS}, settle=6.0)
    leader = team.sequencer()
    assert leader is not None and not team.events("no_quorum")
    team.kill(leader)
    assert team.run(until=lambda: team.sequencer() not in (None, leader), duration=20.0)
    team.run(duration=3 * team.nodes[ROBOTS[0]].config.liveness_timeout)
    assert not team.events("no_quorum"), [e["message"] for e in team.events("no_quorum")]


def test_a_live_majority_without_a_leader_is_reported_as_no_leader_after_twice_the_liveness_timeout():
    team = LocalTeam({r: {} for r in ROBOTS}, settle=6.0)
    liveness = team.nodes[ROBOTS[0]].config.liveness_timeout
    team.bus.fault = lambda topic, data, sender, receiver: [] if topic.endswith("/raft") else None
    t0 = team.bus.time
    team.run(duration=4 * liveness)
    events = team.events("no_quorum")
    assert {e["sender"] for e in events} == set(ROBOTS), [e["message"] for e in events]
    for e in events:
        assert "no leader: 5 of 5 robots live" in e["message"], e["message"]
        assert e["details"]["live"] == 5
        assert e["stamp"] - t0 >= 2 * liveness
    team.bus.fault = None
    assert team.run(until=lambda: team.sequencer() is not None, duration=20.0)
