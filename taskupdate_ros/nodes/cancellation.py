"""Withdrawing a task or some of its sub-tasks on one robot, and sub-tasks that are complete (issue 25).

An operator's ``cancel`` message (msg_schemas/cancel.schema.json, roles ``operator`` and ``supervisor``: kinds.py)
names a task and, optionally, sub-tasks.  With a team file the team's committed log decides it (consensus.ledger:
only the task's operator or a supervisor; nodes/team_log.py) and every robot applies the outcome once, in log order,
through :func:`apply_cancel` (``CancelInbox.committed``, nodes/cancel_inbox.py); without one each robot applies it
as it receives it:

* a task not allocated yet, whole: dropped from this robot's queue (or, being priced now, its computation is
  abandoned and the next task starts); its sub-tasks are never allocated by this robot;
* some sub-tasks of a task not allocated yet: recorded; the task's tables leave them out (:func:`mask_tables`), so
  its allocation assigns them to nobody; an allocation priced before the cancel has them withdrawn from their
  holders once adopted (:func:`withdraw_cancelled`);
* an allocated task: the robots holding cancelled sub-tasks drop them and re-synthesize their behaviour from
  where they are without them (:func:`drop_components`); every robot records the withdrawal in its recovery
  ledger (``Ledger.revoke``), so a later re-allocation of a lost or restarted robot's sub-tasks never brings
  them back; the other robots' behaviours are unchanged.

Completion (:func:`complete_finished`): a sub-task whose formula progresses to ``true`` on the word the robot
executed since it started it (:func:`taskupdate_ros.ltl.progress.complete`, direct LTL semantics: every
continuation satisfies it) is complete: it is reported (``subtask_complete``, heartbeat ``tasks``) and its
automaton is dropped from the robot's task; its behaviour is re-synthesized without it when that is cheaper
than the rest of the current plan.  A recurrent sub-task (``GF ...``) never progresses to ``true`` and stays.

Dropping components: the current plan is projected on the remaining automata (a lasso valid for a set of
automata is valid for any subset, so the projection is a behaviour for them with the same remaining cost), and
the minimum-cost behaviour from the current state for the remaining task is computed (the same search the
tables make for Γ(∅), synchronously, under the planner's synthesis budget); the cheaper of the two is adopted.

Planners without an execution state (``TablePlanner`` of the protocol tests) only lose the sub-tasks from
``assigned``.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.nodes.task_state import RobotStatus
from taskupdate_ros.nodes.tasks import TaskBook, TaskState

MAX_REMEMBERED = 4096  # cancelled tasks / applied cancel ids / completed sub-tasks kept per robot
REPORTED_TASKS = 20  # tasks (besides the queue) the heartbeat's ``tasks`` field describes
WHOLE = None  # Cancellations.cancelled value: the whole task


@dataclass
class CancelOutcome:
    """What one robot did with one cancel: acknowledged by a ``task_cancelled`` or ``cancel_refused`` event."""

    task_id: str
    status: str  # "cancelled" | "refused"
    reason: str = ""  # refused: "unknown" | "already cancelled" | "rejected" | "not permitted"
    detail: str = ""
    state: str = ""  # where the task stood here: queued | pricing | allocated | unknown
    subtasks: list[int] = field(default_factory=list)  # the sub-tasks withdrawn (all of them for a whole task)
    dropped: list[int] = field(default_factory=list)  # those this robot held and dropped
    cost_before: float | None = None  # the remaining cost of this robot's behaviour before and after
    cost_after: float | None = None
    replanned: bool = False
    deferred: str | None = None  # the task being priced here: the behaviour changes once it is allocated
    whole: bool = True  # the whole task (False: some of its sub-tasks)

    def details(self) -> dict[str, Any]:
        return {"reason": self.reason, "state": self.state, "subtasks": self.subtasks, "dropped": self.dropped,
                "whole": self.whole,
                "cost_before": self.cost_before, "cost_after": self.cost_after, "replanned": self.replanned,
                **({"deferred": self.deferred} if self.deferred else {})}


class Cancellations:
    """What this robot cancelled (task -> sub-tasks, or WHOLE) and which finite sub-tasks it completed."""

    def __init__(self) -> None:
        self.cancelled: OrderedDict[str, set[int] | None] = OrderedDict()
        self.completed: OrderedDict[str, set[int]] = OrderedDict()  # task -> sub-tasks complete here
        # (task, sub-task) cancelled while another task was priced from a snapshot that still holds their automata:
        # dropped from the behaviour once that task's allocation was adopted (apply_deferred)
        self.deferred: set[tuple[str, int]] = set()
        self.satisfied_for: tuple[Any, int, frozenset[tuple[str, int]]] | None = None  # (plan, #components, result)

    def whole(self, task_id: str) -> bool:
        return task_id in self.cancelled and self.cancelled[task_id] is WHOLE

    def note(self, task_id: str, subtasks: list[int] | None) -> None:
        if subtasks is None:
            self.cancelled[task_id] = WHOLE
        else:
            old = self.cancelled.get(task_id, set())
            if old is not WHOLE:
                self.cancelled[task_id] = set(old or set()) | set(subtasks)
        self.cancelled.move_to_end(task_id)
        _bound(self.cancelled)

    def cancelled_subtasks(self, task_id: str, m: int) -> list[int]:
        if task_id not in self.cancelled:
            return []
        subs = self.cancelled[task_id]
        return list(range(m)) if subs is WHOLE else sorted(subs)

    def complete(self, task_id: str, j: int) -> None:
        self.completed.setdefault(task_id, set()).add(j)
        self.completed.move_to_end(task_id)
        _bound(self.completed)


def _bound(d: OrderedDict[Any, Any]) -> None:
    while len(d) > MAX_REMEMBERED:
        d.popitem(last=False)


# ------------------------------------------------------------------------------------------ the behaviour
def remaining_cost(planner: Any) -> float | None:
    """The cost still ahead on the robot's plan (prefix left; the cycle's share with w > 0), None if unknown."""
    st = getattr(planner, "state", None)
    plan = getattr(st, "plan", None)
    if st is None or plan is None:
        return None
    try:
        left = float(plan.cost - plan.cost_until(min(st.position, len(plan.prefix))))
    except (TypeError, ValueError, AttributeError):
        return None
    return round(max(left, 0.0), 6)


def claim(planner: Any, task_id: str | None) -> None:
    """Components added by the last behaviour switch (tag ``[None, j, step]``) belong to ``task_id``."""
    tags = getattr(planner, "tags", None)
    if tags is None or task_id is None:
        return
    for t in tags:
        if t is not None and t[0] is None:
            t[0] = task_id


def components_of(planner: Any, task_id: str, subtasks: set[int] | None) -> list[int]:
    """Indices of the planner's components that encode ``task_id``'s sub-tasks (all of them: ``None``)."""
    tags = getattr(planner, "tags", None) or []
    return [i for i, t in enumerate(tags)
            if t is not None and t[0] == task_id and (subtasks is None or t[1] in subtasks)]


def _project(state: Any, keep: list[int]) -> Any:
    """``state`` (an ExecutionState) with only the components ``keep``, following its plan projected on them."""
    plan = state.plan

    def step(s: Any) -> Any:
        return dataclasses.replace(s, buchi=tuple(s.buchi[i] for i in keep))

    new_plan = dataclasses.replace(plan, prefix=[step(s) for s in plan.prefix], cycle=[step(s) for s in plan.cycle],
                                   automata=[plan.automata[i] for i in keep],
                                   roles=[plan.roles[i] if i < len(plan.roles) else "current" for i in keep])

    def pick(xs: list[Any]) -> list[Any]:
        return [xs[i] for i in keep] if len(xs) == len(state.automata) else list(xs)

    return dataclasses.replace(state, automata=[state.automata[i] for i in keep],
                               buchi_states=[state.buchi_states[i] for i in keep], accepted=pick(state.accepted),
                               roles=pick(state.roles), reachable=pick(state.reachable), plan=new_plan)


def drop_components(planner: Any, drop: list[int], replan: bool = True) -> tuple[float | None, float | None, bool]:
    """Remove the components ``drop`` from the planner's task (see the module docstring); returns the remaining
    cost before and after, and whether a re-synthesized behaviour was adopted.  TaskUpdateError (budget) or
    a planner without that state leaves the projection in place."""
    from taskupdate_ros.synthesis import adopt

    st = planner.state
    before = remaining_cost(planner)
    keep = [i for i in range(len(st.automata)) if i not in set(drop)]
    projected = _project(st, keep)
    planner.state = projected
    planner.tags = [planner.tags[i] for i in keep] if len(planner.tags) == len(st.automata) else [None] * len(keep)
    if hasattr(planner, "_satisfied"):
        planner._satisfied = None
    after = remaining_cost(planner)
    adopted = False
    if replan:
        plan = _replan(planner, projected)
        if plan is not None and after is not None and plan.cost < after - 1e-9:
            planner.state = adopt(projected, plan)
            after, adopted = remaining_cost(planner), True
    return before, after, adopted


def _replan(planner: Any, state: Any) -> Any:
    """The minimum-cost behaviour from ``state`` for its task (Γ(∅) of the tables, under the planner's budget)."""
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.nodes.scenario_planner import tables_under_budget

    snap = dataclasses.replace(state, roles=["current"] * len(state.automata))
    try:
        tables = tables_under_budget(planner.model, snap, [], planner.suffix_weight,
                                     getattr(planner, "method", "shared"), planner.budget)
    except TaskUpdateError:
        return None
    return tables.behaviors.get(frozenset())


def _drop_assigned(planner: Any, task_id: str, behaviour_task: str | None, drop: set[int]) -> None:
    if behaviour_task == task_id and hasattr(planner, "assigned"):
        planner.assigned = [j for j in planner.assigned if j not in drop]
        if hasattr(planner, "_satisfied"):
            planner._satisfied = None


# ------------------------------------------------------------------------------------------ one cancel
def apply_cancel(node: Any, task_id: str, subtasks: list[int] | None) -> CancelOutcome:
    """Apply one cancel on robot ``node`` (a RobotNode: its book, runner, ledger, planner, ``cancels``)."""
    reg: Cancellations = node.cancels
    book: TaskBook = node.book
    runner = node.runner
    wanted = sorted(set(subtasks)) if subtasks else None
    if reg.whole(task_id):
        return CancelOutcome(task_id, "refused", "already cancelled", f"task {task_id} is already cancelled")
    rec = book.get(task_id)
    if rec is None or rec.state == TaskState.UNKNOWN:
        if node.task_ids.content_of(task_id) is None:
            return CancelOutcome(task_id, "refused", "unknown", f"{node.robot_id} knows no task {task_id}")
        if wanted is not None:  # admitted, not delivered here yet: priced without them once it is
            reg.note(task_id, wanted)
            return CancelOutcome(task_id, "cancelled", state="queued", subtasks=wanted, whole=False)
        from taskupdate_ros.nodes.tasks import TaskRecord  # admitted, not delivered here yet: never run it

        book.add(TaskRecord(task_id, [], 0.0, "?", runner.mode, TaskState.DONE))
        reg.note(task_id, WHOLE)
        return CancelOutcome(task_id, "cancelled", state="queued")
    m = len(rec.subtasks)
    if wanted is not None and any(j >= m for j in wanted):
        return CancelOutcome(task_id, "refused", "unknown", f"task {task_id} has sub-tasks 0..{m - 1}, not "
                             f"{[j for j in wanted if j >= m]}")
    if rec.state == TaskState.REJECTED:
        return CancelOutcome(task_id, "refused", "rejected", f"{node.robot_id} rejected task {task_id}")
    if rec.allocation is None:
        return _cancel_unallocated(node, rec, wanted)
    return _cancel_allocated(node, rec, wanted)


def _cancel_unallocated(node: Any, rec: Any, wanted: list[int] | None) -> CancelOutcome:
    """Not allocated yet: the whole task leaves the queue (or its pricing is abandoned); never allocated here."""
    book, runner, reg, task_id, m = node.book, node.runner, node.cancels, rec.task_id, len(rec.subtasks)
    state = "pricing" if book.current == task_id else "queued"
    if wanted is not None and set(wanted) | set(reg.cancelled_subtasks(task_id, m)) != set(range(m)):
        if set(wanted) <= set(reg.cancelled_subtasks(task_id, m)):
            return CancelOutcome(task_id, "refused", "already cancelled", f"sub-tasks {wanted} of {task_id} are "
                                 f"already cancelled on {node.robot_id}", state=state)
        # some of a queued task's sub-tasks: its tables leave them out (mask_tables), so its allocation assigns them
        # to nobody; tables priced before (the token already travelling) are withdrawn from at adoption
        reg.note(task_id, wanted)
        return CancelOutcome(task_id, "cancelled", state=state, subtasks=list(wanted), whole=False)
    state = "queued"
    if book.current == task_id:
        state = "pricing"
        book.release(task_id)
        if runner.status is RobotStatus.REPLANNING:
            runner.set_status(RobotStatus.EXECUTING)
    book.dequeue(task_id)
    rec.withdraw(priced_now=state == "pricing")  # (its tables, if a worker still computes them, are dropped)
    reg.note(task_id, WHOLE)
    runner.start_next()
    return CancelOutcome(task_id, "cancelled", state=state, subtasks=list(range(m)))


def _cancel_allocated(node: Any, rec: Any, wanted: list[int] | None) -> CancelOutcome:
    """Allocated: the sub-tasks are withdrawn from whoever holds them; their holders re-plan without them.

    The committed log decided the cancel (what is cancelled already or moved away it refused, consensus.ledger),
    so nothing this robot alone knows refuses it: a sub-task its holder has just completed is withdrawn all the same
    (its automaton is gone already: the cost is unchanged), and every robot gives the same answer."""
    runner, reg, task_id, m = node.runner, node.cancels, rec.task_id, len(rec.subtasks)
    withdraw = set(range(m)) if wanted is None else set(wanted)
    mine_before = set(runner.mine(rec))
    for robot, held in sorted(rec.allocation["assignments"].items()):
        gone = withdraw & set(held)
        if gone:
            node.ledger.revoke({"task_id": task_id, "robot": robot, "subtasks": sorted(gone)})
    reg.note(task_id, WHOLE if wanted is None or withdraw == set(range(m)) else sorted(withdraw))
    dropped = sorted(mine_before & withdraw)
    out = CancelOutcome(task_id, "cancelled", state="allocated", subtasks=sorted(withdraw), dropped=dropped,
                        whole=withdraw == set(range(m)))
    if not dropped:
        out.cost_before = out.cost_after = remaining_cost(node.planner)
        return out
    planner = node.planner
    claim(planner, runner.current_task_of_behaviour)
    comps = components_of(planner, task_id, set(dropped))
    _drop_assigned(planner, task_id, runner.current_task_of_behaviour, set(dropped))
    if comps and node.book.current is not None:  # its tables come from a snapshot with these automata
        reg.deferred.update((task_id, j) for j in dropped)
        out.cost_before, out.deferred = remaining_cost(planner), node.book.current
    elif comps and getattr(planner, "state", None) is not None:
        out.cost_before, out.cost_after, out.replanned = drop_components(planner, comps)
        runner.last_prefix_complete = False
    else:
        out.cost_before = out.cost_after = remaining_cost(planner)
    return out


def withdraw_cancelled(node: Any, task_id: str) -> CancelOutcome | None:
    """After adopting ``task_id``'s allocation: the sub-tasks cancelled while it was queued that the allocation still
    assigns to someone (priced before the cancel) are withdrawn from their holders, as for an allocated task (the
    holder here re-plans without them).  None: nothing to withdraw."""
    reg: Cancellations = node.cancels
    rec = node.book.get(task_id)
    if rec is None or rec.allocation is None or task_id not in reg.cancelled or reg.whole(task_id):
        return None
    cut = set(reg.cancelled_subtasks(task_id, len(rec.subtasks)))
    assigned = {j for held in rec.allocation["assignments"].values() for j in held}
    if not cut & assigned:
        return None
    return _cancel_allocated(node, rec, sorted(cut & assigned))


def mask_tables(node: Any, rec: Any, tables: Any) -> Any:
    """``tables`` for ``rec`` with its cancelled sub-tasks infeasible (ζ_j = 0, no subset holding one), so the
    token and the team allocation assign them to nobody (every robot masks the same: they are the tables it signs
    and publishes).  Costs of the other subsets are unchanged: Γ(S) does not depend on the sub-tasks outside S."""
    m = len(rec.subtasks)
    cut = set(node.cancels.cancelled_subtasks(rec.task_id, m))
    if not cut or tables.m != m:
        return tables
    masked = dataclasses.replace(tables, zeta=[0 if j in cut else z for j, z in enumerate(tables.zeta)],
                                 costs={s: c for s, c in tables.costs.items() if not s & cut})
    names = {f.name for f in dataclasses.fields(tables)}
    for k, val in vars(tables).items():  # (failures, priced_ahead: set on the instance by synthesis)
        if k not in names:
            setattr(masked, k, val)
    for j in cut:
        rec.infeasible(j, "cancelled by its operator while queued")
    return masked


# ------------------------------------------------------------------------------------------ completion
def apply_deferred(node: Any) -> list[tuple[str, list[int], float | None, float | None]]:
    """Cancelled sub-tasks whose automata could not be dropped while a task was priced: dropped now that no task is
    (re-planning as for a cancel).  Returns (task, sub-tasks, cost before, after) per task."""
    reg: Cancellations = node.cancels
    planner = node.planner
    if not reg.deferred or node.book.current is not None or getattr(planner, "state", None) is None:
        return []
    claim(planner, node.runner.current_task_of_behaviour)
    by_task: dict[str, set[int]] = {}
    for tid, j in reg.deferred:
        by_task.setdefault(tid, set()).add(j)
    reg.deferred.clear()
    out = []
    for tid, subs in sorted(by_task.items()):
        comps = components_of(planner, tid, subs)
        if comps:
            before, after, _ = drop_components(planner, comps)
            node.runner.last_prefix_complete = False
            out.append((tid, sorted(subs), before, after))
    return out


def complete_finished(node: Any) -> list[tuple[str, int, float | None, float | None]]:
    """Finite sub-tasks the robot's executed word now satisfies for good: recorded in ``node.cancels.completed``,
    their automata dropped (re-planning when cheaper).  Returns (task, sub-task, cost before, after) for each.

    Each component's formula is progressed incrementally over the steps executed since it started (kept in its
    tag: ``[task, j, start, progressed formula, steps read]``), so a step costs one progression per component,
    whatever the length of the history; one that outgrows the progression's size bound is no longer checked."""
    from taskupdate_ros.ltl.formula import TRUE
    from taskupdate_ros.ltl.progress import progress_word

    planner = node.planner
    st = getattr(planner, "state", None)
    tags = getattr(planner, "tags", None)
    if st is None or tags is None or len(tags) != len(st.automata) or node.book.current is not None:
        return []  # (a task being priced: its snapshot holds these automata; checked again once it is allocated)
    claim(planner, node.runner.current_task_of_behaviour)
    label = planner.model.labels[st.robot_state]
    found = []
    for i, t in enumerate(tags):
        if t is None or t[0] is None:
            continue
        if len(t) < 5:
            if not st.automata[i].formula:
                continue
            t[3:] = [st.automata[i].formula, int(t[2])]
        if t[3] is None:
            continue  # grew over the bound: not checked any more
        upto = int(t[4])
        if upto < len(st.history):
            t[3] = progress_word(t[3], st.history[upto:])
            t[4] = len(st.history)
            if t[3] is None:
                continue
        if progress_word(t[3], [label]) == TRUE:
            found.append(i)
    if not found:
        return []
    done = [(str(tags[i][0]), int(tags[i][1])) for i in found]  # type: ignore[index]
    before, after, _ = drop_components(planner, found)
    out = []
    for tid, j in done:
        node.cancels.complete(tid, j)
        out.append((tid, j, before, after))
    return out


# ------------------------------------------------------------------------------------------ heartbeat
def satisfied_components(node: Any) -> frozenset[tuple[str, int]]:
    """(task, sub-task) of every sub-task component the robot's behaviour satisfies once its prefix is complete:
    ``ltl.holds`` on the word executed since the sub-task started followed by the plan's cycle from the current
    step (as ScenarioPlanner reports ``satisfied`` for its latest switch, here for the older tasks' sub-tasks
    too).  Computed once per plan (the word only repeats the cycle from then on)."""
    planner = node.planner
    st = getattr(planner, "state", None)
    tags = getattr(planner, "tags", None)
    plan = getattr(st, "plan", None)
    if st is None or plan is None or tags is None or len(tags) != len(st.automata) or not plan.cycle:
        return frozenset()
    if st.position < len(plan.prefix):
        return frozenset()
    reg: Cancellations = node.cancels
    cached = reg.satisfied_for
    if cached is not None and cached[0] is plan and cached[1] == len(tags):
        return cached[2]
    from taskupdate_ros.ltl import holds

    cycle = [s.label for s in plan.cycle]
    r = (st.position - len(plan.prefix)) % len(cycle)
    cycle = cycle[r:] + cycle[:r]
    out = frozenset((str(t[0]), int(t[1])) for i, t in enumerate(tags)
                    if t is not None and t[0] is not None and st.automata[i].formula
                    and holds(st.automata[i].formula, st.history[int(t[2]):], cycle))
    reg.satisfied_for = (plan, len(tags), out)
    return out


def _latest(book: TaskBook, reg: Cancellations) -> list[Any]:
    """The latest REPORTED_TASKS records by arrival, besides the queue (but for queued tasks with cancelled
    sub-tasks) and tokens-only records (no sort of every record at every heartbeat)."""
    queued = set(book.queue)
    recs = []
    for rec in reversed(book.records.values()):
        if rec.state != TaskState.UNKNOWN and (rec.task_id not in queued or rec.task_id in reg.cancelled):
            recs.append(rec)
            if len(recs) == REPORTED_TASKS:
                break
    return recs[::-1]


def _state_here(node: Any, rec: Any) -> str:
    if node.cancels.whole(rec.task_id):
        return "cancelled"
    if rec.state == TaskState.REJECTED:
        return "rejected"
    if rec.allocation is not None:
        return "allocated"
    return "pricing" if node.book.current == rec.task_id else "queued"


def task_report(node: Any) -> list[dict[str, Any]]:
    """The heartbeat's ``tasks`` field: where each task this robot knows stands here (the queue is the heartbeat's
    ``queued``; this lists the latest REPORTED_TASKS others): msg_schemas/robot_state.schema.json.  Empty lists
    are left out (20 tasks in every heartbeat), and an allocated task's times (its allocation gives them)."""
    reg: Cancellations = node.cancels
    runner = node.runner
    planner = node.planner
    claim(planner, runner.current_task_of_behaviour)
    satisfied = satisfied_components(node)
    out: list[dict[str, Any]] = []
    for rec in _latest(node.book, reg):
        tid = rec.task_id
        entry: dict[str, Any] = {"task_id": tid, "state": _state_here(node, rec)}
        if rec.injected_at and rec.allocation is None:
            entry["injected_at"] = rec.injected_at
        cancelled = reg.cancelled_subtasks(tid, len(rec.subtasks))
        if cancelled:
            entry["cancelled"] = cancelled
        if rec.allocation is not None:
            mine = [j for j in runner.mine(rec) if j not in cancelled]
            done = sorted(reg.completed.get(tid, set()) & set(mine))
            if getattr(planner, "tags", None) is None and runner.current_task_of_behaviour == tid:
                view = planner.view()  # (a planner without components: its own report for its latest switch)
                satisfied = frozenset((tid, j) for j in view.satisfied) if view.prefix_complete else frozenset()
            cycling = sorted(j for j in mine if (tid, j) in satisfied and j not in done)
            entry.update({k: v for k, v in (("mine", mine), ("done", done), ("cycling", cycling)) if v})
            if runner.current_task_of_behaviour == tid:
                entry.update({"executing": True, "cost": remaining_cost(planner)})
        if rec.reasons:
            entry["reasons"] = {str(j): why[:200] for j, why in sorted(rec.reasons.items())}
        out.append(entry)
    return out


def committed_subtasks(reason: str) -> list[int] | None:
    """The sub-tasks a committed cancel withdrew, from its outcome's reason (consensus.ledger): ``queued`` (the whole
    queued task) -> None; ``queued:0,2`` (some of a queued task's) or ``0,2`` (of an allocated one) -> [0, 2]."""
    if reason == "queued":
        return None
    return [int(j) for j in reason.removeprefix("queued:").split(",") if j]


def refusal_code(ledger_reason: str) -> str:
    """The acknowledgement's ``reason`` code for a cancel the committed log refused (consensus.ledger's text)."""
    if "already cancelled" in ledger_reason or "cancelled or re-allocated already" in ledger_reason:
        return "already cancelled"
    if "may not cancel" in ledger_reason:
        return "not permitted"  # another operator's task, and the sender is no supervisor
    return "unknown"  # "the team has no task T", "T has no sub-task j"
