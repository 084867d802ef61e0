"""What the robot node needs from the core, as one small interface (:class:`Planner`).

The node owns the protocol (messages, token, liveness, queueing); a planner owns the robot's behaviour:
it executes one step at a time, takes a snapshot of the execution state when a new task arrives,
computes ζ and Γ for that snapshot (slow: called in a worker thread, must not touch the live
execution state) and switches to the behaviour of the sub-task set the allocation assigned.

:class:`ScenarioPlanner` (in :mod:`taskupdate_ros.nodes.scenario_planner`) is the real one, on the
synthesis library; :class:`TablePlanner` serves fixed tables on a fixed route, for protocol tests.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from taskupdate_ros.budget import DEFAULT_BUDGET, Budget
from taskupdate_ros.tables import RobotTables, Subset


@dataclass
class ExecView:
    """What robot_state reports about execution (see msg_schemas/robot_state.schema.json)."""

    region: str | None
    actions: list[str]
    buchi_state: Any
    prefix: list[str]
    cycle: list[str]
    index: int  # position on prefix · cycle^ω
    assigned: list[int] = field(default_factory=list)
    satisfied: list[int] = field(default_factory=list)

    @property
    def prefix_complete(self) -> bool:
        return self.index >= len(self.prefix)

    @property
    def phase(self) -> str:
        if not self.cycle and not self.prefix:
            return "none"
        return "cycle" if self.prefix_complete else "prefix"


class Planner(Protocol):
    robot_id: str

    def view(self) -> ExecView: ...

    def advance(self) -> None:
        """Execute one step of the current behaviour."""

    def snapshot(self) -> Any:
        """The execution state a new task's tables are computed from (cheap; on the callback thread)."""

    def check_task(self, subtasks: Sequence[str]) -> None:
        """Raise TaskUpdateError if the sub-tasks are unusable (syntax, unknown propositions)."""

    def compute_tables(self, snapshot: Any, subtasks: Sequence[str]) -> RobotTables:
        """ζ, Γ (and behaviours) for the sub-tasks from ``snapshot``; slow, runs in a worker."""

    def switch_to(self, tables: RobotTables, subset: Sequence[int], subtasks: Sequence[str]) -> None:
        """Adopt the behaviour for ``subset`` (computed from the snapshot); execution resumes from it."""

    def set_budget(self, budget: Budget) -> None:
        """The budget of the next tables computed (a live ``ros2 param set``; tables under way keep theirs)."""


class TablePlanner:
    """A planner with fixed tables and a fixed route: the protocol without synthesis (tests, benchmarks).

    ``tables``: ``{subset_key: cost}`` (``"" -> Γ(∅)``); ``route``: regions the robot cycles through.
    Switching to a subset makes the behaviour a prefix of ``len(subset) + 1`` steps (one per sub-task,
    region ``task<j>``) followed by the route as the cycle; each assigned sub-task is reported satisfied
    once the prefix is complete.  ``team``: the robots of its team (those that vote, without a team file).
    """

    def __init__(self, robot_id: str, costs: Mapping[str, float | None], route: Sequence[str] = ("home",),
                 compute_delay: float = 0.0, fail: bool = False, team: Sequence[str] | None = None) -> None:
        self.robot_id = robot_id
        self.team = list(team) if team is not None else None
        self.costs = dict(costs)
        self.route = list(route)
        self.prefix: list[str] = []
        self.index = 0
        self.assigned: list[int] = []
        self.compute_delay = compute_delay
        self.fail = fail
        self.computed = 0
        self.budget = DEFAULT_BUDGET  # fixed tables: kept, not applied

    def set_budget(self, budget: Budget) -> None:
        self.budget = budget

    def view(self) -> ExecView:
        n = len(self.prefix)
        region = self.prefix[self.index] if self.index < n else self.route[(self.index - n) % len(self.route)]
        done = self.assigned if self.index >= n else []
        return ExecView(region, [], [self.index], list(self.prefix), list(self.route), self.index,
                        list(self.assigned), list(done))

    def advance(self) -> None:
        self.index += 1

    def snapshot(self) -> Any:
        return self.index

    def check_task(self, subtasks: Sequence[str]) -> None:
        from taskupdate_ros.errors import TaskUpdateError

        for s in subtasks:
            if not s.strip() or s.count("(") != s.count(")"):
                raise TaskUpdateError(f"bad sub-task {s!r}")

    def compute_tables(self, snapshot: Any, subtasks: Sequence[str]) -> RobotTables:
        import time

        from taskupdate_ros.tables import parse_subset_key

        if self.compute_delay:
            time.sleep(self.compute_delay)
        if self.fail:
            raise RuntimeError("synthesis failed (test)")
        self.computed += 1
        m = len(subtasks)
        costs: dict[Subset, float] = {}
        for key, c in self.costs.items():
            s = parse_subset_key(key)
            if all(i < m for i in s):
                costs[s] = float("inf") if c is None else float(c)
        zeta = [1 if costs.get(frozenset([j]), float("inf")) < float("inf") else 0 for j in range(m)]
        return RobotTables(self.robot_id, m, zeta, costs)

    def switch_to(self, tables: RobotTables, subset: Sequence[int], subtasks: Sequence[str]) -> None:
        self.assigned = sorted(subset)
        self.prefix = [f"task{j}" for j in self.assigned] + [self.route[0]]
        self.index = 0
