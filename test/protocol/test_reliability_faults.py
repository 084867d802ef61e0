"""Reliability on the deterministic local bus: robots that die, token messages that go wrong, several tasks,
bad input.  Every test checks the two invariants of docs/RELIABILITY.md:

* exactly one allocation per task_id (copies republished for late joiners are byte-identical);
* no sub-task lost: every sub-task ends owned by exactly one live robot, or is reported unassignable.
"""

from __future__ import annotations

import json
import random
import re
from pathlib import Path

import pytest
from helpers.local_team import LocalTeam, SlowTransport  # noqa: E402

from taskupdate_ros.allocation import token_allocate
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.robot import RobotNode, TaskState, reallocation_id
from taskupdate_ros.tables import RobotTables, parse_subset_key
from taskupdate_ros.transport.local import LocalBus, LocalTransport

NS = "/taskupdate"
ROOT = Path(__file__).resolve().parents[2]
# every robot can do every sub-task alone (so survivors can always take over), with different costs
EVERYONE = {
    "robot1": {"": 1, "0": 3, "1": 4, "2": 6, "0,1": 6, "0,2": 8, "1,2": 9, "0,1,2": 12},
    "robot2": {"": 1, "0": 5, "1": 3, "2": 3, "0,1": 7, "0,2": 7, "1,2": 5, "0,1,2": 11},
    "robot3": {"": 1, "0": 4, "1": 5, "2": 2, "0,1": 8, "0,2": 5, "1,2": 6, "0,1,2": 10},
    "robot4": {"": 1, "0": 6, "1": 6, "2": 6, "0,1": 11, "0,2": 11, "1,2": 11, "0,1,2": 16},
}
TASK = ["F a", "F b", "F c"]
KW = {"liveness_timeout": 1.0, "token_retry": 0.5, "startup_grace": 0.2}


class Team(LocalTeam):
    """A local team whose robots' syntheses take ``delays[robot]`` simulated seconds (default 0.05)."""

    def __init__(self, costs=EVERYONE, delays=None, step=0.2, **kw):
        self.delays = delays or {}
        super().__init__(costs, step=step, **{**KW, **kw})

    def transport(self, rid):
        return SlowTransport(rid, self.bus, self.delays.get(rid, 0.05))

    def owners(self, task_id):
        """Final owner of every sub-task of ``task_id``: the allocation, then the re-allocations of it
        (each must take a sub-task from the robot that held it: ``check``)."""
        return self.mon.final_owners(task_id, check=True)


def assert_invariants(team: Team, task_ids):
    texts = team.allocation_texts()
    for tid in task_ids:
        assert len(texts.get(tid, ())) == 1, f"{tid}: {len(texts.get(tid, ()))} distinct allocations"
        owner = team.owners(tid)
        unassigned = [j for j, r in owner.items() if r is None]
        assert not unassigned, f"{tid}: sub-tasks {unassigned} lost"
        if not team.mon.allocations[tid].get("origin"):  # (re-allocations are checked through their origin)
            assert all(r not in team.dead for r in owner.values()), f"{tid}: owned by a dead robot: {owner}"
    # the robots agree on every allocation they know
    for rid in team.live():
        n = team.nodes[rid]
        for tid in task_ids:
            assert n.allocation_of(tid) == team.mon.allocations[tid]


def reference(costs, m=3, robots=None):
    tabs = []
    for rid in sorted(robots or costs):
        cs = {parse_subset_key(k): float(v) for k, v in costs[rid].items()}
        zeta = [1 if frozenset([j]) in cs else 0 for j in range(m)]
        tabs.append(RobotTables(rid, m, zeta, cs))
    return token_allocate(tabs)


