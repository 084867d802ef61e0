"""Cancelling tasks and sub-tasks, completion of finite sub-tasks and the heartbeat's task report (issue 25), on the
local bus with the real planner of the paper's example (nodes/cancellation.py).  The DDS-process versions are in
test/system/test_cancel_dds.py."""

from __future__ import annotations

import functools

import pytest
from helpers.local_team import LocalTeam
from helpers.paper_tasks import PAPER

from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

SC = load_scenario(PAPER)
IDS = SC.robot_ids


def _team(**kw) -> LocalTeam:
    return LocalTeam({r: {} for r in IDS}, planner=lambda r: ScenarioPlanner(SC, r), mode="token+optimal",
                     wait_at_step=SC.new_task.after_steps, **kw)


def _allocated(team: LocalTeam, tid: str) -> bool:
    return all(team.nodes[r].allocation_of(tid) is not None for r in IDS)


def _acks(team: LocalTeam, cid: str) -> dict[str, dict]:
    return {e["sender"]: e for e in team.mon.all_events
            if e["kind"] in ("task_cancelled", "cancel_refused") and (e.get("details") or {}).get("cancel_id") == cid}


def test_cancel_of_an_allocated_sub_task_replans_its_holder_only():
    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    assert team.nodes["robot1"].allocation_of(tid)["alpha"] == ["robot1", "robot1", "robot2"]
    before = {r: (list(team.nodes[r].planner.view().prefix), list(team.nodes[r].planner.view().cycle)) for r in IDS}
    comps = len(team.nodes["robot1"].planner.state.automata)
    cid = team.inj.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    acks = _acks(team, cid)
    assert all(a["kind"] == "task_cancelled" for a in acks.values())
    d1 = acks["robot1"]["details"]
    assert d1["dropped"] == [1] and d1["subtasks"] == [1]
    assert d1["cost_after"] < d1["cost_before"]  # F(room3 & pull_lever) no longer on its way
    assert acks["robot2"]["details"]["dropped"] == [] and acks["robot3"]["details"]["dropped"] == []
    p1 = team.nodes["robot1"].planner
    assert len(p1.state.automata) == comps - 1
    assert "F(room3 & pull_lever)" not in [b.formula for b in p1.state.automata]
    assert team.nodes["robot1"].assigned(tid) == [0]
    for r in ("robot2", "robot3"):
        v = team.nodes[r].planner.view()
        assert (list(v.prefix), list(v.cycle)) == before[r]
    # a second cancel of the same sub-task: refused everywhere
    cid2 = team.inj.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid2)) == 3, 10)
    assert {a["kind"] for a in _acks(team, cid2).values()} == {"cancel_refused"}
    # robot1 goes on and completes what is left; no robot ever pulls the lever in room 3 for this task
    assert team.run(lambda: team.nodes["robot1"].planner.view().prefix_complete, 60)
    team.run(duration=1)
    rep = {t["task_id"]: t for t in team.mon.robots["robot1"]["tasks"]}  # its heartbeat's task report
    assert rep[tid]["cancelled"] == [1] and rep[tid]["mine"] == [0] and rep[tid]["state"] == "allocated"
    assert not any(e["details"].get("subtask") == 1 for e in team.events("subtask_complete"))


def test_cancel_of_a_queued_task_is_never_allocated():
    team = _team()
    first, _ = team.inj.publish(list(SC.new_task.subtasks), "first")
    second, _ = team.inj.publish(["F(room5 & scan)"], "second")
    assert team.run(lambda: all(second in team.nodes[r].queued() or team.nodes[r].current_task == second
                                for r in IDS), 30)
    cid = team.inj.cancel(second)
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    assert {a["kind"] for a in _acks(team, cid).values()} == {"task_cancelled"}
    assert team.run(lambda: _allocated(team, first), 60)
    team.run(duration=10)
    assert not any(a["task_id"] == second for a in team.allocations())
    assert all(second not in team.nodes[r].queued() and team.nodes[r].current_task is None for r in IDS)


