"""Satisfiability vector and cost table of one robot: the interface between synthesis and allocation.

ζ_i (``zeta``) says which single new sub-tasks robot i can add to its current task;
Γ_i (``costs``) maps a set of sub-task indices to the cost of the robot's best behaviour
that satisfies its remaining current task and all of them.  The empty set is the current
task alone.  Infeasible sets cost ``math.inf``; a set absent from ``costs`` is infeasible
too (synthesis prunes supersets of infeasible sets and never stores them).

On the wire (JSON) a subset is keyed by its sorted 0-based indices joined with commas
(``""``, ``"0"``, ``"0,2"``) and an infeasible cost is ``null``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.errors import InputError

INF = math.inf
Subset = frozenset[int]


def subset_key(subset: Iterable[int]) -> str:
    """Canonical text key of a subset: ``{2, 0} -> "0,2"``, ``{} -> ""``."""
    return ",".join(str(i) for i in sorted(subset))


def parse_subset_key(key: str) -> Subset:
    """Inverse of :func:`subset_key`; raises ``ValueError`` (:class:`InputError` or int's own) on anything else."""
    key = key.strip()
    if not key:
        return frozenset()
    items = [int(p) for p in key.split(",")]
    if any(i < 0 for i in items) or len(set(items)) != len(items):
        raise InputError(f"bad subset key {key!r}")
    return frozenset(items)


@dataclass
class RobotTables:
    """ζ_i and Γ_i of one robot for one new task of ``m`` sub-tasks."""

    robot: str
    m: int
    zeta: list[int]
    costs: dict[Subset, float]
    # synthesis plans, not sent on the wire (a mapping: synthesis builds most of them when first asked for)
    behaviors: Mapping[Subset, Any] = field(default_factory=dict)

    def cost(self, subset: Iterable[int]) -> float:
        """Γ_i(subset); ``inf`` if infeasible or never computed (pruned)."""
        return self.costs.get(frozenset(subset), INF)

    def feasible(self, subset: Iterable[int]) -> bool:
        return math.isfinite(self.cost(subset))

    def feasible_subsets(self) -> list[Subset]:
        return sorted((s for s, c in self.costs.items() if math.isfinite(c)), key=lambda s: (len(s), sorted(s)))

    def costs_json(self) -> dict[str, float | None]:
        return {subset_key(s): (c if math.isfinite(c) else None)
                for s, c in sorted(self.costs.items(), key=lambda kv: (len(kv[0]), sorted(kv[0])))}

    def to_json(self) -> dict[str, Any]:
        return {"robot": self.robot, "m": self.m, "zeta": list(self.zeta), "costs": self.costs_json()}

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> RobotTables:
        m = int(data["m"])
        costs: dict[Subset, float] = {}
        for key, c in dict(data["costs"]).items():
            s = parse_subset_key(key)
            if any(i >= m for i in s):
                raise InputError(f"subset {key!r} names a sub-task beyond m={m}")
            costs[s] = INF if c is None else float(c)
        zeta = [int(z) for z in data["zeta"]]
        if len(zeta) != m:
            raise InputError(f"zeta has {len(zeta)} entries for m={m}")
        return RobotTables(str(data["robot"]), m, zeta, costs)
