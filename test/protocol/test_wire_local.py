"""The wire on the deterministic local bus: undecodable samples, frozen robots, exactly one takeover.

A *frozen* robot (a stopped process, a machine under load) runs nothing: its timers do not fire and what it
receives (messages, finished worker jobs) waits; when it thaws it handles the backlog in the order a DDS loop
does (worker results, then the messages, then its timers).
"""

from __future__ import annotations

import json

from test_reliability_faults import EVERYONE, TASK, Team, assert_invariants

from taskupdate_ros.transport.local import LocalBus, LocalTransport


class FreezableTransport(LocalTransport):
    def __init__(self, name: str, bus: LocalBus, delay: float) -> None:
        super().__init__(name, bus)
        self.delay = delay
        self.frozen = False
        self._backlog: list = []
        self._results: list = []

    def _take(self, topic, data, cb):
        if self.frozen:
            self._backlog.append((topic, data, cb))
        else:
            super()._take(topic, data, cb)

    def create_timer(self, period, callback):
        return super().create_timer(period, lambda: None if self.frozen else callback())

    def run_in_worker(self, fn, on_done):
        def job():
            try:
                result, err = fn(), None
            except Exception as exc:
                result, err = None, exc
            self.bus.schedule(self.delay, lambda: self._done(on_done, result, err))
        self.bus.schedule(0.0, job)

    def _done(self, on_done, result, err):
        if self.is_shutdown:
            return
        if self.frozen:
            self._results.append((on_done, result, err))
        else:
            on_done(result, err)

    def freeze(self) -> None:
        self.frozen = True

    def thaw(self, drop: tuple[str, ...] = ()) -> None:
        """``drop``: topics whose backlog is lost (the robot never hears those messages)."""
        self.frozen = False
        results, backlog, self._results, self._backlog = self._results, self._backlog, [], []
        for on_done, result, err in results:
            on_done(result, err)
        for topic, data, cb in backlog:
            if topic not in drop:
                super()._take(topic, data, cb)


class FreezeTeam(Team):
    def transport(self, rid):
        return FreezableTransport(rid, self.bus, self.delays.get(rid, 0.05))


def token_messages(team, tid):
    return [json.loads(d) for d in team.bus.messages("/token") if json.loads(d)["task_id"] == tid]


def test_undecodable_raw_samples_are_dropped_counted_and_reported():
    team = Team()
    raw = LocalTransport("attacker", team.bus)
    for topic in ("new_task", "token", "allocation", "robot_state", "events"):
        raw.publish_raw(f"/taskupdate/{topic}", b'{"type":"token","sender":"\xff\xfe"}')
    team.bus.run(duration=0.5)
    for rid, node in team.nodes.items():
        assert node.t.invalid_samples == 4, rid  # every topic a robot subscribes to (not events)
    assert team.mon.invalid == 5 and team.mon.t.invalid_samples == 5
    reports = [e for e in team.events("invalid_message") if "undecodable" in e["message"]]
    assert {e["sender"] for e in reports} == set(team.nodes)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    assert_invariants(team, ["t1"])


