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
        # each robot knows old-1 from its own committed log on disk (state_dir), as done in its previous life:
        # nothing of it is run again, and nothing was taken from the replay
        assert node.assigned("old-1") == [] and node.book.get("old-1").inherited is True, rid
        assert node.internal_errors == 0
    assert not run2.events("robot_restarted") and not run2.events("caught_up")
    refused = [e for e in run2.events("auth_failed") if e["details"]["reason"] in ("old_boot", "replay")]
    assert refused
    run2.inj.publish(TASK, task_id="new-1")
    assert run2.run(lambda: "new-1" in run2.mon.allocations, duration=20)
    run2.bus.run(duration=1.0)
    assert len(run2.allocation_texts()["new-1"]) == 1


def test_a_restarted_robot_still_catches_up_from_its_live_peers_history(tmp_path):
    """robot2 restarts with its state directory: it has the allocation robot1/robot3 made before (its committed
    log), and takes their boots (as robot2 knew them, seqs it saw) as live once their heartbeats echo its new boot."""
    team = Team(THREE, state_root=tmp_path)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=20)
    team.bus.run(duration=0.5)
    team.nodes["robot2"].close()
    team.kill("robot2")
    team.bus.run(duration=0.2)
    before = len(team.bus.log)
    started = team.bus.time
    node = team.start("robot2")
    assert team.run(lambda: node.allocation_of("t1") is not None, duration=10)
    assert node.allocation_of("t1") == team.mon.allocations["t1"]
    # its peers: robot2 drops robot1's and robot3's heartbeats of the boots its previous run knew until one echoes
    # its new boot; its heartbeats ask for that (confirm), theirs answer (hello), and both stop once it is done
    assert team.run(lambda: set(node.members.live()) >= {"robot1", "robot3"}, duration=5)
    assert team.bus.time - started < 3.0  # live again within a few quiet beats (0.75 s at this step)
    beats = [(m["sender"], m) for _, _, t, d in team.bus.log[before:] if t.endswith("/robot_state")
             for m in [json.loads(d)]]
    asked = {p for rid, m in beats if rid == "robot2" for p in m.get("confirm", [])}
    assert asked == {"robot1", "robot3"}, [(r, sorted(m)) for r, m in beats][:6]
    answers = {rid for rid, m in beats if m.get("hello", {}).get("robot2") == node.codec.signer.boot}
    assert answers == {"robot1", "robot3"}, answers
    team.bus.run(duration=2.0)
    tail = [m for _, _, t, d in team.bus.log[-30:] if t.endswith("/robot_state") for m in [json.loads(d)]]
    assert tail and not any("confirm" in m or "hello" in m for m in tail)  # (the steady state carries neither)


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
    # reported once per (reporter, robot), with the figure; robot1 and the monitor see the same
    skews = {(e["sender"], e["details"]["robot"]): e["message"] for e in team.events("clock_skew")}
    assert len(team.events("clock_skew")) == len(skews) == 6
    assert skews[("robot1", "robot2")].startswith("robot2's clock is 600.0 s ahead of robot1's")
    assert skews[("robot1", "robot3")].startswith("robot3's clock is 600.0 s behind robot1's")
    assert skews[("robot3", "robot2")].startswith("robot2's clock is 1200.0 s ahead of robot3's")
    assert "robot2's clock is 600.0 s ahead of this host's" in team.mon.render()
    assert any("key_compromise" in w or "clock_skew" in w for w in team.mon.warnings())


def test_a_task_id_reused_with_other_content_is_refused_and_the_same_content_gets_the_existing_result():
    from taskupdate_ros.nodes.injector import Injector

    team = Team(THREE)
    team.inj.publish(TASK, task_id="old-1")
    assert team.run(lambda: "old-1" in team.mon.allocations and all(n.allocation_of("old-1")
                                                                     for n in team.nodes.values()), duration=20)
    first = team.mon.allocations["old-1"]
    other = Injector(LocalTransport("inject2", team.bus), "/taskupdate", security=team.security("injector"))
    team.bus.run(duration=0.5)  # (it hears the allocation topic's history: old-1's allocation among it)
    other.publish(["F c", "F a"], task_id="old-1")
    assert other.wait_for_allocation("old-1", timeout=10) is None
    why = other.rejection("old-1")
    assert why is not None and "old-1 was used before for other sub-tasks" in why
    assert team.inj.rejection("old-1") is None  # the first injector's task is not the one refused
    for node in team.nodes.values():
        assert node.allocation_of("old-1") == first and node.internal_errors == 0
    again = Injector(LocalTransport("inject3", team.bus), "/taskupdate", security=team.security("injector"))
    team.bus.run(duration=0.5)
    again.publish(TASK, task_id="old-1")
    assert again.wait_for_allocation("old-1", timeout=10) == first and again.rejection("old-1") is None
    assert len(team.allocation_texts()["old-1"]) == 1


