"""The exact optimum over the cost tables: a dynamic program over subsets, O(n·3^m) (PAPER_NOTES 8).

Minimize Σ_i Γ_i(p_i) over assignments of sub-tasks to robots (each sub-task to at most one robot,
the empty set allowed).  Layer r of the program, f_r[S], is the cheapest way for robots 0..r-1 to
hold exactly the set S between them:

    f_0[∅] = 0,   f_{r+1}[S] = min_{T ⊆ S} f_r[S \\ T] + Γ_r(T)

enumerating the submasks T of every S (3^m pairs per robot).  The sets are ints used as bitmasks and
each layer is computed with ``min(map(add, ...))`` over precomputed submask lists, so the inner loop
runs in C.  The answer is the set S* with f_n[S*] finite that has the most sub-tasks, cheapest
among those: the full set whenever a complete feasible assignment exists, otherwise as many
sub-tasks as possible are assigned and the rest reported unassigned.  The assignment is recovered
by walking the layers back.

Robots whose Γ_i(∅) is infinite (their current task alone is infeasible) cannot take part: they
hold nothing, their cost is reported as ∞, and so is the total.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from functools import lru_cache
from operator import add

from taskupdate_ros.allocation.result import Allocation, allocation_from_alpha, check_tables, cost_vector, from_mask
from taskupdate_ros.errors import InputError
from taskupdate_ros.tables import INF, RobotTables

MAX_M = 16  # 3^16 = 43M submask pairs: beyond that the program is not the right tool


@lru_cache(maxsize=4)
def _submask_lists(m: int) -> tuple[tuple[list[int], list[int]], ...]:
    """For every S: (submasks T of S, S ^ T), T from S down to 0."""
    out = []
    for s in range(1 << m):
        subs, rest = [], []
        t = s
        while True:
            subs.append(t)
            rest.append(s ^ t)
            if t == 0:
                break
            t = (t - 1) & s
        out.append((subs, rest))
    return tuple(out)


def optimal_masks(vectors: Sequence[Sequence[float]], m: int) -> tuple[list[int], float]:
    """The core program over cost vectors indexed by bitmask; returns (mask per robot, total)."""
    if m > MAX_M:
        raise InputError(f"optimal allocation supports m <= {MAX_M}, got {m}")
    size = 1 << m
    lists = _submask_lists(m)
    layers = [[0.0] + [INF] * (size - 1)]
    for vec in vectors:
        f = layers[-1]
        fget, cget = f.__getitem__, vec.__getitem__
        nxt = [min(map(add, map(fget, rest), map(cget, subs))) for subs, rest in lists]
        layers.append(nxt)
    final = layers[-1]
    best_s, best_key = 0, (1, INF)
    for s in range(size):
        c = final[s]
        if c < INF:
            key = (-s.bit_count(), c)
            if key < best_key:
                best_s, best_key = s, key
    if not math.isfinite(final[best_s]):
        return [0] * len(vectors), INF
    masks = [0] * len(vectors)
    s = best_s
    for r in range(len(vectors) - 1, -1, -1):
        f, vec, target = layers[r], vectors[r], layers[r + 1][s]
        subs, rest = lists[s]
        for t, u in zip(subs, rest, strict=True):
            if f[u] + vec[t] == target:
                masks[r] = t
                s = u
                break
        else:  # pragma: no cover - the layers were built from exactly these sums
            raise AssertionError("optimal: backtracking failed")
    return masks, final[best_s]


def optimal_allocate(tables_list: Sequence[RobotTables]) -> Allocation:
    """The exact optimum (see the module docstring); timing phase ``allocation``."""
    m = check_tables(tables_list)
    t0 = time.perf_counter()
    vectors = [cost_vector(t) for t in tables_list]
    able = [r for r, v in enumerate(vectors) if math.isfinite(v[0])]
    masks, _ = optimal_masks([vectors[r] for r in able], m)
    alpha: list[str | None] = [None] * m
    for r, mask in zip(able, masks, strict=True):
        for j in from_mask(mask):
            alpha[j] = tables_list[r].robot
    elapsed = time.perf_counter() - t0
    return allocation_from_alpha("optimal", alpha, tables_list, {"allocation": elapsed})
