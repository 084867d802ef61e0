"""The invariants the simulator checks, after every adoption and every simulated step, and at the end.

Safety (any time):

* ``agreement``: at most one allocation per task id: every robot (every life of it) that adopted an
  allocation of task T adopted the same decision (α and assignments);
* ``order``: every robot executes allocations in the same order: one seq of the task order is one task on
  every robot that ran it, and the tasks two robots both took their turn on were adopted in the same
  relative order;
* ``feasible``: no robot holds a sub-task set its own tables say is infeasible;
* ``internal``: no internal error (``RobotNode.internal_errors``) on any robot;
* ``rerun``: a task allocated before a robot's process started is never computed again: that process catches
  up from the allocation, it takes no turn on the task;
* ``admission`` (only with ``--per-operator N``): a task is rejected for its operator's bound only while the
  operator has that many tasks admitted and not yet allocated (allocations up to 5 s old count as not yet
  known to the log's leader);
* ``revoked``: a robot's sub-tasks are re-allocated away (revoked) only after some robot declared it lost or
  restarted.

Liveness (once the faults stopped and the team settled): every task the operator injected was admitted or
rejected (``lost`` otherwise), and every admitted task is allocated on every live robot (``allocated``), a robot
that restarted after the task's allocation excepted when it never heard of the task; and no operator sub-task is
held by two live robots (``double``: a re-allocation's sub-task counted as its origin's; a robot that resumed its
earlier boot's share and a robot it was re-allocated to would be two); and every sub-task the committed log gives a
robot is held by a live robot or was finished by some life of its holder (``orphaned``: a whole-team power cut
whose robots forgot their shares would leave it to nobody; finished: a completed prefix of a behaviour adopted
at or after it, the protocol's rule).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from taskupdate_ros.consensus.ledger import ALLOCATED
from taskupdate_ros.nodes.tasks import TaskState
from taskupdate_ros.nodes.team_log import TeamLog

if TYPE_CHECKING:
    from taskupdate_ros.sim.world import Adoption, Life, World


def violate(w: World, kind: str, what: str) -> None:
    if not any(k == kind and x == what for _, k, x in w.violations):
        w.violations.append((w.now(), kind, what))
        w.note(f"VIOLATION {kind}: {what}")


def on_adoption(w: World, life: Life, a: Adoption) -> None:
    first = w.decisions.get(a.task_id)
    if first is None:
        w.decisions[a.task_id] = (a.decision, a)
    elif first[0] != a.decision:
        violate(w, "agreement", f"two allocations for {a.task_id}: {first[1].robot} (life {first[1].life}) adopted "
                f"{first[0]} at {first[1].time:.3f}, {a.robot} (life {a.life}) adopted {a.decision} at {a.time:.3f}")
    if first is not None and a.turn_taken and first[1].time < life.started:
        violate(w, "rerun", f"{a.robot} (life {a.life}, started at {life.started:.3f}) took its turn on {a.task_id} "
                f"again: allocated at {first[1].time:.3f} by {first[1].robot} (life {first[1].life})")
    if a.seq is not None:
        other = w.seq_tasks.setdefault(a.seq, a.task_id)
        if other != a.task_id:
            violate(w, "order", f"{a.robot} (life {a.life}) ran {a.task_id} at seq {a.seq}, where another robot ran "
                    f"{other}")
    if not a.turn_taken:
        return
    mine = life.position
    mine[a.task_id] = len(mine)
    before = [t for t, i in mine.items() if i < mine[a.task_id]]
    for other_life in w.history:
        pos = other_life.position
        if other_life is life or a.task_id not in pos:
            continue
        for t in before:
            if t in pos and pos[t] > pos[a.task_id]:
                violate(w, "order", f"{life.robot} (life {life.n}) adopted {t} before {a.task_id}, "
                        f"{other_life.robot} (life {other_life.n}) adopted them the other way round")


ADMISSION_LAG = 5.0  # an allocation may take this long to reach the log's leader (liveness + token_retry, rounded up)


def on_rejection(w: World, leader: str, r: dict[str, str]) -> None:
    """A task rejected for its operator's bound while that operator had fewer tasks queued than the bound (its
    admitted tasks not allocated, or allocated less than ADMISSION_LAG ago)."""
    assert w.limits is not None
    if "per operator" not in r["reason"]:
        return
    now = w.now()
    queued = [t for t in w.admitted if t in w.injected
              and (t not in w.decisions or now - w.decisions[t][1].time < ADMISSION_LAG)]
    if len(queued) < w.limits.per_operator:
        violate(w, "admission", f"{leader} rejected {r['task_id']} ({r['reason']}) while {r['operator']} had "
                f"{len(queued)} task(s) admitted and not allocated: {sorted(queued)}")


def _admissions(w: World, robot: str, log: TeamLog) -> None:
    """What the committed log admitted and refused, as this robot sees it."""
    for tid in log.ledger.tasks:
        w.admitted.setdefault(tid, w.now())
    for tid, why in log.refused.items():
        if tid not in w.rejected:
            w.rejected[tid] = why
            if w.limits is not None:
                on_rejection(w, robot, {"task_id": tid, "reason": why, "operator": "operator"})


def check_step(w: World) -> None:
    for life in w.live():
        node = life.node
        _admissions(w, life.robot, node.order)
        if node.internal_errors:
            msgs = w.errors.get(life.robot) or ["(no error event seen)"]
            violate(w, "internal", f"{life.robot}: {node.internal_errors} internal error(s): {msgs[-1][:300]}")
        for tid, rec in node.book.records.items():
            if rec.allocation is None or rec.tables is None or tid in life.checked_tables:
                continue
            if rec.state != TaskState.DONE:
                continue
            life.checked_tables.add(tid)
            held = node.runner.mine(rec)
            if held and not math.isfinite(rec.tables.cost(held)):
                violate(w, "feasible", f"{life.robot} holds sub-tasks {held} of {tid}, infeasible by its own tables "
                        f"(allocation from {rec.allocation.get('sender')})")
        _note_done(w, life)
        for tid, by_robot in node.ledger.revoked.items():
            for robot, subs in by_robot.items():
                if (tid, robot) in life.revocations_seen or not subs:
                    continue
                life.revocations_seen.add((tid, robot))
                if not w.lost_events.get(robot):
                    violate(w, "revoked", f"{life.robot} revoked sub-tasks {sorted(subs)} of {tid} from {robot}, "
                            "which no robot declared lost or restarted")


def unsettled(w: World) -> list[tuple[str, str]]:
    """What the liveness invariants still miss: (kind, what); empty once the team has settled."""
    out: list[tuple[str, str]] = []
    for tid in w.injected:
        if tid not in w.admitted and tid not in w.rejected:
            out.append(("lost", f"task {tid} was neither admitted nor rejected"))
    for tid in sorted(w.admitted):
        decided = w.decisions.get(tid)
        for life in w.live():
            node = life.node
            rec = node.book.get(tid)
            if rec is not None and (rec.allocation is not None or rec.state == TaskState.REJECTED):
                continue
            if rec is None and decided is not None and decided[1].time < life.started:
                continue  # allocated before this process started and never heard of since: nothing to do here
            state = "unknown" if rec is None else str(rec.state)
            out.append(("allocated", f"admitted task {tid} is not allocated on {life.robot} (life {life.n}, "
                        f"{state}; current {node.book.current}, live {node.members.live()})"))
    holders: dict[tuple[str, int], str] = {}
    for life in w.live():
        for key in held_subtasks(life.node):
            other = holders.setdefault(key, f"{life.robot} (life {life.n})")
            if other != f"{life.robot} (life {life.n})":
                out.append(("double", f"sub-task {key[1]} of {key[0]} is held by {other} and by {life.robot} "
                            f"(life {life.n}) once the team settled"))
    return out + _orphaned(w, set(holders))


def _orphaned(w: World, held: set[tuple[str, int]]) -> list[tuple[str, str]]:
    """Every sub-task the committed log gives a robot is held by a live robot, or some life finished it."""
    lives = w.live()
    if not lives:
        return []
    out = []
    led = max((lf.node.order.ledger for lf in lives), key=lambda led: led.applied)
    for tid, t in led.tasks.items():
        if t.status != ALLOCATED or t.alloc is None:
            continue
        for j, r in enumerate(t.alloc.alpha):
            if r is None or j in t.moved or j in t.cancelled:
                continue
            key = _ledger_root(led, tid, j)
            if key not in held and key not in w.done:
                out.append(("orphaned", f"sub-task {key[1]} of {key[0]} (committed to {r} by {tid}) is held by no "
                            "live robot and was not finished once the team settled"))
    return out


def _note_done(w: World, life: Life) -> None:
    """What ``life`` finished: a completed prefix meets every share adopted up to its behaviour's task (the
    protocol's rule, recovery.Ledger.finished_upto), whatever its planner."""
    node = life.node
    cur = node.runner.current_task_of_behaviour
    rec = node.book.get(cur) if cur is not None else None
    if rec is not None and rec.seq is not None and rec.seq > life.finished_upto and node.planner.view().prefix_complete:
        life.finished_upto = rec.seq
    for tid, r in node.book.records.items():
        if r.allocation is not None and r.seq is not None and r.seq <= life.finished_upto:
            for j in node.runner.mine(r):
                w.done.add(_root(node, tid, j))
    for tid, js in node.cancels.completed.items():  # finite sub-tasks its executed word satisfies for good
        for j in js:
            w.done.add(_root(node, tid, j))


def _ledger_root(led: Any, tid: str, j: int) -> tuple[str, int]:
    for _ in range(64):
        t = led.task(tid)
        o = t.origin if t is not None else None
        if o is None or not 0 <= j < len(o.subtasks):
            break
        tid, j = o.origin, int(o.subtasks[j])
    return tid, j


def held_subtasks(node: Any) -> set[tuple[str, int]]:
    """(task, sub-task) of every operator sub-task ``node`` holds (executes), a re-allocation's or hand-back's
    mapped to the origin task's sub-task it stands for."""
    out = set()
    for tid, rec in node.book.records.items():
        if rec.allocation is None:
            continue
        for j in node.runner.mine(rec):
            out.add(_root(node, tid, j))
    return out


def _root(node: Any, tid: str, j: int) -> tuple[str, int]:
    for _ in range(64):  # (a chain of re-allocations; bounded)
        rec = node.book.get(tid)
        origin = rec.origin if rec is not None else None
        if not origin or not 0 <= j < len(origin.get("subtasks") or []):
            break
        tid, j = str(origin["task_id"]), int(origin["subtasks"][j])
    return tid, j
