"""The budget flags shared by ltl2ba, synth, plan, robot and team (defaults: taskupdate_ros.budget.Budget)."""

from __future__ import annotations

import argparse

from taskupdate_ros import validation
from taskupdate_ros.budget import DEFAULT_BUDGET, Budget

B = DEFAULT_BUDGET


def add_budget_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("budgets (docs/RELIABILITY.md, 'Budgets'; 0 lifts a limit)")
    g.add_argument("--max-automaton-states", type=validation.integer(0, 10**9), default=None, metavar="N",
                   help=f"states of one sub-task's automaton (default {B.automaton_states:,})")
    g.add_argument("--max-automaton-edges", type=validation.integer(0, 10**10), default=None, metavar="N",
                   help=f"transitions of one sub-task's automaton (default {B.automaton_edges:,})")
    g.add_argument("--max-joint-states", type=validation.integer(0, 10**11), default=None, metavar="N",
                   help=f"states of the joint synthesis search before its level-wise fallback "
                        f"(default {B.joint_states:,})")
    g.add_argument("--max-memory-mb", type=validation.number(0.0, 1e7), default=None, metavar="MB",
                   help=f"resident memory of the process (default {B.memory_mb:g} MiB)")
    g.add_argument("--time-budget", type=validation.number(0.0, 86400.0), default=None, metavar="S",
                   help=f"wall time of one translation / synthesis job (default {B.time_s:g} s)")


def budget_from_args(args: argparse.Namespace) -> Budget:
    """The default budget with the limits given on the command line (a bad value is a one-line error)."""
    return DEFAULT_BUDGET.with_(automaton_states=args.max_automaton_states,
                                automaton_edges=args.max_automaton_edges, joint_states=args.max_joint_states,
                                memory_mb=args.max_memory_mb, time_s=args.time_budget)