# ---------------------------------------------------------------------------------------------------- faults
@pytest.mark.parametrize("seed", range(6))
def test_lost_duplicated_delayed_reordered_tokens(seed):
    rng = random.Random(seed)
    team = Team()

    def fault(topic, data, sender, receiver):
        if not topic.endswith("/token"):
            return None
        r = rng.random()
        if r < 0.3:
            return []  # lost
        if r < 0.5:
            return [0.001, rng.uniform(0.0, 1.5)]  # duplicated, the copy late
        if r < 0.7:
            return [rng.uniform(0.2, 2.0)]  # delayed: overtaken by later messages
        return None

    team.bus.fault = fault
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    team.bus.run(duration=5)
    assert_invariants(team, ["t1"])
    assert team.mon.allocations["t1"]["alpha"] == reference(EVERYONE).alpha  # same result as with no fault
    assert all(n.current_task is None for n in team.nodes.values())


def test_every_token_lost_once_is_retransmitted():
    team = Team()
    seen: set[str] = set()

    def fault(topic, data, sender, receiver):
        if topic.endswith("/token"):
            key = json.loads(data)["hop"]
            if (key, receiver) not in seen:
                seen.add((key, receiver))
                return []
        return None

    team.bus.fault = fault
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    assert_invariants(team, ["t1"])
    assert team.mon.allocations["t1"]["alpha"] == reference(EVERYONE).alpha


# ---------------------------------------------------------------------------------------------------- robot failure
def test_robot_dies_while_computing_its_tables():
    team = Team(delays={"robot3": 3.0})
    team.inj.publish(TASK, task_id="t1")
    t0 = team.bus.time
    team.bus.run(duration=0.3)
    assert team.nodes["robot3"].task_state("t1") == TaskState.COMPUTING
    team.kill("robot3")
    assert team.run(lambda: "t1" in team.mon.allocations, duration=team.nodes["robot1"].config.stall_timeout + 5)
    a = team.mon.allocations["t1"]
    assert "robot3" not in a["order"] and a["alpha"] == reference(EVERYONE, robots=team.live()).alpha
    assert team.bus.time - t0 < 1.0 + 0.5 + 0.5  # liveness timeout + one step + token hops
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])


def test_robot_dies_holding_the_token():
    # robot2 computes longest: the token reaches it first and waits there for its tables
    team = Team(delays={"robot2": 2.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot2"].holds_token("t1"), duration=5)
    team.kill("robot2")
    t0 = team.bus.time
    assert team.run(lambda: "t1" in team.mon.allocations, duration=10)
    assert team.bus.time - t0 <= team.nodes["robot1"].config.liveness_timeout + 2 * team.step + 0.5
    assert team.events("token_rerouted")
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])
    assert team.mon.allocations["t1"]["alpha"] == reference(EVERYONE, robots=["robot1", "robot3", "robot4"]).alpha


def test_holder_and_its_sender_die_coordinator_recovers():
    # robot3 holds the token (slow tables); robot2, which sent it, dies as well: nobody answers for the token.
    # 2 of the team's 4 robots are left: no majority, so nothing is decided (and they say so) until robot2 is
    # back; then the coordinator recovers the token and the allocation commits
    team = Team(delays={"robot3": 2.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot3"].holds_token("t1"), duration=5)
    team.kill("robot3")
    team.kill("robot2")
    team.bus.run(duration=8)
    assert "t1" not in team.mon.allocations and not team.nodes["robot1"].allocation_of("t1")
    assert any(re.search(r"no quorum: [12] of 4 robots reachable", e["message"]) for e in team.events("no_quorum"))
    team.start("robot2")
    assert team.run(lambda: "t1" in team.mon.allocations, duration=15)
    assert team.events("token_recovered")
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])


def test_holder_and_its_sender_restart_before_they_count_as_lost():
    """robot3 holds the token (slow tables) and robot2 sent it; both are killed and back within 0.3 s, so
    neither is ever counted lost and neither remembers the hand-over: the coordinator recovers from the last
    hand-over it saw, its sender having restarted since (the DDS soak stalled here for good)."""
    team = Team(delays={"robot3": 2.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot3"].holds_token("t1"), duration=5)
    team.kill("robot3")
    team.kill("robot2")
    team.bus.run(duration=0.3)
    team.start("robot2")
    team.start("robot3")
    assert team.run(lambda: "t1" in team.mon.allocations, duration=20)
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])


