"""The team path's tables (``nodes.scenario_planner.tables_under_budget``, pickled back from a synthesis worker
process) against the table path's (``synthesis.compute_tables`` in-process): identical ζ and Γ, the same plan for
every subset, and the plans still built only when asked for after the trip through pickle (issue 23: the team
path built and pickled all 2^m plans, 12-17 s at m = 16 against 1.1 s for the table path)."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest
from helpers.synth_random_helpers import random_scenario

from taskupdate_ros.budget import DEFAULT_BUDGET, Budget
from taskupdate_ros.model import load_scenario, scenario_from_dict
from taskupdate_ros.nodes.scenario_planner import tables_under_budget
from taskupdate_ros.synthesis import compute_tables, initial_execution
from taskupdate_ros.synthesis.joint import Behaviors

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"


def _key(p):
    """A plan as data (automata by formula: a pickled copy has its own automaton objects)."""
    return (p.prefix, p.cycle, p.prefix_cost, p.cycle_cost, p.period_cost, p.suffix_weight, p.roles,
            [a.formula for a in p.automata])


def _lazy_count(b: Behaviors) -> int:
    return len(b._lazy)


def _team_vs_table(sc, robot, budget=DEFAULT_BUDGET):
    model, _, _, state = initial_execution(sc, robot)
    if state is None:
        return None
    subs = list(sc.new_task.subtasks)
    direct = compute_tables(model, state, subs, sc.suffix_weight)
    team = pickle.loads(pickle.dumps(tables_under_budget(model, state, subs, sc.suffix_weight, "shared", budget)))
    return direct, team


def _assert_same(direct, team):
    assert team.zeta == direct.zeta
    assert team.costs == direct.costs
    assert set(team.behaviors) == set(direct.behaviors)
    if isinstance(direct.behaviors, Behaviors) and _lazy_count(direct.behaviors):
        assert isinstance(team.behaviors, Behaviors)
        assert _lazy_count(team.behaviors) == _lazy_count(direct.behaviors)  # nothing built by the trip
    for s in direct.behaviors:
        assert _key(team.behaviors[s]) == _key(direct.behaviors[s]), s


def test_team_path_matches_the_table_path_on_the_paper_example():
    sc = load_scenario(PAPER)
    for robot in sc.robot_ids:
        pair = _team_vs_table(sc, robot)
        assert pair is not None
        _assert_same(*pair)


@pytest.mark.parametrize("block", range(2))
def test_team_path_matches_the_table_path_on_random_scenarios(block):
    compared = lazy = 0
    for seed in range(block * 40, block * 40 + 40):
        sc = scenario_from_dict(random_scenario(seed, subtasks=(2, 5)), source=f"random{seed}")
        pair = _team_vs_table(sc, "r")
        if pair is None:
            continue
        lazy += isinstance(pair[1].behaviors, Behaviors) and _lazy_count(pair[1].behaviors) > 0
        _assert_same(*pair)
        compared += 1
    assert compared >= 25 and lazy >= 10


def test_pickled_tables_carry_the_search_not_the_plans():
    """The joint subsets' plans are not built by pickling, neither in the sender nor in the copy."""
    sc = scenario_from_dict(random_scenario(7, subtasks=(5, 5)), source="random7")
    model, _, _, state = initial_execution(sc, "r")
    subs = list(sc.new_task.subtasks)
    lazy = tables_under_budget(model, state, subs, sc.suffix_weight, "shared", DEFAULT_BUDGET)
    assert isinstance(lazy.behaviors, Behaviors)
    n_lazy = _lazy_count(lazy.behaviors)
    assert n_lazy >= 20
    back = pickle.loads(pickle.dumps(lazy))
    assert _lazy_count(lazy.behaviors) == n_lazy and _lazy_count(back.behaviors) == n_lazy
    assert b"Plan" not in pickle.dumps(back.behaviors._lazy)  # (the eager singles are Plans; the rest is not)
    full = frozenset(range(len(subs)))
    assert full in back.behaviors._lazy
    assert back.behaviors[full].cost == pytest.approx(back.cost(full), abs=1e-9)
    assert _lazy_count(back.behaviors) == n_lazy - 1


def test_a_subtask_over_budget_renumbers_the_lazy_plans():
    """Sub-task 1 over the automaton budget: the others are priced under their own numbers (keys and roles)."""
    sc = load_scenario(PAPER)
    model, _, _, state = initial_execution(sc, "robot1")
    subs = list(sc.new_task.subtasks)
    big = "F(room1 & X(room2 & X(room3 & X(room4 & X(room5)))))"  # more automaton states than the budget below allows
    texts = [subs[0], big, subs[1]]
    from taskupdate_ros.synthesis import translate_cached

    limit = max(translate_cached(t).num_states for t in (subs[0], subs[1]))
    assert translate_cached(big).num_states > limit
    budget = Budget(automaton_states=limit)
    team = pickle.loads(pickle.dumps(tables_under_budget(model, state, texts, sc.suffix_weight, "shared", budget)))
    direct = compute_tables(model, state, [subs[0], subs[1]], sc.suffix_weight)
    assert team.zeta == [direct.zeta[0], 0, direct.zeta[1]]
    assert 1 in team.failures and "automaton" in team.failures[1]
    rename = {0: 0, 1: 2}
    for s, p in direct.behaviors.items():
        q = team.behaviors[frozenset(rename[i] for i in s)]
        assert q.cost == p.cost and q.prefix == p.prefix and q.cycle == p.cycle
        assert q.roles == [r if r == "current" else rename[r] for r in p.roles]
    assert frozenset({0, 2}) in team.behaviors and frozenset({0, 1}) not in team.behaviors
