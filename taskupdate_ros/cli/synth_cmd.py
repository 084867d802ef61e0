"""`taskupdate synth SCENARIO --robot ID [--json]`: ζ, Γ and the behaviour for each subset of one robot."""

from __future__ import annotations

import argparse
import json
import math
import sys

from taskupdate_ros import validation
from taskupdate_ros.cli.budget_args import add_budget_arguments, budget_from_args
from taskupdate_ros.tables import subset_key

MAX_STEPS = 100_000  # as new_task.after_steps (scenario.schema.json)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML file (docs/SCENARIOS.md)")
    parser.add_argument("--robot", required=True, metavar="ID", help="robot id in the scenario")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.add_argument("--after-steps", type=validation.integer(0, MAX_STEPS), default=None, metavar="N",
                        help="override new_task.after_steps (steps of the current behaviour executed first; "
                             "default: the scenario's)")
    parser.add_argument("--method", choices=["shared", "levelwise", "reference"], default="shared",
                        help="cost-table solver (default: shared joint search)")
    add_budget_arguments(parser)


def _fmt(c: float) -> str:
    return f"{c:.4g}" if math.isfinite(c) else "inf"


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.model.scenario import load_scenario
    from taskupdate_ros.synthesis import synthesize_robot, translate_cached

    scenario = load_scenario(args.scenario)
    scenario.robot_model(args.robot)  # validates the id (ScenarioError)
    budget = budget_from_args(args)
    meter = budget.start()
    for j, f in enumerate(scenario.new_task.subtasks):  # translated (and cached) under the budget, one by one
        with meter.section(f"sub-task {j}"):
            translate_cached(f)
    with meter.section(f"synthesis of {args.robot}"):
        tables, ctx = synthesize_robot(scenario, args.robot, method=args.method, after_steps=args.after_steps,
                                       state_budget=budget.joint_states or 2**62)
    ordered = sorted(tables.costs, key=lambda s: (len(s), sorted(s)))
    if args.json:
        out = {
            "robot": args.robot,
            "subtasks": list(ctx.subtask_formulas),
            "zeta": list(tables.zeta),
            "costs": tables.costs_json(),
            "behaviors": {subset_key(s): tables.behaviors[s].to_json() for s in ordered if s in tables.behaviors},
        }
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    w = sys.stdout.write
    w(f"robot {args.robot} of scenario {scenario.name!r}\n")
    w(f"current task: {' & '.join(f'({f})' for f in ctx.current_formulas) or 'true'}\n")
    if ctx.original_plan is None or ctx.exec_state is None:  # both or neither (synthesis.api)
        w("current task: no behaviour satisfies it; every new sub-task is infeasible\n")
    else:
        k = ctx.exec_state.step
        w(f"original behaviour (executed {k} step{'s' if k != 1 else ''} before the new task):\n")
        w(ctx.original_plan.format("  ") + "\n")
        w(f"state when the new task arrives: {ctx.model.state_name(ctx.exec_state.robot_state)}\n")
    w("new sub-tasks:\n")
    for j, f in enumerate(ctx.subtask_formulas):
        w(f"  {j}: {f}\n")
    w(f"zeta = {tables.zeta}\n")
    w("Gamma:\n")
    for s in ordered:
        w(f"  {{{subset_key(s)}}}: {_fmt(tables.costs[s])}\n")
    if ctx.stats.get("method"):
        w(f"(solver: {ctx.stats['method']}, {ctx.stats.get('searches', 0)} searches)\n")
    for s in ordered:
        plan = tables.behaviors.get(s)
        if plan is None:
            continue
        names = ", ".join(str(j) for j in sorted(s)) or "none (current task only)"
        w(f"\nbehaviour for sub-tasks {{{names}}}:\n")
        w(plan.format("  ") + "\n")
    return 0