def test_inject_wait_never_reports_an_earlier_tasks_allocation(tmp_path):
    """A writer still holds, in the allocation topic's transient-local history, run 1's allocation of old-1;
    run 2 (robots with their state directories) gets old-1 again with other sub-tasks: the injector reports
    the refusal (the id is the team's for life), never the old allocation it heard first."""
    from taskupdate_ros.nodes.injector import Injector

    run1 = Team(THREE, state_root=tmp_path)
    run1.inj.publish(TASK, task_id="old-1")
    assert run1.run(lambda: all(n.allocation_of("old-1") for n in run1.nodes.values()), duration=20)
    for node in run1.nodes.values():
        node.close()
    old = [d for _, _, t, d in run1.bus.log if t.endswith("/allocation")]
    bus = LocalBus(start=run1.bus.time + 600.0)
    run2 = Team(THREE, bus=bus, team_keys=(run1.team, run1.keys), state_root=tmp_path)
    holder = LocalTransport("recorder", bus)
    for d in old:
        holder.publish("/taskupdate/allocation", d)  # kept as its writer's history, replayed to late joiners
    inj = Injector(LocalTransport("inject2", bus), "/taskupdate", security=run2.security("injector"))
    bus.run(duration=0.5)
    assert "old-1" in inj.commits.proposals or "old-1" in inj.commits.decided  # it heard the old allocation
    inj.publish(["F c", "F a", "F b"], task_id="old-1")
    alloc = inj.wait_for_allocation("old-1", timeout=20)
    # the robots keep their committed log (state_dir): old-1 stands for run 1's task for the life of the team,
    # so the injector gets the refusal, never the old allocation it heard
    assert alloc is None and "old-1 was used before for other sub-tasks" in (inj.rejection("old-1") or "")
    assert json.loads(old[0])["subtasks"] == TASK


def test_clock_offsets_are_the_median_and_reported_once():
    from taskupdate_ros.nodes.clocks import ClockOffsets

    now = [1000.0]
    c = ClockOffsets(lambda: now[0], bound=5.0)
    got = [c.sample("robot2", now[0] + 120.0 + d) for d in (0.01, 0.02, 30.0, 0.01, 0.02)]  # one delayed beat
    assert got[:2] == [None, None] and got[2] is not None and abs(got[2] - 120.02) < 1e-9
    assert got[3:] == [None, None] and abs(c.offset("robot2") - 120.02) < 1e-9  # once; the outlier ignored
    assert c.to_local("robot2", 1120.02) == 1000.0 and c.offset("operator") == 0.0
    for _ in range(15):  # its clock was fixed: back within bound/2, then off again: reported again
        c.sample("robot2", now[0])
    assert c.skewed() == {} and "robot2" not in c.reported
    assert [c.sample("robot2", now[0] - 60.0) for _ in range(15)].count(None) == 14


def test_two_live_boots_of_one_robot_are_reported_as_a_key_compromise_by_every_robot():
    team = Team(THREE)
    copy = team.nodes["robot3"]
    planner = type(copy.planner)("robot3", EVERYONE["robot3"])
    team.nodes["robot3-copy"] = type(copy)(team.transport("robot3-copy"), planner, "/taskupdate", team.step,
                                           security=team.security("robot3"), **KW)
    assert team.run(lambda: {e["sender"] for e in team.events("key_compromise")} >= {"robot1", "robot2", "robot3"},
                    duration=20)
    for e in team.events("key_compromise"):
        assert e["details"]["robot"] == "robot3" and "two live processes" in e["message"]
    assert any(w.startswith("key_compromise") for w in team.mon.warnings())


def test_a_restart_is_no_key_compromise():
    team = Team(THREE)
    team.kill("robot3")
    team.start("robot3")
    team.bus.run(duration=10)
    assert not team.events("key_compromise")