def test_unknown_task_and_sub_task_are_refused():
    team = _team()
    cid = team.inj.cancel("no-such-task")
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    assert {a["details"]["reason"] for a in _acks(team, cid).values()} == {"unknown"}


@pytest.mark.parametrize("subtask", [1])
def test_a_finite_sub_task_is_complete_once_executed_and_stops_costing(subtask):
    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    node = team.nodes["robot1"]
    assert team.run(lambda: subtask in node.cancels.completed.get(tid, set()), 60)
    team.run(duration=1)
    ev = [e for e in team.events("subtask_complete") if e["sender"] == "robot1"]
    assert {e["details"]["subtask"] for e in ev} >= {subtask}
    assert "F(room3 & pull_lever)" not in [b.formula for b in node.planner.state.automata]
    # robot2's recurrent task never completes: GF(...) stays with it as long as the task lives
    team.run(lambda: team.nodes["robot2"].planner.view().prefix_complete, 60)
    team.run(duration=5)
    assert not team.nodes["robot2"].cancels.completed.get(tid)


def test_status_through_a_tasks_whole_life_is_schema_checked():
    """`taskupdate status`'s document (nodes/task_status.py) sampled after every delivery on the bus: each one valid
    against msg_schemas/status.schema.json; the paper's task goes queued/pricing -> executing -> cycling (sub-tasks
    0 and 1 complete, the recurrent 2 cycling), a second task waits queued at position 1, then is cancelled."""
    from taskupdate_ros.nodes import task_status

    team = _team()
    seen: dict[str, list[str]] = {"paper": [], "second": []}
    docs = []

    def sample() -> bool:
        doc = task_status.status(team.mon.robots, team.mon.allocations, team.mon.tasks)
        task_status.check(doc)
        docs.append(doc)
        for t in doc["tasks"]:
            if t["task_id"] in seen and (not seen[t["task_id"]] or seen[t["task_id"]][-1] != t["state"]):
                seen[t["task_id"]].append(t["state"])
        return False

    team.inj.publish(list(SC.new_task.subtasks), "paper")
    team.inj.publish(["F(room5 & scan)"], "second")
    team.bus.run(until=lambda: sample() or any(
        t["task_id"] == "second" and t["state"] == "queued" and t["position"] for t in docs[-1]["tasks"]), duration=30)
    second = next(t for t in docs[-1]["tasks"] if t["task_id"] == "second")
    assert second["position"] == 1
    cid = team.inj.cancel("second")
    team.bus.run(until=lambda: sample() or len(_acks(team, cid)) == 3, duration=10)

    def paper_row() -> dict:
        return next(t for t in docs[-1]["tasks"] if t["task_id"] == "paper")

    team.bus.run(until=lambda: sample() or paper_row()["state"] == "cycling", duration=90)
    team.bus.run(until=lambda: sample(), duration=2)
    row = paper_row()
    assert row["state"] == "cycling", seen
    assert [(s["index"], s["robot"], s["state"]) for s in row["subtasks"]] == [
        (0, "robot1", "done"), (1, "robot1", "done"), (2, "robot2", "cycling")]
    assert row["holders"] == {"robot1": [0, 1], "robot2": [2]}
    assert row["injected_at"] and row["allocated_at"] >= row["injected_at"] and row["operator"] == "injector"
    life = seen["paper"]
    order = ["queued", "pricing", "allocated", "executing", "cycling"]
    assert all(s in order for s in life) and life == sorted(life, key=order.index), life  # never back
    assert {"pricing", "executing", "cycling"} <= set(life), life
    assert seen["second"][-1] == "cancelled" and "queued" in seen["second"], seen["second"]
    assert not any(a["task_id"] == "second" for a in team.allocations())
    text = task_status.render(docs[-1])
    assert "paper: cycling" in text and "second: cancelled" in text


