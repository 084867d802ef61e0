"""Alg. 1 + Alg. 2: satisfiability vector ζ_i and cost table Γ_i of one robot.

``compute_tables(model, exec_state, subtasks, suffix_weight)``:

1. Γ(∅) and ζ_j / Γ({j}) by single searches (one-target joint searches sharing one
   :class:`~.joint.JointContext`; the reference solver :func:`~.lasso.min_lasso` where such a search
   is over ``state_budget`` and for the per-subset methods).
2. For the feasible sub-tasks Y = {j : ζ_j = 1}, every subset of Y with two or more
   elements from ONE search over a joint space (:func:`~.joint.joint_search`, PAPER_NOTES 11);
   its plans are built when asked for (:class:`~.joint.Behaviors`).
3. If the joint space exceeds ``state_budget`` states, fall back to a level-wise
   per-subset search that skips every subset with an infeasible sub-subset.

The joint searches run on the compiled kernel (``synthesis/_jointc.c``) where it is built, on the
pure-Python reference loop otherwise (same tables and plans; :mod:`.kernel`).

Costs never decrease when a sub-task is added (the cost definition is monotone), and a
subset that contains an infeasible one is infeasible.
"""

from __future__ import annotations

import contextlib
import gc
import itertools
import math
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

from taskupdate_ros.errors import InputError
from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.execution import ExecutionState
from taskupdate_ros.synthesis.joint import Behaviors, JointContext, Record, joint_search
from taskupdate_ros.synthesis.lasso import min_lasso
from taskupdate_ros.synthesis.plan import Plan
from taskupdate_ros.tables import RobotTables

INF = math.inf
# Joint states before the level-wise fallback.  Measured: ~400 B a joint state (a 1.74M-state search,
# 10 sub-tasks of which 2 recurrences on 3 capabilities, peaks at 678 MiB and takes 45 s), so 8M states
# stay within ~3.5 GiB; the level-wise fallback is far slower (that robot: > 20 min at a 1M budget).
DEFAULT_STATE_BUDGET = 8_000_000
METHODS = ("shared", "levelwise", "reference")  # compute_tables(method=...)


def as_buchi(sub: Buchi | str) -> Buchi:
    if isinstance(sub, Buchi):
        return sub
    from taskupdate_ros.synthesis.api import translate_cached

    return translate_cached(sub)


def solve_subset(model: RobotModel, exec_state: ExecutionState, subtasks: Sequence[Buchi], subset: Iterable[int],
                 suffix_weight: float = 0.0) -> Plan | None:
    """Reference: the best plan for the current task plus the sub-tasks in ``subset`` (one search)."""
    chosen = sorted(subset)
    autos = list(exec_state.automata) + [subtasks[j] for j in chosen]
    cont: list[int | Sequence[int] | None] = [*exec_state.consistent(), *([None] * len(chosen))]
    roles: list[Any] = ["current"] * len(exec_state.automata) + chosen
    return min_lasso(model, exec_state.robot_state, autos, cont, suffix_weight, roles)


