"""Synthesis layer: product of robot model and Buchi automata, minimum-cost lassos, satisfiability and cost tables.

Entry points:

- :func:`synthesize_robot` ``(scenario, robot_id) -> (RobotTables, SynthesisContext)``
- :func:`compute_tables` ``(model, exec_state, subtasks, suffix_weight) -> RobotTables``
- :func:`current_plan`, :func:`execute`, :func:`advance`, :func:`adopt`: behaviours and execution
- :func:`min_lasso`, :func:`solve_subset`: the per-subset reference solver
- :class:`Plan`, :class:`Step`, :class:`ExecutionState`
"""

from taskupdate_ros.synthesis.api import SynthesisContext, initial_execution, synthesize_robot, translate_cached
from taskupdate_ros.synthesis.cycles import CycleOracle
from taskupdate_ros.synthesis.execution import ExecutionState, adopt, advance, current_plan, execute, start_execution
from taskupdate_ros.synthesis.lasso import min_lasso
from taskupdate_ros.synthesis.plan import Plan, Step
from taskupdate_ros.synthesis.product import DEAD, AutomatonView, Product
from taskupdate_ros.synthesis.tables import compute_tables, solve_subset

__all__ = [
    "DEAD", "AutomatonView", "CycleOracle", "ExecutionState", "Plan", "Product", "Step", "SynthesisContext",
    "adopt", "advance", "compute_tables", "current_plan", "execute", "initial_execution", "min_lasso",
    "solve_subset", "start_execution", "synthesize_robot", "translate_cached",
]
