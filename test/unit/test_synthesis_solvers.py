"""Product, lassos, execution and the cost-table solvers (shared joint search vs per-subset reference)."""

import math

import pytest
from helpers.synth_random_helpers import random_scenario

from taskupdate_ros.ltl import holds
from taskupdate_ros.ltl.buchi import Buchi, Guard
from taskupdate_ros.model import WTS, build_robot_model, motion_model, scenario_from_dict
from taskupdate_ros.synthesis import (
    adopt,
    advance,
    compute_tables,
    current_plan,
    execute,
    min_lasso,
    synthesize_robot,
    translate_cached,
)


def buchi_F(a):
    return Buchi((a,), 2, 0, frozenset({1}),
                 [[(Guard.literal(a, False), 0), (Guard.literal(a), 1)], [(Guard.true(), 1)]], f"F {a}")


def buchi_GF(a):
    row = [(Guard.literal(a, False), 0), (Guard.literal(a), 1)]
    return Buchi((a,), 2, 0, frozenset({1}), [list(row), list(row)], f"GF {a}")


def line_model(stay=0.0):
    mot = motion_model(["x", "y", "z"], [("x", "y", 1.0, False), ("y", "z", 2.0, False)], stay)
    cam = WTS.build("cam", {"off": [], "on": ["p"]}, "off", [("off", "on", 0.5), ("on", "off", 0.0)])
    return build_robot_model("rob", mot, [cam], "x")


def test_hand_built_F_and_GF():
    m = line_model()
    plan = min_lasso(m, m.initial, [buchi_F("z")], [None])
    assert plan.cost == pytest.approx(3.0)
    assert [s.region for s in plan.prefix] == ["x", "y"] and plan.cycle[0].region == "z"
    # the first label is read: F x holds at once, cost 0
    assert min_lasso(m, m.initial, [buchi_F("x")], [None]).cost == 0.0
    # GF z & GF x: prefix to a state where both have accepted, on a cycle visiting both
    plan = min_lasso(m, m.initial, [buchi_GF("z"), buchi_GF("x")], [None, None])
    assert plan.cost == pytest.approx(3.0)
    assert plan.cycle_cost == pytest.approx(6.0)
    assert {s.region for s in plan.cycle} >= {"x", "z"}
    # with a cycle weight the cycle is priced
    plan = min_lasso(m, m.initial, [buchi_GF("z"), buchi_GF("x")], [None, None], suffix_weight=0.5)
    assert plan.cost == pytest.approx(3.0 + 0.5 * 6.0)
    # an atom the robot lacks is always false for it: F q is infeasible
    assert min_lasso(m, m.initial, [buchi_F("q")], [None]) is None


def test_plan_printing_and_json():
    m = line_model()
    plan = min_lasso(m, m.initial, [buchi_F("p"), buchi_GF("z")], [None, None])
    text = plan.format()
    assert "prefix:" in text and "cycle (repeats):" in text and "back to step" in text
    js = plan.to_json()
    assert js["cost"] == plan.cost and len(js["prefix"]) == len(plan.prefix)
    assert js["automata"][0]["formula"] == "F p"
    assert all(len(s["buchi"]) == 2 for s in js["prefix"] + js["cycle"])


def test_execution_follows_the_run():
    m = line_model()
    b = buchi_GF("z")
    plan = current_plan(m, [b])
    for k in range(0, 9):
        st = execute(m, plan, k)
        assert st.step == k and len(st.history) == k and len(st.trajectory) == k + 1
        assert st.robot_state == plan.step_at(k).state
        # the Büchi state is one the automaton reaches on the executed word
        zs = {b.initial}
        for lab in st.history + [m.labels[st.robot_state]]:
            zs = {t for z in zs for t in b.successors(z, lab)}
        assert st.buchi_states[0] in zs
        assert st.cost == pytest.approx(plan.cost_until(k))
    st = execute(m, plan, 5)
    assert advance(execute(m, plan, 2), m, 3).robot_state == st.robot_state
    assert st.progress()[0]["accepted"]


def test_absorbing_two_new_tasks_in_turn():
    """A robot that absorbed one new task absorbs another: its current task then has two automata."""
    m = line_model()
    cur = [translate_cached("F(z & p)")]
    plan = current_plan(m, cur)
    st = execute(m, plan, 1)
    t1 = compute_tables(m, st, ["GF x", "F(y & p)"])
    assert t1.zeta == [1, 1]
    st2 = adopt(st, t1.behaviors[frozenset({0})])
    assert len(st2.automata) == 2
    st2 = advance(st2, m, 2)
    t2 = compute_tables(m, st2, ["G F y", "F(x & p)"])
    assert t2.zeta == [1, 1]
    hist = st2.history
    for subset, plan2 in t2.behaviors.items():
        pre, cyc = plan2.word()
        assert holds("F(z & p)", hist + pre, cyc)  # the original current task, whole word
        assert holds("GF x", hist[st.step:] + pre, cyc)  # the first new task, from when it arrived
        for j in subset:
            assert holds(["G F y", "F(x & p)"][j], pre, cyc)
    # monotone
    assert t2.cost({0, 1}) >= max(t2.cost({0}), t2.cost({1}))


