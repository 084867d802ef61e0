"""Heartbeats that need no check yet (nodes/heartbeat.py, ``Heartbeats.unneeded`` and ``check_late``; issue 23,
item 3): a robot alone in its process verifies a quiet peer's heartbeat every other beat, puts the others aside
unchecked, and still finds a dead peer lost ``liveness_timeout`` after its last genuine heartbeat; a changed
heartbeat is taken at once; forged copies of an unchanged one keep no dead robot alive.

The robots here do not share nodes/decode_cache.py (as robots in separate processes: the default of LocalTeam).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from helpers.local_team import LocalTeam

from taskupdate_ros.nodes import decode_cache
from taskupdate_ros.transport.local import LocalTransport

ROBOTS = [f"robot{i}" for i in range(1, 5)]
SOURCE = "robot4"
STEP = 1.0
LIVENESS = 10.0  # quiet beat 2 s (a quarter of it, at most 2 s); resample_after 4.5 s


@pytest.fixture
def team() -> Iterator[LocalTeam]:
    assert not decode_cache.enabled()
    yield LocalTeam({r: {} for r in ROBOTS}, step=STEP, settle=4.0, liveness_timeout=LIVENESS)


def receivers(team: LocalTeam) -> dict[str, Any]:
    return {r: n for r, n in team.nodes.items() if r != SOURCE}


def beats_of(team: LocalTeam, robot: str) -> list[str]:
    return [t for t in team.bus.messages("/robot_state") if json.loads(t)["sender"] == robot]


def count_checks(team: LocalTeam) -> dict[str, list[int]]:
    """node -> [robot_state signature checks of SOURCE's heartbeats]; counted from now on."""
    out: dict[str, list[int]] = {}
    for rid, node in receivers(team).items():
        box = out[rid] = [0]
        inner = node.codec.verifier.verify

        def count(kind: str, msg: dict[str, Any], *a: Any, inner: Any = inner, box: list[int] = box,
                  **kw: Any) -> Any:
            if kind == "robot_state" and msg.get("sender") == SOURCE:
                box[0] += 1
            return inner(kind, msg, *a, **kw)
        node.codec.verifier.verify = count  # type: ignore[method-assign]
    return out


def lost_at(team: LocalTeam, robot: str) -> dict[str, float]:
    """node -> bus time of its robot_lost event about ``robot``."""
    return {e["sender"]: e["stamp"] for e in team.events("robot_lost") if e["details"].get("robot") == robot}


def test_a_quiet_peer_is_verified_every_other_beat_and_stays_live(team):
    checks = count_checks(team)
    n0 = len(beats_of(team, SOURCE))
    unchecked0 = {r: n.heartbeats.unchecked for r, n in receivers(team).items()}
    team.run(duration=40.0)
    sent = len(beats_of(team, SOURCE)) - n0
    assert sent >= 18  # a beat every 2 s
    for rid, node in receivers(team).items():
        assert 0.35 * sent <= checks[rid][0] <= 0.65 * sent, (rid, checks[rid][0], sent)
        assert node.heartbeats.unchecked - unchecked0[rid] >= 0.35 * sent
        assert node.heartbeats.checked_late == 0  # each one put aside was superseded by the next, checked one
        assert node.members.is_live(SOURCE)
    assert not team.events("robot_lost")


def test_a_dead_peer_whose_last_heartbeat_was_put_aside_is_lost_a_liveness_timeout_after_it(team):
    node = team.nodes["robot1"]
    # run until SOURCE's newest heartbeat is the one robot1 put aside (every other one is)
    assert team.run(until=lambda: SOURCE in node.heartbeats._aside
                    and node.heartbeats._aside[SOURCE][0] == beats_of(team, SOURCE)[-1], duration=20.0)
    last = team.bus.time
    team.kill(SOURCE)
    team.run(until=lambda: "robot1" in lost_at(team, SOURCE), duration=3 * LIVENESS)
    assert node.heartbeats.checked_late == 1  # checked once, near the timeout: genuine, it counted when it came
    lost_after = lost_at(team, SOURCE)["robot1"] - last
    assert LIVENESS < lost_after <= LIVENESS + STEP + 0.01, lost_after
    assert not any(e["details"].get("sender") == SOURCE for e in team.events("auth_failed"))


def test_a_changed_heartbeat_is_checked_and_taken_at_once(team):
    team.run(duration=8.0)
    checks = count_checks(team)
    src = team.nodes[SOURCE]
    n0 = len(beats_of(team, SOURCE))
    team.run(until=lambda: len(beats_of(team, SOURCE)) > n0, duration=3.0)  # an unchanged one: put aside
    team.run(duration=0.1)
    before = {r: c[0] for r, c in checks.items()}
    src.heartbeats.asked["robot1"] = "0000000000000001"  # an echo for robot1 (``hello``): another content
    src.heartbeats.publish()
    team.run(duration=0.1)
    for rid, node in receivers(team).items():
        assert checks[rid][0] == before[rid] + 1, rid
        assert node.members.info(SOURCE).get("hello") == {"robot1": "0000000000000001"}


def test_forged_copies_of_an_unchanged_heartbeat_keep_no_dead_robot_alive(team):
    """After SOURCE dies, an attacker sends copies of its last heartbeat with higher seqs (the same content, so
    they may be put aside) and an old or a made-up signature: no node counts SOURCE live on them; each finds it
    lost at most a step after the liveness timeout from its last genuine heartbeat (up to a beat sooner, when a
    forged copy displaced the genuine one put aside), and refuses the forged copy it checks."""
    team.run(duration=6.0)
    team.kill(SOURCE)
    team.run(duration=0.05)
    last_text = beats_of(team, SOURCE)[-1]
    last = json.loads(last_text)
    died = team.bus.time
    attacker = LocalTransport("attacker", team.bus)
    topic = team.nodes["robot1"].topics["robot_state"]
    for k in range(1, 30):
        team.run(duration=0.5)
        forged = dict(last, auth=dict(last["auth"], seq=last["auth"]["seq"] + k,
                                      sig=(last["auth"]["sig"] if k % 2 else "A" * 86 + "==")))
        attacker.publish(topic, json.dumps(forged, separators=(",", ":"), sort_keys=True))
    lost = lost_at(team, SOURCE)
    assert set(lost) == set(receivers(team))
    beat = team.nodes["robot1"].config.quiet_beat
    for rid, at in lost.items():
        assert LIVENESS - beat - STEP <= at - died <= LIVENESS + STEP + 0.06, (rid, at - died)
        assert not team.nodes[rid].members.is_live(SOURCE)
    refused = {e["sender"] for e in team.events("auth_failed") if e["details"].get("sender") == SOURCE}
    assert refused == set(receivers(team))


def test_what_is_not_a_repeat_is_never_put_aside(team):
    """Anything but a repeat of the last heartbeat checked from a peer goes through every check: not JSON, an
    unknown sender, another boot, a seq not higher, a lost peer."""
    team.run(duration=6.0)
    node = team.nodes["robot1"]
    hb = node.heartbeats
    text = beats_of(team, SOURCE)[-1]
    msg = json.loads(text)
    boot, seq = msg["auth"]["boot"], msg["auth"]["seq"]
    again = dict(msg, auth=dict(msg["auth"], seq=seq + 1))

    def dumps(m: dict[str, Any]) -> str:
        return json.dumps(m, separators=(",", ":"), sort_keys=True)
    hb._checked[SOURCE] = (boot, seq, hb._checked[SOURCE][2], team.bus.time)  # as if ``text`` was the last checked
    assert hb.unneeded(dumps(again))
    assert not hb.unneeded("{not json")
    assert not hb.unneeded(json.dumps([1, 2]))
    assert not hb.unneeded(dumps(dict(again, sender="robot9")))
    assert not hb.unneeded(dumps(dict(again, auth=dict(again["auth"], boot="f" * len(boot)))))
    assert not hb.unneeded(dumps(dict(again, auth=dict(again["auth"], seq=seq))))
    assert not hb.unneeded(dumps(dict(again, auth=dict(again["auth"], seq=str(seq + 1)))))
    assert not hb.unneeded(dumps(dict(again, status="replanning")))
    node.members.lost.add(SOURCE)
    assert not hb.unneeded(dumps(again))
    node.members.lost.discard(SOURCE)
    team.bus.time += node.config.resample_after
    assert not hb.unneeded(dumps(again))  # due: checked
