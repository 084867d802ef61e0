"""Budgets: translation and synthesis stop at explicit limits with one clear line, never MemoryError or a hang.

The 22-F-goal conjunction (470 characters over the paper example's propositions) is the formula that froze
every robot for 31 s and then failed with MemoryError; here it fails in seconds with the limit it ran over,
in the core, in `taskupdate ltl2ba`, `synth` and `plan`, and as a sub-task the robots cannot price.
"""

import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from taskupdate_ros.budget import DEFAULT_BUDGET, Budget, BudgetExceeded, checkpoint
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.ltl import translate

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
ACTIONS = ("pick_up", "drop_off", "pull_lever", "scan", "use_camera")


def big_formula(k: int = 22) -> str:
    """A conjunction of k reach goals F(room_r & action): 2^k tableau states, 3^k transitions."""
    return " & ".join([f"F(room{r} & {a})" for a in ACTIONS for r in range(1, 6)][:k])


def test_the_big_formula_is_the_issue_size():
    f = big_formula()
    assert f.count("F(") == 22 and 460 <= len(f) <= 480


def test_defaults_and_overrides():
    b = DEFAULT_BUDGET
    assert (b.automaton_states, b.automaton_edges, b.joint_states, b.memory_mb, b.time_s) == \
        (100_000, 1_000_000, 8_000_000, 4096.0, 300.0)
    assert b.with_(automaton_states=5, time_s=None).automaton_states == 5
    assert b.with_(time_s=None).time_s == 300.0
    assert Budget(automaton_states=0).limit("automaton_states") is None  # 0 lifts a limit
    for bad in (-1, float("nan"), float("inf"), True, "3"):
        with pytest.raises(TaskUpdateError, match="budget automaton_states must be a non-negative number"):
            Budget(automaton_states=bad)


def test_checkpoint_is_a_no_op_without_a_budget():
    checkpoint("automaton_states", 10**12)  # nothing active: never raises


def test_translation_stops_at_the_state_limit():
    with pytest.raises(BudgetExceeded, match=r"^sub-task 3: automaton over 100 states$"):
        with Budget(automaton_states=100).start().section("sub-task 3"):
            translate(big_formula(8))
    # the same formula within the default budget: 256 states
    with DEFAULT_BUDGET.start().section("sub-task 3"):
        assert translate(big_formula(8)).num_states == 256


def test_the_22_goal_formula_stops_within_its_budget():
    t0 = time.monotonic()
    with pytest.raises(BudgetExceeded, match=r"^sub-task 3: automaton over 1,000,000 transitions$") as info:
        with DEFAULT_BUDGET.start().section("sub-task 3"):
            translate(big_formula())
    assert info.value.label == "sub-task 3"
    # about 4 s idle (50 s measured at a load average of 50): the transition limit, long before the time budget
    assert time.monotonic() - t0 < DEFAULT_BUDGET.time_s


def test_wall_time_and_memory_limits():
    with pytest.raises(BudgetExceeded, match=r"^tables: over the time budget of 0.01 s$"):
        with Budget(time_s=0.01).start().section("tables"):
            time.sleep(0.02)
            checkpoint("time")
    with pytest.raises(BudgetExceeded, match=r"^tables: over the memory budget of 1 MiB \(\d+ MiB resident\)$"):
        with Budget(memory_mb=1).start().section("tables"):
            checkpoint("time")


def test_memory_error_inside_a_section_is_a_budget_error():
    with pytest.raises(BudgetExceeded, match="^sub-task 0: out of memory$"):
        with DEFAULT_BUDGET.start().section("sub-task 0"):
            raise MemoryError()


def test_planner_prices_the_other_subtasks_and_names_the_one_over_budget():
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
    from taskupdate_ros.synthesis import synthesize_robot

    sc = load_scenario(PAPER)
    p = ScenarioPlanner(sc, "robot1", budget=Budget(automaton_states=200))
    for _ in range(sc.new_task.after_steps):
        p.advance()
    subtasks = list(sc.new_task.subtasks) + [big_formula(9)]
    t = p.compute_tables(p.snapshot(), subtasks)
    ref, _ = synthesize_robot(sc, "robot1")
    assert t.m == 4 and t.zeta == list(ref.zeta) + [0]
    assert t.failures == {3: "sub-task 3: automaton over 200 states"}
    assert t.costs[frozenset([3])] == float("inf")
    assert {s: c for s, c in t.costs.items() if 3 not in s} == ref.costs
    for s, plan in t.behaviors.items():  # roles name the sub-tasks by their index in the task
        assert sorted(r for r in plan.roles if r != "current") == sorted(s)


@pytest.mark.parametrize("isolate", [True, False])
def test_a_changed_budget_applies_to_the_next_tables_also_for_a_cached_automaton(isolate):
    """``ros2 param set max_automaton_states`` sets the planner's budget: the worker process (each job carries
    its budget) and the in-process path apply it to the next computation; a sub-task whose automaton is already
    cached from the first job is checked against the new limit too, and fails with the reason."""
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

    sc = load_scenario(PAPER)
    p = ScenarioPlanner(sc, "robot1", isolate=isolate)
    try:
        subtasks = list(sc.new_task.subtasks)
        first = p.compute_tables(p.snapshot(), subtasks)
        assert not first.failures and sum(first.zeta) > 0
        p.budget = DEFAULT_BUDGET.with_(automaton_states=1)
        second = p.compute_tables(p.snapshot(), subtasks)
        assert second.zeta == [0] * len(subtasks)
        assert set(second.failures.values()) == {f"sub-task {j}: automaton over 1 states"
                                                 for j in range(len(subtasks))}
        p.budget = DEFAULT_BUDGET
        assert p.compute_tables(p.snapshot(), subtasks).zeta == first.zeta
    finally:
        p.close()


def run_cli(*args, timeout=400):
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=timeout)
    return p, time.monotonic() - t0


def assert_one_line(p, *fragments):
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr and "MemoryError" not in p.stderr, p.stderr
    for frag in fragments:
        assert frag in lines[0], lines[0]


@pytest.fixture(scope="module")
def big_scenario(tmp_path_factory):
    data = yaml.safe_load(PAPER.read_text())
    data["new_task"]["subtasks"].append(big_formula())
    path = tmp_path_factory.mktemp("budget") / "paper_big.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_cli_ltl2ba_clean_error_within_budget():
    p, took = run_cli("ltl2ba", "--stats", big_formula())
    assert_one_line(p, "argument 1: automaton over 1,000,000 transitions")
    assert took < DEFAULT_BUDGET.time_s
    p, _ = run_cli("ltl2ba", "--stats", "--max-automaton-states", "50", big_formula(6))
    assert_one_line(p, "argument 1: automaton over 50 states")
    p, _ = run_cli("ltl2ba", "--stats", "--max-automaton-states", "100", big_formula(6))
    assert p.returncode == 0 and "64 states" in p.stdout, p.stderr


def test_cli_synth_and_plan_clean_error_within_budget(big_scenario):
    p, took = run_cli("synth", str(big_scenario), "--robot", "robot1")
    assert_one_line(p, "sub-task 3: automaton over 1,000,000 transitions")
    assert took < DEFAULT_BUDGET.time_s
    p, took = run_cli("plan", str(big_scenario), "--json", "--max-automaton-edges", "100000")
    assert_one_line(p, "sub-task 3: automaton over 100,000 transitions")
    assert took < DEFAULT_BUDGET.time_s
    p, _ = run_cli("plan", str(PAPER), "--json", "--time-budget", "-1")
    assert_one_line(p, "--time-budget: time_budget must be in [0, 86400], got -1.0")