def test_a_cancel_while_another_task_is_priced_waits_for_its_allocation():
    """robot1 prices a second task from a snapshot that still holds sub-task 1's automaton when the cancel comes:
    the behaviour is re-planned without it once that task is allocated (cancel_applied), never mixed up."""
    from helpers.local_team import SlowTransport

    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    node = team.nodes["robot1"]
    node.t.delay = 3.0  # its next synthesis takes 3 simulated seconds
    node.runner.worker = functools.partial(SlowTransport.run_in_worker, node.t)
    team.inj.publish(["F(room5 & scan)"], "later")
    assert team.run(lambda: node.current_task == "later", 10)
    cid = team.inj.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    d1 = _acks(team, cid)["robot1"]["details"]
    assert d1["dropped"] == [1] and d1["deferred"] == "later"
    assert "F(room3 & pull_lever)" in [b.formula for b in node.planner.state.automata]  # not yet
    assert team.run(lambda: all(team.nodes[r].allocation_of("later") is not None for r in IDS), 30)
    assert team.run(lambda: any(e["kind"] == "cancel_applied" for e in team.mon.all_events), 10)
    assert "F(room3 & pull_lever)" not in [b.formula for b in node.planner.state.automata]
    assert node.internal_errors == 0


def test_only_an_operator_may_cancel():
    """A cancel signed by a robot's key (role robot) is dropped by every robot (auth_failed); nothing changes."""
    from taskupdate_ros.nodes import messages
    from taskupdate_ros.transport.local import LocalTransport

    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    t = LocalTransport("forger", team.bus)
    codec = messages.Codec(team.security("robot3"), t.monotonic)
    t.advertise("/taskupdate/cancel")
    msg = messages.make("cancel", "robot3", t.wall(), task_id=tid, cancel_id="forged-1", subtasks=[1])
    t.publish("/taskupdate/cancel", codec.encode("cancel", msg))
    team.run(duration=2)
    assert not _acks(team, "forged-1")
    assert any(e["kind"] == "auth_failed" and "cancel" in e["message"] for e in team.mon.all_events)
    assert team.nodes["robot1"].assigned(tid) == [0, 1]


def test_an_older_tasks_recurrent_sub_task_stays_cycling_after_a_newer_allocation():
    """robot2 cycles on the paper's GF sub-task; a later task's allocation switches behaviours: once the new prefix
    is complete, the paper's sub-task 2 is reported cycling again (checked on the executed word, not carried)."""
    from taskupdate_ros.nodes import task_status

    team = _team()
    team.inj.publish(list(SC.new_task.subtasks), "paper")

    def row(tid):
        doc = task_status.status(team.mon.robots, team.mon.allocations, team.mon.tasks)
        task_status.check(doc)
        return next((t for t in doc["tasks"] if t["task_id"] == tid), None)

    assert team.run(lambda: (r := row("paper")) is not None and r["state"] == "cycling", 90)
    team.inj.publish(["F(room5 & use_camera)"], "camera")  # robot2 or robot3 have the camera
    assert team.run(lambda: (r := row("camera")) is not None and r["state"] == "done", 90)
    assert team.run(lambda: row("paper")["state"] == "cycling", 60)
    assert row("paper")["subtasks"][2]["state"] == "cycling"


@pytest.mark.parametrize("delay", [0.0, 0.3, 0.6, 1.0, 1.5])
def test_a_cancel_racing_the_allocation_has_exactly_one_outcome_on_every_robot(delay):
    """The whole paper task cancelled ``delay`` s after its injection, while it is queued, priced or being
    allocated: the committed log orders the cancel and the allocation, so every robot gives the same answer:
    either the task is withdrawn before any allocation (no robot ever adopts one) or it was allocated first and
    every robot withdraws its sub-tasks."""
    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "race")
    team.bus.run(duration=delay)
    cid = team.inj.cancel(tid)
    assert team.run(lambda: len(_acks(team, cid)) == 3, 30)
    team.bus.run(duration=3.0)
    acks = _acks(team, cid)
    assert {a["kind"] for a in acks.values()} == {"task_cancelled"}, acks
    adopted = {r: team.nodes[r].allocation_of(tid) is not None for r in IDS}
    assert len(set(adopted.values())) == 1, adopted  # all or none
    for r in IDS:
        assert team.nodes[r].assigned(tid) == [] and team.nodes[r].internal_errors == 0
        assert team.nodes[r].current_task is None, (r, team.nodes[r].summary())
    states = {a["details"]["state"] for a in acks.values()}
    assert states <= ({"allocated"} if adopted["robot1"] else {"queued", "pricing"}), states
    ledgers = {team.nodes[r].order.ledger.fingerprint() for r in IDS}
    assert len(ledgers) == 1


