"""TeamLedger: the deterministic state machine of the team's decisions."""

from __future__ import annotations

import pytest

from taskupdate_ros.consensus import (
    AdmitTask,
    Allocate,
    Cancel,
    ConsensusError,
    DeclareLost,
    Entry,
    LedgerLimits,
    Noop,
    Reallocate,
    Resume,
    TeamLedger,
    command_from_dict,
)

TEAM = ("r1", "r2", "r3")


class Run:
    def __init__(self, limits=None):
        self.led = TeamLedger(TEAM, limits)

    def __call__(self, cmd):
        return self.led.apply(Entry(self.led.applied + 1, 1, cmd))


T1 = AdmitTask.of("t1", "op", ("F(a)", "F(b)", "F(c)"))


def alloc(task=T1, alpha=("r1", "r2", "r2")):
    return Allocate(task.task_id, task.digest, alpha, "r3", TEAM)


def test_admission_duplicates_and_other_content():
    run = Run()
    assert run(T1).status == "admitted"
    same = run(AdmitTask.of("t1", "someone-else", ("F(a)", "F(b)", "F(c)")))
    assert same.status == "duplicate" and "same content" in same.reason
    other = run(AdmitTask.of("t1", "op", ("F(z)",)))
    assert other.status == "refused" and "admitted before with other content" in other.reason
    forged = run(AdmitTask("t2", T1.digest, "op", ("F(q)",), "token"))
    assert forged.status == "refused" and "digest does not match" in forged.reason


def test_at_most_one_allocation_per_task_ever():
    run = Run()
    run(T1)
    assert run(alloc()).status == "allocated"
    second = run(alloc(alpha=("r3", "r3", "r3")))
    assert second.status == "noop" and "already has its committed allocation (entry 2)" in second.reason
    assert run.led.task("t1").alloc.alpha == ("r1", "r2", "r2")
    assert run(T1).status == "duplicate"  # and the same content again is the existing result
    assert run(alloc(AdmitTask.of("t9", "op", ("F(a)",)))).status == "refused"  # never admitted
    wrong = run(Allocate("t1", "f" * 64, ("r1",) * 3, "r3", TEAM))
    assert wrong.status == "refused"


def test_allocation_shape_and_members():
    run = Run()
    run(T1)
    assert "2 entries for 3 sub-tasks" in run(alloc(alpha=("r1", "r2"))).reason
    assert "not in the team" in run(alloc(alpha=("r1", "r9", None))).reason
    assert run(alloc(alpha=(None, None, None))).status == "allocated"


def test_reallocation_only_of_a_robot_the_log_declared_lost():
    run = Run()
    run(T1)
    early = run(DeclareLost("r2", "b1"))  # lost before the allocation: gives no right over it
    run(alloc())
    re = Reallocate("t1/re-r2", "t1", "r2", "b1", (1, 2))
    assert "not declared lost after t1 was allocated" in run(re).reason
    assert early.status == "lost"
    assert run(DeclareLost("r2", "b2")).status == "lost"
    assert run(DeclareLost("r2", "b2")).status == "noop"
    assert "not r2's to re-allocate" in run(Reallocate("x", "t1", "r2", "b2", (0,))).reason  # r1's sub-task
    ok = run(Reallocate("t1/re-r2", "t1", "r2", "b2", (1, 2)))
    assert ok.status == "admitted"
    new = run.led.task("t1/re-r2")
    assert new.admit.subtasks == ("F(b)", "F(c)") and new.origin.robot == "r2"
    assert "not r2's to re-allocate" in run(Reallocate("again", "t1", "r2", "b2", (2,))).reason  # moved already
    assert "no committed allocation" in run(Reallocate("y", "t9", "r2", "b2", (0,))).reason
    assert run(DeclareLost("r9", "b")).status == "refused"


def test_limits_cancel_and_retention():
    run = Run(LedgerLimits(per_operator=2, total=3, max_tasks=4))
    assert [run(AdmitTask.of(f"a{i}", "op1", ("F(a)",))).status for i in range(3)] == ["admitted"] * 2 + ["refused"]
    assert run(AdmitTask.of("b0", "op2", ("F(a)",))).status == "admitted"
    assert "queue is full" in run(AdmitTask.of("b1", "op2", ("F(a)",))).reason
    assert run(Cancel("a0", "op2")).status == "noop"  # not op2's
    assert run(Cancel("a0", "op1")).status == "cancelled"
    assert run(Cancel("a0", "op1")).status == "noop"
    assert run(AdmitTask.of("b1", "op2", ("F(a)",))).status == "admitted"
    a1 = AdmitTask.of("a1", "op1", ("F(a)",))
    assert run(Allocate("a1", a1.digest, ("r1",), "r3", TEAM)).status == "allocated"
    assert "ledger full" in run(AdmitTask.of("c", "op3", ("F(a)",))).reason
    assert run(Noop()).status == "noop"