def test_a_robot_with_another_team_file_is_reported_and_not_counted():
    from taskupdate_ros.security import Security, generate_team
    from taskupdate_ros.security import Team as TeamFile

    team = Team(THREE, extra_robots=("robot4",))
    other = TeamFile(dict(team.team.members))  # robot4's copy lists one more operator
    other.members.update(generate_team([], ["mallory"])[0].members)
    team.costs["robot4"] = EVERYONE["robot4"]
    node = team.start("robot4", security=Security("robot4", team.keys["robot4"], other))
    assert node.heartbeats.team_digest != team.nodes["robot1"].heartbeats.team_digest
    team.bus.run(duration=3)
    reports = {(e["sender"], e["details"]["robot"]) for e in team.events("team_mismatch")}
    assert {("robot1", "robot4"), ("robot2", "robot4"), ("robot3", "robot4"), ("robot4", "robot1")} <= reports
    assert "robot4" not in team.nodes["robot1"].live_robots() and team.nodes["robot4"].live_robots() == ["robot4"]
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations and all(team.nodes[r].allocation_of("t1") for r in THREE),
                    duration=20)
    assert "robot4" not in team.mon.allocations["t1"]["order"]


def _thief(team, member="robot3"):
    """A codec signing with ``member``'s stolen key, on the real process's boot (a seq ahead of it, inside the
    replay window, so the real robot is not fenced)."""
    from taskupdate_ros.nodes import messages
    from taskupdate_ros.security import Signer

    codec = messages.Codec(team.security(member), team.bus.time.__float__)
    real = team.nodes[member].codec.signer
    codec.signer = Signer(member, team.keys[member], real.epoch)
    codec.signer._seq = real._seq + 1000
    return codec, messages


def test_a_stolen_robot_key_cannot_self_declare_rights():
    """robot3's key stolen while robot3 runs: an allocation with its own turns listing everyone, sent right
    after the injection before any token; a token that skips live robot1; 300 origin tasks; an origin task
    naming live robot1: none adopted or admitted, no internal error, the operator's tasks allocated."""
    team = Team(THREE)
    codec, messages = _thief(team)
    evil = LocalTransport("evil", team.bus)

    def send(kind, **fields):
        topic = "/taskupdate/" + ("events" if kind == "event" else kind)
        evil.publish(topic, codec.encode(kind, messages.make(kind, "robot3", team.bus.time, **fields)))

    team.inj.publish(TASK, task_id="t1")
    team.bus.run(duration=0.05)
    send("allocation", task_id="t1", mode="token", injected_at=team.bus.time, time_from_injection=0.0,
         order=["robot1", "robot2", "robot3"], turns=["robot1", "robot2", "robot3"], digests={},
         alpha=["robot3"] * 3, assignments={"robot1": [], "robot2": [], "robot3": [0, 1, 2]}, unassigned=[],
         costs={"robot3": 10.0}, total_cost=10.0, algorithm="token", subtasks=TASK)
    send("token", task_id="t1", to="robot3", hop=1, injected_at=team.bus.time,
         token={"task_id": "t1", "m": 3, "order": ["robot1", "robot2", "robot3"], "alpha": [None] * 3,
                "visited": ["robot2"], "digests": {}})
    for k in range(300):
        send("new_task", task_id=f"t1/re-robot1-{k}", subtasks=["F a"], origin={"task_id": "t1", "robot": "robot1",
                                                                             "subtasks": [0]})
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=30)
    a = team.nodes["robot1"].allocation_of("t1")  # (the monitor shows the first signed one: the forgery)
    assert a is not None and a["digests"] and a["sender"] in THREE  # the real one (the forgery has none)
    team.bus.run(duration=2.0)  # (the rate-limited events' budget refills)
    send("new_task", task_id="t1/re-robot1", subtasks=["F a"], origin={"task_id": "t1", "robot": "robot1",
                                                                      "subtasks": a["assignments"]["robot1"][:1]
                                                                      or [0]})
    team.inj.publish(["F b"], task_id="t2")
    assert team.run(lambda: "t2" in team.mon.allocations, duration=30)
    team.bus.run(duration=2.0)
    for rid, n in team.nodes.items():
        assert n.allocation_of("t1") == a and n.internal_errors == 0, rid
        assert not any(t.startswith("t1/re-") for t in n.book.records), rid
        assert len(n.order.open) <= n.order.limits.total
    rejected = [e["message"] for e in team.events("message_rejected")]
    assert any("skips robot1" in m for m in rejected), rejected[:5]
    # re-allocations are decisions of the committed log: a message claiming one is refused whatever it names
    assert any("t1/re-robot1 " in m and "never a message's claim" in m for m in rejected), rejected[:5]