def test_restarted_coordinator_restarting_a_token_revives_the_stuck_one():
    """The holder, its sender and the coordinator all restart while the token waits at the holder: the new
    coordinator knows nothing and starts a fresh chain, which the robots that had their turn drop as stale;
    they answer with the latest hand-over they saw, the old chain goes on, one allocation."""
    team = Team(delays={"robot4": 2.0})
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.nodes["robot4"].holds_token("t1"), duration=5)
    for r in ("robot4", "robot3", "robot1"):  # robot2 keeps its memory of its turn
        team.kill(r)
    team.bus.run(duration=0.3)
    for r in ("robot1", "robot3", "robot4"):
        team.start(r)
    assert team.run(lambda: "t1" in team.mon.allocations, duration=30)
    team.bus.run(duration=3)
    assert_invariants(team, ["t1"])


def test_assigned_robot_dies_its_subtasks_are_reallocated():
    team = Team(step=0.5)  # prefixes take a few steps: time to die before finishing
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    a = team.mon.allocations["t1"]
    victim = next(r for r, subs in sorted(a["assignments"].items()) if subs)
    team.kill(victim)
    rid = reallocation_id("t1", victim)
    assert team.run(lambda: rid in team.mon.allocations, duration=10)
    ev = [e for e in team.events("subtasks_reallocated") if e["task_id"] == rid]
    assert ev and ev[0]["details"]["robot"] == victim
    assert team.mon.allocations[rid]["origin"] == {"task_id": "t1", "robot": victim,
                                                   "subtasks": a["assignments"][victim]}
    team.bus.run(duration=5)
    assert_invariants(team, ["t1", rid])
    # the survivors that took the orphans execute them
    for r, subs in team.mon.allocations[rid]["assignments"].items():
        if subs:
            assert team.nodes[r].current_task_of_behaviour == rid


def test_finished_subtasks_are_not_reallocated():
    team = Team(step=0.2)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.mon.all_switched_and_complete("t1"), duration=20)
    a = team.mon.allocations["t1"]
    victim = next(r for r, subs in sorted(a["assignments"].items()) if subs)
    team.kill(victim)
    team.bus.run(duration=5)
    assert not team.events("subtasks_reallocated")
    assert len(team.allocation_texts()) == 1


def test_restarted_robot_catches_up_without_second_allocation():
    team = Team(step=0.5)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    a = team.mon.allocations["t1"]
    final = next(r for r in sorted(a["assignments"]) if a["assignments"][r])
    team.kill(final)  # dies before finishing its sub-tasks (and takes its memory with it)
    team.bus.run(duration=0.3)
    node = team.start(final)  # back before anyone counted it lost
    rid = reallocation_id("t1", final)
    # its previous life's unfinished sub-tasks are re-allocated among the live robots, itself included
    assert team.run(lambda: rid in team.mon.allocations, duration=10)
    assert team.events("robot_restarted")
    team.bus.run(duration=3)
    assert node.allocation_of("t1") == a and node.assigned("t1") == []
    assert node.book.get("t1").inherited is True  # from its own share of the log: its previous life's
    assert team.mon.allocations[rid]["origin"]["subtasks"] == a["assignments"][final]
    assert_invariants(team, ["t1", rid])


def test_allocation_publisher_restarts_token_sender_is_answered():
    """The last holder dies right after publishing, restarts, and the coordinator republishes its allocation."""
    team = Team(step=0.2)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: team.mon.all_switched_and_complete("t1"), duration=20)
    a = team.mon.allocations["t1"]
    team.kill(a["sender"])
    team.bus.run(duration=0.3)
    node = team.start(a["sender"])
    assert team.run(lambda: node.allocation_of("t1") == a, duration=10)
    team.bus.run(duration=3)
    assert not team.events("subtasks_reallocated")  # its sub-tasks (if any) were finished before it died
    assert_invariants(team, ["t1"])


