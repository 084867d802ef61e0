"""The sequencer's task order under load (nodes/task_order.py: teams without a team file), on the local bus.

Flood goal of issue 11 item 3 at CI scale: 300 valid tasks within one second from one operator, then one
more from another: every admitted task is allocated exactly once, every robot runs the tasks in the same
order (the sequencer's), every task not admitted is reported, the last one is allocated within 10 s of
reaching the head of the queue.  Also: lost order messages are fetched, the sequencer's loss and a
sequencer that others think lost (no split brain), newcomers, the queue bounds and the inject CLI.
"""

from __future__ import annotations

import json
import random
from typing import Any

import pytest
from helpers.local_team import NS, ROOT, LocalTeam, SlowTransport

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.task_order import DEFAULT_PER_OPERATOR, DEFAULT_TOTAL, AdmissionLimits, beats
from taskupdate_ros.transport.local import LocalTransport

COSTS = {
    "robot1": {"": 1, "0": 3, "1": 4, "0,1": 6},
    "robot2": {"": 1, "0": 5, "1": 3, "0,1": 7},
    "robot3": {"": 1, "0": 4, "1": 5, "0,1": 8},
}
KW = {"liveness_timeout": 1.0, "token_retry": 0.5, "startup_grace": 0.2}


class Team(LocalTeam):
    """The sequencer's protocol (nodes/task_order.py) is what a team without a team file runs: these teams are
    insecure (a team with a team file decides through the committed log: test_team_log_local.py)."""

    def __init__(self, costs=COSTS, delay: float = 0.05, **kw: Any) -> None:
        self.delay = delay
        super().__init__(costs, **{"insecure": True, **KW, **kw})

    def transport(self, rid):
        return SlowTransport(rid, self.bus, self.delay)

    def bounce(self, rid: str, down: float = 0.3) -> None:
        """Kill ``rid`` and start it again ``down`` seconds later: back before anyone counts it lost."""
        self.kill(rid)
        self.bus.run(duration=down)
        self.start(rid)

    def received_order(self, rid: str) -> list[str]:
        """The tasks robot ``rid`` queued, in the order it queued them (its task_received events)."""
        out = []
        for _, sender, topic, data in self.bus.log:
            if sender == rid and topic.endswith("/events"):
                e = json.loads(data)
                if e["kind"] == "task_received":
                    out.append(e["task_id"])
        return out

    def sequence(self, strict: bool = False) -> list[str]:
        """The team's order: the entries published on task_order by seq, for each seq the newest term's (a
        deposed sequencer's late entry loses; ``strict``: no seq was ever published with two tasks)."""
        seqs: dict[int, tuple[tuple[int, str], str | None]] = {}
        for d in self.bus.messages("/task_order"):
            for e in json.loads(d)["entries"]:
                term = (e["term"][0], e["term"][1])
                old = seqs.get(e["seq"])
                assert not strict or old is None or old[1] == e["task_id"], f"seq {e['seq']} decided twice"
                if old is None or beats(term, old[0]):
                    seqs[e["seq"]] = (term, e["task_id"])
        return [seqs[s][1] for s in sorted(seqs) if seqs[s][1] is not None]


def publish(team: Team, operator: str, tid: str, subtasks: list[str] | None = None) -> None:
    """A new_task from ``operator`` (a plain publisher: the team's injector ``team.inj`` sees the outcome)."""
    ops = team.__dict__.setdefault("operators", {})
    if operator not in ops:  # each operator signs with its own key (a member of the team file)
        ops[operator] = (LocalTransport(operator, team.bus),
                         messages.Codec(team.security(operator, role="operator"), lambda: team.bus.time))
    t, codec = ops[operator]
    msg = messages.make("new_task", operator, team.bus.time, task_id=tid, subtasks=subtasks or ["F a", "F b"])
    t.publish(f"{NS}/new_task", codec.encode("new_task", msg))


def flood(team: Team, n: int, operator: str = "flooder", seconds: float = 1.0, bursts: int = 10) -> list[str]:
    ids = [f"f{k:04d}" for k in range(n)]
    per = n // bursts
    for b in range(bursts):
        for tid in ids[b * per:(b + 1) * per]:
            publish(team, operator, tid)
        team.bus.run(duration=seconds / bursts)
    return ids


