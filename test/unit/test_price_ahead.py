"""Pricing a queued task ahead of its turn (nodes/price_ahead.py): the tables served from the speculation
equal the tables computed at the task's turn, whatever subset of the task before the robot adopted; a robot
that moved, or took sub-tasks where only the empty case was priced, computes them at its turn."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"
TASK_A = ["F(room4 & pick_up)", "F(room5 & drop_off)", "F(room3 & scan)"]
TASK_B = ["F(room1 & pull_lever)", "F(room2 & pick_up)", "GF(room5 & scan)"]


@pytest.fixture(scope="module")
def paper():
    return load_scenario(PAPER)


def _decide_a(p: ScenarioPlanner, subset):
    """Task A priced and allocated ``subset``; returns the snapshot task B is priced from."""
    snap = p.snapshot()
    ta = p.compute_tables(snap, TASK_A)
    p.switch_to(ta, subset, TASK_A)
    return p.snapshot()


def _assert_same(got, want):
    assert got.zeta == want.zeta
    assert set(got.feasible_subsets()) == set(want.feasible_subsets())
    for s in want.feasible_subsets():
        assert got.cost(s) == pytest.approx(want.cost(s), abs=1e-9), s
        a, b = got.behaviors[s], want.behaviors[s]
        assert a.cost == pytest.approx(b.cost, abs=1e-9)
        assert a.roles == b.roles and [x.formula for x in a.automata] == [x.formula for x in b.automata]
        assert a.step_at(0).state == b.step_at(0).state


@pytest.mark.parametrize("robot", ["robot1", "robot3"])
def test_the_union_speculation_serves_every_subset_of_the_task_before(paper, robot):
    """Task B queued while A is decided: whatever subset of A the robot is given, B's tables come from the
    speculation (no computation at B's turn) and equal those computed at B's turn."""
    ref = ScenarioPlanner(paper, robot, price_ahead=False)
    probe = ref.compute_tables(ref.snapshot(), TASK_A)
    subsets = [s for s in probe.feasible_subsets()]
    assert len(subsets) >= 4
    for S in subsets:
        p = ScenarioPlanner(paper, robot)
        snap = p.snapshot()
        ta = p.compute_tables(snap, TASK_A)
        p.price_ahead(TASK_B)  # B arrives while A waits for its allocation
        p.switch_to(ta, sorted(S), TASK_A)
        got = p.compute_tables(p.snapshot(), TASK_B)
        assert getattr(got, "priced_ahead", False), S
        assert p._ahead is not None and p._ahead.hits == 1 and p._ahead.computed == 1
        q = ScenarioPlanner(paper, robot, price_ahead=False)
        want = q.compute_tables(_decide_a(q, sorted(S)), TASK_B)
        _assert_same(got, want)
        # and the behaviour adopted from the served tables is the one the robot follows
        best = min(got.feasible_subsets(), key=lambda s: (-len(s), got.cost(s)))
        p.switch_to(got, sorted(best), TASK_B)
        assert math.isclose(p.state.plan.cost, got.cost(best), abs_tol=1e-9)
        p.close()


def test_empty_case_only_when_the_union_is_too_big(paper):
    """Over the union's size only the empty case is priced: a robot that took sub-tasks computes at its turn."""
    for S, hit in [((), True), ((0,), False)]:
        p = ScenarioPlanner(paper, "robot3")
        assert p._ahead is not None
        p._ahead.max_subtasks = 4  # 3 + 3 sub-tasks: over it
        snap = p.snapshot()
        ta = p.compute_tables(snap, TASK_A)
        p.price_ahead(TASK_B)
        p.switch_to(ta, list(S), TASK_A)
        got = p.compute_tables(p.snapshot(), TASK_B)
        assert bool(getattr(got, "priced_ahead", False)) is hit
        q = ScenarioPlanner(paper, "robot3", price_ahead=False)
        _assert_same(got, q.compute_tables(_decide_a(q, list(S)), TASK_B))
        p.close()


def test_a_robot_that_moved_computes_at_its_turn(paper):
    p = ScenarioPlanner(paper, "robot1")
    p.compute_tables(p.snapshot(), TASK_A)
    p.price_ahead(TASK_B)
    for _ in range(3):
        p.advance()  # (not what a node does while a task is decided: the speculation no longer applies)
    got = p.compute_tables(p.snapshot(), TASK_B)
    assert not getattr(got, "priced_ahead", False)
    q = ScenarioPlanner(paper, "robot1", price_ahead=False)
    for _ in range(3):
        q.advance()
    _assert_same(got, q.compute_tables(q.snapshot(), TASK_B))
    p.close()


def test_a_backlog_is_priced_from_each_new_snapshot(paper):
    """Three tasks queued at once: each is served from a speculation once the one before it is decided."""
    tasks = [TASK_A, TASK_B, ["F(room2 & use_camera)", "F(room4 & scan)"], ["F(room3 & pick_up)"]]
    p = ScenarioPlanner(paper, "robot3")
    tables = p.compute_tables(p.snapshot(), tasks[0])
    for t in tasks[1:]:
        p.price_ahead(t)
    served = []
    for k, (prev, nxt) in enumerate(itertools.pairwise(tasks)):
        feas = [s for s in tables.feasible_subsets() if s]
        p.switch_to(tables, sorted(feas[k % len(feas)]) if feas else [], prev)
        tables = p.compute_tables(p.snapshot(), nxt)
        served.append(bool(getattr(tables, "priced_ahead", False)))
    assert served == [True, True, True]
    p.close()


def test_a_speculation_under_another_budget_is_not_used(paper):
    from taskupdate_ros.budget import Budget

    p = ScenarioPlanner(paper, "robot3")
    ta = p.compute_tables(p.snapshot(), TASK_A)
    p.price_ahead(TASK_B)
    assert p._ahead is not None
    p._ahead._jobs[0].done.wait(30)  # priced under the default budget
    p.set_budget(Budget(automaton_states=50))  # a `ros2 param set` before B's turn
    p.switch_to(ta, [], TASK_A)
    got = p.compute_tables(p.snapshot(), TASK_B)
    assert not getattr(got, "priced_ahead", False)
    p.close()