def test_a_cancellation_still_holds_after_its_holder_restarts():
    """Sub-task 1 (robot1's F(room3 & pull_lever)) is cancelled; robot1 restarts with its share of the log: it
    knows the cancel from its log, holds nothing of the task, and nobody is given the cancelled sub-task again."""
    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    cid = team.inj.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    team.kill("robot1")
    team.bus.run(duration=0.5)
    back = team.start("robot1")
    team.bus.run(duration=8.0)
    assert back.cancels.cancelled_subtasks(tid, 3) == [1], back.cancels.cancelled
    assert back.assigned(tid) == [] and back.internal_errors == 0
    for r in IDS:
        ledger = team.nodes[r].order.ledger
        assert ledger.task(tid).cancelled == {1}
        assert all(1 not in team.nodes[r].assigned(t) for t in team.nodes[r].book.records), r


def _second_cancelled_while_queued() -> tuple[LocalTeam, str, str]:
    """The paper's task, then a second of three sub-tasks queued behind it on every robot, whose sub-task 1 is
    cancelled (every robot acknowledged): (team, the second's id, the cancel's id)."""
    team = _team()
    team.inj.publish(list(SC.new_task.subtasks), "first")
    second, _ = team.inj.publish(["F(room5 & scan)", "F(room4 & drop_off)", "F(room2 & scan)"], "second")
    assert team.run(lambda: all(second in team.nodes[r].queued() for r in IDS), 30)
    cid = team.inj.cancel(second, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    return team, second, cid


def _injector(team: LocalTeam, member: str):
    from helpers.local_team import NS

    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.transport.local import LocalTransport

    return Injector(LocalTransport(member, team.bus), NS, security=team.security(member, role="operator"))


def test_a_partial_cancel_of_a_queued_task_is_allocated_without_those_sub_tasks_also_after_a_restart():
    """A second task waits queued behind the paper's; its sub-task 1 is cancelled there (committed while queued:
    every robot acknowledges it, state queued).  robot3 restarts with its share of the log before the task is
    priced.  The task is then allocated without sub-task 1: no robot is given it (alpha[1] is None in the committed
    allocation, nobody holds it), the other sub-tasks are allocated; the status shows it cancelled."""
    from taskupdate_ros.nodes import task_status

    team, second, cid = _second_cancelled_while_queued()
    acks = _acks(team, cid)
    assert {a["kind"] for a in acks.values()} == {"task_cancelled"}, acks
    assert all(a["details"]["subtasks"] == [1] and a["details"]["state"] == "queued" for a in acks.values())
    assert all(team.nodes[r].allocation_of(second) is None for r in IDS)  # it was queued for real
    team.run(duration=0.5)  # a heartbeat: the status of the queued task shows the sub-task cancelled
    doc = task_status.status(team.mon.robots, team.mon.allocations, team.mon.tasks, second)
    task_status.check(doc)
    assert doc["tasks"][0]["state"] in ("queued", "pricing"), doc
    assert [s["state"] for s in doc["tasks"][0]["subtasks"]] == ["pending", "cancelled", "pending"], doc
    team.kill("robot3")
    team.bus.run(duration=0.5)
    team.start("robot3")
    assert team.run(lambda: _allocated(team, second), 90)
    team.run(duration=2)
    alphas = {r: team.nodes[r].allocation_of(second)["alpha"] for r in IDS}
    assert len({tuple(a) for a in alphas.values()}) == 1 and alphas["robot1"][1] is None, alphas
    assert alphas["robot1"][0] is not None and alphas["robot1"][2] is not None, alphas  # the rest is allocated
    for r in IDS:
        node = team.nodes[r]
        assert 1 not in node.assigned(second) and node.internal_errors == 0, r
        assert node.cancels.cancelled_subtasks(second, 3) == [1], (r, node.cancels.cancelled)
        assert node.order.ledger.task(second).cancelled == {1}
        assert "F(room4 & drop_off)" not in [b.formula for b in getattr(node.planner.state, "automata", [])]
    assert not [e for e in team.events("cancel_applied") if e["details"].get("task_id") == second]  # nothing to drop
    doc = task_status.status(team.mon.robots, team.mon.allocations, team.mon.tasks, second)
    task_status.check(doc)
    row = doc["tasks"][0]
    assert row["subtasks"][1]["state"] == "cancelled" and row["state"] != "unassignable", row
    assert 1 not in [j for js in row["holders"].values() for j in js]


@pytest.mark.parametrize("delay", [0.0, 0.4, 0.8, 1.2])
def test_a_partial_cancel_racing_the_allocation_leaves_nobody_holding_the_sub_task(delay):
    """Sub-task 1 of the paper's task cancelled ``delay`` s after its injection: committed before the allocation
    (the task is priced without it, or an allocation priced before it is adopted and then withdrawn from) or after
    it (withdrawn from robot1): every robot ends with the same answer, and nobody holds sub-task 1."""
    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "race")
    team.bus.run(duration=delay)
    cid = team.inj.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 30)
    assert {a["kind"] for a in _acks(team, cid).values()} == {"task_cancelled"}, _acks(team, cid)
    assert team.run(lambda: _allocated(team, tid), 60)
    team.run(duration=3)
    for r in IDS:
        node = team.nodes[r]
        assert 1 not in node.assigned(tid) and node.internal_errors == 0, r
        assert node.cancels.cancelled_subtasks(tid, 3) == [1]
        assert "F(room3 & pull_lever)" not in [b.formula for b in node.planner.state.automata], r
    assert team.nodes["robot1"].assigned(tid) == [0] and team.nodes["robot2"].assigned(tid) == [2]
    assert len({team.nodes[r].order.ledger.fingerprint() for r in IDS}) == 1


