"""The robot-node protocol on the deterministic local bus, with fixed tables (no synthesis)."""

import json
import random

import pytest
from helpers.local_team import LocalTeam  # noqa: E402

from taskupdate_ros.allocation import optimal_allocate, token_allocate
from taskupdate_ros.allocation.random_tables import random_team
from taskupdate_ros.nodes.planner import TablePlanner
from taskupdate_ros.nodes.robot import TaskState
from taskupdate_ros.tables import subset_key
from taskupdate_ros.transport.local import LocalBus, LocalTransport

NS = "/taskupdate"
PAPER_LIKE = {
    "robot1": {"": 3, "0": 5, "1": 6, "0,1": 7},
    "robot2": {"": 2, "2": 4, "1": 9, "1,2": 12},
    "robot3": {"": 4},
}
TASK = ["F a", "F b", "F c"]


def setup(costs=PAPER_LIKE, mode="token", bus=None, **kw):
    t = LocalTeam(costs, bus=bus, mode=mode, **kw)
    return t.bus, t.nodes, t.mon, t.inj


def allocations(bus):
    return [json.loads(d) for d in bus.messages("/allocation")]


def test_paper_like_allocation_and_switch():
    bus, nodes, mon, inj = setup()
    tid, _ = inj.publish(TASK, task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    a = mon.allocations["t1"]
    assert a["alpha"] == ["robot1", "robot1", "robot2"]
    assert a["assignments"] == {"robot1": [0, 1], "robot2": [2], "robot3": []}
    assert a["costs"] == {"robot1": 7.0, "robot2": 4.0, "robot3": 4.0} and a["total_cost"] == 15.0
    assert a["algorithm"] == "token" and a["mode"] == "token" and a["subtasks"] == TASK
    assert a["order"] == ["robot1", "robot2", "robot3"] and a["sender"] == "robot3"
    assert a["time_from_injection"] >= 0
    assert len(allocations(bus)) == 1
    # the token travelled robot1 -> robot2 -> robot3
    assert [json.loads(d)["to"] for d in bus.messages("/token")] == ["robot2", "robot3"]
    assert bus.run(until=lambda: mon.all_switched_and_complete("t1"), duration=10)
    assert nodes["robot1"].planner.assigned == [0, 1]
    assert mon.robots["robot1"]["satisfied"] == [0, 1] and mon.robots["robot1"]["status"] == "cycling"
    kinds = {e["kind"] for e in mon.all_events}
    assert {"task_received", "tables_ready", "token_started", "token_passed", "allocation_published",
            "behaviour_switched", "prefix_complete"} <= kinds
    assert "t1" in inj.acks and inj.acks["t1"] == {"robot1", "robot2", "robot3"}
    text = mon.render()
    assert "robot1" in text and "total cost 15.000" in text
    seq = next(n for n in nodes.values() if n.order.leader)  # who the heartbeats say leads the log
    assert mon.sequencer() == tuple(seq.order.leader_term)
    assert f"team log: leader {seq.robot_id} (term {seq.order.leader_term[0]})" in text


def test_hold_position_while_replanning():
    bus, nodes, mon, inj = setup(bus=LocalBus(worker_delay=2.0))  # synthesis takes 2 simulated seconds
    before = nodes["robot1"].planner.index
    inj.publish(TASK, task_id="t1")
    bus.run(duration=0.5)
    seen = len(bus.messages("/robot_state"))
    bus.run(duration=1.0)  # (more than the quiet beat: an unchanged heartbeat goes out every 0.75 s)
    states = [json.loads(d) for d in bus.messages("/robot_state")[seen:]]
    assert {s["robot"] for s in states} == set(nodes)  # heartbeats go on while computing
    assert {s["status"] for s in states} == {"replanning"}
    assert nodes["robot1"].planner.index == before  # holding position
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)