def test_snapshot_round_trip_and_fingerprint():
    run = Run()
    for cmd in (T1, alloc(), DeclareLost("r2", "b"), Reallocate("t1/re", "t1", "r2", "b", (1,)), Cancel("t1/re", "op")):
        run(cmd)
    copy = TeamLedger.from_snapshot(run.led.snapshot(), TEAM)
    assert copy.snapshot() == run.led.snapshot() and copy.fingerprint() == run.led.fingerprint()
    nxt = Entry(run.led.applied + 1, 2, alloc())
    assert copy.apply(nxt) == run.led.apply(nxt) and copy.fingerprint() == run.led.fingerprint()
    other = Run()
    other(T1)
    other(alloc(alpha=("r3", "r3", "r3")))
    assert other.led.fingerprint() != TeamLedger.from_snapshot(Run().led.snapshot(), TEAM).fingerprint()


@pytest.mark.parametrize("data", [None, {"version": 2}, {"version": 1, "applied": -1},
                                  {"version": 1, "applied": 1, "fingerprint": "x", "tasks": [{"admit": 5}], "lost": []},
                                  {"version": 1, "applied": 1, "fingerprint": "x", "tasks": [], "lost": [[1]]}])
def test_bad_snapshot_data_is_one_line(data):
    with pytest.raises(ConsensusError) as exc:
        TeamLedger.from_snapshot(data, TEAM)
    assert "\n" not in str(exc.value)


def test_entries_apply_in_order_only():
    with pytest.raises(ValueError):
        TeamLedger(TEAM).apply(Entry(2, 1, Noop()))


def test_cancel_of_an_allocated_task_withdraws_sub_tasks_once_and_they_are_not_reallocated():
    run = Run()
    run(T1)
    run(alloc())
    out = run(Cancel("t1", "op", (1,)))
    assert (out.status, out.reason) == ("cancelled", "1")
    assert run(Cancel("t1", "op", (1,))).status == "noop"  # exactly once
    assert "has no sub-task 5" in run(Cancel("t1", "op", (5,))).reason
    assert "intruder may not cancel t1: it was injected by op" in run(Cancel("t1", "intruder", (2,))).reason
    run(DeclareLost("r2", "b"))
    assert "not r2's to re-allocate" in run(Reallocate("t1/re", "t1", "r2", "b", (1,))).reason  # cancelled
    assert run(Reallocate("t1/re", "t1", "r2", "b", (2,))).status == "admitted"
    out = run(Cancel("t1", "op"))  # the rest: what is left of it (0; 1 is cancelled, 2 moved away)
    assert (out.status, out.reason) == ("cancelled", "0")
    again = TeamLedger.from_snapshot(run.led.snapshot(), TEAM)
    assert again.task("t1").cancelled == {0, 1} and again.fingerprint() == run.led.fingerprint()
    assert Cancel.from_dict(Cancel("t1", "op", (2, 0)).to_dict(), "c") == Cancel("t1", "op", (0, 2))
    with pytest.raises(ConsensusError, match="distinct"):
        Cancel.from_dict({"kind": "cancel", "task_id": "t1", "operator": "op", "subtasks": [1, 1]}, "c")


# ------------------------------------------------------------------------------------------ hand-back (issue 24)
def _returned(task="t1", robot="r2", subtasks=(1,), tid=None, reason="much costlier"):
    from taskupdate_ros.consensus import ReturnSubtasks

    return ReturnSubtasks(tid or f"{task}/back-{robot}-{'.'.join(map(str, subtasks))}", task, robot,
                          tuple(subtasks), reason)


