"""Heartbeats in a `taskupdate team` process: one parse per heartbeat for all the process's nodes, a short path
per node for a heartbeat whose content did not change, and every security check still every node's own.

The robots here share nodes/decode_cache.py as the nodes of one `taskupdate team` process do (the local bus
hands each node its copy of a sample; the cache is per process).  Issue 23, items 3 and 5.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from helpers.local_team import LocalTeam

from taskupdate_ros.nodes import decode_cache
from taskupdate_ros.transport.local import LocalTransport

ROBOTS = [f"robot{i}" for i in range(1, 7)]
SOURCE = "robot6"
STEP = 1.0  # the n100m10 layout's step: liveness 10 s, quiet beat 2 s
LIVENESS = 10.0


@pytest.fixture
def team() -> Iterator[LocalTeam]:
    decode_cache.enable()
    try:
        yield LocalTeam({r: {} for r in ROBOTS}, step=STEP, settle=4.0, liveness_timeout=LIVENESS)
    finally:
        decode_cache.disable()


def receivers(team: LocalTeam) -> dict[str, Any]:
    return {r: n for r, n in team.nodes.items() if r != SOURCE}


def beats_of(team: LocalTeam, robot: str) -> list[str]:
    return [t for t in team.bus.messages("/robot_state") if json.loads(t)["sender"] == robot]


def refusals(team: LocalTeam) -> set[tuple[str, str]]:
    """(node, reason) of the auth_failed events about SOURCE's messages."""
    return {(e["sender"], e["details"]["reason"]) for e in team.events("auth_failed")
            if e["details"].get("sender") == SOURCE}


def reporters(team: LocalTeam, kind: str) -> set[str]:
    """The nodes that reported ``kind`` (robot_lost, robot_rejoined) about SOURCE."""
    return {e["sender"] for e in team.events(kind) if e["details"].get("robot") == SOURCE}


def test_a_team_process_parses_each_heartbeat_once_and_takes_unchanged_ones_short(team, monkeypatch):
    """Per heartbeat, one JSON parse for the process (not one copy per node); every node still verifies it (its
    replay state), and an unchanged one refreshes liveness and the peer's latest heartbeat on the short path."""
    loads = json.loads
    parsed: list[str] = []

    def counting(s: Any, *a: Any, **kw: Any) -> Any:
        if isinstance(s, str) and '"type":"robot_state"' in s:
            parsed.append(s)
        return loads(s, *a, **kw)

    verified = [0]
    for node in team.nodes.values():
        inner = node.codec.verifier.verify

        def count(*a: Any, inner: Any = inner, **kw: Any) -> Any:
            if a[0] == "robot_state":
                verified[0] += 1
            return inner(*a, **kw)
        node.codec.verifier.verify = count  # type: ignore[method-assign]
    short0 = {r: n.heartbeats.short for r, n in team.nodes.items()}
    sent0 = len(team.bus.messages("/robot_state"))
    monkeypatch.setattr(json, "loads", counting)
    team.run(duration=12.0)
    monkeypatch.setattr(json, "loads", loads)
    texts = team.bus.messages("/robot_state")[sent0:]
    assert len(texts) >= 6 * len(ROBOTS)  # a quiet beat of 2 s: about 6 each
    # one parse per text for the robots' process, one each in the monitor's and the injector's own codec (before:
    # one copy per robot node, 5 + 2)
    assert len(parsed) == 3 * len(texts), (len(parsed), len(texts))
    assert verified[0] == len(ROBOTS) * len(texts)  # each node verifies every heartbeat (its own as well)
    for rid, node in team.nodes.items():
        short = node.heartbeats.short - short0[rid]
        assert short >= 0.8 * (len(ROBOTS) - 1) * 6, (rid, short)  # unchanged: nearly all of them short
        for peer in ROBOTS:
            if peer != rid:
                assert node.members.is_live(peer)
                delivered = [t for t in beats_of(team, peer) if json.loads(t)["stamp"] < team.bus.time - 0.01]
                assert node.members.info(peer) == json.loads(delivered[-1])  # the newest one


def test_the_content_key_ignores_only_what_changes_at_every_beat(team):
    """Two heartbeats of a robot that differ only in stamp, seq, signature and execution progress have the same
    key (the same object); any other field gives another key."""
    src = team.nodes[SOURCE]
    texts: list[str] = []
    publish = src.t.publish
    src.t.publish = lambda topic, text: texts.append(text) if topic.endswith("robot_state") else None
    try:
        src.heartbeats.publish()
        team.bus.time += 1.0
        src.step += 7
        src.heartbeats.publish()
        src.heartbeats.asked["robot1"] = "0000000000000001"  # an echo for robot1 (``hello``): content
        src.heartbeats.publish()
    finally:
        src.t.publish = publish
    a, b, c = (json.loads(t) for t in texts)
    assert a["stamp"] != b["stamp"] and a["auth"]["seq"] != b["auth"]["seq"] and a["step"] != b["step"]
    for t in texts:
        decode_cache.shared("robot_state", t)
    ka, kb, kc = (decode_cache.beat_key(t) for t in texts)
    assert ka is kb and ka is not None
    assert kc != ka
    assert decode_cache.beat_key("not a heartbeat text seen") is None


