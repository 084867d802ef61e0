"""Acceptance on the paper's example (Sec. III-C): ζ per robot, α = [1, 1, 2], robot1 interleaves."""

import itertools
import json
import math
from pathlib import Path

import pytest

from taskupdate_ros.cli.main import main
from taskupdate_ros.ltl import holds
from taskupdate_ros.model import load_scenario
from taskupdate_ros.synthesis import synthesize_robot

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario(PAPER)
    return sc, {r: synthesize_robot(sc, r) for r in sc.robot_ids}


def test_zeta(paper):
    _, res = paper
    assert res["robot1"][0].zeta == [1, 1, 0]
    assert res["robot2"][0].zeta == [0, 0, 1]  # only robot2 (scan + camera) can do sub-task 3
    assert res["robot3"][0].zeta == [1, 1, 0]


def _brute_force_alpha(tables):
    """Cheapest assignment of every sub-task to a robot (exhaustive over m^n... here 3^3)."""
    m = tables[0].m
    best = (math.inf, None)
    for assign in itertools.product(range(len(tables)), repeat=m):
        total = sum(t.cost([j for j in range(m) if assign[j] == i]) for i, t in enumerate(tables))
        if total < best[0] - 1e-12:
            best = (total, assign)
    return [i + 1 for i in best[1]], best[0]


def test_alpha_is_1_1_2(paper):
    sc, res = paper
    tables = [res[r][0] for r in sc.robot_ids]
    alpha, total = _brute_force_alpha(tables)
    assert alpha == [1, 1, 2]
    # the optimum is strict: any other feasible assignment costs more
    others = []
    for assign in itertools.product(range(3), repeat=3):
        if [i + 1 for i in assign] != alpha:
            others.append(sum(t.cost([j for j in range(3) if assign[j] == i]) for i, t in enumerate(tables)))
    assert min(others) > total + 0.1


def test_alpha_with_the_allocation_library(paper):
    alloc = pytest.importorskip("taskupdate_ros.allocation")
    sc, res = paper
    tables = [res[r][0] for r in sc.robot_ids]
    for algorithm in ("token", "optimal"):
        a = alloc.allocate(tables, algorithm)
        assert list(a.alpha) == ["robot1", "robot1", "robot2"], algorithm


def _first(word, pred):
    return next((i for i, lab in enumerate(word) if pred(lab)), None)


def test_robot1_interleaves(paper):
    _, res = paper
    tables, ctx = res["robot1"]
    plan = tables.behaviors[frozenset({0, 1})]
    word = [plan.step_at(t).label for t in range(len(plan.prefix) + len(plan.cycle))]
    pick = _first(word, lambda s: {"room2", "pick_up"} <= s)
    scan1 = _first(word, lambda s: {"room1", "scan"} <= s)
    assert pick is not None and scan1 is not None
    assert pick < scan1  # picks up the box in room2 before the current task's scan in room1
    # the current task's scan in room 1 was not done before the new task arrived
    assert not any({"room1", "scan"} <= lab for lab in ctx.exec_state.history)
    # the original behaviour went room4 -> room1 without room2
    orig = ctx.original_plan
    owords = [orig.step_at(t).label for t in range(len(orig.prefix) + len(orig.cycle))]
    assert _first(owords, lambda s: "pick_up" in s) is None


def test_every_behaviour_satisfies_its_formulas(paper):
    sc, res = paper
    for r in sc.robot_ids:
        tables, ctx = res[r]
        hist = ctx.exec_state.history
        for subset, plan in tables.behaviors.items():
            pre, cyc = plan.word()
            for f in ctx.current_formulas:  # the current task holds on the full word, history included
                assert holds(f, hist + pre, cyc), (r, subset, f)
            for j in subset:  # a new sub-task holds from the moment it arrives
                assert holds(ctx.subtask_formulas[j], pre, cyc), (r, subset, j)
            assert plan.step_at(0).state == ctx.exec_state.robot_state
        # monotone costs
        for s, c in tables.costs.items():
            for j in s:
                assert c >= tables.cost(s - {j}) - 1e-9


def test_synth_cli_json(capsys):
    assert main(["synth", str(PAPER), "--robot", "robot1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"robot", "subtasks", "zeta", "costs", "behaviors"}
    assert data["robot"] == "robot1" and data["zeta"] == [1, 1, 0]
    assert len(data["subtasks"]) == 3
    assert data["costs"]["2"] is None and data["costs"]["0,1"] > data["costs"][""]
    assert set(data["behaviors"]) == {k for k, v in data["costs"].items() if v is not None}
    b = data["behaviors"]["0,1"]
    assert b["cost"] == data["costs"]["0,1"]
    assert b["prefix"][0]["region"] == "room4" and b["cycle"]
    assert {"region", "actions", "cost"} <= set(b["prefix"][0])


def test_synth_cli_text(capsys):
    assert main(["synth", str(PAPER), "--robot", "robot2"]) == 0
    out = capsys.readouterr().out
    assert "zeta = [0, 0, 1]" in out and "prefix:" in out and "cycle (repeats):" in out


def test_plot_cli(tmp_path):
    out = tmp_path / "r1.png"
    assert main(["plot", str(PAPER), "--robot", "robot1", "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(PAPER), "--robot", "robot1", "-o", str(out), "--subset", "2"]) == 2


def test_plot_without_positions_uses_a_layout(tmp_path):
    import yaml

    data = yaml.safe_load(PAPER.read_text())
    del data["workspace"]["positions"]
    src = tmp_path / "nopos.yaml"
    src.write_text(yaml.safe_dump(data))
    out = tmp_path / "r3.png"
    assert main(["plot", str(src), "--robot", "robot3", "-o", str(out), "--subset", "1"]) == 0
    assert out.stat().st_size > 1000