def test_only_the_tasks_operator_or_a_supervisor_may_cancel_it_with_a_team_file():
    """The team file has operators injector and op2 and the supervisor boss: op2's cancel of injector's task is
    refused by the committed log on every robot (reason ``not permitted``, one line naming who may) and changes
    nothing; boss's cancel of the same sub-task is applied (robot1 drops it)."""
    from taskupdate_ros.security import generate_team

    team = _team(team_keys=generate_team(IDS, ["injector", "op2"], supervisors=["boss"]))
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    op2, boss = _injector(team, "op2"), _injector(team, "boss")
    cid = op2.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    acks = _acks(team, cid)
    assert {a["kind"] for a in acks.values()} == {"cancel_refused"}
    assert {a["details"]["reason"] for a in acks.values()} == {"not permitted"}
    assert all("op2 may not cancel paper: it was injected by injector" in a["message"] for a in acks.values())
    assert team.nodes["robot1"].assigned(tid) == [0, 1]
    cid = boss.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    acks = _acks(team, cid)
    assert {a["kind"] for a in acks.values()} == {"task_cancelled"} and acks["robot1"]["details"]["dropped"] == [1]
    assert team.nodes["robot1"].assigned(tid) == [0]
    assert {team.nodes[r].order.ledger.task(tid).cancelled == {1} for r in IDS} == {True}