def test_a_forged_or_replayed_heartbeat_is_refused_by_every_node_of_a_team_process(team):
    """A dead robot's last heartbeat sent again, or with a new seq or stamp but its old signature (the same content
    key as the heartbeats every node takes on the short path), is refused by every node: the robot stays silent
    to all of them and each counts it lost on time."""
    team.run(duration=6.0)
    team.kill(SOURCE)
    team.run(duration=0.1)  # (what it sent last delivered)
    last = beats_of(team, SOURCE)[-1]
    seen = {r: n.members.peers[SOURCE].last_seen for r, n in receivers(team).items()}
    attacker = LocalTransport("attacker", team.bus)
    msg = json.loads(last)
    bumped = dict(msg, auth=dict(msg["auth"], seq=msg["auth"]["seq"] + 1000))
    restamped = dict(msg, stamp=msg["stamp"] + 5.0)
    topic = next(n.topics["robot_state"] for n in receivers(team).values())
    for _ in range(3):
        team.run(duration=1.5)
        for text in (last, json.dumps(bumped, separators=(",", ":")), json.dumps(restamped, separators=(",", ":"))):
            attacker.publish(topic, text)
        team.run(duration=0.5)
    for rid, node in receivers(team).items():
        assert node.members.peers[SOURCE].last_seen == seen[rid], rid  # nothing refreshed it
    by_node = refusals(team)
    for rid in receivers(team):
        assert (rid, "replay") in by_node and (rid, "bad_signature") in by_node, (rid, sorted(by_node))
    team.run(duration=LIVENESS)
    assert reporters(team, "robot_lost") == set(receivers(team))
    for node in receivers(team).values():
        assert not node.members.is_live(SOURCE)


def test_replay_protection_stays_per_node_in_a_team_process(team):
    """A genuine heartbeat that some nodes of the process missed (and the process has parsed) is new to those
    nodes only: they take it, the nodes that had it refuse it as a replay."""
    team.run(duration=4.0)
    missed = {"robot1", "robot2"}
    team.bus.fault = lambda topic, data, sender, receiver: ([] if topic.endswith("robot_state") and sender == SOURCE
                                                            and receiver in missed else None)
    n0 = len(beats_of(team, SOURCE))
    team.run(until=lambda: len(beats_of(team, SOURCE)) > n0, duration=5.0)
    team.bus.fault = None
    team.kill(SOURCE)
    team.run(duration=0.5)
    text = beats_of(team, SOURCE)[-1]
    seen = {r: n.members.peers[SOURCE].last_seen for r, n in receivers(team).items()}
    team.run(duration=1.0)
    topic = team.nodes["robot1"].topics["robot_state"]
    LocalTransport("attacker", team.bus).publish(topic, text)
    team.run(duration=0.5)
    for rid, node in receivers(team).items():
        fresh = node.members.peers[SOURCE].last_seen > seen[rid]
        assert fresh == (rid in missed), rid
    assert {r for r, why in refusals(team) if why == "replay"} == set(receivers(team)) - missed


def test_a_lost_robot_heard_again_with_the_same_heartbeat_takes_the_full_path(team):
    """The short path is for a peer heard before and live: a robot counted lost that comes back with the same
    content is reported back (robot_rejoined) by every node, as a changed heartbeat is taken in full."""
    team.run(duration=4.0)
    cut = [True]
    team.bus.fault = lambda topic, data, sender, receiver: ([] if cut[0] and topic.endswith("robot_state")
                                                            and sender == SOURCE else None)
    team.run(duration=LIVENESS + 2 * STEP)
    assert reporters(team, "robot_lost") == set(receivers(team))
    short = {r: n.heartbeats.short for r, n in receivers(team).items()}
    cut[0] = False
    team.run(duration=3.0)
    assert reporters(team, "robot_rejoined") == set(receivers(team))
    team.run(duration=5.0)  # and its unchanged heartbeats are short again
    for rid, node in receivers(team).items():
        assert node.heartbeats.short > short[rid], rid
    for node in receivers(team).values():
        assert node.members.is_live(SOURCE) and SOURCE not in node.members.lost


@pytest.mark.parametrize(("robots", "shared"), [("robot1", False), ("robot1,robot2", True)])
def test_a_team_process_shares_decodes_only_between_two_nodes_or_more(robots, shared):
    """`taskupdate team` turns the process's shared decode on for two robots or more; a process of one robot leaves
    it off, as `taskupdate robot` does (with nothing to share, the content key cost more per heartbeat than the
    short path saved: docs/results/team_idle.md, eighth round)."""
    from pathlib import Path

    from taskupdate_ros.cli.main import main

    paper = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"
    decode_cache.disable()
    try:
        assert main(["team", str(paper), "--robots", robots, "--transport", "local", "--insecure",
                     "--duration", "0.3"]) == 0
        assert decode_cache.enabled() is shared
    finally:
        decode_cache.disable()
