"""nodes/handback.py's decision: re-plan around blocked moves, hand back what is over return_factor or infeasible."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.handback import blocked_model, decide, return_id
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def robot1():
    """robot1 of the paper's example running its behaviour for sub-tasks 0 and 1 of the new task (from room2)."""
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    p = ScenarioPlanner(sc, "robot1", price_ahead=False)
    subtasks = list(sc.new_task.subtasks)
    tables = p.compute_tables(p.snapshot(), subtasks)
    p.switch_to(tables, [0, 1], subtasks)
    for t in p.tags:
        if t is not None:
            t[0] = "paper"
    comps = {i: ("paper", int(t[1])) for i, t in enumerate(p.tags) if t is not None}
    assert sorted(comps.values()) == [("paper", 0), ("paper", 1)]
    return p, comps


def _remaining(p):
    st = p.state
    return float(st.plan.cost - st.plan.cost_until(st.position))


def test_blocked_model_removes_only_the_moves_named():
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    m = sc.robot_model("robot1")
    b = blocked_model(m, [("room2", "room3")])
    assert blocked_model(m, []) is m
    for i, (row, new) in enumerate(zip(m.succ, b.succ, strict=True)):
        r = m.regions_of
        gone = {(r[i], r[j]) for j, _ in row} - {(r[i], r[j]) for j, _ in new}
        assert gone == ({("room2", "room3")} if m.regions_of[i] == "room2" else set())
    assert m.succ != b.succ and m.num_states == b.num_states


def test_nothing_is_handed_back_within_the_factor(robot1):
    p, comps = robot1
    before = _remaining(p)
    d = decide(p, p.snapshot(), [], comps, 2.0, before, 0.0)
    assert d.returned == {} and d.plan is not None and d.keep == list(range(len(p.state.automata)))
    assert d.cost_all == pytest.approx(before)  # from the same state, unblocked: the same cost


def test_over_the_factor_the_sub_task_saving_most_goes_first(robot1):
    p, comps = robot1
    before = _remaining(p)
    blocked = [("room2", "room4")]  # its first move
    d = decide(p, p.snapshot(), blocked, comps, 1.0, before, 0.0)
    assert d.cost_all > before and d.returned and d.cost_after <= d.limit == round(before, 6)
    handed = d.returned["paper"]
    kept = [i for i in comps if comps[i][1] not in handed]
    assert sorted(i for i in d.keep if i in comps) == kept
    # the plan avoids the blocked move
    regions = [s.region for s in d.plan.prefix]
    assert all((a, b) != blocked[0] for a, b in zip(regions, regions[1:], strict=False))


def test_infeasible_hands_back_every_team_sub_task_even_at_a_large_factor(robot1):
    p, comps = robot1
    here = p.model.region(p.state.robot_state)
    out = [(here, r) for r in p.scenario.workspace.regions if r != here]  # every move out of where it is
    d = decide(p, p.snapshot(), out, comps, 1e6, _remaining(p), 0.0)
    assert d.cost_all is None and d.returned == {"paper": [0, 1]}
    assert d.plan is None or math.isfinite(d.cost_after)  # (its own task may be infeasible too: then it holds)


def test_return_id_is_deterministic_and_bounded():
    assert return_id("paper", "robot1", [1, 0]) == "paper/back-robot1-0.1"
    long = return_id("t" * 70, "robot1", [0])
    assert len(long) <= 80 and long == return_id("t" * 70, "robot1", [0]) and long != return_id("t" * 70, "r2", [0])
