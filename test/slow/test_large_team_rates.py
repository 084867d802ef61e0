"""A robot's heartbeat and Raft work in a team of more than 50 robots does not grow with the team (issue 23, item 3).

Above QUIET_TEAM (50) robots the default liveness timeout is four quiet beats of 2 s x n / 50, the quiet beat
follows, and the leader's Raft heartbeat is no more frequent than the quiet beat (nodes/reliability.py,
nodes/consensus_node.node_raft): every robot hears at most about 25 heartbeats a second and the log's leader at
most about 25 answers a second, whatever n.  The team here is 60 robots on the deterministic local bus, signed,
every default; the old defaults (a 3 s liveness timeout at the 0.2 s step) gave each robot 79 heartbeats a second
and the leader 200 answers.
"""

from __future__ import annotations

import json
from collections import Counter

from helpers.local_team import LocalTeam

N = 60
MEASURE = 20.0


def test_an_idle_team_of_60_hears_at_most_25_heartbeats_and_the_leader_25_answers_a_second():
    team = LocalTeam({f"robot{i}": {} for i in range(1, N + 1)}, settle=16.0)
    leader = team.sequencer()
    assert leader is not None
    cfg = team.nodes["robot1"].config
    assert cfg.large_team == N and cfg.liveness_timeout == 0.16 * N and cfg.quiet_beat == 0.04 * N
    beats: Counter[str] = Counter()
    answers = [0]

    def count(topic: str, data: str, sender: str, receiver: str) -> None:
        if topic.endswith("/robot_state"):
            beats[receiver] += 1
        elif topic.endswith("/raft") and receiver == leader and sender != leader:
            if any(m.get("dst") == leader for m in json.loads(data)["msgs"]):
                answers[0] += 1
        return None

    team.bus.fault = count
    team.run(duration=MEASURE)
    team.bus.fault = None
    per_robot = [beats[r] / MEASURE for r in team.nodes]
    assert max(per_robot) <= 25.0 * 1.1, max(per_robot)  # (n - 1) / 2.4 s = 24.6
    assert min(per_robot) >= (N - 1) / (cfg.quiet_beat + 1.0)  # every peer heard at its quiet beat
    assert answers[0] / MEASURE <= 25.0 * 1.1, answers[0] / MEASURE
    assert team.sequencer() == leader  # one leader throughout, nobody lost
    assert not team.events("robot_lost") and not team.events("quorum_lost")
