"""`taskupdate team` creates its robots, so submits their synthesis jobs, in the order the token visits them."""

from __future__ import annotations

import random

from taskupdate_ros.cli.team_cmd import hosting_order, parse_robots
from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.reliability import ReliabilityConfig


def test_a_team_process_hosts_its_robots_in_the_tokens_order():
    ids = [f"robot{i}" for i in range(1, 101)]
    rng = random.Random(3)
    for _ in range(20):
        hosted = rng.sample(ids, 25)
        coordinator = Membership("robot1", lambda: 100.0, ReliabilityConfig.from_options(1.0))
        for r in ids[1:]:
            coordinator.heard({"robot": r, "sender": r, "status": "executing", "boot": 1.0, "stamp": 100.0})
        token_order = coordinator.live()  # (nodes/token_protocol.py: the coordinator's order)
        assert hosting_order(hosted) == [r for r in token_order if r in hosted]
    # robot10 is the token's second robot, not the tenth: a range is hosted in that order
    assert hosting_order(parse_robots("robot1..robot12", ids))[:4] == ["robot1", "robot10", "robot11", "robot12"]
