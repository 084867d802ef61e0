"""Issue 21 on the deterministic local bus: time that cannot split the team, nothing of an earlier run re-run,
task ids bound to their content, key compromise visible, no self-declared rights."""

from __future__ import annotations

import json

from test_reliability_faults import EVERYONE, KW, TASK, Team

from taskupdate_ros.transport.local import LocalBus, LocalTransport

THREE = {r: EVERYONE[r] for r in ("robot1", "robot2", "robot3")}


def _replay(bus: LocalBus, recording: list[tuple[float, str, str, str]]) -> None:
    """Publish every recorded text again, byte for byte, from a foreign writer (no key needed)."""
    rec = LocalTransport("recorder", bus)
    for _, _, topic, data in recording:
        rec.publish(topic, data)


def test_a_recording_of_an_earlier_run_changes_nothing_in_the_next_run(tmp_path):
    """Run 1 allocates old-1; everything it put on the bus is replayed into run 2 of the same team (same keys,
    same state directories, new processes), once before the robots hear each other and once after: nothing of
    it is adopted, no robot_restarted, and run 2's own task is allocated once."""
    run1 = Team(THREE, state_root=tmp_path)
    run1.inj.publish(TASK, task_id="old-1")
    assert run1.run(lambda: all(n.allocation_of("old-1") for n in run1.nodes.values()), duration=20)
    run1.bus.run(duration=1.0)
    for node in run1.nodes.values():
        node.close()
    recording = list(run1.bus.log)
    assert any(t.endswith("/allocation") for _, _, t, _ in recording)

    bus = LocalBus(start=run1.bus.time + 600.0)  # (inside the old 3,600 s window)
    _replay(bus, recording)  # before any robot of run 2 has spoken
    run2 = Team(THREE, bus=bus, team_keys=(run1.team, run1.keys), state_root=tmp_path)
    _replay(bus, recording)  # and again once they heard each other
    run2.bus.run(duration=3.0)
    for rid, node in run2.nodes.items():
        assert node.task_state("old-1") is None and node.allocation_of("old-1") is None, rid
        assert node.internal_errors == 0
    assert not run2.events("robot_restarted") and not run2.events("caught_up")
    refused = [e for e in run2.events("auth_failed") if e["details"]["reason"] in ("old_boot", "replay")]
    assert refused
    run2.inj.publish(TASK, task_id="new-1")
    assert run2.run(lambda: "new-1" in run2.mon.allocations, duration=20)
    run2.bus.run(duration=1.0)
    assert len(run2.allocation_texts()["new-1"]) == 1


def test_a_restarted_robot_still_catches_up_from_its_live_peers_history(tmp_path):
    """robot2 restarts with its state directory: the allocation robot1/robot3 made before (their boot as
    robot2 knew it, seqs it saw) is kept until their heartbeats confirm that boot live, then adopted."""
    team = Team(THREE, state_root=tmp_path)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=20)
    team.bus.run(duration=0.5)
    team.nodes["robot2"].close()
    team.kill("robot2")
    team.bus.run(duration=0.2)
    node = team.start("robot2")
    assert team.run(lambda: node.allocation_of("t1") is not None, duration=10)
    assert node.allocation_of("t1") == team.mon.allocations["t1"]


def test_robots_minutes_apart_on_the_wall_clock_allocate_once():
    """robot2's wall clock is 600 s ahead, robot3's 600 s behind (their monotonic clocks agree, as on real
    hosts): the team allocates the task once, and time_from_injection is the publisher's own measure."""

    class Skewed(Team):
        def transport(self, rid):
            t = super().transport(rid)
            t.wall_offset = {"robot2": 600.0, "robot3": -600.0}.get(rid, 0.0)
            return t

    team = Skewed(THREE)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=20)
    team.bus.run(duration=2.0)
    texts = team.allocation_texts()["t1"]
    assert len(texts) == 1
    alloc = json.loads(next(iter(texts)))
    assert 0 <= alloc["time_from_injection"] < 5.0
    assert all(n.internal_errors == 0 for n in team.nodes.values())
    assert KW["liveness_timeout"] == 1.0 and not team.events("robot_lost")
