"""The result of an allocation algorithm, and helpers shared by the algorithms.

An :class:`Allocation` says, for every new sub-task, which robot does it (``alpha``, ``None`` for a
sub-task nobody takes), every robot's set of sub-tasks and its cost Γ_i(p_i), the total cost
Σ_i Γ_i(p_i) (robots that take nothing still pay Γ_i(∅), their current task alone: that is the
paper's objective) and the sub-tasks left unassigned.  ``to_json()`` is exactly the object printed by
``taskupdate plan --json`` and carried by the allocation message.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.tables import INF, RobotTables

ALGORITHMS = ("token", "optimal", "exhaustive", "team")


class AllocationError(TaskUpdateError, ValueError):
    """Inconsistent allocation input (tables of different m, duplicate robots, bad allocation JSON)."""


def _json_cost(c: float) -> float | None:
    return c if math.isfinite(c) else None


def _cost_from_json(c: Any) -> float:
    if c is None:
        return INF
    if isinstance(c, bool) or not isinstance(c, (int, float)):
        raise AllocationError(f"cost must be a number or null, got {c!r}")
    return float(c)


@dataclass
class Allocation:
    """α, per-robot sub-tasks and costs, total cost, unassigned sub-tasks and timings (seconds per phase)."""

    algorithm: str
    alpha: list[str | None]
    assignments: dict[str, list[int]]
    costs: dict[str, float]
    total_cost: float
    unassigned: list[int]
    timings: dict[str, float] = field(default_factory=dict)
    timed_out: bool = False  # exhaustive only: the time limit stopped the enumeration (best found so far)

    @property
    def m(self) -> int:
        return len(self.alpha)

    @property
    def complete(self) -> bool:
        return not self.unassigned

    def to_json(self) -> dict[str, Any]:
        """``{"algorithm", "alpha", "assignments", "costs", "total_cost", "unassigned", "timings"}``; ∞ is null."""
        return {
            "algorithm": self.algorithm,
            "alpha": list(self.alpha),
            "assignments": {r: list(p) for r, p in self.assignments.items()},
            "costs": {r: _json_cost(c) for r, c in self.costs.items()},
            "total_cost": _json_cost(self.total_cost),
            "unassigned": list(self.unassigned),
            "timings": dict(self.timings),
        }

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> Allocation:
        """Inverse of :meth:`to_json`; raises :class:`AllocationError` on malformed input."""
        if not isinstance(data, Mapping):
            raise AllocationError("allocation must be a JSON object")
        missing = [k for k in ("algorithm", "alpha", "assignments", "costs", "total_cost", "unassigned")
                   if k not in data]
        if missing:
            raise AllocationError(f"allocation lacks {', '.join(missing)}")
        alpha = data["alpha"]
        if not isinstance(alpha, list) or any(a is not None and not isinstance(a, str) for a in alpha):
            raise AllocationError("alpha must be a list of robot ids or null")
        if not isinstance(data["assignments"], Mapping) or not isinstance(data["costs"], Mapping):
            raise AllocationError("assignments and costs must be objects")
        assignments = {str(r): [int(j) for j in p] for r, p in data["assignments"].items()}
        costs = {str(r): _cost_from_json(c) for r, c in data["costs"].items()}
        timings = {str(k): float(v) for k, v in dict(data.get("timings") or {}).items()}
        alloc = Allocation(str(data["algorithm"]), list(alpha), assignments, costs,
                           _cost_from_json(data["total_cost"]), [int(j) for j in data["unassigned"]], timings)
        for j, a in enumerate(alpha):
            if a is not None and j not in assignments.get(a, []):
                raise AllocationError(f"alpha[{j}] = {a!r} but {a!r} is not assigned sub-task {j}")
        if sorted(j for j, a in enumerate(alpha) if a is None) != sorted(alloc.unassigned):
            raise AllocationError("unassigned does not match the null entries of alpha")
        return alloc

    def describe(self, subtasks: Sequence[str] | None = None) -> str:
        """Human-readable text: α, each robot's sub-tasks and cost, total, unassigned, timings."""
        note = " (time limit reached: best found so far)" if self.timed_out else ""
        lines = [f"algorithm: {self.algorithm}{note}",
                 "alpha: [" + ", ".join(a if a is not None else "-" for a in self.alpha) + "]"]
        width = max((len(r) for r in self.assignments), default=5)
        for r, p in self.assignments.items():
            names = ", ".join(str(j) if subtasks is None else f"{j}: {subtasks[j]}" for j in p) or "(none)"
            lines.append(f"  {r:<{width}}  cost {_fmt(self.costs.get(r, INF)):>9}  sub-tasks {names}")
        lines.append(f"total cost: {_fmt(self.total_cost)}")
        if self.unassigned:
            lines.append("unassigned (no robot can take them): " + ", ".join(str(j) for j in self.unassigned))
        if self.timings:
            lines.append("time per phase: " + ", ".join(f"{k} {v:.3f} s" for k, v in self.timings.items()))
        return "\n".join(lines)


def _fmt(c: float) -> str:
    return f"{c:.3f}" if math.isfinite(c) else "inf"


# --- helpers shared by the algorithms -------------------------------------------------------------

def check_tables(tables_list: Sequence[RobotTables]) -> int:
    """Validate a team's tables (same m, unique robot ids); return m."""
    if not tables_list:
        raise AllocationError("no robots to allocate to")
    ms = {t.m for t in tables_list}
    if len(ms) != 1:
        raise AllocationError(f"tables disagree on the number of sub-tasks: {sorted(ms)}")
    ids = [t.robot for t in tables_list]
    if len(set(ids)) != len(ids):
        raise AllocationError(f"duplicate robot ids in {ids}")
    return ms.pop()


def to_mask(subset: Iterable[int]) -> int:
    mask = 0
    for j in subset:
        mask |= 1 << j
    return mask


def from_mask(mask: int) -> list[int]:
    out, j = [], 0
    while mask:
        if mask & 1:
            out.append(j)
        mask >>= 1
        j += 1
    return out


def cost_vector(tables: RobotTables) -> list[float]:
    """Γ_i as a list indexed by bitmask (bit j = sub-task j); absent subsets are ∞."""
    vec = [INF] * (1 << tables.m)
    for s, c in tables.costs.items():
        vec[to_mask(s)] = float(c)
    return vec


def allocation_from_alpha(algorithm: str, alpha: Sequence[str | None], tables_list: Sequence[RobotTables],
                          timings: Mapping[str, float] | None = None, timed_out: bool = False) -> Allocation:
    """Build the :class:`Allocation` of α over the given robots (every robot listed, empty sets included)."""
    assignments: dict[str, list[int]] = {t.robot: [] for t in tables_list}
    for j, r in enumerate(alpha):
        if r is not None:
            if r not in assignments:
                raise AllocationError(f"alpha[{j}] names unknown robot {r!r}")
            assignments[r].append(j)
    costs = {t.robot: t.cost(assignments[t.robot]) for t in tables_list}
    total = math.fsum(costs.values()) if all(math.isfinite(c) for c in costs.values()) else INF
    unassigned = [j for j, r in enumerate(alpha) if r is None]
    return Allocation(algorithm, list(alpha), assignments, costs, total, unassigned, dict(timings or {}), timed_out)