@contextlib.contextmanager
def _no_cyclic_gc() -> Iterator[None]:
    """The cyclic garbage collector off for the duration (on again if it was): synthesis allocates
    hundreds of thousands of small tuples that are no cycles, and the collector's passes over them cost
    10-15% of a table computation (measured).  Reference counting frees them as usual."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def compute_tables(model: RobotModel, exec_state: ExecutionState, subtasks: Sequence[Buchi | str],
                   suffix_weight: float = 0.0, *, method: str = "shared",
                   state_budget: int = DEFAULT_STATE_BUDGET, stats: dict[str, Any] | None = None,
                   kernel: bool | None = None) -> RobotTables:
    """ζ_i, Γ_i and the behaviour for every feasible subset, from the snapshot ``exec_state``.

    ``method``: ``"shared"`` (joint search, the default), ``"levelwise"`` (per-subset
    searches with superset pruning) or ``"reference"`` (per-subset searches of every subset
    of the feasible sub-tasks, no pruning: for tests).  ``kernel`` (``"shared"``): None runs the joint
    searches on the compiled kernel where it loads, False on the pure-Python reference loop, True requires
    the kernel (the same tables and plans either way).  A bad argument is an :class:`InputError` before any
    search starts.
    """
    if method not in METHODS:
        raise InputError(f"compute_tables: unknown method {method!r} ({', '.join(METHODS)})")
    if not (isinstance(suffix_weight, (int, float)) and math.isfinite(suffix_weight) and suffix_weight >= 0):
        raise InputError(f"compute_tables: suffix_weight must be a finite number >= 0, got {suffix_weight!r}")
    if isinstance(state_budget, bool) or not isinstance(state_budget, int) or state_budget < 1:
        raise InputError(f"compute_tables: state_budget must be a positive integer, got {state_budget!r}")
    with _no_cyclic_gc():
        return _compute_tables(model, exec_state, subtasks, suffix_weight, method, state_budget, stats, kernel)


def _compute_tables(model: RobotModel, exec_state: ExecutionState, subtasks: Sequence[Buchi | str],
                    suffix_weight: float, method: str, state_budget: int, stats: dict[str, Any] | None,
                    kernel: bool | None) -> RobotTables:
    subs = [as_buchi(s) for s in subtasks]
    m = len(subs)
    w = suffix_weight
    costs: dict[frozenset[int], float] = {}
    behaviors = Behaviors()
    st = stats if stats is not None else {}
    st.setdefault("searches", 0)

    def record(subset: frozenset[int], plan: Plan | None) -> None:
        costs[subset] = round(plan.cost, 9) if plan is not None else INF  # no float noise like 4.6000000000000005
        if plan is not None:
            behaviors.add(subset, plan)

    zeta = [0] * m
    ctx = JointContext(model, exec_state, subs, w, kernel) if method == "shared" else None
    base = _single(ctx, model, exec_state, subs, [], w, state_budget)
    st["searches"] += 1
    record(frozenset(), base)
    for j in range(m):
        plan = _single(ctx, model, exec_state, subs, [j], w, state_budget) if base is not None else None
        st["searches"] += 1
        record(frozenset([j]), plan)
        zeta[j] = int(plan is not None)
    Y = [j for j in range(m) if zeta[j]]
    st["method"] = method
    if len(Y) >= 2:
        if method == "shared":
            assert ctx is not None
            js = joint_search(ctx, Y, state_budget, st)
            if js is not None:
                for t, T, cost in js.results():
                    costs[T] = round(cost, 9) if cost is not None else INF
                    if cost is not None:
                        behaviors.add_lazy(T, js, t)
            else:
                st["method"] = "levelwise (joint space over budget)"
                _levelwise(model, exec_state, subs, Y, w, costs, record, st)
        elif method == "levelwise":
            _levelwise(model, exec_state, subs, Y, w, costs, record, st)
        else:  # "reference"
            for k in range(2, len(Y) + 1):
                for combo in itertools.combinations(Y, k):
                    record(frozenset(combo), solve_subset(model, exec_state, subs, combo, w))
                    st["searches"] += 1
    return RobotTables(model.name, m, zeta, costs, behaviors)


def _single(ctx: JointContext | None, model: RobotModel, exec_state: ExecutionState, subs: Sequence[Buchi],
            Y: list[int], w: float, state_budget: int) -> Plan | None:
    """Γ(∅) (``Y = []``) or Γ({j}) (``Y = [j]``): a joint search of one target where ``ctx`` is given,
    the reference solver otherwise and where that search is over budget."""
    if ctx is not None:
        js = ctx.search(Y, [(1 << len(Y)) - 1], state_budget)
        if js.ok:
            out: list[Plan | None] = []
            js.record_all(lambda _T, plan: out.append(plan))
            return out[0]
    return solve_subset(model, exec_state, subs, Y, w)


def _levelwise(model: RobotModel, exec_state: ExecutionState, subs: Sequence[Buchi], Y: Sequence[int], w: float,
               costs: dict[frozenset[int], float], record: Record, st: dict[str, Any]) -> None:
    for k in range(2, len(Y) + 1):
        for T in itertools.combinations(Y, k):
            if any(not math.isfinite(costs.get(frozenset(T) - {j}, INF)) for j in T):
                continue  # an infeasible sub-subset: infeasible, skipped (absent from costs)
            record(frozenset(T), solve_subset(model, exec_state, subs, T, w))
            st["searches"] += 1
