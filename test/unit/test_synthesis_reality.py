"""synthesis.reality: a step that ended elsewhere is recorded as it happened, and the behaviour re-planned from
there satisfies the task (checked by direct LTL semantics on the executed word plus the new lasso)."""

from pathlib import Path

import pytest

from taskupdate_ros.ltl import holds
from taskupdate_ros.model import load_scenario
from taskupdate_ros.synthesis import adopt, advance, current_plan, start_execution, translate_cached
from taskupdate_ros.synthesis.reality import Infeasible, relocate, replan, state_in

ROOT = Path(__file__).resolve().parents[2]


def robot(formulas, rid="robot1"):
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    model = sc.robot_model(rid)
    autos = [translate_cached(f) for f in formulas]
    return model, start_execution(model, current_plan(model, autos))


def test_relocate_records_the_real_step_and_replan_starts_there():
    f = "(!(room1 & scan) U (room4 & scan)) & F(room1 & scan)"  # robot1's task (eq. 10)
    model, st = robot([f])
    st = advance(st, model, 1)
    planned = st.plan.step_at(st.position + 1).region
    there = next(r for r in ("room3", "room5", "room1") if r != planned)
    moved = relocate(st, model, state_in(model, there))
    assert moved.step == st.step + 1 and len(moved.history) == len(st.history) + 1
    assert model.region(moved.robot_state) == there and moved.trajectory[-1] == moved.robot_state
    plan = replan(moved, model)
    assert plan.step_at(0).state == moved.robot_state
    done = adopt(moved, plan)
    executed = done.history + [s.label for s in plan.prefix]
    assert holds(f, executed, [s.label for s in plan.cycle])


def test_a_word_that_already_violates_the_task_is_infeasible():
    model, st = robot(["G !room5 & GF room1"])
    with pytest.raises(Infeasible, match="violates"):
        relocate(st, model, state_in(model, "room5"))


def test_state_in_matches_the_actions_or_falls_back_to_idle():
    model, _ = robot(["F room1"])
    s = state_in(model, "room4", ["scan"])
    assert model.region(s) == "room4" and model.actions(s) == ("scan",)
    assert model.actions(state_in(model, "room4", ["no_such_action"])) == ()
    with pytest.raises(KeyError):
        state_in(model, "room9")