def test_a_hand_back_is_admitted_once_as_a_new_task_of_the_holders_sub_tasks():
    run = Run()
    run(T1)
    run(alloc())  # r1: 0, r2: 1 and 2
    out = run(_returned(subtasks=(1, 2)))
    assert out.status == "admitted" and out.task_id == "t1/back-r2-1.2"
    t = run.led.task("t1/back-r2-1.2")
    assert t.admit.subtasks == ("F(b)", "F(c)") and t.admit.operator == "op" and t.status == "open"
    assert t.origin.robot == "r2" and t.origin.reason == "much costlier"
    assert run.led.task("t1").moved == {1, 2}
    again = run(_returned(subtasks=(1, 2)))  # a retry, a replay, a new leader proposing it again
    assert again.status == "noop" and "back at entry 3" in again.reason
    assert run(_returned(subtasks=(1,))).status == "refused"  # moved already: never a second time
    # its allocation is once, as any task's
    back = run.led.task("t1/back-r2-1.2").admit
    assert run(Allocate(back.task_id, back.digest, ("r3", "r3"), "r3", TEAM)).status == "allocated"
    assert run(Allocate(back.task_id, back.digest, ("r1", "r1"), "r1", TEAM)).status == "noop"
    # a lost r2's re-allocation no longer covers what it handed back
    run(DeclareLost("r2", "b1"))
    assert run(Reallocate("t1/re-r2", "t1", "r2", "b1", (1,))).status == "refused"


@pytest.mark.parametrize("cmd, why", [
    (_returned(robot="r1", subtasks=(1,)), "not r1's to hand back"),  # r2 holds 1: the request's claim is not believed
    (_returned(robot="r3", subtasks=(0,)), "not r3's"),
    (_returned(subtasks=(7,)), "not r2's"),
    (_returned(task="t9"), "has no committed allocation"),
    (_returned(robot="r9"), "not a robot of the team"),
    (_returned(tid="t1"), "admitted before for something else"),  # an existing id
])
def test_a_hand_back_of_what_the_robot_does_not_hold_is_refused(cmd, why):
    run = Run()
    run(T1)
    run(alloc())
    out = run(cmd)
    assert out.status == "refused" and why in out.reason, out
    assert run.led.task("t1").moved == set()


def test_a_hand_back_of_a_queued_or_cancelled_sub_task_is_refused_and_the_ledgers_agree():
    run = Run()
    run(T1)
    assert run(_returned()).status == "refused"  # not allocated yet
    run(alloc())
    run(Cancel("t1", "op", (1,)))
    assert "not r2's to hand back" in run(_returned()).reason
    assert run(_returned(subtasks=(2,))).status == "admitted"
    other = Run()
    snap = TeamLedger.from_snapshot(run.led.snapshot(), TEAM)
    assert snap.fingerprint() == run.led.fingerprint() and snap.task("t1/back-r2-2").origin.robot == "r2"
    assert other.led.fingerprint() != run.led.fingerprint()


def test_return_command_round_trip_and_bad_input():
    from taskupdate_ros.consensus import ReturnSubtasks, command_from_dict

    c = _returned(subtasks=(2, 1))
    assert command_from_dict(c.to_dict()) == ReturnSubtasks(c.task_id, "t1", "r2", (1, 2), "much costlier")
    for bad in ({"subtasks": []}, {"subtasks": [1, 1]}, {"subtasks": [True]}, {"reason": "x" * 501}):
        with pytest.raises(ConsensusError):
            command_from_dict({**c.to_dict(), **bad})


def test_a_partial_cancel_of_a_queued_task_is_never_assigned_and_a_later_whole_one_closes_it():
    """Sub-tasks cancelled while the task is queued: recorded (reason ``queued:j``, exactly once); its allocation is
    committed without them (the outcome says so; no re-allocation can bring them back); cancelling what is left of
    a queued task cancels it whole.  The ledger survives a snapshot with them."""
    run = Run()
    run(T1)
    out = run(Cancel("t1", "op", (1,)))
    assert (out.status, out.reason) == ("cancelled", "queued:1")
    assert run(Cancel("t1", "op", (1,))).status == "noop"  # once
    assert "has no sub-task 3" in run(Cancel("t1", "op", (3,))).reason
    assert run.led.task("t1").status == "open" and run.led.task("t1").cancelled == {1}
    again = TeamLedger.from_snapshot(run.led.snapshot(), TEAM)
    assert again.task("t1").cancelled == {1} and again.fingerprint() == run.led.fingerprint()
    out = run(alloc(alpha=("r1", None, "r2")))
    assert out.status == "allocated" and "without the cancelled sub-task(s) 1" in out.reason
    run(DeclareLost("r1", "b"))
    assert run(Reallocate("t1/re", "t1", "r1", "b", (1,))).status == "refused"  # not r1's (nor anyone's)
    assert run(Cancel("t1", "op", (1,))).status == "noop"  # allocated now: already cancelled
    # a second task: its sub-tasks cancelled one by one while queued -> the task, whole
    t2 = AdmitTask.of("t2", "op", ("F(a)", "F(b)"))
    run(t2)
    assert run(Cancel("t2", "op", (0,))).reason == "queued:0"
    out = run(Cancel("t2", "op", (1,)))
    assert (out.status, out.reason) == ("cancelled", "queued") and run.led.task("t2").status == "cancelled"
    assert run(alloc(t2, ("r1", "r2"))).status == "noop"  # never allocated