def assert_agreed(team: Team, ids: list[str], robots: list[str] | None = None) -> list[str]:
    """Exactly-once allocation of every admitted task, the same order on every robot; returns the order."""
    order = team.sequence()
    assert len(order) == len(set(order)), "a task has two seqs"
    texts = team.allocation_texts()
    for tid in order:
        assert len(texts.get(tid, ())) == 1, f"{tid}: {len(texts.get(tid, ()))} allocations"
    admitted = [t for t in order if t in set(ids)]
    for rid in robots or team.live():
        assert [t for t in team.received_order(rid) if t in set(ids)] == admitted, f"{rid} ran another order"
    return admitted


def test_flood_300_tasks_one_operator_then_one_more():
    team = Team()
    ids = flood(team, 300)
    team.bus.run(duration=1.0)  # "then one more", a second after the flood, from another operator
    publish(team, "operator2", "last")
    assert team.run(lambda: "last" in team.mon.allocations, duration=120)
    team.bus.run(duration=1.0)
    admitted = assert_agreed(team, ids + ["last"])
    rejected = set(team.inj.admission_rejected)
    # every task is admitted or rejected, never both, never neither; the rejections were reported
    assert set(admitted) | rejected == set(ids) | {"last"} and not set(admitted) & rejected
    assert DEFAULT_PER_OPERATOR <= len(admitted) - 1 < 300 and len(rejected) >= 300 - 150
    ev = [e for e in team.events("task_rejected") if e["details"].get("admission")]
    assert {t for e in ev for t in e["details"]["task_ids"]} == rejected
    assert all(e["sender"] == "robot1" and "limit 32 per operator" in e["message"] for e in ev)
    # the queue bound held: never more than 32 of the flooder's tasks admitted and unallocated
    alloc_at = {tid: a["stamp"] for tid, a in team.mon.allocations.items()}
    admitted_at = {}
    for t, _, topic, d in team.bus.log:
        if topic.endswith("/task_order"):
            for e in json.loads(d)["entries"]:
                admitted_at.setdefault(e["task_id"], t)
    for t in sorted(admitted_at.values()):
        waiting = sum(1 for tid, a in admitted_at.items() if tid != "last" and a <= t and alloc_at[tid] > t)
        assert waiting <= DEFAULT_PER_OPERATOR
    # the last one: allocated within 10 s of reaching the head of the queue (its predecessor's allocation)
    pos = admitted.index("last")
    head_at = max(alloc_at[admitted[pos - 1]], admitted_at["last"]) if pos else admitted_at["last"]
    assert alloc_at["last"] - head_at < 10.0
    assert team.inj.accepted.get("last") == len(team.sequence(strict=True))
    assert all(n.internal_errors == 0 for n in team.nodes.values())


def test_lost_order_messages_and_new_tasks_are_fetched():
    """Each robot hears a different random subset of the flood's new_task messages and robot3 loses a third
    of the task_order messages: it fetches the missing entries (order_request) and runs the same order."""
    team = Team()
    rng = random.Random(7)

    def fault(topic, data, sender, receiver):
        if topic.endswith("/new_task") and receiver.startswith("robot") and receiver != "robot1":
            return [] if rng.random() < 0.6 else None
        if topic.endswith("/task_order") and receiver == "robot3" and rng.random() < 0.33:
            return []
        return None

    team.bus.fault = fault
    ids = flood(team, 120, bursts=4)
    assert team.run(lambda: all(not n.book.queue and n.current_task is None for n in team.nodes.values())
                    and len(team.mon.allocations) >= len(team.sequence()), duration=120)
    team.bus.fault = None
    admitted = assert_agreed(team, ids)
    assert len(admitted) >= DEFAULT_PER_OPERATOR
    assert any(json.loads(d)["sender"] == "robot3" for d in team.bus.messages("/order_request"))