def test_without_a_team_file_a_cancel_is_applied_on_receipt():
    """The insecure path (no team file: nothing to count a majority of): each robot applies the cancel as it
    receives it, once per cancel id: a partial cancel of a queued task too (allocated without the sub-task)."""
    team = _team(insecure=True)
    first, _ = team.inj.publish(list(SC.new_task.subtasks), "first")
    assert team.run(lambda: _allocated(team, first), 60)
    cid = team.inj.cancel(first, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    assert _acks(team, cid)["robot1"]["details"]["dropped"] == [1]
    assert team.nodes["robot1"].assigned(first) == [0]
    team.inj.publish(list(SC.new_task.subtasks), "again")
    team.inj.publish(["F(room5 & scan)", "F(room4 & drop_off)"], "queued")
    assert team.run(lambda: all("queued" in team.nodes[r].queued() for r in IDS), 30)
    cid = team.inj.cancel("queued", [0])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    assert {a["kind"] for a in _acks(team, cid).values()} == {"task_cancelled"}
    assert team.run(lambda: _allocated(team, "queued"), 90)
    assert {tuple(team.nodes[r].allocation_of("queued")["alpha"])[0] for r in IDS} == {None}
    assert all(0 not in team.nodes[r].assigned("queued") for r in IDS)


def test_a_cancel_that_overtakes_its_new_task_still_cancels_it():
    """The cancel and the new_task travel on two topics: a cancel sent right after the injection may reach the
    leader first.  The leader holds it until the task is in the log (or token_retry passed with no such task
    pending), so the task is cancelled, never allocated, instead of the cancel refused as unknown and the task run."""
    team = _team()
    cid = team.inj.cancel("early")  # on the wire before its task
    team.inj.publish(list(SC.new_task.subtasks), "early")
    assert team.run(lambda: len(_acks(team, cid)) == 3, 20)
    acks = _acks(team, cid)
    assert {a["kind"] for a in acks.values()} == {"task_cancelled"}, acks
    team.run(duration=5)
    assert not any(a["task_id"] == "early" for a in team.allocations())
    assert all(team.nodes[r].order.ledger.task("early").status == "cancelled" for r in IDS)
    # a cancel of a task nobody injected is still refused (once token_retry passed): one answer, unknown
    cid = team.inj.cancel("never")
    assert team.run(lambda: len(_acks(team, cid)) == 3, 20)
    assert {a["details"]["reason"] for a in _acks(team, cid).values()} == {"unknown"}


def test_a_cancel_of_a_sub_task_its_holder_has_just_finished_has_one_answer_on_every_robot():
    """robot1 completes sub-task 1 of the paper's task (F(room3 & pull_lever): only robot1 knows, from its own
    executed word); the operator cancels that sub-task right then.  The committed log decides the cancel, so every
    robot gives the same answer: all acknowledge it as cancelled (robot1 once refused it as finished while the
    others cancelled it)."""
    team = _team()
    tid, _ = team.inj.publish(list(SC.new_task.subtasks), "paper")
    assert team.run(lambda: _allocated(team, tid), 60)
    holder = team.nodes["robot1"]
    assert team.run(lambda: 1 in holder.cancels.completed.get(tid, set()), 60)
    assert not any(1 in team.nodes[r].cancels.completed.get(tid, set()) for r in ("robot2", "robot3"))
    cid = team.inj.cancel(tid, [1])
    assert team.run(lambda: len(_acks(team, cid)) == 3, 10)
    acks = _acks(team, cid)
    assert {a["kind"] for a in acks.values()} == {"task_cancelled"}, acks
    assert {tuple(a["details"]["subtasks"]) for a in acks.values()} == {(1,)}, acks
    assert all(team.nodes[r].internal_errors == 0 and 1 not in team.nodes[r].assigned(tid) for r in IDS)
    assert holder.assigned(tid) == [0]


def test_a_sub_task_cancelled_while_queued_is_not_reported_unassignable():
    """A queued task's sub-task 1 cancelled: its allocation assigns it to nobody, as it should, and no robot reports
    ``task_unassignable`` for it (nobody could not take it: it was cancelled)."""
    team, second, cid = _second_cancelled_while_queued()
    assert team.run(lambda: _allocated(team, second), 90)
    team.run(duration=1)
    assert team.nodes["robot1"].allocation_of(second)["alpha"][1] is None
    about = [e for e in team.events("task_unassignable")
             if e.get("task_id") == second or (e.get("details") or {}).get("task_id") == second]
    assert not about, about
