"""The reference solver: the minimum-cost valid lasso of one product, as a :class:`~.plan.Plan`.

:func:`min_lasso` is :func:`~.search.dijkstra` over ``(product state, mask of automata that have
visited acceptance)`` for the prefix; every state whose mask is full is a candidate ``q*``, in
increasing prefix cost, and :class:`~.cycles.CycleCache` gives its cycle.  The cycle search is a
Dijkstra over ``(product state, mask of acceptance sets visited on the cycle)``: the
degeneralization of the generalized Büchi condition that is exact for the cheapest cycle (an
ordered 0..r counter would only find cycles meeting the sets in order within one turn).  With a
cycle weight ``w > 0`` the search goes on while a cheaper prefix could still give a cheaper total.
:func:`build_plan` turns a prefix and a cycle into a plan (the joint search of :mod:`.joint` uses
it too).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.cycles import Cycle, CycleCache
from taskupdate_ros.synthesis.plan import Plan, make_steps
from taskupdate_ros.synthesis.product import Masked, Product, State, view
from taskupdate_ros.synthesis.search import dijkstra, rebuild_path


def build_plan(model: RobotModel, prefix_states: Sequence[State], prefix_costs: Sequence[float],
               cycle: Cycle, automata: Sequence[Buchi], roles: Sequence[Any], suffix_weight: float) -> Plan:
    """A :class:`Plan` from a prefix path ending at ``q*`` (included) and a cycle through ``q*``."""
    pre_states = list(prefix_states[:-1])
    pcost = prefix_costs[-1]
    _, cstates, ccosts = cycle
    prefix = make_steps(model, [p[0] for p in pre_states], prefix_costs[:-1], [p[1] for p in pre_states])
    cyc = make_steps(model, [p[0] for p in cstates], [pcost + c for c in ccosts], [p[1] for p in cstates])
    turn, period = _turn(model, cycle)
    return Plan(model.name, prefix, cyc, pcost, turn, suffix_weight, list(automata), list(roles), period)


def _turn(model: RobotModel, cycle: Cycle) -> tuple[float, float | None]:
    """A cycle's turn (closing move included) and period cost (None unless it is a cycle of stays)."""
    ccost, cstates, ccosts = cycle
    last, first = cstates[-1][0], cstates[0][0]
    turn = ccosts[-1] + min(c for s2, c in model.succ[last] if s2 == first)
    period = None if abs(turn - ccost) <= 1e-9 else ccost  # a cycle of stays: the cycle's cost is one stay's
    return turn, period


def lasso_cost(model: RobotModel, prefix_cost: float, cycle: Cycle, suffix_weight: float) -> float:
    """``build_plan(...).cost`` without building the plan (the same arithmetic)."""
    if not suffix_weight:
        return prefix_cost
    turn, period = _turn(model, cycle)
    return prefix_cost + suffix_weight * (turn if period is None else period)


def min_lasso(model: RobotModel, start: int, automata: Sequence[Buchi],
              continuing: Sequence[int | Sequence[int] | None], suffix_weight: float = 0.0,
              roles: Sequence[Any] | None = None) -> Plan | None:
    """Reference solver: the minimum-cost valid lasso of ``model x automata`` from ``start``.

    ``continuing[i]`` is the state automaton ``i`` is already in at ``start`` (the current
    task, continuing its run) or the set of states it may be in (all history-consistent ones: the
    search starts from every combination), or ``None`` for an automaton that starts at ``start`` and
    reads ``L(start)`` first (a new sub-task).  Returns None if there is no valid lasso.
    """
    prod = Product(model, [view(model, b) for b in automata])
    cycles = CycleCache(model, prod.views, suffix_weight)
    all_idx = list(range(len(automata)))
    full = prod.full
    w = suffix_weight
    best: list[tuple[float, Masked, Cycle]] = []  # the best lasso so far (at most one)

    def candidate(node: Masked, d: float) -> bool:
        """Price ``node`` as q*; true stops the search (nothing cheaper can follow)."""
        if best and d >= best[0][0]:
            return True
        q, m = node
        if m == full:
            cyc = cycles.cycle(q[0], q[1], all_idx)
            if cyc is not None:
                total = d + w * cyc[0] if w else d
                if not best or total < best[0][0]:
                    best[:] = [(total, node, cyc)]
                if not w:
                    return True
        return False

    sources = [((q, prod.acc_mask(q[1])), 0.0) for q in prod.initial_states(start, continuing)]
    dist, pred, _ = dijkstra(sources, prod.masked_successors, goal=candidate)
    if not best:
        return None
    _, node, cyc = best[0]
    path = rebuild_path(pred, node)
    return build_plan(model, [p[0] for p in path], [dist[p] for p in path], cyc, automata,
                      list(roles) if roles is not None else ["current"] * len(automata), suffix_weight)
