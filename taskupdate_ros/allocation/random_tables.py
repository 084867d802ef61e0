"""Random cost tables with the structure synthesis produces, for tests and allocation benchmarks.

Properties kept (they hold for every table synthesis computes):
- Γ(S) is finite only if every sub-task of S has ζ = 1, and every subset of a feasible set is feasible
  (an infeasible set makes every superset infeasible);
- cost never decreases when a sub-task is added (monotone);
- costs are non-additive: a set can cost less than the sum of its parts (shared travel).
"""

from __future__ import annotations

import random
from itertools import combinations
from typing import Any

from taskupdate_ros.tables import RobotTables


def random_tables(rng: random.Random, robot: str, m: int, p_able: float = 0.6, p_conflict: float = 0.1,
                  integer: bool = False) -> RobotTables:
    """One robot's tables: ζ_j = 1 with probability ``p_able``; each set of >= 2 feasible sub-tasks is
    made infeasible with probability ``p_conflict`` (with all its supersets); costs are a base cost plus
    a discounted sum of per-sub-task costs, made monotone.  ``integer`` draws small integer costs (ties)."""
    zeta = [1 if rng.random() < p_able else 0 for _ in range(m)]
    able = [j for j in range(m) if zeta[j]]

    def draw(lo: float, hi: float) -> float:
        return float(rng.randint(int(lo), int(hi))) if integer else rng.uniform(lo, hi)

    base = draw(0, 10)
    weight = {j: draw(1, 6) for j in able}
    costs: dict[frozenset[int], float] = {frozenset(): base}
    for size in range(1, len(able) + 1):
        for combo in combinations(able, size):
            s = frozenset(combo)
            if any(s - {j} not in costs for j in s):
                continue  # a subset is infeasible
            if size >= 2 and rng.random() < p_conflict:
                continue
            raw = base + sum(weight[j] for j in s) * (1.0 if size == 1 else rng.uniform(0.5, 1.0))
            if integer:
                raw = float(round(raw))
            costs[s] = max([raw] + [costs[s - {j}] for j in s])
    return RobotTables(robot, m, zeta, costs)


def random_team(rng: random.Random, n: int, m: int, **kwargs: Any) -> list[RobotTables]:
    return [random_tables(rng, f"r{i}", m, **kwargs) for i in range(n)]
