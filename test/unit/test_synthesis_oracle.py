"""Independent brute-force oracle for the synthesized costs.

On small random scenarios the oracle rebuilds the robot's moves from the raw scenario dict
(not from the model layer) and enumerates every lasso ``s_0 .. s_l .. s_{n-1} (-> s_l)`` of
robot states up to length L; for each automaton it searches a run on that lasso
(``Buchi.successors`` only) meeting the cost definition of docs/ARCHITECTURE.md: the run starts
in any state consistent with the history (recomputed here from the labels), visits acceptance on
the prefix ``s_0..s_l`` and on the cycle ``s_l..s_{n-1}``, and closes.  The cost is
``cost(s_0..s_l) + w · cost(cycle)``, a cycle of stays in one state costing one stay.
The solver's cost must equal the oracle's minimum whenever the solver's plan fits in L steps,
and never exceed it otherwise; every synthesized behaviour must satisfy its formulas by direct
LTL semantics (``holds``), the
current task on the whole word including the execution history.
"""

import itertools
import math

import pytest
from helpers.synth_random_helpers import random_scenario, raw_robot

from taskupdate_ros.ltl import holds
from taskupdate_ros.model import scenario_from_dict
from taskupdate_ros.synthesis import synthesize_robot

INF = math.inf


def lasso_ok(buchi, z_init, fresh, word, loop):
    """Is there a run of ``buchi`` on the lasso ``word`` (closing to ``loop``) meeting the cost definition?

    Forward over runs, tracking (state, state at the loop position, accepted on the prefix, on the cycle).
    """
    n = len(word)
    first = buchi.successors(buchi.initial, word[0]) if fresh else tuple(z_init)
    frontier = set()
    for z in first:
        a = buchi.is_accepting(z)
        frontier.add((z, z if loop == 0 else None, a, a if loop == 0 else False))
    for t in range(1, n):
        nxt = set()
        for z, zl, ap, ac in frontier:
            for z2 in buchi.successors(z, word[t]):
                a = buchi.is_accepting(z2)
                nxt.add((z2, z2 if t == loop else zl, ap or (a and t <= loop), (ac or a) if t >= loop else False))
        frontier = nxt
    for z, zl, ap, ac in frontier:
        if ap and ac and zl in buchi.successors(z, word[loop]):
            return True
    return False


def oracle(states_succ, label, start, autos, w, max_len):
    """min cost per mask of automata (all masks) over lassos of at most ``max_len`` states."""
    r = len(autos)
    best = {}
    paths = [[start]]
    stack = [[start]]
    while stack:
        p = stack.pop()
        if len(p) < max_len:
            for s2 in states_succ[p[-1]]:
                q = p + [s2]
                paths.append(q)
                stack.append(q)
    for p in paths:
        word = [label(s) for s in p]
        costs = [0.0]
        for a, b in zip(p, p[1:], strict=False):
            costs.append(costs[-1] + states_succ[a][b])
        for loop in range(len(p)):
            back = states_succ[p[-1]].get(p[loop])
            if back is None:
                continue
            cyc = costs[-1] - costs[loop] + back
            if all(s == p[loop] for s in p[loop:]):
                cyc = back  # k stays in one state: the robot's period is one stay
            total = costs[loop] + w * cyc
            okm = 0
            for i, (b, z, fresh) in enumerate(autos):
                if lasso_ok(b, z, fresh, word, loop):
                    okm |= 1 << i
            for mask in range(1 << r):
                if okm & mask == mask and total < best.get(mask, INF):
                    best[mask] = total
    return best


def _length_bound(succ, start, max_paths=4000):
    """The longest L such that there are at most ``max_paths`` robot paths of L states from ``start``."""
    counts = {start: 1}
    total, L = 1, 1
    while L < 8:
        nxt = {}
        for s, k in counts.items():
            for s2 in succ[s]:
                nxt[s2] = nxt.get(s2, 0) + k
        if total + sum(nxt.values()) > max_paths:
            break
        counts = nxt
        total += sum(nxt.values())
        L += 1
    return L


EXACT = []


@pytest.mark.xdist_group("oracle")  # (with the check below, on one pytest-xdist worker: it reads what this collects)
@pytest.mark.parametrize("seed", range(100, 124))
def test_costs_equal_the_exhaustive_minimum(seed):
    data = random_scenario(seed, max_regions=4, subtasks=(1, 3))
    sc = scenario_from_dict(data, source=f"oracle{seed}")
    tables, ctx = synthesize_robot(sc, "r")
    states, label, succ = raw_robot(data, "r")
    w = sc.suffix_weight
    model = ctx.model

    def raw_state(i):
        cs = model.component_states(i)
        return (cs["region"],) + tuple(cs[c] for c in data["robots"]["r"]["capabilities"])

    # the current behaviour from the start
    cur_autos = [(b, None, True) for b in ctx.current_automata]
    L = _length_bound(succ, raw_state(model.initial))
    best0 = oracle(succ, label, raw_state(model.initial), cur_autos, w, L)
    full0 = (1 << len(cur_autos)) - 1
    if ctx.original_plan is None:
        assert full0 not in best0
        return
    plan_len = len(ctx.original_plan.prefix) + len(ctx.original_plan.cycle)
    if plan_len <= L:
        assert ctx.original_plan.cost == pytest.approx(best0[full0])
    else:
        assert ctx.original_plan.cost <= best0.get(full0, INF) + 1e-9

    # the tables from the snapshot after after_steps
    st = ctx.exec_state
    autos = [(b, zs, False) for b, zs in zip(st.automata, st.consistent(), strict=True)]
    for b, zs, z in zip(st.automata, st.consistent(), st.buchi_states, strict=True):  # history-consistent states
        run = {b.initial}
        for lab in st.history + [label(raw_state(st.robot_state))]:
            run = {z2 for z1 in run for z2 in b.successors(z1, lab)}
        assert set(zs) == run and z in run
    autos += [(b, None, True) for b in ctx.subtasks]
    rc = len(st.automata)
    L = _length_bound(succ, raw_state(st.robot_state))
    best = oracle(succ, label, raw_state(st.robot_state), autos, w, L)
    m = len(ctx.subtasks)
    for sub in itertools.product([0, 1], repeat=m):
        S = frozenset(j for j in range(m) if sub[j])
        mask = ((1 << rc) - 1) | sum(1 << (rc + j) for j in S)
        got = tables.cost(S)
        want = best.get(mask, INF)
        plan = tables.behaviors.get(S)
        if S not in tables.costs:  # pruned: must contain an infeasible subset
            assert any(not tables.feasible(S - {j}) for j in S) or any(tables.zeta[j] == 0 for j in S)
            assert math.isinf(want)
            continue
        if plan is None:
            assert math.isinf(got) and math.isinf(want), (S, got, want)
            continue
        if len(plan.prefix) + len(plan.cycle) <= L:
            assert got == pytest.approx(want), (S, got, want)
            EXACT.append((seed, S))
        else:
            assert got <= want + 1e-9
        pre, cyc = plan.word()
        for f in ctx.current_formulas:
            assert holds(f, st.history + pre, cyc)
        for j in S:
            assert holds(ctx.subtask_formulas[j], pre, cyc)


@pytest.mark.xdist_group("oracle")  # (on the worker that ran the test above: it checks what that collected)
def test_oracle_compared_exactly_often():
    """The length bound is large enough that most comparisons above were exact (run after them)."""
    if len(EXACT) == 0:
        pytest.skip("run together with test_costs_equal_the_exhaustive_minimum")
    assert len({seed for seed, _ in EXACT}) >= 12
