"""The team's order and admission under load, on the committed log (nodes/team_log.py), on the local bus.

Flood goal of issue 11 item 3 at CI scale: 300 valid tasks within one second from one operator, then one
more from another: every admitted task is allocated exactly once, every robot runs the tasks in the same
order (the log's), every task not admitted is refused and reported, the queue bounds hold at every step, the
last one is allocated within 10 s of reaching the head of the queue.  Also: the leader's loss mid-flood, the
total bound, the limits as parameters and in the CLI.  Every team runs both ways where it matters: without a
team file (insecure: the scenario's robots vote) and with one (signed).
"""

from __future__ import annotations

import json
from typing import Any

import pytest
from helpers.local_team import NS, ROOT, LocalTeam, SlowTransport

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.admission import DEFAULT_PER_OPERATOR, DEFAULT_TOTAL, AdmissionLimits
from taskupdate_ros.transport.local import LocalTransport

COSTS = {
    "robot1": {"": 1, "0": 3, "1": 4, "0,1": 6},
    "robot2": {"": 1, "0": 5, "1": 3, "0,1": 7},
    "robot3": {"": 1, "0": 4, "1": 5, "0,1": 8},
}
KW = {"liveness_timeout": 1.0, "token_retry": 0.5, "startup_grace": 0.2}


class Team(LocalTeam):
    """Three robots whose synthesis takes ``delay`` simulated seconds (SlowTransport)."""

    def __init__(self, costs=COSTS, delay: float = 0.05, **kw: Any) -> None:
        self.delay = delay
        super().__init__(costs, **{**KW, **kw})

    def transport(self, rid):
        return SlowTransport(rid, self.bus, self.delay)

    def received_order(self, rid: str) -> list[str]:
        """The tasks robot ``rid`` queued, in the order it queued them (its task_received events)."""
        out = []
        for _, sender, topic, data in self.bus.log:
            if sender == rid and topic.endswith("/events"):
                e = json.loads(data)
                if e["kind"] == "task_received":
                    out.append(e["task_id"])
        return out

    def order(self, rid: str) -> list[str]:
        """The log's order of the tasks, as robot ``rid``'s ledger holds it (by the admitting entry's index)."""
        tasks = self.nodes[rid].order.ledger.tasks
        return sorted(tasks, key=lambda t: tasks[t].index)


def publish(team: Team, operator: str, tid: str, subtasks: list[str] | None = None) -> None:
    """A new_task from ``operator`` (a plain publisher: the team's injector ``team.inj`` sees the outcome)."""
    ops = team.__dict__.setdefault("operators", {})
    if operator not in ops:  # each operator signs with its own key (a member of the team file)
        ops[operator] = (LocalTransport(operator, team.bus),
                         messages.Codec(team.security(operator, role="operator"), lambda: team.bus.time))
    t, codec = ops[operator]
    msg = messages.make("new_task", operator, team.bus.time, task_id=tid, subtasks=subtasks or ["F a", "F b"])
    t.publish(f"{NS}/new_task", codec.encode("new_task", msg))


def flood(team: Team, n: int, operator: str = "flooder", seconds: float = 1.0, bursts: int = 10,
          check=None) -> list[str]:
    ids = [f"f{k:04d}" for k in range(n)]
    per = n // bursts
    for b in range(bursts):
        for tid in ids[b * per:(b + 1) * per]:
            publish(team, operator, tid)
        team.bus.run(duration=seconds / bursts)
        if check is not None:
            check()
    return ids


def open_per_operator(team: Team) -> dict[str, int]:
    """The most tasks any live robot's ledger holds open (admitted, not allocated) per operator."""
    out: dict[str, int] = {}
    for rid in team.live():
        counts: dict[str, int] = {}
        for op in team.nodes[rid].order.open.values():
            counts[op] = counts.get(op, 0) + 1
        for op, c in counts.items():
            out[op] = max(out.get(op, 0), c)
    return out


