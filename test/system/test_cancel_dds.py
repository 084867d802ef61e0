"""Cancelling over DDS with robot processes, as an operator runs it (issue 25): `taskupdate inject`, `cancel`,
`status --json` against three `taskupdate robot` processes of the paper's example on the test's own domain (a team
file: every cancel is decided by the team's committed log, nodes/team_log.py).  The race of a cancel with the
allocation, and the partial cancel of a queued task, are on the local bus (test/protocol/test_cancel_local.py)."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
import time

import pytest
from helpers.cli_errors import error_lines
from helpers.dds_domain import use_dds_domain
from helpers.paper_tasks import PAPER

from taskupdate_ros import resources
from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
from taskupdate_ros.model import load_scenario

pytest.importorskip("cyclonedds")
pytestmark = [pytest.mark.dds, pytest.mark.timeout(300)]
SC = load_scenario(PAPER)
IDS = SC.robot_ids


def cli(*args, env, timeout=90):
    return subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", *args, "--transport", "dds"], env=env,
                          capture_output=True, text=True, timeout=timeout)


def status(env, task_id=None):
    out = cli("status", *([task_id] if task_id else []), "--json", "--robots", "3", env=env)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert resources.first_violation("status.schema.json", doc) is None
    return {t["task_id"]: t for t in doc["tasks"]}


def wait_until(fn, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = fn()
        if got:
            return got
        time.sleep(0.5)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def env(monkeypatch):
    return use_dds_domain(monkeypatch)


def operator(t, max_events=500):
    """The operator's monitor and injector on transport ``t`` (signed with the session keystore's operator key)."""
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security import load_security

    sec = load_security(member="operator")
    return Monitor(t, security=sec, max_events=max_events), Injector(t, sender="operator", security=sec)


def spin_until(t, procs, fn, timeout, what):
    """Spin ``t`` until ``fn()``; every robot process must stay up meanwhile."""
    end = time.monotonic() + timeout
    while not fn():
        assert time.monotonic() < end and all(p.poll() is None for p in procs), what
        t.spin(timeout=0.1)


def test_cancel_sub_task_1_after_the_allocation_then_restart(env, tmp_path):
    """The paper's task allocated (alpha [robot1, robot1, robot2]); `cancel --subtask 1` (F(room3 & pull_lever)):
    robot1 drops it and re-plans (new cost printed), robots 2 and 3 unchanged; unknown or finished: exit 2;
    robot1 restarted: no robot takes sub-task 1 back (the survivors' re-allocation leaves it out).

    Steps of 3 s: robot1 would pull the lever three steps after its switch; the cancel comes before."""
    from taskupdate_ros.transport.dds import DdsTransport

    def robot(rid, log_dir, wait=None):  # each with its state_dir: its share of the committed log survives a restart
        return start_robots(str(PAPER), [rid], env, log_dir, 3.0, "token+optimal", wait_at_step=wait,
                            extra=["--state-dir", str(tmp_path / "state" / rid)])[0]

    procs = [robot(r, tmp_path, SC.new_task.after_steps) for r in IDS]
    t = DdsTransport("test_cancel", domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        mon, inj = operator(t)
        until = functools.partial(spin_until, t, procs)

        until(lambda: inj.sequencer and len(mon.robots) == 3
                   and all(st["status"] == "waiting" for st in mon.robots.values()), 90, "three waiting robots")
        inj.publish(list(SC.new_task.subtasks), task_id="paper")
        until(lambda: all("paper" in (mon.robots[r].get("allocated") or []) for r in IDS), 60, "the allocation")
        assert mon.allocations["paper"]["alpha"] == ["robot1", "robot1", "robot2"]
        before = {r: mon.robots[r]["plan"] for r in IDS}
        out = cli("cancel", "paper", "--subtask", "1", "--robots", "3", env=env)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = out.stdout.splitlines()
        assert lines[0] == "cancelled paper sub-task(s) [1]"
        r1 = next(ln for ln in lines if ln.strip().startswith("robot1"))
        assert "dropped sub-task(s) [1]: cost" in r1, out.stdout
        old, new = (float(x) for x in r1.split("cost ")[1].split(" (")[0].split(" -> "))
        assert new < old, r1
        for r in ("robot2", "robot3"):
            assert any(ln.strip().startswith(f"{r}: held none") for ln in lines), out.stdout
        t.spin(timeout=4.0)
        assert mon.robots["robot2"]["plan"] == before["robot2"] and mon.robots["robot3"]["plan"] == before["robot3"]
        assert mon.robots["robot1"]["plan"] != before["robot1"]
        # another operator (no supervisor) may not: the team's log refuses it, one line, exit 2, nothing changes
        out = cli("cancel", "paper", "--subtask", "2", "--robots", "3", "--as", "operator2", env=env)
        assert out.returncode == 2 and len(error_lines(out.stderr)) == 1, out.stdout + out.stderr
        assert "operator2 may not cancel paper: it was injected by operator" in out.stderr, out.stderr
        row = status(env, "paper")["paper"]
        assert [s["state"] for s in row["subtasks"]][1] == "cancelled"
        assert row["holders"] == {"robot1": [0], "robot2": [2]}
        # again: that sub-task is cancelled already -> one line, exit 2; an unknown task too
        out = cli("cancel", "paper", "--subtask", "1", "--robots", "3", env=env)
        assert out.returncode == 2 and len(error_lines(out.stderr)) == 1 and "cancelled" in out.stderr
        out = cli("cancel", "no-such-task", "--robots", "3", env=env)
        assert out.returncode == 2 and len(error_lines(out.stderr)) == 1 and "unknown" in out.stderr
        # robot1 restarts with its state_dir: it learns the cancel from its log (its own report says so), and its
        # unfinished sub-tasks go to the survivors, never the cancelled one
        procs[0].terminate()
        procs[0].wait(20)
        (tmp_path / "again").mkdir()
        boot = mon.robots["robot1"].get("boot")
        procs[0] = robot("robot1", tmp_path / "again")
        until(lambda: mon.robots["robot1"].get("boot") != boot and any(
            e.get("task_id") == "paper" and e.get("cancelled") == [1] for e in mon.robots["robot1"].get("tasks") or []),
            60, "robot1 back, reporting paper's sub-task 1 cancelled")
        t.spin(timeout=10.0)
        assert not any(1 in (e.get("mine") or []) for e in mon.robots["robot1"].get("tasks") or []
                       if e.get("task_id") == "paper")
        lever = "F(room3 & pull_lever)"
        for tid, alloc in mon.allocations.items():
            if tid != "paper":  # (a re-allocation of robot1's unfinished sub-tasks, if it had any)
                assert lever not in (alloc.get("subtasks") or []), (tid, alloc)
        assert [s["state"] for s in status(env)["paper"]["subtasks"]][1] == "cancelled"
    finally:
        t.shutdown()
        stop_processes(procs)


GRACE = 25.0  # --startup-grace of every robot: no token starts before this (the allocation cannot finish yet)


def test_cancel_of_a_queued_task_is_never_allocated(env, tmp_path):
    """The first task cannot be allocated yet: every robot runs with ``--startup-grace 25``, so none starts a
    token for 25 s after its quorum (the team's log admits tasks at once), and two more tasks wait queued behind
    the first.  `cancel` of the second is committed while it is queued: every robot drops it from its queue (exit 0,
    one line per robot); the `supervisor` cancels sub-task 0 of the third (the operator's).  Once the grace is over
    the first task is allocated, the third without its sub-task 0, and the second never is (no token, allocation or
    commit event for it on any robot; `status --json`: cancelled, never allocated)."""
    from taskupdate_ros.nodes import task_status
    from taskupdate_ros.transport.dds import DdsTransport

    procs = start_robots(str(PAPER), IDS, env, tmp_path, 0.2, "token", wait_at_step=SC.new_task.after_steps,
                         extra=["--startup-grace", str(GRACE)])
    t = DdsTransport("test_cancel_queued", domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        mon, inj = operator(t)
        until = functools.partial(spin_until, t, procs)

        def about(tid):
            return [e for e in mon.all_events if e.get("task_id") == tid
                    or (e.get("details") or {}).get("task_id") == tid]

        until(lambda: inj.sequencer and len(mon.robots) == 3, 60, "three robots and the log's leader")
        started = time.monotonic()
        inj.publish(list(SC.new_task.subtasks), task_id="first")
        inj.publish(["F(room5 & scan)"], task_id="later")
        inj.publish(["F(room4 & drop_off)", "F(room2 & scan)"], task_id="part")
        until(lambda: all({"later", "part"} <= set(mon.robots[r].get("queued") or []) for r in IDS), 30,
                   "the second and third tasks in every robot's queue")
        row = task_status.status(mon.robots, mon.allocations, mon.tasks, "later")["tasks"][0]
        assert row["state"] == "queued" and row["position"] == 1, row
        out = cli("cancel", "later", "--robots", "3", env=env)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = out.stdout.splitlines()
        assert lines[0] == "cancelled later", out.stdout
        assert sum("dropped the task from its queue" in ln for ln in lines) == 3, out.stdout
        # a supervisor withdraws sub-task 0 of the queued third task (an operator's): it is allocated without it
        out = cli("cancel", "part", "--subtask", "0", "--robots", "3", "--as", "supervisor", env=env)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = out.stdout.splitlines()
        assert lines[0] == "cancelled part sub-task(s) [0]", out.stdout
        assert sum("withdrew sub-task(s) [0] from the task it has queued" in ln for ln in lines) == 3, out.stdout
        # the precondition held through the cancels: nothing was allocated yet (the tasks were queued for real)
        assert time.monotonic() - started < GRACE, "the cancels came after the grace: the test proves nothing"
        kinds = {e["kind"] for e in mon.all_events}
        assert "token_started" not in kinds and "allocation_committed" not in kinds, sorted(kinds)
        until(lambda: "first" in mon.allocations and "part" in mon.allocations, GRACE + 90,
                   "the first and third tasks' allocations")
        assert mon.allocations["part"]["alpha"][0] is None and mon.allocations["part"]["alpha"][1] is not None
        t.spin(timeout=5.0)
        assert "later" not in mon.allocations
        bad = [e for e in about("later") if e["kind"] in ("token_started", "token_passed", "allocation_published",
                                                         "allocation_committed", "tables_ready")]
        assert not bad, bad[:3]
        assert all("later" not in (mon.robots[r].get("allocated") or []) for r in IDS)
        rows = status(env)
        assert rows["later"]["state"] == "cancelled" and rows["later"]["allocated_at"] is None, rows["later"]
        assert rows["later"]["holders"] == {} and rows["first"]["state"] != "cancelled", rows
        assert [x["state"] for x in rows["part"]["subtasks"]][0] == "cancelled", rows["part"]
        assert 0 not in [j for js in rows["part"]["holders"].values() for j in js], rows["part"]
        out = cli("cancel", "later", "--robots", "3", env=env)
        assert out.returncode == 2 and len(error_lines(out.stderr)) == 1 and "cancelled" in out.stderr
    finally:
        t.shutdown()
        stop_processes(procs)


def test_a_cancel_racing_the_allocation_has_one_outcome_on_every_robot(env, tmp_path):
    """The paper's task injected and cancelled whole 0 to 2.5 s later, six times, while the robots move on (no
    --wait-at-step): the committed log orders each cancel with the task's allocation, so every robot gives the same
    answer: all acknowledge it as queued or pricing and no allocation is ever committed (no robot adopts one), or all
    acknowledge it as allocated (the committed allocation withdrawn: nobody holds a sub-task of it)."""
    from taskupdate_ros.transport.dds import DdsTransport

    procs = start_robots(str(PAPER), IDS, env, tmp_path, 0.5, "token+optimal")
    t = DdsTransport("test_cancel_race", domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        mon, inj = operator(t, max_events=2000)
        spin_until(t, procs, lambda: inj.sequencer and len(mon.robots) == 3 and len(inj.robots) == 3, 60,
                   "three robots and a leader")
        outcomes = {}
        for k, delay in enumerate([0.0, 0.3, 0.6, 1.0, 1.5, 2.5]):
            tid = f"race{k}"
            inj.publish(list(SC.new_task.subtasks), task_id=tid)
            t.spin(timeout=delay)
            acks = inj.wait_for_cancel(inj.cancel(tid), 30)
            assert set(acks) == set(IDS), (tid, sorted(acks))
            assert {a["kind"] for a in acks.values()} == {"task_cancelled"}, (tid, acks)
            outcomes[tid] = {a["details"]["state"] for a in acks.values()}
        t.spin(timeout=5.0)
        for tid, states in outcomes.items():
            committed = tid in mon.allocations
            adopted = {r: tid in (mon.robots[r].get("allocated") or []) for r in IDS}
            if states <= {"queued", "pricing"}:
                assert not committed and not any(adopted.values()), (tid, states, adopted)
                assert not [e for e in mon.all_events if e["kind"] == "allocation_committed"
                            and (e.get("details") or {}).get("task_id") == tid], tid
            else:
                assert states == {"allocated"} and committed, (tid, states)
            for r in IDS:
                rep = [e for e in mon.robots[r].get("tasks") or [] if e.get("task_id") == tid]
                assert all(e["state"] == "cancelled" and not e.get("mine") for e in rep), (tid, r, rep)
        print("outcomes:", outcomes)
    finally:
        t.shutdown()
        stop_processes(procs)
