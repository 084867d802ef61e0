"""The compiled joint-search kernel against the pure-Python reference loop: identical ζ, Γ and plans.

Both run the same algorithm (taskupdate_ros/synthesis/joint.py): the tests compare whole tables and every
plan (prefix, cycle, costs, automaton states) on random scenarios of the synthesis tests, on robots of the
allocation experiments' generator and on the paper's example, and check that the pure-Python path is taken,
with one log line, where the kernel cannot load.  The comparisons skip where the kernel is not built (a
pure-Python install); the fallback tests run everywhere.
"""

from __future__ import annotations

import importlib
import logging
import math
import sys
from pathlib import Path

import pytest
from helpers.synth_random_helpers import random_scenario

from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
from taskupdate_ros.model import load_scenario, scenario_from_dict
from taskupdate_ros.synthesis import compute_tables, initial_execution, kernel, translate_cached
from taskupdate_ros.synthesis.joint import Behaviors

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"


def _kernel_or_skip():
    kernel.reset()
    k = kernel.load()
    if k is None:
        pytest.skip("the compiled kernel is not built here (pure-Python install)")
    return k


def _both(sc, robot, state_budget=None):
    """Tables of ``robot`` by the pure-Python loop and by the kernel, with their statistics."""
    model, autos, plan, state = initial_execution(sc, robot)
    if state is None:
        return None
    subs = list(sc.new_task.subtasks)
    out = []
    for use in (False, True):
        st: dict = {}
        kw = {} if state_budget is None else {"state_budget": state_budget}
        t = compute_tables(model, state, subs, sc.suffix_weight, stats=st, kernel=use, **kw)
        out.append((t, st))
    return out


def _plan_key(p):
    return (p.prefix, p.cycle, p.prefix_cost, p.cycle_cost, p.period_cost, p.suffix_weight, p.roles,
            [id(a) for a in p.automata])


def _assert_identical(pair):
    (a, sa), (b, sb) = pair
    assert a.zeta == b.zeta
    assert a.costs == b.costs  # exact: the same float arithmetic in the same order
    assert set(a.behaviors) == set(b.behaviors)
    for s in a.behaviors:
        assert _plan_key(a.behaviors[s]) == _plan_key(b.behaviors[s]), s
    for key in ("joint_states", "joint_settled", "joint_edges", "joint_automaton_parts", "method", "searches"):
        assert sa.get(key) == sb.get(key), key
    if "joint_kernel" in sa:
        assert (sa["joint_kernel"], sb["joint_kernel"]) == ("python", "c")


@pytest.mark.parametrize("block", range(6))
def test_kernel_matches_reference_on_random_scenarios(block):
    """300 random scenarios of the synthesis tests (50 per case), w = 0 and w = 0.5, every plan compared."""
    _kernel_or_skip()
    compared = 0
    for seed in range(block * 50, block * 50 + 50):
        sc = scenario_from_dict(random_scenario(seed, subtasks=(2, 5)), source=f"random{seed}")
        pair = _both(sc, "r")
        if pair is None:
            continue
        _assert_identical(pair)
        compared += 1
    assert compared >= 30


@pytest.mark.parametrize("spec", ["robots-0-0:robot2:6", "robots-0-23:robot5:5", "robots-0-3:robot1:7",
                                  "robots-0-7:robot3:6", "robots-0-11:robot9:6", "robots-0-23:robot16:5"])
def test_kernel_matches_reference_on_generated_robots(spec):
    _kernel_or_skip()
    seed, robot, m = spec.split(":")
    data = single_robot_scenario(generate_scenario(seed, int(robot.removeprefix("robot")), int(m)), robot)
    pair = _both(scenario_from_dict(data, source=spec), robot)
    assert pair is not None
    _assert_identical(pair)


def test_kernel_matches_reference_on_the_paper_example():
    _kernel_or_skip()
    sc = load_scenario(PAPER)
    for robot in sc.robot_ids:
        pair = _both(sc, robot)
        assert pair is not None
        _assert_identical(pair)


def test_kernel_over_budget_falls_back_like_the_reference():
    _kernel_or_skip()
    sc = load_scenario(PAPER)
    pair = _both(sc, "robot1", state_budget=10)
    assert pair is not None
    assert pair[0][1]["method"].startswith("levelwise") and pair[1][1]["method"].startswith("levelwise")
    _assert_identical(pair)