def test_a_robot_back_from_a_freeze_never_continues_a_token_someone_else_took_over():
    # robot2 holds the token waiting for its tables, then freezes past the liveness timeout: robot1 (the sender)
    # re-routes the token to robot3, which is slow, so robot2 thaws with its tables done while robot3 holds it
    team = FreezeTeam(delays={"robot2": 1.0, "robot3": 4.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot2"].holds_token("t1"), duration=5)
    t2 = team.nodes["robot2"].t
    t2.freeze()
    assert team.run(lambda: bool(team.events("token_rerouted")), duration=5)
    team.bus.run(duration=1.0)
    assert "t1" not in team.mon.allocations
    t2.thaw()
    assert team.run(lambda: "t1" in team.mon.allocations, duration=20)
    team.bus.run(duration=2)
    reroutes = [e for e in team.mon.all_events if e["kind"] in ("token_rerouted", "token_recovered")
                and e.get("task_id") == "t1"]
    assert len(reroutes) == 1 and reroutes[0]["sender"] == "robot1"
    msgs = token_messages(team, "t1")
    # hop 2 is the take-over: one robot sent it (robot1, resending the same copy); robot2 dropped its hop-1 copy
    assert {m["sender"] for m in msgs if m["hop"] == 2} == {"robot1"}
    assert len({json.dumps(m["token"], sort_keys=True) for m in msgs if m["hop"] == 2}) == 1
    assert [e["sender"] for e in team.mon.all_events if e["kind"] == "token_superseded"] == ["robot2"]
    # back and live, robot2 gets its turn later from robot3 like any robot of the order that has not had one
    assert [m["sender"] for m in msgs if m["to"] == "robot2" and m["hop"] > 2] == ["robot3"]
    assert_invariants(team, ["t1"])


def test_a_team_frozen_together_past_forget_after_does_not_split():
    # every robot freezes while computing for longer than forget_after (30 s): after thawing none of them
    # declares the others lost or forgotten, and the task gets one allocation with the whole team in its order
    team = FreezeTeam(costs={r: EVERYONE[r] for r in ("robot1", "robot2", "robot3")}, delays={"robot1": 0.5,
                      "robot2": 0.5, "robot3": 0.5})
    team.inj.publish(TASK, task_id="t1")
    team.bus.run(duration=0.1)
    for n in team.nodes.values():
        n.t.freeze()
    team.bus.run(duration=35.0)
    for n in team.nodes.values():
        n.t.thaw()
    assert team.run(lambda: "t1" in team.mon.allocations, duration=20)
    team.bus.run(duration=2)
    assert team.mon.allocations["t1"]["order"] == ["robot1", "robot2", "robot3"]
    assert not [e for e in team.mon.all_events if e["kind"] in ("robot_lost", "quorum_lost", "token_rerouted")]
    assert all(n.members.stalls == 1 for n in team.nodes.values())
    assert_invariants(team, ["t1"])


def test_synthesis_failure_keeps_the_robot_in_the_team_and_in_the_token():
    from taskupdate_ros.nodes.planner import TablePlanner

    team = Team(costs={r: EVERYONE[r] for r in ("robot1", "robot2", "robot3")},
                planner=lambda rid: TablePlanner(rid, EVERYONE[rid], fail=rid == "robot1"))
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations, duration=10)
    team.bus.run(duration=2)
    a = team.mon.allocations["t1"]
    assert "robot1" not in a["assignments"] and set(a["alpha"]) <= {"robot2", "robot3"}  # no tables, no share
    assert [e["sender"] for e in team.events("synthesis_failed")] == ["robot1"]
    starts = [e for e in team.mon.all_events if e["kind"] == "token_started"]
    assert len(starts) == 1 and starts[0]["details"]["order"] == ["robot1", "robot2", "robot3"]
    assert len(team.allocation_texts()["t1"]) == 1


def test_shared_decode_cache_validates_once_and_hands_out_copies():
    import pytest

    from taskupdate_ros.errors import MessageError
    from taskupdate_ros.nodes import decode_cache, messages

    text = messages.encode("new_task", messages.make("new_task", "inj", 1.0, task_id="t1", subtasks=["F a"]))
    decode_cache.enable(size=2)
    try:
        before = decode_cache.hits
        a, b = decode_cache.decode("new_task", text), decode_cache.decode("new_task", text)
        assert a == b == messages.decode("new_task", text) and a is not b and a["subtasks"] is not b["subtasks"]
        assert decode_cache.hits == before + 1
        for _ in range(2):
            with pytest.raises(MessageError, match="new_task"):
                decode_cache.decode("new_task", '{"type": "new_task"}')
        assert decode_cache.hits == before + 2
        # a team on one bus with the cache on allocates exactly as without it
        team = Team()
        team.inj.publish(TASK, task_id="t1")
        assert team.run(lambda: "t1" in team.mon.allocations)
        assert decode_cache.hits > before + 10
        assert_invariants(team, ["t1"])
        assert team.mon.allocations["t1"]["alpha"] == reference_alpha()
        # every node holds the one decoded copy of each robot's tables (not one copy per node)
        for robot in team.nodes:  # (a robot's own tables are the ones it computed)
            held = {id(n.tokens.store.get("t1", robot)[1]) for r, n in team.nodes.items() if r != robot}
            assert len(held) == 1, robot
        # hostile tables fail the same way every time (cached as the reason)
        from taskupdate_ros.allocation.wire import TablesWireError

        for _ in range(2):
            with pytest.raises(TablesWireError, match="encoding"):
                decode_cache.tables('{"x": 1}', {"encoding": "other"})
    finally:
        decode_cache.disable()


def test_shared_decode_caches_are_bounded_by_their_defaults():
    """``taskupdate team`` calls ``enable()`` with no argument: 512 decoded samples, 4096 signature checks and
    1024 tables texts are kept, the oldest go first, and an evicted text decodes (and fails) as before."""
    import pytest

    from taskupdate_ros.allocation.wire import TablesWireError
    from taskupdate_ros.nodes import decode_cache, messages

    decode_cache.enable()
    try:
        memo = decode_cache.signatures()
        assert memo is not None and memo.size == 4096
        texts = [messages.encode("new_task", messages.make("new_task", "inj", 1.0, task_id=f"t{k}",
                                                              subtasks=["F a"])) for k in range(513)]
        for text in texts:
            decode_cache.decode("new_task", text)
        assert decode_cache._cache is not None and len(decode_cache._cache) == 512
        assert ("new_task", texts[0]) not in decode_cache._cache  # the oldest went first
        before = decode_cache.hits
        assert decode_cache.decode("new_task", texts[0])["task_id"] == "t0"  # decoded afresh, not a hit
        assert decode_cache.hits == before
        for k in range(4097):
            memo.add((b"key", f"text{k}"))
        assert len(memo._seen) == 4096 and not memo.checked((b"key", "text0")) and memo.checked((b"key", "text1"))
        for k in range(1025):
            with pytest.raises(TablesWireError):
                decode_cache.tables(f'{{"k": {k}}}', {"encoding": "other"})
        assert decode_cache._tables is not None and len(decode_cache._tables) == 1024
        assert '{"k": 0}' not in decode_cache._tables
        with pytest.raises(TablesWireError, match="encoding"):  # evicted: checked again, fails the same way
            decode_cache.tables('{"k": 0}', {"encoding": "other"})
    finally:
        decode_cache.disable()


def reference_alpha():
    from test_reliability_faults import reference

    return reference(EVERYONE).alpha


def test_synthesis_pool_survives_a_killed_worker():
    """A worker killed mid-job (out of memory, a stray signal) fails that job with one line; the next job gets a
    fresh pool.  The job (16 sub-tasks on the paper's robot1, ~0.2 s of CPU) is killed once it runs."""
    import os
    import signal
    import threading
    import time

    import pytest
    from helpers.paper_tasks import EXTRA, MORE, PAPER

    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner, SynthesisPool

    sc = load_scenario(PAPER)
    pool = SynthesisPool(1)
    p = ScenarioPlanner(sc, "robot1", pool=pool)
    try:
        def cpu(pid):
            fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
            return int(fields[11]) + int(fields[12])  # clock ticks

        def kill_worker():  # (the pool's worker is up before the job: warm; killed once the job runs in it)
            deadline = time.monotonic() + 60
            while not getattr(pool._pool, "_processes", None) and time.monotonic() < deadline:
                time.sleep(0.01)
            procs = list(pool._pool._processes.values())
            base = {pr.pid: cpu(pr.pid) for pr in procs}
            while time.monotonic() < deadline and all(cpu(pr.pid) - base[pr.pid] < 2 for pr in procs):
                time.sleep(0.005)
            for proc in procs:
                os.kill(proc.pid, signal.SIGKILL)

        threading.Thread(target=kill_worker, daemon=True).start()
        with pytest.raises(TaskUpdateError, match="^synthesis worker died: "):
            p.compute_tables(p.snapshot(), list(sc.new_task.subtasks) + EXTRA + MORE)  # seconds: killed in it
        assert pool.restarts == 1
        assert p.compute_tables(p.snapshot(), list(sc.new_task.subtasks)).zeta == [1, 1, 0]
    finally:
        pool.close()


def test_a_robot_whose_hand_over_lost_the_race_with_the_take_over_takes_its_turn_on_the_surviving_chain():
    # as above, but robot2 never hears the take-over (its token backlog is lost): it takes its turn and passes
    # hop 2 to robot3, which already has robot1's hop 2 and drops it; robot3 later passes the surviving chain to
    # robot2, which had "had its turn" on a dead copy: it takes its turn on the live chain (no deadlock)
    team = FreezeTeam(delays={"robot2": 1.0, "robot3": 4.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot2"].holds_token("t1"), duration=5)
    t2 = team.nodes["robot2"].t
    t2.freeze()
    assert team.run(lambda: bool(team.events("token_rerouted")), duration=5)
    team.bus.run(duration=1.0)
    t2.thaw(drop=("/taskupdate/token",))
    assert team.run(lambda: "t1" in team.mon.allocations, duration=20)
    team.bus.run(duration=2)
    msgs = token_messages(team, "t1")
    assert {m["sender"] for m in msgs if m["hop"] == 2} == {"robot1", "robot2"}  # the race
    assert [e["sender"] for e in team.mon.all_events if e["kind"] == "token_returned"] == ["robot2"]
    a = team.mon.allocations["t1"]
    assert sorted(a["order"]) == ["robot1", "robot2", "robot3", "robot4"]
    assert_invariants(team, ["t1"])


def test_synthesis_workers_run_at_a_lower_cpu_priority():
    """Both kinds of synthesis worker (a robot's own process, a team's shared pool) run at SYNTHESIS_NICE more
    than the node, so that tables being computed never starve the heartbeats on a loaded machine."""
    import os

    from helpers.paper_tasks import PAPER

    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.scenario_planner import SYNTHESIS_NICE, ScenarioPlanner, SynthesisPool

    sc = load_scenario(PAPER)
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    pool = SynthesisPool(1)
    own = ScenarioPlanner(sc, "robot2", isolate=True)
    try:
        shared = ScenarioPlanner(sc, "robot1", pool=pool)
        assert shared.compute_tables(shared.snapshot(), list(sc.new_task.subtasks)).zeta == [1, 1, 0]
        assert own.compute_tables(own.snapshot(), list(sc.new_task.subtasks)).zeta == [0, 0, 1]
        workers = [p.pid for p in pool._pool._processes.values()] + [own._worker._proc.pid]
        assert len(workers) == 2
        assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in workers] == [min(19, mine + SYNTHESIS_NICE)] * 2
    finally:
        pool.close()
        own.close()


def test_missing_tables_are_asked_for_in_the_heartbeat_and_sent_again():
    """robot3 loses the first copy of every other robot's tables message (a restart, or the tables topic's
    history moved on under a flood): it holds the token, names the robots in its heartbeat's wants_tables,
    they send their signed tables again byte for byte, and the task allocates as if nothing was lost (the
    soak on DDS lost 70 of 90 tasks behind one robot stuck like this)."""
    first_seen: set[str] = set()

    def fault(topic, data, sender, receiver):
        if topic.endswith("/tables") and receiver == "robot3" and sender != "robot3" and sender not in first_seen:
            first_seen.add(sender)
            return []
        return None

    team = Team()
    team.bus.fault = fault
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations and team.mon.all_switched_and_complete("t1"), duration=60)
    assert first_seen == set(EVERYONE) - {"robot3"}
    assert team.mon.allocations["t1"]["alpha"] == reference_alpha()
    assert_invariants(team, ["t1"])
    wants = [json.loads(d).get("wants_tables") for d in team.bus.messages("/robot_state")
             if json.loads(d)["robot"] == "robot3"]
    asked = {r for w in wants if w for item in w if item["task_id"] == "t1" for r in item["robots"]}
    assert asked and asked <= first_seen  # (only the tables it relied on)
    for r in asked:  # sent again, the same signed text (the others drop the copy as a duplicate)
        texts = [d for d in team.bus.messages("/tables") if json.loads(d)["sender"] == r]
        assert len(texts) >= 2 and len(set(texts)) == 1, r
    assert not team.events("message_dropped")


def test_missing_tables_of_a_robot_that_restarted_since_are_sent_by_the_coordinator():
    """robot3 lost robot2's tables, and robot2 restarted since (its own copy of the signed text is gone): the
    coordinator, which kept the text it received, sends it again, byte for byte (found by the soak: a robot
    held a token for good behind tables whose owner had restarted)."""
    dropped: list[str] = []

    def fault(topic, data, sender, receiver):
        if topic.endswith("/tables") and receiver == "robot3" and sender == "robot2" and not dropped:
            dropped.append(data)
            return []
        return None

    team = Team()
    team.bus.fault = fault
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: bool(dropped) and ("token", "t1") in team.nodes["robot3"].held, duration=30)
    team.kill("robot2")
    team.bus.run(duration=0.2)
    team.start("robot2")  # back at once: not lost, but it no longer has its tables message for t1
    assert team.run(lambda: "t1" in team.mon.allocations, duration=60)
    resent = [d for _, sender, topic, d in team.bus.log if topic.endswith("/tables") and d == dropped[0]
              and sender != "robot2"]
    assert resent, "the coordinator did not send robot2's tables again"
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])


