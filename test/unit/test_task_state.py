"""nodes/task_state.py: per-task state with one owner (phases and their transitions, the token view, hand-overs as
values, the table's queue invariants, the heartbeat status), including random walks over every method."""

import json
import random

import pytest

from taskupdate_ros import resources
from taskupdate_ros.nodes.task_state import (
    FINAL,
    TRANSITIONS,
    Handover,
    RobotStatus,
    TaskPhase,
    TaskRecord,
    TaskStateError,
    TaskTable,
    TokenView,
)

P = TaskPhase


def rec(tid="t1", seq=None, injected=1.0, m=3):
    return TaskRecord(tid, [f"F a{j}" for j in range(m)], injected, "operator", "token", received_at=0.0, seq=seq)


def test_the_life_of_a_task_and_its_history():
    r = rec()
    assert r.phase is P.QUEUED
    gen = r.start_pricing(1.0)
    assert not r.priced and r.priced_with(gen, "tables") and r.priced and r.tables == "tables"
    assert not r.priced_with(gen, "again")  # a second result of one generation changes nothing
    assert r.allocate({"stamp": 5.0, "assignments": {"robot1": [0, 2]}}, None, 2.0)
    r.execute([2, 0], 3.0)
    assert r.assigned == (0, 2)
    assert r.revoke({2}, 4.0) == (0,) and r.phase is P.EXECUTING
    assert r.revoke({0}, 5.0) == () and r.phase is P.DONE
    assert [p for p, _, _ in r.history] == [P.QUEUED, P.PRICING, P.ALLOCATED, P.EXECUTING, P.DONE]
    assert [t for _, t, _ in r.history] == [0.0, 1.0, 2.0, 3.0, 5.0]


def test_every_transition_not_listed_is_refused_and_changes_nothing():
    moves = {P.PRICING: lambda r: r.start_pricing(9.0), P.QUEUED: lambda r: r.set_aside(9.0),
             P.ALLOCATED: lambda r: r.allocate({"stamp": 1.0}, None, 9.0), P.EXECUTING: lambda r: r.execute([0], 9.0),
             P.DONE: lambda r: r.finish(9.0), P.CANCELLED: lambda r: r.cancel(9.0, "test")}
    paths = {P.QUEUED: [], P.PRICING: [P.PRICING], P.ALLOCATED: [P.ALLOCATED], P.EXECUTING: [P.ALLOCATED, P.EXECUTING],
             P.DONE: [P.ALLOCATED, P.DONE], P.CANCELLED: [P.CANCELLED]}
    assert set(paths) == set(P) and set(moves) == set(P)
    for start, path in paths.items():
        for to in P:
            r = rec()
            for step in path:
                moves[step](r)
            assert r.phase is start
            before = r.history
            if to is P.ALLOCATED and (r.allocation is not None or start is P.CANCELLED):
                # one allocation per task: a later copy is no transition; a cancelled task keeps the team's
                assert moves[to](r) is (start is P.CANCELLED) and r.phase is start and r.history == before
                assert r.allocation is not None
            elif to in TRANSITIONS[start]:
                moves[to](r)
                assert r.phase is to
            else:
                with pytest.raises(TaskStateError, match=f"{start} -> {to} is not a transition"):
                    moves[to](r)
                assert r.phase is start and r.history == before
    assert FINAL == {P.DONE, P.CANCELLED}


def test_a_stale_worker_result_is_dropped():
    r = rec()
    old = r.start_pricing(1.0)
    r.set_aside(2.0)  # its tables are computed again later
    assert not r.priced_with(old, "late")  # not in pricing
    new = r.start_pricing(3.0)
    assert new != old and not r.priced_with(old, "late") and r.tables is None
    assert r.priced_with(new, None) and r.failed and r.priced  # a failed synthesis is a result too


def test_one_allocation_per_task_its_text_kept_once():
    r = rec()
    assert r.allocate({"stamp": 7.0}, None, 1.0)
    assert not r.allocate({"stamp": 8.0}, "other", 2.0) and r.allocation_text is None  # another message
    assert not r.allocate({"stamp": 7.0}, "same", 3.0) and r.allocation_text == "same"
    assert r.allocation["stamp"] == 7.0
    with pytest.raises(TypeError):
        r.allocation["stamp"] = 0.0  # read-only: a caller cannot change what was adopted
    with pytest.raises(AttributeError):
        r.phase = P.DONE  # the phase changes through the methods only


def test_execute_checks_what_it_is_given():
    r = rec(m=2)
    r.allocate({"stamp": 1.0}, None, 1.0)
    with pytest.raises(TaskStateError, match="executing nothing"):
        r.execute([], 2.0)
    with pytest.raises(TaskStateError, match=r"sub-tasks \[2\] out of range"):
        r.execute([0, 2], 2.0)
    assert r.phase is P.ALLOCATED


def test_handover_is_a_value():
    msg = {"task_id": "t1", "to": "robot2", "hop": 3, "injected_at": 1.5, "token": {"alpha": [None]},
           "sender": "robot1", "stamp": 9.0}
    h = Handover.from_message(msg)
    msg["token"]["alpha"][0] = "robot9"  # the message the value came from changes: the value does not
    assert h.token["alpha"] == [None]
    assert h.fields() == {"to": "robot2", "hop": 3, "injected_at": 1.5, "token": dict(h.token)}
    with pytest.raises(AttributeError):
        h.hop = 4  # type: ignore[misc]
    with pytest.raises(TypeError):
        h.token["alpha"] = []  # type: ignore[index]
    assert h == Handover("t1", "robot2", 3, 1.5, dict(h.token), "robot1", 9.0) and hash(h.task_id)
    with pytest.raises(TaskStateError, match="hop -1"):
        Handover("t1", "robot2", -1, 0.0, {})
    # injected_at is optional in token.schema.json: a hand-over without it is republished without it
    bare = Handover.from_message({k: v for k, v in msg.items() if k != "injected_at"})
    assert bare.injected_at is None and "injected_at" not in bare.fields() and bare.fields()["hop"] == 3
    out = h.fields()
    out["token"]["alpha"].append("robot7")  # what is published is a copy: the value stays as it was
    assert h.token["alpha"] == [None]