def assert_agreed(team: Team, ids: list[str], robots: list[str] | None = None) -> list[str]:
    """Exactly-once allocation of every admitted task, the same order on every robot; returns the order."""
    robots = robots or team.live()
    orders = {rid: [t for t in team.order(rid) if t in set(ids)] for rid in robots}
    admitted = orders[robots[0]]
    assert all(o == admitted for o in orders.values()), "the robots' ledgers disagree on the order"
    texts = team.allocation_texts()
    for tid in admitted:
        assert all(team.nodes[r].order.allocated(tid) for r in robots), f"{tid} not allocated everywhere"
        adopted = {json.dumps(team.nodes[r].book.get(tid).allocation, sort_keys=True) for r in robots}
        assert len(adopted) == 1, f"{tid}: {len(adopted)} different allocations adopted"
        assert texts.get(tid), f"{tid}: no allocation published"
    for rid in robots:
        assert [t for t in team.received_order(rid) if t in set(ids)] == admitted, f"{rid} ran another order"
    return admitted


@pytest.mark.parametrize("insecure", [True, False], ids=["no-team-file", "team-file"])
def test_flood_300_tasks_one_operator_then_one_more(insecure):
    team = Team(insecure=insecure)
    highest: dict[str, int] = {}

    def bound_held() -> None:
        for op, c in open_per_operator(team).items():
            highest[op] = max(highest.get(op, 0), c)

    ids = flood(team, 300, check=bound_held)
    team.bus.run(duration=1.0)  # "then one more", a second after the flood, from another operator
    publish(team, "operator2", "last")
    while not team.run(lambda: "last" in team.mon.allocations, duration=1.0):
        bound_held()
        assert team.bus.time < 200, "the last task was not allocated"
    team.run(lambda: all(not team.nodes[r].order.open for r in team.live()), duration=60)
    team.bus.run(duration=1.0)
    admitted = assert_agreed(team, ids + ["last"])
    rejected = set(team.inj.admission_rejected)
    # every task is admitted or refused, never both, never neither; the refusals were reported
    assert set(admitted) | rejected == set(ids) | {"last"} and not set(admitted) & rejected
    assert DEFAULT_PER_OPERATOR <= len(admitted) - 1 < 300 and len(rejected) >= 300 - 150
    ev = [e for e in team.events("task_rejected") if e["details"].get("admission")]
    assert {t for e in ev for t in e["details"]["task_ids"]} == rejected
    assert all("limit 32 per operator" in e["message"] for e in ev)
    assert len({e["sender"] for e in ev}) == 1  # the leader's (one leader all along)
    # the queue bound held at every step: never more than 32 of the flooder's tasks admitted and unallocated
    assert 0 < highest["flooder"] <= DEFAULT_PER_OPERATOR, highest
    # the last one: allocated within 10 s of reaching the head of the queue (its predecessor's allocation)
    alloc_at = {tid: a["stamp"] for tid, a in team.mon.allocations.items()}
    received = next(t for t, s, topic, d in team.bus.log if topic.endswith("/events")
                    and json.loads(d)["kind"] == "task_received" and json.loads(d).get("task_id") == "last")
    pos = admitted.index("last")
    head_at = max(alloc_at[admitted[pos - 1]], received) if pos else received
    assert alloc_at["last"] - head_at < 10.0
    assert all(n.internal_errors == 0 for n in team.nodes.values())


def test_the_leader_dies_mid_flood_the_next_one_takes_over():
    team = Team(delay=0.1)
    first = team.sequencer()
    assert first is not None
    ids = flood(team, 90, bursts=3)
    team.kill(first)
    assert team.run(lambda: team.sequencer() not in (None, first), duration=10)
    for k in range(5):
        publish(team, "op2", f"after{k}", ["F a"])
    assert team.run(lambda: all(f"after{k}" in team.mon.allocations for k in range(5)), duration=120)
    team.run(lambda: all(not team.nodes[r].order.open for r in team.live()), duration=60)
    team.bus.run(duration=1.0)
    admitted = assert_agreed(team, ids + [f"after{k}" for k in range(5)])
    assert all(f"after{k}" in admitted for k in range(5))
    refused = set(team.inj.admission_rejected)
    assert set(admitted) | refused >= set(ids) | {f"after{k}" for k in range(5)}  # none lost with the leader
    assert all(n.internal_errors == 0 for n in team.nodes.values())


