"""The budget flags shared by ltl2ba, synth, plan, robot and team: made from the budget parameters of the robot's
parameter table (nodes/ros_params.py: type, range, default, description), so each flag checks what
``ros2 param set`` checks, in the same words."""

from __future__ import annotations

import argparse

from taskupdate_ros.budget import DEFAULT_BUDGET, Budget


def add_budget_arguments(parser: argparse.ArgumentParser, ros: bool = False) -> None:
    """``ros``: the command is a robot's (its help names the ROS parameters)."""
    from taskupdate_ros.cli.robot_cmd import add_param_arguments
    from taskupdate_ros.nodes.ros_params import BUDGET_PARAMS

    g = parser.add_argument_group("budgets (docs/RELIABILITY.md, 'Budgets'; 0 lifts a limit)")
    add_param_arguments(g, tuple(BUDGET_PARAMS), ros=ros)


def budget_from_args(args: argparse.Namespace) -> Budget:
    """The default budget with the limits given on the command line (a bad value is a one-line error)."""
    return DEFAULT_BUDGET.with_(automaton_states=args.max_automaton_states,
                                automaton_edges=args.max_automaton_edges, joint_states=args.max_joint_states,
                                memory_mb=args.max_memory_mb, time_s=args.time_budget)