def test_sequencer_dies_mid_flood_the_next_one_takes_over():
    team = Team(delay=0.1)
    ids = flood(team, 90, bursts=3)
    team.kill("robot1")
    assert team.run(lambda: team.sequencer() == "robot2", duration=10)
    for k in range(5):
        publish(team, "op2", f"after{k}", ["F a"])
    assert team.run(lambda: all(f"after{k}" in team.mon.allocations for k in range(5)), duration=120)
    team.bus.run(duration=1.0)
    order = team.sequence()
    admitted = assert_agreed(team, ids + [f"after{k}" for k in range(5)], robots=["robot2", "robot3"])
    assert all(f"after{k}" in admitted for k in range(5))
    assert all(t in team.mon.allocations for t in order)
    started = [e for e in team.events("sequencer_started")]
    assert [e["sender"] for e in started] == ["robot1", "robot2"]
    assert started[1]["details"]["term"] == [2, "robot2"]


def test_sequencer_that_others_think_lost_steps_down_no_split_brain():
    """robot2 and robot3 stop hearing robot1's heartbeats (robot1 still hears them and still sequences):
    robot2 takes over with a newer term, robot1 steps down when it sees it, nothing is decided twice."""
    team = Team(delay=0.1)
    ids = flood(team, 40, bursts=2)
    team.bus.fault = (lambda topic, data, s, r: [] if topic.endswith("/robot_state") and s == "robot1" else None)
    for k in range(10):
        publish(team, "op2", f"x{k}", ["F b"])
        team.bus.run(duration=0.3)
    assert team.run(lambda: team.nodes["robot2"].order.sequencing, duration=10)
    team.bus.fault = None
    assert team.run(lambda: all(f"x{k}" in team.mon.allocations or f"x{k}" in team.inj.admission_rejected
                                for k in range(10)), duration=120)
    assert team.run(lambda: all(not n.book.queue and n.current_task is None for n in team.nodes.values()),
                    duration=60)
    assert not team.nodes["robot1"].order.sequencing
    assert any(e["kind"] == "sequencer_changed" and e["sender"] == "robot1" for e in team.mon.all_events)
    order = team.sequence()
    assert_agreed(team, ids + [f"x{k}" for k in range(10)])
    assert not team.events("order_conflict")
    admitted_x = [f"x{k}" for k in range(10) if f"x{k}" in order]
    assert admitted_x == [f"x{k}" for k in range(10)]  # none lost in the hand-over


def test_newcomer_after_a_flood_starts_at_done_below_and_runs_the_rest_in_order():
    team = Team(delay=0.2)
    ids = flood(team, 60, bursts=2)
    team.costs["robot4"] = COSTS["robot3"]
    node = team.start("robot4")
    assert team.run(lambda: all(not n.book.queue and n.current_task is None for n in team.nodes.values()),
                    duration=120)
    admitted = assert_agreed(team, ids, robots=["robot1", "robot2", "robot3"])
    mine = [t for t in team.received_order("robot4") if t in set(ids)]
    assert mine == admitted[len(admitted) - len(mine):]  # a suffix of the order: the tasks still open + a few
    assert node.order.cursor == len(team.sequence()) + 1


def test_total_queue_bound():
    """Five operators of 32 tasks each, nothing allocated meanwhile (slow synthesis): 128 admitted, the rest
    rejected as 'the team's queue is full'."""
    team = Team(delay=30.0)
    for k in range(5):
        for i in range(32):
            publish(team, f"op{k}", f"o{k}-{i}", ["F a"])
    team.bus.run(duration=1.0)
    seq = team.nodes["robot1"].order
    assert seq.limits == AdmissionLimits(DEFAULT_PER_OPERATOR, DEFAULT_TOTAL) == AdmissionLimits(32, 128)
    assert len(seq.open) == 128 and len(team.sequence()) == 128
    assert set(team.inj.admission_rejected) == {f"o4-{i}" for i in range(32)}
    assert all("queue is full (128 tasks, limit 128)" in r for r in team.inj.admission_rejected.values())


def test_admission_limits_are_settable_and_checked():
    team = Team(delay=30.0, admission=AdmissionLimits(per_operator=2, total=3))
    for i in range(3):
        team.inj.publish(["F a"], task_id=f"a{i}")
    team.bus.run(duration=1.0)
    assert set(team.inj.admission_rejected) == {"a2"}
    assert "limit 2 per operator" in team.inj.rejection("a2")
    for bad in (0, -1, 1.5, True):
        with pytest.raises(TaskUpdateError, match=r"admission limit per_operator \(max_queued_per_operator\) must"):
            AdmissionLimits(per_operator=bad)