def test_newcomer_missing_an_old_allocation_is_answered():
    """A robot of the team file starts late, when no allocation writer's history holds the old task's
    allocation any more: it learns the old task and its allocation from the committed log (decided before it
    took part: nothing of it is its to do), so it does not block the tasks behind it."""
    costs = dict(EVERYONE, robot5={"": 1, "0": 9, "1": 9, "2": 9, "0,1": 18, "0,2": 18, "1,2": 18, "0,1,2": 27})
    team = Team(costs, started=tuple(r for r in costs if r != "robot5"))
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    team.bus.run(duration=1)
    team.bus._retained.pop(f"{NS}/allocation", None)  # every allocation writer's history has moved on
    node = team.start("robot5")
    team.inj.publish(["F p"], task_id="t2")
    assert team.run(lambda: "t2" in team.mon.allocations, duration=15)
    assert team.run(lambda: node.allocation_of("t1") is not None, duration=node.config.token_retry + 1)
    assert node.allocation_of("t1") == team.mon.allocations["t1"]
    team.bus.run(duration=2)
    assert node.current_task is None and not node.queued()
    assert_invariants(team, ["t1", "t2"])


def test_lost_robot_comes_back_after_reallocation_drops_its_old_subtasks():
    team = Team(step=0.5)
    team.inj.publish(TASK, task_id="t1")
    assert team.run(lambda: "t1" in team.mon.allocations)
    a = team.mon.allocations["t1"]
    victim = next(r for r, subs in sorted(a["assignments"].items()) if subs)
    team.kill(victim)
    rid = reallocation_id("t1", victim)
    assert team.run(lambda: rid in team.mon.allocations, duration=10)
    node = team.start(victim)
    team.bus.run(duration=4)
    assert node.allocation_of("t1") == a and node.allocation_of(rid) == team.mon.allocations[rid]
    assert node.assigned("t1") == []  # the old sub-tasks went to the survivors
    assert_invariants(team, ["t1", rid])


# ---------------------------------------------------------------------------------------------------- several tasks
def test_tasks_at_once_in_different_orders_are_all_allocated_once():
    team = Team()
    inj2 = Injector(LocalTransport("inject2", team.bus), NS, security=team.security("injector"))
    # robots hear the two injectors in different orders
    team.bus.fault = (lambda topic, data, s, r: [0.3] if topic.endswith("/new_task")
                      and (s == "inject") == (r in ("robot2", "robot4")) else None)
    team.inj.publish(TASK, task_id="ta")
    inj2.publish(["F x", "F y"], task_id="tb")
    for k in range(4):
        team.inj.publish(["F p"], task_id=f"tc{k}")
    ids = ["ta", "tb"] + [f"tc{k}" for k in range(4)]
    assert team.run(lambda: set(ids) <= set(team.mon.allocations), duration=60)
    team.bus.run(duration=2)
    texts = team.allocation_texts()
    assert all(len(texts[t]) == 1 for t in ids)
    assert all(n.current_task is None and not n.queued() for n in team.nodes.values())


def test_back_to_back_tasks_allocated_in_injection_order():
    team = Team()
    ids = [f"k{i}" for i in range(6)]
    for tid in ids:
        team.inj.publish(TASK, task_id=tid)
    assert team.run(lambda: set(ids) <= set(team.mon.allocations), duration=60)
    order = []
    for d in team.bus.messages("/allocation"):
        t = json.loads(d)["task_id"]
        if t not in order:
            order.append(t)
    assert order == ids
    assert any(e["details"].get("queued") for e in team.events("task_received"))
    assert_invariants(team, ids)


# ---------------------------------------------------------------------------------------------------- bad input
def test_unassignable_and_rejected_tasks_are_reported():
    costs = {"robot1": {"": 1, "0": 2}, "robot2": {"": 1, "0": 3}}
    team = Team(costs)
    team.inj.publish(["F a", "F nobody"], task_id="half")
    assert team.run(lambda: "half" in team.mon.allocations)
    assert team.mon.allocations["half"]["unassigned"] == [1]
    team.bus.run(duration=0.5)
    ev = team.events("task_unassignable")
    assert ev and ev[0]["details"]["unassigned"] == [1]
    team.inj.publish(["F (a"], task_id="bad")
    team.bus.run(duration=1)
    assert {e["sender"] for e in team.events("task_rejected")} == {"robot1", "robot2"}
    assert "bad" not in team.mon.allocations