def test_missing_tables_whose_owner_and_coordinator_both_restarted_come_from_the_next_robot_in_turn():
    """The holder robot4, the owner of tables it relied on (robot3) and the coordinator robot1 all restart;
    robot2 remembers its turn and revives the old chain (token_answered), so robot4 needs robot3's old signed
    tables, which only robot2 kept (received live; on DDS a dead writer's history is gone).  robot2 sends them in
    its turn: rank 1 among the robots but the asker, once robot4 has asked for token_retry; one allocation."""
    team = Team(delays={"robot4": 2.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot4"].holds_token("t1"), duration=5)
    old = [d for _, sender, topic, d in team.bus.log if topic.endswith("/tables") and sender == "robot3"]
    for r in ("robot4", "robot3", "robot1"):
        team.kill(r)
    team.bus.run(duration=0.3)
    for r in ("robot1", "robot3", "robot4"):
        team.start(r)
    assert team.run(lambda: "t1" in team.mon.allocations, duration=30)
    asked = [t for t, sender, topic, d in team.bus.log if sender == "robot4" and topic.endswith("/robot_state")
             and any(w["task_id"] == "t1" and "robot3" in w["robots"] for w in json.loads(d).get("wants_tables", []))]
    resent = [(t, sender) for t, sender, topic, d in team.bus.log if topic.endswith("/tables") and d in old]
    resent = [(t, s) for t, s in resent if t > asked[0] - 1e-9] if asked else resent
    assert asked and resent and {s for _, s in resent} == {"robot2"}, (asked[:1], resent)
    assert resent[0][0] - asked[0] >= team.nodes["robot2"].config.token_retry - 1e-6, (asked[0], resent)
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])


