"""`taskupdate plan` on the paper's example and a `taskupdate experiment --quick` smoke test."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from taskupdate_ros.cli.main import main
from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "config" / "paper_example.yaml"


def test_plan_paper_example_alpha(capsys):
    assert main(["plan", str(EXAMPLE), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert list(data) == ["algorithm", "alpha", "assignments", "costs", "total_cost", "unassigned", "timings"]
    assert data["algorithm"] == "token"
    assert data["alpha"] == ["robot1", "robot1", "robot2"]  # the paper's α = [1, 1, 2]
    assert data["assignments"] == {"robot1": [0, 1], "robot2": [2], "robot3": []}
    assert data["unassigned"] == []
    assert abs(data["total_cost"] - sum(data["costs"].values())) < 1e-9
    assert {"load", "execution", "synthesis", "synthesis:robot1", "allocation"} <= set(data["timings"])


def test_plan_paper_example_all_algorithms_agree(capsys):
    out = {}
    for algo in ("optimal", "exhaustive"):
        assert main(["plan", str(EXAMPLE), "--algorithm", algo, "--json"]) == 0
        out[algo] = json.loads(capsys.readouterr().out)
    assert out["optimal"]["alpha"] == out["exhaustive"]["alpha"] == ["robot1", "robot1", "robot2"]
    assert main(["plan", str(EXAMPLE)]) == 0
    text = capsys.readouterr().out
    assert "alpha: [robot1, robot1, robot2]" in text and "total cost:" in text and "time per phase:" in text


def test_plan_bad_scenario_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    assert main(["plan", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("taskupdate: error:") and "\n" not in err


def test_generator_is_seeded_and_prefix_stable():
    a, b = generate_scenario(4, 5, 8), generate_scenario(4, 5, 8)
    assert a == b
    small = generate_scenario(4, 2, 3)
    assert small["robots"] == {k: a["robots"][k] for k in ("robot1", "robot2")}
    assert small["new_task"]["subtasks"] == a["new_task"]["subtasks"][:3]
    assert len(set(a["new_task"]["subtasks"])) == 8
    assert generate_scenario(5, 5, 8) != a
    one = single_robot_scenario(a, "robot3")
    assert list(one["robots"]) == ["robot3"] and one["new_task"] == a["new_task"]


def test_generated_scenarios_are_valid():
    from taskupdate_ros.model.scenario import scenario_from_dict

    for seed in range(5):
        sc = scenario_from_dict(generate_scenario(seed, 6, 10))
        assert len(sc.robots) == 6 and len(sc.new_task.subtasks) == 10


def test_experiment_quick_smoke(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "robots", "--quick", "--out", str(out), "--no-progress"]) == 0
    files = {p.name for p in out.iterdir()}
    assert {"robots_raw.csv", "robots_summary.csv", "robots_cost.png", "robots_time.png"} <= files
    rows = list(csv.DictReader((out / "robots_raw.csv").read_text().splitlines()))
    assert len(rows) == 3 * 2
    for r in rows:
        assert float(r["token_cost"]) >= float(r["optimal_cost"]) - 1e-9 or int(r["token_assigned"]) < int(
            r["optimal_assigned"])
        if r["exhaustive_timed_out"] == "0":
            assert abs(float(r["exhaustive_cost"]) - float(r["optimal_cost"])) < 1e-6
    summary = list(csv.DictReader((out / "robots_summary.csv").read_text().splitlines()))
    assert [int(r["n"]) for r in summary] == [1, 2, 3]
    # a second run, with two worker processes, reuses the cached tables and gives the same results
    assert main(["experiment", "robots", "--quick", "--out", str(out), "--no-progress", "--jobs", "2"]) == 0
    again = list(csv.DictReader((out / "robots_raw.csv").read_text().splitlines()))
    assert [(r["token_cost"], r["optimal_cost"]) for r in again] == [(r["token_cost"], r["optimal_cost"]) for r in rows]
    assert all(r["synth_cached"] == "1" for r in csv.DictReader((out / "robots_raw.csv").read_text().splitlines()))
    assert "n=3" in capsys.readouterr().out


def test_every_generated_robot_with_two_ordering_tasks_has_a_current_behaviour():
    """The generator's robots must be able to run their current task (a robot with none stops a whole `taskupdate
    team` of a generated scenario: "its current task has no behaviour").  The robots at risk are those whose two
    current formulas both order a room first; each gets its current plan from the real synthesis."""
    from taskupdate_ros.model.scenario import scenario_from_dict
    from taskupdate_ros.synthesis import current_plan, translate_cached

    checked = 0
    for seed in range(40):
        d = generate_scenario(seed, 300, 2)
        at_risk = [rid for rid, r in d["robots"].items() if sum(" U " in f for f in r["task"]) == 2]
        if not at_risk:
            continue
        sc = scenario_from_dict({**d, "robots": {rid: d["robots"][rid] for rid in at_risk}})
        for rid in at_risk:
            autos = [translate_cached(f) for f in sc.robots[rid].task]
            assert current_plan(sc.robot_model(rid), autos, sc.suffix_weight) is not None, (seed, rid)
            checked += 1
    assert checked > 200