def test_token_view_keeps_its_invariants():
    v: TokenView[str] = TokenView()
    assert not v.in_flight() and v.stale(-1) and not v.stale(0)
    v.hold("tok", 2, quoted="signed text")
    with pytest.raises(TaskStateError, match="older"):
        v.hold("older", 1)
    assert v.held == "tok" and v.hop == 2 and v.quoted == "signed text" and v.stale(2)
    assert v.take_turn(5.0) == "tok" and v.held is None and v.turn_taken and v.progress_at == 5.0
    with pytest.raises(TaskStateError, match="without a held token"):
        v.take_turn(6.0)
    mine = Handover("t1", "robot3", 3, 1.0, {})
    v.handed_over(mine, 6.0)
    with pytest.raises(TaskStateError, match="after mine"):
        v.handed_over(Handover("t1", "robot3", 2, 1.0, {}), 7.0)
    v.resent(8.0)
    assert v.sent == mine and v.sent_at == 8.0
    assert v.observe(Handover("t1", "robot3", 3, 1.0, {}, "robot2", 1.0), 9.0)
    assert not v.observe(Handover("t1", "robot1", 3, 1.0, {}, "robot2", 1.0), 10.0)  # not newer
    assert v.progress_at == 9.0
    v.defer_final("final")
    assert v.take_final() == "final" and v.take_final() is None
    with pytest.raises(AttributeError):
        v.held = "x"  # type: ignore[misc]


def test_a_token_before_its_task_is_adopted_by_it():
    table: TaskTable[str, str] = TaskTable()
    early = table.early_token("t1")
    early.hold("tok", 1)
    early.observe(Handover("t1", "robot1", 1, 1.0, {}, "robot2", 1.0), 2.0)
    r = table.add(rec("t1"))
    assert r.token.held == "tok" and r.token.hop == 1 and r.token.seen.sender == "robot2"
    assert table.early_token("t1") is r.token  # from now on the record's
    with pytest.raises(TaskStateError, match="known already"):
        table.add(rec("t1"))


def test_the_table_runs_one_task_at_a_time_in_the_teams_order():
    table: TaskTable[str, str] = TaskTable()
    for tid, seq in (("c", 3), ("a", 1), ("b", 2)):
        table.add(rec(tid, seq))
    assert table.queue == ("a", "b", "c")
    assert table.start_next(1.0, ready=lambda r: False) is None  # the head must wait
    a = table.start_next(1.0)
    assert a.task_id == "a" and a.phase is P.PRICING and table.current is a and table.queue == ("b", "c")
    assert table.start_next(1.0) is None  # one at a time
    table.set_aside_for("c", 2.0)  # c's token already travels: c next, then a and b in order
    assert table.queue == ("c", "a", "b") and table.current is None and a.phase is P.QUEUED
    table.check()
    table.add(rec("a0", 0))  # a task earlier in the order still comes after the one set first
    assert table.queue == ("c", "a0", "a", "b")
    table.check()
    c = table.start_next(3.0)
    assert c.task_id == "c" and table.queue == ("a0", "a", "b")
    assert table.allocate("c", {"stamp": 1.0}, None, 4.0) and table.current is None
    assert table.allocate("b", {"stamp": 1.0}, None, 4.0) and table.queue == ("a0", "a")  # decided before my turn
    table.cancel("a0", 5.0, "rejected")
    assert table.queue == ("a",) and table.get("a0").phase is P.CANCELLED
    assert [r.task_id for r in table.in_phase(P.ALLOCATED)] == ["b", "c"]
    table.check()


def test_random_walks_keep_every_invariant():
    rng = random.Random(22)
    for _ in range(200):
        table: TaskTable[str, str] = TaskTable()
        now = 0.0
        for step in range(40):
            now += 1.0
            known = list(table.records)
            op = rng.randrange(6)
            try:
                if op == 0 or not known:
                    tid = f"t{step}"
                    table.add(rec(tid, rng.choice([None, *range(5)]), injected=rng.random()))
                elif op == 1:
                    table.start_next(now)
                elif op == 2 and table.queue:
                    table.set_aside_for(rng.choice(table.queue), now)
                elif op == 3:
                    table.allocate(rng.choice(known), {"stamp": float(step)}, None, now)
                elif op == 4:
                    table.cancel(rng.choice(known), now, "walk")
                elif op == 5 and table.current is not None:
                    cur = table.current
                    cur.priced_with(cur.generation, "tables")
            except TaskStateError as exc:
                assert "not a transition" in str(exc) or "nothing priced now" in str(exc), exc
            table.check()
            for r in table.records.values():  # every recorded history is a path of TRANSITIONS
                phases = [p for p, _, _ in r.history]
                assert all(b in TRANSITIONS[a] for a, b in zip(phases, phases[1:], strict=False)), phases


def test_robot_status_is_the_schemas():
    schema = resources.load_schema("robot_state.schema.json")
    assert [s.value for s in RobotStatus] == schema["properties"]["status"]["enum"]
    assert json.dumps({"status": RobotStatus.CYCLING}) == '{"status": "cycling"}' and str(RobotStatus.ERROR) == "error"