def test_robot_cli_checks_the_limits(capsys):
    from taskupdate_ros.cli.main import main

    argv = ["robot", "--transport", "local", "--scenario", str(ROOT / "config" / "paper_example.yaml"), "--robot-id",
            "robot1"]
    with pytest.raises(SystemExit) as stop:  # argparse: one line, exit 2
        main([*argv, "--max-queued", "0"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "argument --max-queued: max_queued must be in [1, 1000000], got 0" in err
    with pytest.raises(TaskUpdateError, match="admission limit total \\(max_queued\\) must be a positive integer"):
        AdmissionLimits(per_operator=1, total=0)  # the library's own check (RobotNode(admission=...))


def test_terms_order():
    assert beats((2, "robot3"), (1, "robot1")) and beats((1, "robot1"), (1, "robot2")) and beats((1, "r"), None)
    assert not beats((1, "robot2"), (1, "robot1")) and not beats((1, "robot1"), (1, "robot1"))


def test_inject_prints_task_rejected(monkeypatch, capsys, tmp_path):
    from taskupdate_ros.cli import _common
    from taskupdate_ros.cli.main import main
    from taskupdate_ros.security.keys import write_private_key

    # (a team with a team file: the committed log's leader admits, the ledger refuses over the bound)
    team = Team(delay=30.0, admission=AdmissionLimits(per_operator=1, total=10), insecure=False)
    team.inj.publish(["F a"], task_id="first")  # the operator "injector" has its one task queued
    team.bus.run(duration=0.5)
    monkeypatch.setattr(_common, "open_transport", lambda *a, **k: LocalTransport("taskupdate_inject", team.bus))
    team.team.dump(tmp_path / "team.yaml")  # the CLI signs as the team's injector, from a keystore on disk
    write_private_key(tmp_path / "injector.key", team.keys["injector"])
    monkeypatch.setenv("TASKUPDATE_KEYS", str(tmp_path))
    assert main(["inject", "F b", "--task-id", "second", "--robots", "3", "--as", "injector"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "task_rejected" in err and "second" in err and "limit 1 per operator" in err


def test_hostile_task_order_messages_do_not_stop_the_team():
    """From a team member with a valid key (a stolen robot key: anyone else is dropped unverified): a seq
    absurdly far ahead is invalid_message; a forged newer term held by nobody live is taken over."""
    team = Team()
    team.inj.publish(["F a"], task_id="t0")
    assert team.run(lambda: "t0" in team.mon.allocations, duration=20)
    evil = LocalTransport("evil", team.bus)
    codec = messages.Codec(team.security("evil"), lambda: team.bus.time)

    def order(**kw):
        msg = messages.make("task_order", "evil", team.bus.time, **{"base": 0, "top": 1, "done_below": 1,
                                                                    "entries": [], **kw})
        evil.publish(f"{NS}/task_order", codec.encode("task_order", msg))

    order(term=[1, "robot1"], top=10**9)
    team.bus.run(duration=0.5)
    bad = [e for e in team.events("invalid_message") if "over 10000 beyond" in e["message"]]
    assert {e["sender"] for e in bad} == set(team.nodes)
    order(term=[1000, "evil"])
    assert team.run(lambda: team.nodes["robot1"].order.term == (1001, "robot1"), duration=10)
    team.inj.publish(["F b"], task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations, duration=20)
    assert team.sequence() == ["t0", "t1"]
    assert all(n.internal_errors == 0 for n in team.nodes.values())


@pytest.mark.parametrize("seed", [13])
def test_sequencer_silent_to_the_others_during_a_flood_with_delayed_messages(seed):
    """Tasks from three operators; 5 % of all deliveries delayed up to 0.3 s (reordered); robot1's heartbeats
    stop reaching anyone for a while, so robot2 takes over while robot1 still sequences.  Seed 13 once
    skipped a seq robot1 had decided (robot2 took office before robot1's last entries arrived): now robot1
    yields on the takeover query and its answer is awaited.  Every task admitted once, allocated once, run
    in the same order by every robot, no order conflict."""
    rng = random.Random(seed)
    team = Team(delay=rng.choice([0.05, 0.1, 0.3]))
    rng.random()  # (keeps the draws of the stress run that found the race)
    cut = [False]

    def fault(topic, data, s, r):
        if topic.endswith("/robot_state") and s == "robot1" and cut[0]:
            return []
        return [rng.uniform(0, 0.3)] if rng.random() < 0.05 else None

    team.bus.fault = fault
    ids = []
    for k in range(60):
        ids.append(f"s{k}")
        publish(team, rng.choice(["a", "b", "c"]), f"s{k}", ["F a"])
        team.bus.run(duration=rng.uniform(0, 0.1))
        cut[0] = 20 <= k < 45
    assert team.run(lambda: all(not n.book.queue and n.current_task is None for n in team.nodes.values())
                    and all(t in team.mon.allocations for t in team.sequence()), duration=200)
    team.bus.fault = None
    team.bus.run(duration=3)
    order = team.sequence()
    assert set(ids) <= set(order)
    assert_agreed(team, order)
    assert not team.events("order_conflict")
    assert len({tuple(team.received_order(r)) for r in team.nodes}) == 1


def test_injector_follows_the_leader_and_ignores_a_forged_one():
    """The demo injects once the team's log has a leader (Injector.sequencer, from the signed heartbeats'
    ``consensus``): a new leader after the old one's loss replaces it; an unsigned heartbeat claiming to lead,
    or an unsigned term announcement, changes nothing."""
    team = Team(insecure=False)
    assert team.run(lambda: team.inj.sequencer is not None, duration=10)
    leader = team.inj.sequencer
    other = next(r for r in COSTS if r != leader)
    fake = messages.make("robot_state", other, team.inj.t.now(), robot=other, status="executing", step=0,
                         consensus={"role": "leader", "term": 99, "leader": other, "commit": 0, "reachable": 3,
                                    "team": 3, "quorum": True})
    forger = LocalTransport("forger", team.bus)
    forger.publish(f"{NS}/robot_state", messages.encode("robot_state", fake))
    forged = messages.make("task_order", other, team.inj.t.now(), term=[9, other], base=0, top=0, done_below=1,
                           entries=[])
    forger.publish(f"{NS}/task_order", messages.encode("task_order", forged))
    team.bus.run(duration=0.5)
    assert team.inj.sequencer == leader
    team.kill(leader)
    assert team.run(lambda: team.inj.sequencer not in (None, leader), duration=15)


def test_sequencer_killed_and_back_before_it_counts_as_lost_is_replaced():
    """The sequencer restarts within 0.3 s, so nobody counts it lost, and its new process knows no term: the
    coordinator sees it restarted since its term began and takes over; tasks before and after allocate."""
    team = Team(costs={r: COSTS["robot1"] for r in ("robot1", "robot2", "robot3")})
    publish(team, "op", "before", ["F a"])
    assert team.run(lambda: "before" in team.mon.allocations, duration=30)
    # robot2 becomes the sequencer (robot1 lost), then robot1 is back as the coordinator beside it
    assert team.sequencer() == "robot1"
    team.kill("robot1")
    assert team.run(lambda: team.sequencer() == "robot2", duration=10)
    team.start("robot1")
    team.bus.run(duration=3.0)
    assert team.sequencer() == "robot2"
    team.bounce("robot2")  # back before it counts as lost, its term forgotten
    assert team.run(lambda: team.sequencer() == "robot1", duration=15)
    publish(team, "op", "after", ["F b"])
    assert team.run(lambda: "after" in team.mon.allocations, duration=30)
    started = [e["details"]["term"] for e in team.events("sequencer_started")]
    assert started[-1][1] == "robot1" and started[-1][0] > started[-2][0]



def test_sequencer_that_is_the_coordinator_killed_and_back_takes_office_again():
    """The coordinator is the sequencer; killed and back within 0.3 s (never counted lost), its new process
    must take office again in a newer term (nobody else may: it is the coordinator) and go on."""
    team = Team(costs={r: COSTS["robot1"] for r in ("robot1", "robot2", "robot3")})
    publish(team, "op", "before", ["F a"])
    assert team.run(lambda: "before" in team.mon.allocations, duration=30)
    assert team.sequencer() == "robot1"
    team.bounce("robot1")
    publish(team, "op", "after", ["F b"])
    assert team.run(lambda: "after" in team.mon.allocations, duration=30), [
        (r, n.order.summary()) for r, n in team.nodes.items()]
    started = [e["details"]["term"] for e in team.events("sequencer_started")]
    assert started[-1] == [2, "robot1"], started


def test_restarted_sequencer_that_hears_only_a_stale_term_takes_office_again():
    """The soak's seed-2 stall.  robot1 (coordinator) sequences term 3, after robot2's term 2; killed and back
    before anyone counts it lost, its new process hears only the history that live writers still hold: robot3's
    answer to robot1's takeover, naming robot2's term 2 (robot1's own status messages died with its process).
    robot2 is live, so that term looked in office, and robot2, a follower of term 3, waits for robot1: nobody
    sequenced again.  The heartbeat says who sequences: robot2 does not claim term 2, so robot1 takes over."""
    team = Team(costs={r: COSTS["robot1"] for r in ("robot1", "robot2", "robot3")})
    publish(team, "op", "before", ["F a"])
    assert team.run(lambda: "before" in team.mon.allocations, duration=30)
    assert team.sequencer() == "robot1"
    team.kill("robot1")  # counted lost: robot2 takes term 2
    assert team.run(lambda: team.sequencer() == "robot2", duration=10)
    team.start("robot1")
    team.bus.run(duration=3.0)
    team.bounce("robot2")  # back before it counts as lost: robot1, the coordinator, takes term 3
    assert team.run(lambda: team.sequencer() == "robot1", duration=15)
    publish(team, "op", "middle", ["F b"])
    assert team.run(lambda: "middle" in team.mon.allocations, duration=30)
    term = team.nodes["robot1"].order.term
    team.bounce("robot1")  # the sequencer and coordinator, back before it counts as lost
    publish(team, "op", "after", ["F c"])
    assert team.run(lambda: "after" in team.mon.allocations, duration=30), [
        (r, n.order.summary()) for r, n in team.nodes.items()]
    started = [e["details"]["term"] for e in team.events("sequencer_started")]
    assert started[-1][1] == "robot1" and beats(tuple(started[-1]), term), (started, term)


def test_a_new_sequencer_counts_as_queued_only_what_is_above_done_below():
    """A restarted robot that takes office knows few allocations (their history is the writers'), so counting
    every entry of its log it does not know as allocated made the soak's new sequencers reject tasks of an
    operator it believed had 37 queued (limit 32).  Entries below done_below (the old sequencer's word: all
    allocated) are not queued: 45 entries, done_below 40 -> 6 open, and the operator's next task is admitted."""
    from taskupdate_ros.nodes.context import NodeContext
    from taskupdate_ros.nodes.membership import Membership
    from taskupdate_ros.nodes.reliability import ReliabilityConfig
    from taskupdate_ros.nodes.task_order import TaskOrder

    now = [100.0]
    clock = lambda: now[0]  # noqa: E731
    config = ReliabilityConfig.from_options(0.2, liveness_timeout=1.0, token_retry=0.5, startup_grace=0.2)
    members = Membership("robot1", clock, config)
    sent: list[tuple[str, dict[str, Any]]] = []
    ctx = NodeContext("robot1", config, clock, members, lambda kind, **f: sent.append((kind, f)), lambda *a, **k: None)
    order = TaskOrder(ctx, lambda msg, text, seq: None, lambda tid: False)
    entries = [{"seq": s, "term": [1, "robot2"], "task_id": f"t{s}", "operator": "op", "injected_at": 1.0,
                "subtasks": ["F a"]} for s in range(1, 46)]
    order.on_task_order({"sender": "robot2", "term": [1, "robot2"], "base": 0, "top": 45, "done_below": 40,
                         "entries": entries})
    for r in ("robot2", "robot3"):
        members.heard({"robot": r, "status": "executing", "boot": 1.0})
    now[0] += 2.0  # robot2 silent since: lost; robot3 still heard
    members.heard({"robot": "robot3", "status": "executing", "boot": 1.0})
    for _ in range(4):
        members.note_beat()  # (its own heartbeat: the node publishes one every step)
        order.tick()
        now[0] += 0.3
        members.heard({"robot": "robot3", "status": "executing", "boot": 1.0})
    assert order.sequencing, order.summary()
    assert sorted(order.open) == [f"t{s}" for s in range(40, 46)]
    order.on_new_task({"task_id": "next", "sender": "op", "stamp": 2.0, "subtasks": ["F b"]}, None)
    assert "next" in order.index and "next" not in order.rejected
