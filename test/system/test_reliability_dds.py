"""Robot failure over Cyclone DDS processes on loopback: SIGKILL at each failure point of issue 6.

Four robot processes (fixed-cost tables, so a "synthesis" takes a chosen time), one task of three sub-tasks
that every robot could do alone.  Each test kills a robot at one point and asserts the final allocation,
exactly one allocation message per task_id, and that no sub-task is lost (each ends with a live robot).
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

from helpers.reliability_procs import Fleet  # noqa: E402

from taskupdate_ros.nodes.robot import reallocation_id  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]
COSTS = {
    "robot1": {"": 1, "0": 3, "1": 4, "2": 6, "0,1": 6, "0,2": 8, "1,2": 9, "0,1,2": 12},
    "robot2": {"": 1, "0": 5, "1": 3, "2": 3, "0,1": 7, "0,2": 7, "1,2": 5, "0,1,2": 11},
    "robot3": {"": 1, "0": 4, "1": 5, "2": 2, "0,1": 8, "0,2": 5, "1,2": 6, "0,1,2": 10},
    "robot4": {"": 1, "0": 6, "1": 6, "2": 6, "0,1": 11, "0,2": 11, "1,2": 11, "0,1,2": 16},
}
TASK = ["F a", "F b", "F c"]
LIVENESS, RETRY = 1.5, 0.5


def fleet(tmp_path, delays=None, step=0.2, liveness=LIVENESS):
    f = Fleet(COSTS, delays, step=step, liveness=liveness, retry=RETRY, grace=1.0, log_dir=tmp_path)
    f.start_all()
    f.open_watch()
    assert f.wait_robots(timeout=40), f"robots not up: {sorted(f.mon.robots)}"
    f.spin(timeout=1.5)  # every robot has heard every other one
    return f


def publish(f, tid):
    f.inj.publish(TASK, task_id=tid)
    assert f.spin(lambda: len({e["sender"] for e in f.events("task_received", tid)}) == len(f.live()), 15)


def bound(f):
    """The configured bound on the extra time a failure costs: liveness timeout, one step, a few retries."""
    return LIVENESS + f.step + 3 * RETRY + 3.0  # + slack for a loaded 2-core machine


def test_sigkill_while_computing_tables(tmp_path):
    f = fleet(tmp_path, {"robot1": 0.3, "robot2": 0.3, "robot3": 6.0, "robot4": 0.3})
    try:
        publish(f, "c1")
        assert f.spin(lambda: f.state("robot3").get("status") == "replanning", 5)
        f.kill("robot3")  # in the middle of its 6 s table computation
        t0 = time.monotonic()
        assert f.spin(lambda: "c1" in f.mon.allocations, 0.6 + bound(f) + 5)
        took = time.monotonic() - t0
        a = f.mon.allocations["c1"]
        assert not a["assignments"].get("robot3")
        assert sorted(j for s in a["assignments"].values() for j in s) == [0, 1, 2]
        assert took < 0.6 + bound(f), took
        f.spin(timeout=2)
        f.check_invariants(["c1"])
    finally:
        f.stop_all()


def test_sigkill_while_holding_the_token(tmp_path):
    f = fleet(tmp_path, {"robot1": 0.2, "robot2": 5.0, "robot3": 0.2, "robot4": 0.2})
    try:
        publish(f, "h1")
        # robot2 gets the token before its tables are ready and holds it
        assert f.spin(lambda: f.state("robot2").get("token") == "h1", 15)
        f.kill("robot2")
        t0 = time.monotonic()
        assert f.spin(lambda: "h1" in f.mon.allocations, bound(f) + 5)
        assert time.monotonic() - t0 < bound(f)
        a = f.mon.allocations["h1"]
        assert not a["assignments"].get("robot2") and a["unassigned"] == []
        assert f.events("token_rerouted", "h1")
        f.spin(timeout=2)
        f.check_invariants(["h1"])
    finally:
        f.stop_all()


def _lose_disk(f, rid):
    """``rid``'s state_dir emptied (its share of the committed log, its boot and peers records gone): it starts
    again as a robot without its disk (a learner until it has caught up, docs/PROTOCOL.md "Learners")."""
    shutil.rmtree(f.state_root / rid, ignore_errors=True)


@pytest.mark.parametrize("disk", [True, False], ids=["with_disk", "without_disk"])
def test_sigkill_after_assignment_reallocates_then_restart_catches_up(tmp_path, disk):
    f = fleet(tmp_path, step=0.6)  # a prefix of k sub-tasks takes k+1 steps: time to die before finishing
    try:
        publish(f, "a1")
        assert f.spin(lambda: "a1" in f.mon.allocations, 20)
        a = f.mon.allocations["a1"]
        victim = max((r for r in a["assignments"] if a["assignments"][r]), key=lambda r: len(a["assignments"][r]))
        f.kill(victim)
        rid = reallocation_id("a1", victim)
        t0 = time.monotonic()
        assert f.spin(lambda: rid in f.mon.allocations, bound(f) + 10)
        assert time.monotonic() - t0 < bound(f) + 3
        ev = f.events("subtasks_reallocated", rid)
        assert ev and ev[0]["details"]["robot"] == victim
        ra = f.mon.allocations[rid]
        assert ra["origin"] == {"task_id": "a1", "robot": victim, "subtasks": a["assignments"][victim]}
        assert ra["unassigned"] == [] and not ra["assignments"].get(victim)
        f.check_invariants(["a1", rid])
        # the survivors that got the orphans execute them to completion
        takers = [r for r, s in ra["assignments"].items() if s]
        assert f.spin(lambda: f.mon.all_switched_and_complete(rid, takers), 30)
        # the lost robot restarts: it catches up with both allocations and does not allocate anything again
        if not disk:
            _lose_disk(f, victim)
        f.start(victim)
        assert f.spin(lambda: {"a1", rid} <= set(f.state(victim).get("allocated", []))
                      and f.state(victim).get("step", 99) < 50 and not f.state(victim).get("queued")
                      and f.state(victim).get("status") in ("executing", "cycling"), 30), json.dumps(f.state(victim))
        f.spin(timeout=3)
        assert f.events("robot_rejoined")
        f.check_invariants(["a1", rid])
        assert f.state(victim).get("assigned") == []  # its old sub-tasks stay with the survivors
    finally:
        f.stop_all()


@pytest.mark.parametrize("disk", [True, False], ids=["with_disk", "without_disk"])
def test_sigkill_assigned_robot_restarts_before_it_counts_as_lost(tmp_path, disk):
    """A robot with unfinished sub-tasks is killed and restarted at once: it never counts as lost.  With its disk
    (state_dir) it resumes its previous life's share (docs/PROTOCOL.md, "Resume"): the team's log commits its
    claim, nobody re-allocates it (no ``reallocation_id`` task), and it executes those sub-tasks to completion.
    Without it, its memory is gone, so its previous life's sub-tasks are re-allocated (the new life may take them
    again); the restarted robot catches up with the allocation; no second allocation of the task either way.  The
    liveness timeout is 6 s here: the new process must be heard before it runs out, and a Python process with
    cyclonedds and cryptography takes about 1 s to start on a quiet machine but over 1.5 s (the other tests'
    timeout) on a loaded one (a CI failure: robot_lost)."""
    f = fleet(tmp_path, step=0.6, liveness=6.0)
    try:
        publish(f, "p1")
        assert f.spin(lambda: "p1" in f.mon.allocations, 20)
        a = f.mon.allocations["p1"]
        victim = max((r for r in a["assignments"] if a["assignments"][r]), key=lambda r: len(a["assignments"][r]))
        assert f.spin(lambda: f.state(victim).get("task_id") == "p1"  # its heartbeat since the switch
                      and f.state(victim).get("assigned") == a["assignments"][victim], 20), f.state(victim)
        assert not f.state(victim).get("prefix_complete")  # mid-task
        old_boot = str(f.state(victim)["boot"])
        f.kill(victim)
        if not disk:
            _lose_disk(f, victim)
        f.start(victim)
        rid = reallocation_id("p1", victim)
        if disk:
            assert f.spin(lambda: (f.state(victim).get("resume") or {}).get("decided"), 30), f.state(victim)
            assert f.state(victim)["resume"] == {"boot": old_boot, "decided": True, "resumed": True, "tasks": ["p1"]}
            resumed = [e for e in f.events("share_resumed") if e["sender"] == victim]
            assert len(resumed) == 1 and resumed[0]["details"]["tasks"] == {"p1": a["assignments"][victim]}
            assert f.spin(lambda: f.mon.all_switched_and_complete("p1", [victim]), 30), f.state(victim)
            assert f.state(victim)["assigned"] == a["assignments"][victim]
            f.spin(timeout=3)  # time for a wrong re-allocation to show
            assert rid not in f.mon.allocations and not f.events("subtasks_reallocated")
            assert not [e for e in f.events("allocation_committed") if e.get("task_id") == rid]
        else:
            assert f.spin(lambda: rid in f.mon.allocations, 30)
        assert not f.events("robot_lost")  # back within the liveness timeout
        assert f.events("robot_restarted")
        assert f.spin(lambda: {"p1", rid} & set(f.mon.allocations) <= set(f.state(victim).get("allocated", []))
                      and f.state(victim).get("step", 99) < 80, 30), f.state(victim)
        f.spin(timeout=2)
        f.check_invariants(["p1"] + ([] if disk else [rid]))
        if not disk:
            assert f.mon.allocations[rid]["origin"]["subtasks"] == a["assignments"][victim]
    finally:
        f.stop_all()


def test_paper_robots_real_synthesis_assigned_robot_killed_its_subtasks_replanned(tmp_path):
    """The paper's three robots (`taskupdate robot`, real synthesis): robot1, assigned two sub-tasks, is killed
    before finishing them; the survivors synthesize tables for those sub-tasks from where they stand, one of
    them takes them and executes them until they are satisfied (checked by LTL semantics on its word)."""
    import yaml

    root = Path(__file__).resolve().parents[2]
    paper = root / "config" / "paper_example.yaml"
    subtasks = yaml.safe_load(paper.read_text())["new_task"]["subtasks"]
    f = Fleet({r: {} for r in ("robot1", "robot2", "robot3")}, step=0.5, liveness=LIVENESS, log_dir=tmp_path)
    f.argv = lambda rid: [sys.executable, "-m", "taskupdate_ros.cli.main", "robot", "--transport", "dds",
                          "--scenario", str(paper), "--robot-id", rid, "--step-period", "0.5", "--wait-at-step", "1",
                          "--liveness-timeout", str(LIVENESS), "--token-retry", str(RETRY)]
    try:
        f.start_all()
        f.open_watch()
        assert f.spin(lambda: all(f.state(r).get("step", 0) >= 1 for r in f.costs), 90), sorted(f.mon.robots)
        f.spin(timeout=2.5)  # past the robots' start-up grace
        f.inj.publish(subtasks, task_id="paper")
        assert f.spin(lambda: "paper" in f.mon.allocations, 60)
        a = f.mon.allocations["paper"]
        assert a["alpha"] == ["robot1", "robot1", "robot2"]
        f.kill("robot1")
        rid = reallocation_id("paper", "robot1")
        assert f.spin(lambda: rid in f.mon.allocations, 60)
        ra = f.mon.allocations[rid]
        assert ra["origin"] == {"task_id": "paper", "robot": "robot1", "subtasks": [0, 1]}
        assert ra["subtasks"] == subtasks[:2] and ra["unassigned"] == []
        f.check_invariants(["paper", rid])
        takers = [r for r, s in ra["assignments"].items() if s]
        assert f.spin(lambda: f.mon.all_switched_and_complete(rid, takers), 90), {r: f.state(r) for r in takers}
    finally:
        f.stop_all()


def test_the_followers_answers_reach_the_leader_alone_and_the_team_still_allocates(tmp_path):
    """Four robot processes: once the log has a leader, its followers' answers go to the leader's inbox topic
    (<namespace>/<leader>/raft), not to the team topic every robot reads (issue 23, item 3: at n = 100 each robot
    took and dropped 99 answers a round); the leader's appends stay on the team topic; a task still allocates."""
    f = fleet(tmp_path)
    try:
        team, inbox = [], []
        f.t.subscribe("/taskupdate/raft", team.append)
        for r in COSTS:
            f.t.subscribe(f"/taskupdate/{r}/raft", lambda d, r=r: inbox.append((r, d)))
        assert f.spin(lambda: any(f.state(r).get("consensus", {}).get("role") == "leader" for r in COSTS), 20)
        f.spin(timeout=2.0)  # every inbox matched (discovery)
        team.clear()
        inbox.clear()
        f.spin(timeout=3.0)  # about ten raft rounds at the 0.2 s step
        lead = next(r for r in COSTS if f.state(r).get("consensus", {}).get("role") == "leader")
        single = [m for m in map(json.loads, team) if len({d["dst"] for d in m["msgs"]}) == 1]
        assert not [m for m in single if m["sender"] != lead], "a follower's answer went to every robot"
        answers = [json.loads(d) for r, d in inbox]
        assert answers and {r for r, _ in inbox} == {lead}
        assert {m["sender"] for m in answers} == set(COSTS) - {lead}
        assert all(d["dst"] == lead and d["kind"] == "append_resp" for m in answers for d in m["msgs"])
        publish(f, "i1")
        assert f.spin(lambda: "i1" in f.mon.allocations, 20)
        f.check_invariants(["i1"])
    finally:
        f.stop_all()