def test_an_operator_key_cannot_claim_an_origin():
    team = Team(THREE)
    from taskupdate_ros.nodes import messages

    op = messages.Codec(team.security("injector"), lambda: team.bus.time)
    team.inj.t.publish("/taskupdate/new_task", op.encode("new_task", messages.make(
        "new_task", "injector", team.bus.time, task_id="x/re-robot1", subtasks=["F a"],
        origin={"task_id": "x", "robot": "robot1", "subtasks": [0]})))
    team.bus.run(duration=2.0)
    assert all("x/re-robot1" not in n.book.records for n in team.nodes.values())
    assert any("x/re-robot1" in e["message"] and "never a message's claim" in e["message"]
               for e in team.events("message_rejected"))


def test_a_stolen_key_cannot_pass_a_forged_old_allocation_off_as_catch_up():
    """An allocation stamped long ago (catch-up: made before the receivers started) for a task not injected
    yet, signed with robot3's stolen key and no hand-over: not adopted, so the task, injected later, runs."""
    team = Team(THREE)
    codec, messages = _thief(team)
    evil = LocalTransport("evil", team.bus)
    forged = messages.make("allocation", "robot3", team.bus.time - 3600.0, task_id="future-1", mode="token",
                           injected_at=team.bus.time - 3600.0, time_from_injection=0.0, order=list(THREE),
                           turns=list(THREE), digests={}, alpha=["robot3"] * 3,
                           assignments={"robot1": [], "robot2": [], "robot3": [0, 1, 2]}, unassigned=[],
                           costs={"robot3": 10.0}, total_cost=10.0, algorithm="token", subtasks=TASK)
    evil.publish("/taskupdate/allocation", codec.encode("allocation", forged))
    team.bus.run(duration=1.0)
    assert all(n.allocation_of("future-1") is None for n in team.nodes.values())
    team.inj.publish(TASK, task_id="future-1")
    assert team.run(lambda: all(n.allocation_of("future-1") for n in team.nodes.values()), duration=30)
    real = team.nodes["robot1"].allocation_of("future-1")
    assert real is not None and real["digests"] and real.get("handover")
    assert all(n.allocation_of("future-1") == real for n in team.nodes.values())


def _log_of(node):
    return node.order.node.replica


def test_a_robot_restarted_without_its_disk_is_a_learner_catches_up_and_every_task_is_allocated_once():
    """robot2 (not the leader) restarts with an empty store (no state_dir): it is a learner until it holds the
    team's log, the leader sends it everything (its new boot resets the leader's view of it), and the tasks
    before, during and after its restart are each allocated exactly once, robot2 adopting every one."""
    from taskupdate_ros.consensus import MemoryStorage

    team = Team(THREE)
    for k in (1, 2):
        team.inj.publish(TASK, task_id=f"t{k}")
    assert team.run(lambda: all(n.allocation_of("t2") for n in team.nodes.values()), duration=30)
    lead = next(r for r, n in team.nodes.items() if n.order.leader)
    victim = next(r for r in ("robot2", "robot3", "robot1") if r != lead)
    team.nodes[victim].close()
    team.kill(victim)
    team.inj.publish(TASK, task_id="t3")  # decided while it is down
    assert team.run(lambda: "t3" in team.mon.allocations, duration=30)
    node = team.start(victim, consensus_storage=MemoryStorage())  # its disk is gone
    became_learner = []
    team.run(lambda: became_learner.append(not _log_of(node).node.voter) or not _log_of(node).node.voter,
             duration=10)
    assert any(became_learner), "a robot back without its disk must be a learner before it has caught up"
    team.inj.publish(TASK, task_id="t4")
    tids = ["t1", "t2", "t3", "t4"]
    leader_log = _log_of(team.nodes[lead])
    assert team.run(lambda: all(node.allocation_of(t) and t in team.mon.allocations for t in tids)
                    and _log_of(node).node.voter
                    and _log_of(node).ledger.applied == leader_log.ledger.applied, duration=40)
    assert _log_of(node).ledger.fingerprint() == leader_log.ledger.fingerprint()
    assert node.order.status().get("learner") is None  # a voter again
    texts = team.allocation_texts()
    for t in tids:
        assert len(texts[t]) == 1, f"{t}: {len(texts[t])} allocations"
        assert node.allocation_of(t) == team.mon.allocations[t]