def test_wants_tables_and_kept_texts_are_bounded_by_their_defaults():
    """A heartbeat asks for the tables of at most MAX_WANTED (8) held tasks and stays schema-valid; a node keeps
    the signed tables texts of the latest TEXT_TASKS (16) tasks and resends each at most once per token_retry."""
    from taskupdate_ros.nodes import messages
    from taskupdate_ros.nodes.held import MAX_WANTED
    from taskupdate_ros.nodes.token_protocol import TEXT_TASKS

    assert (MAX_WANTED, TEXT_TASKS) == (8, 16)
    team = Team()
    node = team.nodes["robot1"]
    for k in range(12):
        node.held.hold("token", {"task_id": f"w{k}", "sender": "robot2"}, None, "waits", ("robot2", "robot3", "robot1"))
    wants = node.held.wants_tables()["wants_tables"]
    assert [w["task_id"] for w in wants] == [f"w{k}" for k in range(MAX_WANTED)]  # the oldest first
    assert all(w["robots"] == ["robot2", "robot3"] for w in wants)  # never its own
    team.bus.run(duration=0.5)  # heartbeats carry them, and pass the schema
    beats = [json.loads(d) for d in team.bus.messages("/robot_state") if json.loads(d)["robot"] == "robot1"]
    assert beats[-1]["wants_tables"] == wants
    messages.decode("robot_state", json.dumps(beats[-1]))
    node.held.release("w0")  # what arrives is no longer asked for
    assert [w["task_id"] for w in node.held.wants_tables()["wants_tables"]][0] == "w1"

    tokens = node.tokens
    for k in range(TEXT_TASKS + 4):
        tokens.keep_text(f"k{k}", "robot2", f"text{k}")
    assert len(tokens.tables_texts) == TEXT_TASKS and "k3" not in tokens.tables_texts
    assert tokens.tables_to_resend("k3", "robot2") is None  # forgotten
    assert tokens.tables_to_resend("k19", "robot2") == "text19"
    assert tokens.tables_to_resend("k19", "robot2") is None  # once per token_retry
    team.bus.run(duration=node.config.token_retry + 0.1)
    assert tokens.tables_to_resend("k19", "robot2") == "text19"