def test_fallback_when_the_kernel_does_not_import(monkeypatch, caplog):
    """An install without the compiled module: one log line, then the pure-Python search, same tables."""
    monkeypatch.setitem(sys.modules, kernel.MODULE, None)  # import raises ImportError
    monkeypatch.delenv(kernel.ENV, raising=False)
    kernel.reset()
    try:
        with caplog.at_level(logging.WARNING, logger="taskupdate_ros.synthesis"):
            assert kernel.load() is None
            assert kernel.load() is None  # logged once per process
        lines = [r.getMessage() for r in caplog.records if "compiled joint search unavailable" in r.getMessage()]
        assert len(lines) == 1 and "pure-Python" in lines[0] and "does not import" in lines[0]
        sc = load_scenario(PAPER)
        model, _, _, state = initial_execution(sc, "robot1")
        st: dict = {}
        t = compute_tables(model, state, list(sc.new_task.subtasks), sc.suffix_weight, stats=st)
        assert st["joint_kernel"] == "python"
        assert t.zeta == [1, 1, 0] and math.isfinite(t.cost({0, 1}))
        with pytest.raises(RuntimeError, match="not available"):
            compute_tables(model, state, list(sc.new_task.subtasks), sc.suffix_weight, kernel=True)
    finally:
        kernel.reset()


def test_fallback_when_asked_by_the_environment(monkeypatch, caplog):
    monkeypatch.setenv(kernel.ENV, "1")
    kernel.reset()
    try:
        with caplog.at_level(logging.WARNING, logger="taskupdate_ros.synthesis"):
            assert kernel.load() is None
        assert any(f"{kernel.ENV} is set" in r.getMessage() for r in caplog.records)
    finally:
        kernel.reset()


def test_kernel_with_another_interface_is_not_used(monkeypatch, caplog):
    real = importlib.import_module
    fake = type(sys)("fake_jointc")
    fake.ABI = kernel.ABI + 1  # type: ignore[attr-defined]
    monkeypatch.setattr(importlib, "import_module", lambda name: fake if name == kernel.MODULE else real(name))
    monkeypatch.delenv(kernel.ENV, raising=False)
    kernel.reset()
    try:
        with caplog.at_level(logging.WARNING, logger="taskupdate_ros.synthesis"):
            assert kernel.load() is None
        assert any("rebuild it" in r.getMessage() for r in caplog.records)
    finally:
        kernel.reset()


def test_plans_are_built_on_demand_and_pickle_whole():
    import pickle

    sc = load_scenario(PAPER)
    model, _, _, state = initial_execution(sc, "robot1")
    t = compute_tables(model, state, list(sc.new_task.subtasks), sc.suffix_weight)
    assert isinstance(t.behaviors, Behaviors)
    subsets = set(t.behaviors)
    assert subsets == {s for s, c in t.costs.items() if math.isfinite(c)}
    for s in subsets:
        assert t.behaviors[s].cost == pytest.approx(t.costs[s], abs=1e-9)
        assert t.behaviors.get(s) is t.behaviors[s]  # built once
    back = pickle.loads(pickle.dumps(t))
    assert set(back.behaviors) == subsets and back.costs == t.costs
    assert t.behaviors.get(frozenset({0, 1, 2})) is None  # infeasible: no plan


@pytest.mark.parametrize("use_kernel", [False, True])
def test_time_and_memory_budgets_stop_either_loop(use_kernel):
    """The budget's checkpoints run inside the joint search (every 256 expanded states), on both loops."""
    from taskupdate_ros.budget import Budget, BudgetExceeded

    if use_kernel:
        _kernel_or_skip()
    spec = "robots-0-23:robot16:10"  # ~0.5 s on the kernel, ~10 s on the reference loop
    seed, robot, m = spec.split(":")
    data = single_robot_scenario(generate_scenario(seed, 16, int(m)), robot)
    sc = scenario_from_dict(data, source=spec)
    model, _, _, state = initial_execution(sc, robot)
    subs = [translate_cached(f) for f in sc.new_task.subtasks]  # translated here: the search meets the budget
    with pytest.raises(BudgetExceeded, match=r"^synthesis: over the time budget of 0.02 s$"):
        with Budget(time_s=0.02).start().section("synthesis"):
            compute_tables(model, state, subs, sc.suffix_weight, kernel=use_kernel)
    with pytest.raises(BudgetExceeded, match=r"^synthesis: over the memory budget of 1 MiB"):
        with Budget(memory_mb=1).start().section("synthesis"):
            compute_tables(model, state, subs, sc.suffix_weight, kernel=use_kernel)
    # and the search still works afterwards (nothing left half-done in the kernel)
    t = compute_tables(model, state, subs[:4], sc.suffix_weight, kernel=use_kernel)
    assert sum(t.zeta) == 4