@pytest.mark.parametrize("seed", range(8))
def test_random_tables_token_and_optimal_modes(seed):
    rng = random.Random(seed)
    tabs = random_team(rng, 5, 4)
    costs = {t.robot: {subset_key(s): c for s, c in t.costs.items()} for t in tabs}
    for mode in ("token", "token+optimal"):
        bus, nodes, mon, inj = setup(costs, mode)
        inj.publish(["F a", "F b", "F c", "F d"], task_id="t")
        assert bus.run(until=lambda mon=mon: "t" in mon.allocations, duration=20)
        a = mon.allocations["t"]
        ref = token_allocate(sorted(tabs, key=lambda t: t.robot))
        if mode == "token":
            assert a["alpha"] == ref.alpha and a["algorithm"] == "token"
        else:
            opt = optimal_allocate(sorted(tabs, key=lambda t: t.robot))
            assert a["token_result"]["alpha"] == ref.alpha
            assert a["optimal_result"]["total_cost"] == pytest.approx(opt.total_cost)
            assert a["total_cost"] == pytest.approx(min(ref.total_cost, opt.total_cost)) or a["unassigned"]
        assert len(allocations(bus)) == 1


def test_queue_second_task_while_first_runs():
    bus, nodes, mon, inj = setup(bus=LocalBus(worker_delay=0.5))
    inj.publish(TASK, task_id="t1")
    bus.run(duration=0.05)
    inj.publish(["F a"], task_id="t2")
    assert bus.run(until=lambda: {"t1", "t2"} <= set(mon.allocations), duration=20)
    assert mon.allocations["t2"]["alpha"] == ["robot1"]
    assert [json.loads(d)["task_id"] for d in bus.messages("/allocation")] == ["t1", "t2"]
    assert any(e["kind"] == "task_received" and e["details"].get("queued") for e in mon.all_events)
    assert all(n.current_task is None and not n.queued() for n in nodes.values())


def test_invalid_messages_dropped_with_event():
    bus, nodes, mon, inj = setup()
    t = LocalTransport("evil", bus)
    bad = ["", "{", "[1,2]", '{"type":"token"}', json.dumps({"schema_version": 2, "type": "new_task",
           "sender": "x", "stamp": 1, "task_id": "t", "subtasks": []}), "x" * 2_000_000, "NaN",
           json.dumps({"schema_version": 2, "type": "token", "sender": "x", "stamp": 1, "task_id": "t",
                       "to": "robot1", "hop": 1, "token": {"task_id": "t", "m": 1, "order": ["robot9"],
                                                           "alpha": ["robot1"], "visited": [], "tables": {}}})]
    for topic in ("new_task", "token", "allocation", "robot_state"):
        for b in bad:
            t.publish(f"{NS}/{topic}", b)
    bus.run(duration=2.0)
    invalid = [e for e in mon.all_events if e["kind"] == "invalid_message"]
    assert len(invalid) >= 3 * 4 * 3 - 5  # each robot reports; the rate limit may fold a few
    assert any("violates its schema" in e["message"] for e in invalid)
    assert any("over the" in e["message"] for e in invalid)
    assert any("token message violates its schema" in e["message"] for e in invalid)  # v1 token: tables inline
    # and the team still works
    inj.publish(TASK, task_id="ok")
    assert bus.run(until=lambda: "ok" in mon.allocations, duration=10)
    assert mon.allocations["ok"]["alpha"] == ["robot1", "robot1", "robot2"]


