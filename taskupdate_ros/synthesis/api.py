"""High-level entry points other layers call (pure: no I/O, no transport).

``synthesize_robot(scenario, robot_id)`` runs the whole per-robot pipeline of the paper:
current behaviour (min-cost lasso for the current task from the start), execution up to
``new_task.after_steps``, then Alg. 1 + Alg. 2 (:func:`compute_tables`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.execution import ExecutionState, current_plan, execute
from taskupdate_ros.synthesis.plan import Plan
from taskupdate_ros.synthesis.tables import DEFAULT_STATE_BUDGET, compute_tables
from taskupdate_ros.tables import INF, RobotTables

if TYPE_CHECKING:
    from taskupdate_ros.model.scenario import Scenario


@lru_cache(maxsize=1024)
def translate_cached(text: str) -> Buchi:
    """``translate(text)``, memoized by text (automata are shared, read-only)."""
    from taskupdate_ros.ltl import translate

    return translate(text)


@dataclass
class SynthesisContext:
    """Everything behind one robot's tables: model, original plan, snapshot, automata."""

    robot: str
    model: RobotModel
    current_formulas: list[str]
    current_automata: list[Buchi]
    original_plan: Plan | None
    exec_state: ExecutionState | None
    subtask_formulas: list[str]
    subtasks: list[Buchi]
    suffix_weight: float
    tables: RobotTables
    stats: dict[str, Any] = field(default_factory=dict)

    def plan_for(self, subset: Iterable[int]) -> Plan | None:
        return self.tables.behaviors.get(frozenset(subset))


def initial_execution(scenario: Scenario, robot_id: str, steps: int | None = None
                      ) -> tuple[RobotModel, list[Buchi], Plan | None, ExecutionState | None]:
    """Model, current-task automata, original plan and the snapshot after ``steps`` (default after_steps)."""
    model = scenario.robot_model(robot_id)
    spec = scenario.robots[robot_id]
    autos = [translate_cached(f) for f in spec.task]
    plan = current_plan(model, autos, scenario.suffix_weight)
    k = scenario.new_task.after_steps if steps is None else steps
    state = execute(model, plan, k) if plan is not None else None
    return model, autos, plan, state


def synthesize_robot(scenario: Scenario, robot_id: str, *, method: str = "shared", after_steps: int | None = None,
                     state_budget: int = DEFAULT_STATE_BUDGET) -> tuple[RobotTables, SynthesisContext]:
    """ζ_i, Γ_i and behaviours of robot ``robot_id`` for the scenario's new task.

    The robot executes ``after_steps`` (default: the scenario's ``new_task.after_steps``)
    steps of its current behaviour first.  If its current task has no behaviour at all,
    every entry is infeasible (ζ = 0, Γ(∅) = inf).
    """
    model, autos, plan, state = initial_execution(scenario, robot_id, after_steps)
    formulas = list(scenario.new_task.subtasks)
    subs = [translate_cached(f) for f in formulas]
    stats: dict[str, Any] = {}
    m = len(subs)
    if state is None:
        tables = RobotTables(robot_id, m, [0] * m, {frozenset(): INF, **{frozenset([j]): INF for j in range(m)}})
    else:
        tables = compute_tables(model, state, subs, scenario.suffix_weight, method=method,
                                state_budget=state_budget, stats=stats)
    ctx = SynthesisContext(robot_id, model, list(scenario.robots[robot_id].task), autos, plan, state, formulas, subs,
                           scenario.suffix_weight, tables, stats)
    return tables, ctx
