"""The team's default allocation: the exact optimum at the last token holder when it fits a time budget,
otherwise the token's result improved by local search.

The last holder of the token (Alg. 3) has every robot's tables, so it can price any assignment.  The
exact optimum (:mod:`.optimal`, O(n·3^m)) takes about 0.15 s at n = 20, m = 10 on this machine; its
running time is predictable from n·3^m, so :func:`team_allocate` runs it whenever the estimate fits
``time_budget`` (default 1 s: every point of both experiment sweeps, m ≤ 10, n ≤ 20) and otherwise
improves the token's allocation by first-improvement local search (move one sub-task to another
robot; swap two sub-tasks between robots; every robot's set stays feasible) until no move helps or
the budget is spent.  Either way the result is never worse than the token's: the comparison is by
(unassigned sub-tasks, total cost), as in the nodes' ``token+optimal`` mode.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace

from taskupdate_ros.allocation.optimal import MAX_M, optimal_allocate
from taskupdate_ros.allocation.result import Allocation, allocation_from_alpha, check_tables, cost_vector
from taskupdate_ros.allocation.token import token_allocate
from taskupdate_ros.tables import RobotTables

SECONDS_PER_PAIR = 1.3e-7  # measured: n = 20, m = 10 (20 x 3^10 = 1.2M submask pairs) in about 0.15 s
DEFAULT_TIME_BUDGET = 1.0


def optimal_fits(n: int, m: int, time_budget: float = DEFAULT_TIME_BUDGET) -> bool:
    """Is the exact optimum's estimated running time (n·3^m submask pairs) within ``time_budget``?"""
    return m <= MAX_M and n * 3 ** m * SECONDS_PER_PAIR * 3 <= time_budget  # x3: a loaded machine


def _key(a: Allocation) -> tuple[int, float]:
    return len(a.unassigned), a.total_cost


def team_allocate(tables_list: Sequence[RobotTables], token: Allocation | None = None,
                  time_budget: float = DEFAULT_TIME_BUDGET) -> Allocation:
    """The default allocation (module docstring).  ``token``: the token's result (computed if None).

    ``algorithm`` is ``"optimal"`` when the exact optimum ran and won, ``"token+improved"`` when local
    search improved the token's result, else ``"token"``; timing phase ``allocation``.
    """
    m = check_tables(tables_list)
    t0 = time.perf_counter()
    if token is None:
        token = token_allocate(tables_list)
    if optimal_fits(len(tables_list), m, time_budget):
        best = optimal_allocate(tables_list)
        if _key(best) >= _key(token):
            best = token
    else:
        best = improve(tables_list, token, t0 + time_budget)
    return replace(best, timings={**best.timings, "allocation": time.perf_counter() - t0})


def improve(tables_list: Sequence[RobotTables], start: Allocation, deadline: float) -> Allocation:
    """First-improvement local search from ``start`` (moves, then swaps) until none helps or ``deadline``
    (one whole pass at least)."""
    robots = [t.robot for t in tables_list]
    vec = [cost_vector(t) for t in tables_list]
    index = {r: i for i, r in enumerate(robots)}
    held = [0] * len(robots)
    for j, r in enumerate(start.alpha):
        if r is not None:
            held[index[r]] |= 1 << j
    m = len(start.alpha)
    changed, any_change, passes = True, False, 0
    while changed and (passes == 0 or time.perf_counter() < deadline):
        passes += 1
        changed = False
        for j in range(m):  # moves: sub-task j from its robot a to robot b (or from nobody to b)
            bit = 1 << j
            a = next((i for i, h in enumerate(held) if h & bit), None)
            for b in range(len(robots)):
                if b == a:
                    continue
                nb = held[b] | bit
                if a is None:
                    if math.isfinite(vec[b][nb]):  # assigns one more sub-task: always better
                        held[b] = nb
                        changed = any_change = True
                        break
                    continue
                na = held[a] & ~bit
                delta = vec[a][na] + vec[b][nb] - vec[a][held[a]] - vec[b][held[b]]
                if delta < -1e-12:
                    held[a], held[b] = na, nb
                    changed = any_change = True
                    break
        for j in range(m):  # swaps: j (on ra) and k (on rb) change robots
            ra = next((i for i, h in enumerate(held) if h >> j & 1), None)
            if ra is None:
                continue
            for k in range(j + 1, m):
                rb = next((i for i, h in enumerate(held) if h >> k & 1), None)
                if rb is None or rb == ra:
                    continue
                na = (held[ra] & ~(1 << j)) | 1 << k
                nb = (held[rb] & ~(1 << k)) | 1 << j
                delta = vec[ra][na] + vec[rb][nb] - vec[ra][held[ra]] - vec[rb][held[rb]]
                if delta < -1e-12:
                    held[ra], held[rb] = na, nb
                    changed = any_change = True
                    break
            if passes > 1 and time.perf_counter() >= deadline:
                break
    if not any_change:
        return start
    alpha: list[str | None] = [None] * m
    for i, h in enumerate(held):
        for j in range(m):
            if h >> j & 1:
                alpha[j] = robots[i]
    out = allocation_from_alpha("token+improved", alpha, tables_list, dict(start.timings))
    return out if _key(out) < _key(start) else start
