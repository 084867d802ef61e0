"""Handing sub-tasks back to the team when they became infeasible or much costlier from where the robot really is
(issue 24; docs/PROTOCOL.md "Hand-back", docs/EXECUTION.md).

After a step failed (or ended elsewhere) the body driver (nodes/body.py) re-plans from the state the robot is
really in.  A move that failed or timed out with the robot still in its region is **blocked**: the re-plan avoids
it for ``BLOCKED_FOR_S`` (a model without that move: :func:`blocked_model`).  :func:`decide` then compares the
re-planned remaining cost with the remaining cost of the plan it executed before (at least that step's cost):
over ``return_factor`` times that, or with no behaviour at all (infeasible: always), the robot hands back sub-tasks
of team tasks it holds (never its own scenario task), the one whose hand-back saves the most first, until the rest
is within the factor (or feasible).  In the worker: at most ``MAX_CANDIDATES``² syntheses, each under the
planner's budget.

:class:`HandBack` is the node's side.  The robot drops the sub-tasks from its behaviour at once (it adopts the
behaviour without them) and sends a signed ``subtask_return`` request (robot, task, sub-tasks, reason), again every
``token_retry`` until its committed log decides it.  The log's leader proposes ``ReturnSubtasks`` under the id
:func:`return_id` (computed by the leader, never taken from the message); the ledger believes the request only as
far as the committed allocation gave those sub-tasks to that robot; every robot applies the committed entry in log
order: the sub-tasks are revoked from the robot and become a new task, priced and allocated once by the token
among the team **without** the returning robot (it passes its turn taking nothing: nodes/task_runner.py).

Without a team file the same happens over the unsigned log (its voters: the scenario's robots).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

BLOCKED_FOR_S = 60.0  # a move that failed or timed out in place is avoided by re-plans for this long
MAX_CANDIDATES = 6  # sub-tasks considered for a hand-back at once (the greedy search is quadratic in them)
MAX_REQUESTS = 64  # hand-backs a robot keeps asking for until its log decides them
DEFAULT_RETURN_FACTOR = 2.0


def return_id(task_id: str, robot: str, subtasks: Sequence[int]) -> str:
    """The task id of ``robot``'s hand-back of ``subtasks`` of ``task_id`` (every robot computes the same one:
    a second proposal of it is a duplicate the ledger ignores)."""
    rid = f"{task_id}/back-{robot}-{'.'.join(str(j) for j in sorted(subtasks))}"
    if len(rid) <= 80:
        return rid
    h = hashlib.sha256(rid.encode()).hexdigest()[:12]
    return f"{task_id[:50]}/back-{h}"


# ------------------------------------------------------------------------------------------ the decision (worker)
def blocked_model(model: Any, moves: Sequence[tuple[str, str]]) -> Any:
    """``model`` without the moves ``(origin, target)`` (every capability state of ``origin`` loses its
    successors in ``target``); the same states, so a plan found on it is a plan of ``model``."""
    if not moves:
        return model
    gone = set(moves)
    regions = model.regions_of
    succ = [[(j, c) for j, c in row if (regions[i], regions[j]) not in gone or regions[i] == regions[j]]
            for i, row in enumerate(model.succ)]
    return dataclasses.replace(model, succ=succ, _cache={})


@dataclass
class Decision:
    """What the re-plan found: the components kept (indices of the snapshot's), the behaviour for them (None:
    none exists), the sub-tasks handed back (task id -> indices) and the costs compared."""

    keep: list[int]
    plan: Any
    returned: dict[str, list[int]] = field(default_factory=dict)
    cost_before: float | None = None
    cost_after: float | None = None
    cost_all: float | None = None  # the re-planned cost keeping every sub-task (None: infeasible)
    limit: float | None = None


def _solve(planner: Any, model: Any, snapshot: Any, keep: list[int]) -> tuple[Any, float]:
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.nodes.cancellation import _project
    from taskupdate_ros.nodes.scenario_planner import tables_under_budget

    st = snapshot if len(keep) == len(snapshot.automata) else _project(snapshot, keep)
    snap = dataclasses.replace(st, roles=["current"] * len(st.automata))
    try:
        tables = tables_under_budget(model, snap, [], planner.suffix_weight, getattr(planner, "method", "shared"),
                                     planner.budget)
    except TaskUpdateError:
        return None, math.inf
    plan = tables.behaviors.get(frozenset())
    return plan, (float(plan.cost) if plan is not None else math.inf)


def decide(planner: Any, snapshot: Any, blocked: Sequence[tuple[str, str]], candidates: dict[int, tuple[str, int]],
           factor: float, cost_before: float | None, floor: float) -> Decision:
    """The behaviour from ``snapshot`` avoiding ``blocked`` moves, and the sub-tasks to hand back (see the module
    docstring).  ``candidates``: component index -> (task id, sub-task) of the team's sub-tasks it holds."""
    model = blocked_model(planner.model, blocked)
    keep = list(range(len(snapshot.automata)))
    plan, cost = _solve(planner, model, snapshot, keep)
    limit = factor * max(cost_before or 0.0, floor)
    out = Decision(list(keep), plan, cost_before=cost_before, limit=round(limit, 6),
                   cost_all=None if plan is None else round(cost, 6))
    left = sorted(candidates)[:MAX_CANDIDATES]
    dropped: list[int] = []
    while (plan is None or cost > limit + 1e-9) and left:
        best: tuple[float, int, Any] | None = None
        for c in left:
            p, k = _solve(planner, model, snapshot, [i for i in keep if i != c])
            if best is None or k < best[0]:
                best = (k, c, p)
        assert best is not None
        cost, c, plan = best
        keep.remove(c)
        left.remove(c)
        dropped.append(c)
    chosen: dict[str, list[int]] = {}
    for c in dropped:
        tid, j = candidates[c]
        chosen.setdefault(tid, []).append(j)
    out.keep, out.plan, out.returned = keep, plan, {t: sorted(js) for t, js in chosen.items()}
    out.cost_after = None if plan is None else round(cost, 6)
    return out


