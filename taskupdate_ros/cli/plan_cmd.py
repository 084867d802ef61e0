"""`taskupdate plan SCENARIO`: offline planning of a new task over the whole team.

Every robot executes its current behaviour up to ``new_task.after_steps``, computes its tables
(ζ_i, Γ_i: Alg. 1 and 2), then the chosen algorithm allocates the new sub-tasks.  Prints α (robot
ids, ``-`` for a sub-task nobody can take), each robot's sub-tasks and cost, the total cost and the
time per phase; ``--json`` prints one object ``{"algorithm", "alpha", "assignments", "costs",
"total_cost", "unassigned", "timings"}`` (timings: ``load``, ``execution``, ``synthesis`` (all
robots), ``synthesis:<robot>`` (each robot), ``allocation``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import TYPE_CHECKING

from taskupdate_ros import validation
from taskupdate_ros.allocation import ALGORITHMS, DEFAULT_TIME_LIMIT, allocate
from taskupdate_ros.budget import DEFAULT_BUDGET, Budget
from taskupdate_ros.cli.budget_args import add_budget_arguments, budget_from_args
from taskupdate_ros.tables import INF, RobotTables

if TYPE_CHECKING:
    from taskupdate_ros.model.scenario import Scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML file (docs/SCENARIOS.md)")
    parser.add_argument("--algorithm", choices=ALGORITHMS, default="token",
                        help="token: the paper's Alg. 3 (default); optimal: exact subset DP; exhaustive: baseline")
    parser.add_argument("--time-limit", type=validation.number(0.0, 86400.0, exclusive_minimum=True),
                        default=DEFAULT_TIME_LIMIT, metavar="S",
                        help="exhaustive only: stop after S seconds with the best assignment found "
                        f"(default {DEFAULT_TIME_LIMIT:g})")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_budget_arguments(parser)


def synthesize_team(scenario: Scenario, budget: Budget = DEFAULT_BUDGET) -> tuple[list[RobotTables], dict[str, float]]:
    """Execution to after_steps and tables for every robot, in scenario order, under ``budget`` (one line
    naming the sub-task or robot past it); timings per phase."""
    from taskupdate_ros.synthesis import compute_tables, initial_execution, translate_cached

    meter = budget.start()
    for j, f in enumerate(scenario.new_task.subtasks):  # translated (and cached) under the budget, one by one
        with meter.section(f"sub-task {j}"):
            translate_cached(f)

    timings: dict[str, float] = {"execution": 0.0, "synthesis": 0.0}
    per_robot: dict[str, float] = {}
    subtasks = list(scenario.new_task.subtasks)
    team = []
    for robot in scenario.robots:
        t0 = time.perf_counter()
        model, _autos, _plan, state = initial_execution(scenario, robot)
        t1 = time.perf_counter()
        m = len(subtasks)
        if state is None:  # the current task alone has no behaviour: nothing is feasible
            tables = RobotTables(robot, m, [0] * m, {frozenset(): INF})
        else:
            with meter.section(f"synthesis of {robot}"):
                tables = compute_tables(model, state, [translate_cached(f) for f in subtasks], scenario.suffix_weight,
                                        state_budget=budget.joint_states or 2**62)
            tables.robot = robot
        t2 = time.perf_counter()
        timings["execution"] += t1 - t0
        timings["synthesis"] += t2 - t1
        per_robot[f"synthesis:{robot}"] = t2 - t1
        team.append(tables)
    timings.update(per_robot)
    return team, timings


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.model.scenario import load_scenario

    t0 = time.perf_counter()
    scenario = load_scenario(args.scenario)
    timings = {"load": time.perf_counter() - t0}
    team, synth_timings = synthesize_team(scenario, budget_from_args(args))
    timings.update(synth_timings)
    alloc = allocate(team, args.algorithm, args.time_limit)
    alloc.timings = {**timings, "allocation": alloc.timings.get("allocation", 0.0)}
    if alloc.timed_out:
        print(f"taskupdate: warning: exhaustive search stopped after {args.time_limit:g} s; "
              "the result is the best assignment found so far", file=sys.stderr)
    if args.json:
        print(json.dumps(alloc.to_json(), allow_nan=False))
        return 0
    subtasks = list(scenario.new_task.subtasks)
    print(f"scenario {scenario.name}: {len(team)} robots, {len(subtasks)} new sub-tasks, "
          f"injected after {scenario.new_task.after_steps} steps")
    for j, f in enumerate(subtasks):
        print(f"  sub-task {j}: {f}")
    for t in team:
        print(f"  {t.robot}: zeta {t.zeta}")
    print(alloc.describe())
    return 0