def test_only_the_tasks_operator_or_a_supervisor_may_cancel_it():
    """``LedgerLimits.cancel_any``: the team file's supervisors (security.keys.Team.cancellers) cancel any operator's
    task; another operator's cancel is a noop that names the reason, and changes nothing."""
    run = Run(LedgerLimits(cancel_any=frozenset({"boss"})))
    run(T1)
    refused = run(Cancel("t1", "op2", (0,)))
    assert refused.status == "noop" and refused.reason == (
        "op2 may not cancel t1: it was injected by op, and only its operator or a supervisor may cancel it")
    assert run.led.task("t1").cancelled == set()
    assert run(Cancel("t1", "boss", (0,))).reason == "queued:0"
    run(alloc(alpha=(None, "r1", "r2")))
    assert run(Cancel("t1", "boss", (2,))).reason == "2"
    assert run(Cancel("t1", "op")).reason == "1"  # its own operator, the rest
    assert "the team has no task t9" in run(Cancel("t9", "boss")).reason


def test_resume_and_declare_lost_of_one_boot_the_first_in_the_log_decides():
    """A robot back with its disk resumes its boot's share (Resume) or the team re-allocates it (DeclareLost, then
    Reallocate): whichever the log holds first; the other is refused or a noop, on every robot alike."""
    run = Run()
    run(T1)
    run(alloc())
    assert run(Resume("r2", "b1", "b2")).status == "resumed"
    lost = run(DeclareLost("r2", "b1"))
    assert lost.status == "noop" and "resumed its share as boot b2" in lost.reason
    re = run(Reallocate("t1/re-r2", "t1", "r2", "b1", (1, 2)))
    assert re.status == "refused" and "not declared lost" in re.reason and run.led.task("t1").moved == set()
    assert run(Resume("r2", "b1", "b2")).status == "noop"  # a retry
    # the resuming boot holds the share now: if it is lost in turn, the share is re-allocated from it
    assert run(DeclareLost("r2", "b2")).status == "lost"
    assert run(Reallocate("t1/re-r2", "t1", "r2", "b2", (1, 2))).status == "admitted"
    # the other order: lost first, then the resume claim is refused (its sub-tasks are the team's)
    other = Run()
    other(T1)
    other(alloc())
    assert other(DeclareLost("r1", "c1")).status == "lost"
    refused = other(Resume("r1", "c1", "c2"))
    assert refused.status == "refused" and "declared lost at entry 3" in refused.reason
    assert other(Resume("r9", "c1", "c2")).status == "refused"  # not a robot of the team


def test_resumed_boots_survive_a_snapshot_and_change_the_fingerprint():
    a, b = Run(), Run()
    for run in (a, b):
        run(T1)
        run(alloc())
    a(Resume("r2", "b1", "b2"))
    b(DeclareLost("r2", "b1"))
    assert a.led.fingerprint() != b.led.fingerprint()
    again = TeamLedger.from_snapshot(a.led.snapshot(), TEAM)
    assert again.resumed == {("r2", "b1"): (3, "b2")} and again.fingerprint() == a.led.fingerprint()
    bad = {**a.led.snapshot(), "resumed": [["r2", "b1"]]}
    with pytest.raises(ConsensusError, match=r"resumed\[0\]: expected"):
        TeamLedger.from_snapshot(bad, TEAM)
    assert command_from_dict(Resume("r2", "b1", "b2").to_dict()) == Resume("r2", "b1", "b2")
    with pytest.raises(ConsensusError, match="new_boot"):
        command_from_dict({"kind": "resume", "robot": "r2", "boot": "b1"})