# ------------------------------------------------------------------------------------------ the node's side
class HandBack:
    """One robot's hand-backs: requests sent until the log decides them, the commit applied on every robot."""

    def __init__(self, node: Any, factor: float = DEFAULT_RETURN_FACTOR) -> None:
        self.node = node
        self.factor = factor
        # return id -> (task, sub-tasks, reason, when last sent)
        self.requests: OrderedDict[str, tuple[str, list[int], str, float]] = OrderedDict()
        # handed back while another task was priced from a snapshot that still holds them: dropped once it is not
        self.deferred: dict[str, set[int]] = {}

    def candidates(self) -> dict[int, tuple[str, int]]:
        """Components of the planner's task that encode sub-tasks of team tasks this robot holds (main thread)."""
        from taskupdate_ros.nodes import cancellation

        node = self.node
        planner = node.planner
        cancellation.claim(planner, node.runner.current_task_of_behaviour)
        tags = getattr(planner, "tags", None) or []
        st = getattr(planner, "state", None)
        if st is None or len(tags) != len(st.automata):
            return {}
        out = {}
        for i, t in enumerate(tags):
            if t is None or t[0] is None:
                continue
            rec = node.book.get(str(t[0]))
            if rec is not None and rec.allocation is not None and int(t[1]) in node.runner.mine(rec):
                out[i] = (str(t[0]), int(t[1]))
        return out

    def adopt(self, snapshot: Any, d: Decision, reason: str) -> None:
        """The decision's behaviour, the handed-back components dropped; requests sent for them (main thread)."""
        from taskupdate_ros.nodes import cancellation
        from taskupdate_ros.synthesis import adopt

        node, planner = self.node, self.node.planner
        if not d.returned:
            return
        tags = planner.tags
        state = cancellation._project(snapshot, d.keep)
        planner.state = adopt(state, d.plan) if d.plan is not None else state
        planner.tags = [tags[i] for i in d.keep]
        planner._satisfied = None
        node.runner.last_prefix_complete = False
        for tid, subs in d.returned.items():
            cancellation._drop_assigned(planner, tid, node.runner.current_task_of_behaviour, set(subs))
            rid = return_id(tid, node.robot_id, subs)
            node.event("subtask_returned", f"{node.robot_id} hands sub-tasks {subs} of {tid} back to the team "
                       f"({reason}): remaining cost {d.cost_before} before, "
                       f"{'infeasible' if d.cost_all is None else d.cost_all} re-planned with them, "
                       f"{'infeasible' if d.cost_after is None else d.cost_after} without them (limit {d.limit}, "
                       f"return_factor {self.factor:g}); re-allocated as {rid} once "
                       "the team's log commits it", "warning", task_id=tid, subtasks=subs, reason=reason, return_id=rid,
                       cost_before=d.cost_before, cost_with=d.cost_all, cost_after=d.cost_after, limit=d.limit,
                       infeasible=d.cost_all is None, status="requested")
            self.requests[rid] = (tid, list(subs), reason[:400], -math.inf)
            while len(self.requests) > MAX_REQUESTS:
                self.requests.popitem(last=False)
            if node.book.current is not None:  # (that task's behaviour will bring their automata back)
                self.deferred.setdefault(tid, set()).update(subs)
        self.tick()

    def tick(self) -> None:
        """Send each undecided request (again every token_retry: a lost one, a new leader); drop what was handed
        back while a task was priced once none is."""
        node = self.node
        if self.deferred and node.book.current is None:
            deferred, self.deferred = self.deferred, {}
            for tid, js in deferred.items():
                self._drop_still_held(tid, sorted(js))
        if not self.requests:
            return
        now = node.t.monotonic()
        for rid, (tid, subs, reason, at) in list(self.requests.items()):
            if node.order.ledger.task(rid) is not None:
                continue  # decided: _committed removes it
            if now - at < node.config.token_retry:
                continue
            sent = node._publish("subtask_return", robot=node.robot_id, task_id=tid, subtasks=subs, reason=reason)
            self.requests[rid] = (tid, subs, reason, now)
            if sent is not None:
                self.on_request(*sent)  # (my own request: the leader may be me)

    def on_request(self, msg: dict[str, Any], text: str | None) -> None:
        """A robot's signed request: offered to the log (the leader proposes it).  The robot is the signer; what
        it holds is the ledger's to check."""
        from taskupdate_ros.consensus import ReturnSubtasks
        from taskupdate_ros.errors import MessageError

        if msg["robot"] != msg["sender"]:
            raise MessageError(f"subtask_return for {msg['robot']!r} sent by {msg['sender']!r}")
        subs = tuple(sorted(set(msg["subtasks"])))
        self.node.order.offer_return(ReturnSubtasks(return_id(msg["task_id"], msg["sender"], subs), msg["task_id"],
                                                    msg["sender"], subs, str(msg.get("reason") or "")))

    def committed(self, c: Any, out: Any, inherited: bool) -> None:
        """The log decided a hand-back (every robot, in log order)."""
        node = self.node
        mine = c.robot == node.robot_id
        if mine:
            self.requests.pop(c.task_id, None)
        if out.status == "admitted":
            if mine:
                self._drop_still_held(c.origin, list(c.subtasks))
            if not inherited:
                node.event("return_committed", f"the team's log holds {c.robot}'s hand-back of sub-tasks "
                           f"{list(c.subtasks)} of {c.origin} (entry {out.index}: {c.reason}); re-allocated among the "
                           f"team without {c.robot} as {c.task_id}", "warning", task_id=c.task_id, origin_task=c.origin,
                           robot=c.robot, subtasks=list(c.subtasks), reason=c.reason, index=out.index)
        elif out.status == "refused" and mine and not inherited:
            node.event("return_refused", f"the team's log refused {node.robot_id}'s hand-back of sub-tasks "
                       f"{list(c.subtasks)} of {c.origin}: {out.reason}", "warning", task_id=c.origin,
                       subtasks=list(c.subtasks), reason=out.reason)

    def _drop_still_held(self, task_id: str, subs: list[int]) -> None:
        """The returning robot: components of those sub-tasks still in its task (it handed back from an earlier
        life, or a behaviour switch kept them) are dropped now."""
        from taskupdate_ros.nodes import cancellation

        node = self.node
        planner = node.planner
        if getattr(planner, "state", None) is None:
            return
        if node.book.current is not None:  # a task is priced from a snapshot with them: dropped after it
            self.deferred.setdefault(task_id, set()).update(subs)
            return
        cancellation.claim(planner, node.runner.current_task_of_behaviour)
        comps = cancellation.components_of(planner, task_id, set(subs))
        cancellation._drop_assigned(planner, task_id, node.runner.current_task_of_behaviour, set(subs))
        if comps:
            cancellation.drop_components(planner, comps)
            node.runner.last_prefix_complete = False