def test_scenario_robots_reject_bad_ltl_and_report_unsatisfiable():
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

    scenario = load_scenario(ROOT / "config" / "paper_example.yaml")
    bus = LocalBus()
    nodes = [RobotNode(LocalTransport(r, bus), ScenarioPlanner(scenario, r), NS, 0.2, **KW) for r in scenario.robots]
    mon = Monitor(LocalTransport("watch", bus), NS)
    inj = Injector(LocalTransport("inject", bus), NS)
    bus.run(duration=1.0)
    inj.publish(["F (room1 &"], task_id="syntax")
    inj.publish(["F unicorn"], task_id="unknown")
    inj.publish(["F room1 & G !room1"], task_id="unsat")
    assert bus.run(until=lambda: "unsat" in mon.allocations, duration=60)
    bus.run(duration=0.5)
    rejected = {(e["task_id"], e["sender"]) for e in mon.all_events if e["kind"] == "task_rejected"}
    assert {t for t, _ in rejected} == {"syntax", "unknown"} and len(rejected) == 6
    assert any("unicorn" in e["message"] for e in mon.all_events if e["kind"] == "task_rejected")
    assert mon.allocations["unsat"]["unassigned"] == [0]
    assert any(e["kind"] == "task_unassignable" for e in mon.all_events)
    inj.publish(["F(room3 & scan)"], task_id="fine")
    assert bus.run(until=lambda: "fine" in mon.allocations, duration=60)
    assert mon.allocations["fine"]["unassigned"] == []
    assert all(n.current_task is None for n in nodes)


# ---------------------------------------------------------------------------------------------------- CLI, scenario
@pytest.mark.parametrize("argv, needle", [
    (["inject", "F (a"], "sub-task 0"),
    (["inject"], "at least one LTL sub-task"),
    (["inject", "F a", "--task-id", "bad id!"], "bad task id"),
    (["inject", "--file", "/nonexistent/task.yaml"], "cannot read"),
    (["robot", "--transport", "local"], "--scenario and --robot-id"),
    (["robot", "--transport", "local", "--scenario", "/nonexistent.yaml", "--robot-id", "r"], "nonexistent"),
])
def test_cli_bad_input_is_one_clear_line(argv, needle, capsys):
    from taskupdate_ros.cli.main import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("content, needle", [
    ("robots: [1, 2", "YAML"),
    ("name: x\nrobots: {}\n", ""),
    ("- just\n- a list\n", ""),
])
def test_bad_scenario_files_are_one_clear_error(tmp_path, content, needle, capsys):
    from taskupdate_ros.cli.main import main

    p = tmp_path / "bad.yaml"
    p.write_text(content)
    assert main(["robot", "--transport", "local", "--scenario", str(p), "--robot-id", "robot1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1 and needle in err, err
    assert main(["inject", "--file", str(p)]) == 2


def test_token_for_an_unknown_robot_is_reported_once():
    team = Team(insecure=True)  # (signed teams drop it earlier: auth_failed, test_security_node.py)
    evil = LocalTransport("evil", team.bus)
    tok = {"version": 2, "task_id": "x1", "m": 1, "order": ["ghost"], "alpha": [None], "visited": [], "digests": {}}
    evil.publish(f"{NS}/token", json.dumps({"schema_version": 2, "type": "token", "sender": "evil", "stamp": 1.0,
                                            "task_id": "x1", "to": "ghost", "hop": 1, "token": tok}))
    team.bus.run(duration=0.5)
    ev = [e for e in team.events("invalid_message") if "ghost" in e["message"]]
    assert len(ev) == 1 and ev[0]["sender"] == "robot1"