def test_total_queue_bound():
    """Five operators of 32 tasks each, nothing allocated meanwhile (slow synthesis): 128 admitted, the rest
    refused as 'the team's queue is full'."""
    team = Team(delay=30.0)
    for k in range(5):
        for i in range(32):
            publish(team, f"op{k}", f"o{k}-{i}", ["F a"])
    team.bus.run(duration=2.0)
    log = team.nodes["robot1"].order
    assert log.limits == AdmissionLimits(DEFAULT_PER_OPERATOR, DEFAULT_TOTAL) == AdmissionLimits(32, 128)
    assert all(len(team.nodes[r].order.open) == 128 for r in team.live())
    assert len(team.inj.admission_rejected) == 32
    assert all("queue is full (128 tasks, limit 128)" in r for r in team.inj.admission_rejected.values()), \
        set(team.inj.admission_rejected.values())


@pytest.mark.parametrize("insecure", [True, False], ids=["no-team-file", "team-file"])
def test_admission_limits_are_settable_and_checked(insecure):
    team = Team(delay=30.0, admission=AdmissionLimits(per_operator=2, total=3), insecure=insecure)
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


def test_inject_prints_task_rejected(monkeypatch, capsys, tmp_path):
    from taskupdate_ros.cli import _common
    from taskupdate_ros.cli.main import main
    from taskupdate_ros.security.keys import write_private_key

    team = Team(delay=30.0, admission=AdmissionLimits(per_operator=1, total=10))
    team.inj.publish(["F a"], task_id="first")  # the operator "injector" has its one task queued
    team.bus.run(duration=0.5)
    monkeypatch.setattr(_common, "open_transport", lambda *a, **k: LocalTransport("taskupdate_inject", team.bus))
    team.team.dump(tmp_path / "team.yaml")  # the CLI signs as the team's injector, from a keystore on disk
    write_private_key(tmp_path / "injector.key", team.keys["injector"])
    monkeypatch.setenv("TASKUPDATE_KEYS", str(tmp_path))
    assert main(["inject", "F b", "--task-id", "second", "--robots", "3", "--as", "injector"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "task_rejected" in err and "second" in err and "limit 1 per operator" in err


def test_injector_follows_the_leader_and_ignores_a_forged_one():
    """The demo injects once the team's log has a leader (Injector.sequencer, from the signed heartbeats'
    ``consensus``): a new leader after the old one's loss replaces it; an unsigned heartbeat claiming to lead
    changes nothing."""
    team = Team()
    assert team.run(lambda: team.inj.sequencer is not None, duration=10)
    leader = team.inj.sequencer
    other = next(r for r in COSTS if r != leader)
    fake = messages.make("robot_state", other, team.inj.t.now(), robot=other, status="executing", step=0,
                         consensus={"role": "leader", "term": 99, "leader": other, "commit": 0, "reachable": 3,
                                    "team": 3, "quorum": True})
    LocalTransport("forger", team.bus).publish(f"{NS}/robot_state", messages.encode("robot_state", fake))
    team.bus.run(duration=0.5)
    assert team.inj.sequencer == leader
    team.kill(leader)
    assert team.run(lambda: team.inj.sequencer not in (None, leader), duration=15)


def test_without_a_team_file_the_voters_must_be_known():
    """An insecure robot decides with the scenario's robots (ScenarioPlanner.team, or ``voters``): a planner
    that names no team, and no ``voters``, is one clear error, never a team of one."""
    from taskupdate_ros.nodes.planner import TablePlanner
    from taskupdate_ros.nodes.robot import RobotNode
    from taskupdate_ros.transport.local import LocalBus

    bus = LocalBus()
    with pytest.raises(TaskUpdateError, match="without a team file the robots that vote"):
        RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1}), NS)
    with pytest.raises(TaskUpdateError, match="without a team file the robots that vote"):
        RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1}), NS, voters=["robot2"])
    node = RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1}, team=["robot1", "robot2"]), NS)
    assert node.voters == ["robot1", "robot2"]