def test_duplicated_and_reordered_tokens_give_one_allocation():
    bus, nodes, mon, inj = setup()
    bus.fault = lambda topic, data, s, r: [0.0, 0.3, 0.01] if topic.endswith("/token") else None
    inj.publish(TASK, task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    bus.run(duration=3)
    assert len(allocations(bus)) == 1
    assert mon.allocations["t1"]["alpha"] == ["robot1", "robot1", "robot2"]


def test_rejected_task_and_synthesis_failure():
    bus, nodes, mon, inj = setup()
    nodes["robot2"].planner.fail = True
    inj.publish(["F (a"], task_id="bad")
    bus.run(duration=1.0)
    assert {e["sender"] for e in mon.all_events if e["kind"] == "task_rejected"} == set(nodes)
    inj.publish(TASK, task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    a = mon.allocations["t1"]
    assert a["alpha"] == ["robot1", "robot1", None] and a["unassigned"] == [2]
    assert any(e["kind"] == "synthesis_failed" for e in mon.all_events)


def test_token_before_new_task_and_late_allocation_replay():
    team = LocalTeam({**PAPER_LIKE, "robot0": {"": 1, "0": 1}}, started=("robot1", "robot2", "robot3"))
    bus, mon, inj = team.bus, team.mon, team.inj
    # robot3 hears the new task late: the token for it arrives first and waits
    bus.fault = lambda topic, data, s, r: [2.0] if topic.endswith("/new_task") and r == "robot3" else None
    inj.publish(TASK, task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    assert mon.allocations["t1"]["alpha"] == ["robot1", "robot1", "robot2"]
    bus.fault = None
    # a late joiner (in the team file from the start) learns t1 and its allocation from the team's log and does
    # not start a second allocation; what was decided before it joined is not its to do
    late = team.start("robot0")
    bus.run(duration=3)
    assert late.task_state("t1") == TaskState.DONE and len(allocations(bus)) == 1
    assert late.allocation_of("t1") == team.nodes["robot1"].allocation_of("t1") and late.assigned("t1") == []


@pytest.mark.parametrize("victim, alpha", [("robot2", ["robot1", "robot1", None]),
                                           ("robot3", ["robot1", "robot1", "robot2"])])
def test_token_rerouted_when_its_addressee_dies(victim, alpha):
    bus, nodes, mon, inj = setup()

    def fault(topic, data, sender, receiver):
        if topic.endswith("/token") and json.loads(data)["to"] == victim and not nodes[victim].t.is_shutdown:
            nodes[victim].t.shutdown()  # killed just as the token is on its way
        return None

    bus.fault = fault
    inj.publish(TASK, task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=30)
    bus.run(duration=5)
    a = mon.allocations["t1"]
    assert a["alpha"] == alpha and victim not in a["assignments"]
    assert len(allocations(bus)) == 1
    assert any(e["kind"] == "token_rerouted" and e["details"]["lost"] == victim for e in mon.all_events)


def test_lost_token_message_is_sent_again():
    bus, nodes, mon, inj = setup(token_retry=1.0)
    dropped = []

    def fault(topic, data, sender, receiver):
        if topic.endswith("/token") and receiver == "robot2" and not dropped:
            dropped.append(data)
            return []  # the first hand-over to robot2 is lost
        return None

    bus.fault = fault
    inj.publish(TASK, task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=10)
    assert dropped and mon.allocations["t1"]["alpha"] == ["robot1", "robot1", "robot2"]
    bus.run(duration=5)
    assert len(allocations(bus)) == 1
    hops = [(json.loads(d)["to"], json.loads(d)["hop"]) for d in bus.messages("/token")]
    assert hops == [("robot2", 1), ("robot2", 1), ("robot3", 2)]  # one re-send, no re-sends after progress


def test_bug_in_a_handler_is_an_error_event_not_invalid_message(caplog):
    """An internal error while handling a valid message is reported as ``error`` (traceback in the log,
    counted), never as ``invalid_message``; the node keeps running and the team still allocates."""

    class Buggy(TablePlanner):
        def check_task(self, subtasks):
            if subtasks == ["F boom"]:
                raise KeyError("planner bug")
            super().check_task(subtasks)

    team = LocalTeam(PAPER_LIKE, planner=lambda r: (Buggy if r == "robot2" else TablePlanner)(r, PAPER_LIKE[r]))
    team.inj.publish(["F boom"], task_id="boom")
    team.run(duration=1.0)
    errors = [e for e in team.events("error") if e["sender"] == "robot2"]
    assert len(errors) == 1 and "KeyError" in errors[0]["message"] and errors[0]["level"] == "error"
    assert errors[0]["details"]["count"] == 1 and team.nodes["robot2"].internal_errors == 1
    assert not [e for e in team.events("invalid_message") if e["sender"] == "robot2"]
    assert any(r.exc_info and r.exc_info[0] is KeyError for r in caplog.records)  # the traceback is logged
    team.inj.publish(TASK, task_id="t1")
    assert team.run(until=lambda: "t1" in team.mon.allocations, duration=10)