def check_run(plan, exec_state, model):
    """The plan is a lasso of the product: robot moves with the stated costs, and runs of every automaton."""
    steps = plan.prefix + plan.cycle
    assert steps[0].state == exec_state.robot_state
    move = [dict(model.succ[s]) for s in range(model.num_states)]
    walk = [st.state for st in steps] + [plan.cycle[0].state]
    costs = [0.0]
    for a, b in zip(walk, walk[1:], strict=False):
        costs.append(costs[-1] + move[a][b])
    assert [st.cost for st in steps] == pytest.approx(costs[:-1])
    assert plan.prefix_cost == pytest.approx(costs[len(plan.prefix)])
    assert plan.cycle_cost == pytest.approx(costs[-1] - costs[len(plan.prefix)])
    first = steps[0]
    n_cur = len(exec_state.automata)
    for z, zs in zip(first.buchi[:n_cur], exec_state.consistent(), strict=True):
        assert z in zs  # the current task continues from a history-consistent state
    for b, z in zip(plan.automata[n_cur:], first.buchi[n_cur:], strict=True):
        assert z in b.successors(b.initial, first.label)
    pairs = list(zip(steps, steps[1:], strict=False)) + [(steps[-1], plan.cycle[0])]
    for a, c in pairs:
        for i, b in enumerate(plan.automata):
            assert c.buchi[i] in b.successors(a.buchi[i], c.label)
    for i, b in enumerate(plan.automata):  # acceptance on the prefix (q* included) and on the cycle
        assert any(b.is_accepting(st.buchi[i]) for st in plan.prefix + plan.cycle[:1])
        assert any(b.is_accepting(st.buchi[i]) for st in plan.cycle)


def _compare(tables_a, tables_b):
    for s in set(tables_a.costs) | set(tables_b.costs):
        ca, cb = tables_a.cost(s), tables_b.cost(s)
        assert (math.isinf(ca) and math.isinf(cb)) or ca == pytest.approx(cb, abs=1e-9), (s, ca, cb)


@pytest.mark.parametrize("seed", range(40))
def test_shared_solver_agrees_with_reference(seed):
    sc = scenario_from_dict(random_scenario(seed, subtasks=(2, 4)), source=f"random{seed}")
    shared, ctx = synthesize_robot(sc, "r")
    if ctx.exec_state is None:
        return
    ref = compute_tables(ctx.model, ctx.exec_state, ctx.subtasks, sc.suffix_weight, method="reference")
    _compare(shared, ref)
    lw = compute_tables(ctx.model, ctx.exec_state, ctx.subtasks, sc.suffix_weight, method="levelwise")
    for s, c in lw.costs.items():
        assert c == pytest.approx(ref.cost(s)) or (math.isinf(c) and math.isinf(ref.cost(s)))
    for s in ref.costs:  # levelwise may skip only supersets of infeasible sets
        if s not in lw.costs:
            assert any(not lw.feasible(s - {j}) for j in s)
    tiny = compute_tables(ctx.model, ctx.exec_state, ctx.subtasks, sc.suffix_weight, state_budget=5)
    for s, c in tiny.costs.items():
        assert c == pytest.approx(ref.cost(s)) or (math.isinf(c) and math.isinf(ref.cost(s)))
    # every behaviour satisfies its formulas; costs are monotone
    hist = ctx.exec_state.history
    for s, plan in shared.behaviors.items():
        pre, cyc = plan.word()
        for f in ctx.current_formulas:
            assert holds(f, hist + pre, cyc), (s, f)
        for j in s:
            assert holds(ctx.subtask_formulas[j], pre, cyc), (s, j)
        assert plan.cost == pytest.approx(shared.cost(s))
        check_run(plan, ctx.exec_state, ctx.model)
    for plan in ref.behaviors.values():
        check_run(plan, ctx.exec_state, ctx.model)
    for s, c in shared.costs.items():
        for j in s:
            assert c >= shared.cost(s - {j}) - 1e-9


def test_joint_space_shares_work_and_falls_back_over_budget():
    from taskupdate_ros.model import load_scenario

    sc = load_scenario("config/paper_example.yaml")
    tables, ctx = synthesize_robot(sc, "robot1")
    assert ctx.stats["method"] == "shared"
    assert ctx.stats["searches"] == 1 + 3 + 1  # Γ(∅), one per sub-task, one joint search for the rest
    st: dict = {}
    small = compute_tables(ctx.model, ctx.exec_state, ctx.subtasks, state_budget=10, stats=st)
    assert st["method"].startswith("levelwise")
    assert small.costs == tables.costs
