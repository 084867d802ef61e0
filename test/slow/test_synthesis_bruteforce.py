"""Plans as cheap as the robot allows, whatever the automaton: a brute-force oracle without automata.

The oracle knows no Büchi automaton.  It rebuilds the robot's moves from the raw scenario dict,
enumerates the robot's lassos ``π = s_0 .. s_p`` (``s_0`` the robot's state when the new task
arrives, ``s_p = q*``) and cycles ``s_p -> c_1 .. -> s_p`` up to a length bound, and keeps a lasso
iff for every formula

* its word satisfies it by the direct semantics (``holds``): a current formula on
  history · prefix · cycle^ω (the whole word since the robot started), a new sub-task on
  prefix · cycle^ω;
* the prefix π (q* included, history excluded) holds a *witness position* of it: a position where
  every eventuality of its negation normal form (``F b``, ``a U b``, ``a M b``) that holds there
  is fulfilled there (``b``; ``a & b`` for ``M``).  This is the automaton-free reading of the cost
  definition's "every automaton visits an accepting state along π": for the formulas drawn here
  (reach, recurrence, until, weak until, response, avoid-until: the templates of issue 13; no
  ``X``), an automaton built for them accepts after the step that fulfils what is pending.

Its cost is ``cost(π) + w · cost(cycle)`` (docs/ARCHITECTURE.md "Cost definition").  The
synthesized Γ(S) must never exceed the cheapest kept lasso, for every subset S: the plan does not
pay for the translator's choices (which run it took on the history, whether an accepting state has
a self-loop).  Both minimal cases of issue 13 are fixed cases with their exact values.
"""

import itertools
import math

import pytest
from helpers.synth_random_helpers import raw_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskupdate_ros.ltl import holds, nnf, parse
from taskupdate_ros.ltl.semantics import satisfying_positions
from taskupdate_ros.model import scenario_from_dict
from taskupdate_ros.synthesis import synthesize_robot

INF = math.inf


def two_regions(w, stay, after_steps):
    return {"name": "issue13", "cost": {"suffix_weight": w},
            "workspace": {"regions": ["r1", "r2"], "moves": [["r1", "r2", 1.0]], "stay_cost": stay},
            "capabilities": {},
            "robots": {"rb": {"capabilities": [], "start": {"region": "r1"}, "task": ["GF r1"]}},
            "new_task": {"after_steps": after_steps, "subtasks": ["F r2"]}}


@pytest.mark.parametrize("w, stay, after_steps, want", [
    (1.0, 0.3, 0, (0.3, 2.3)),  # structure: staying in r1 is one stay, whatever GF r1's automaton looks like
    (0.0, 0.1, 1, (0.0, 1.0)),  # history: every state consistent with the executed r1 r1, not only the run's
])
def test_issue13_minimal_cases(w, stay, after_steps, want):
    data = two_regions(w, stay, after_steps)
    tables, ctx = synthesize_robot(scenario_from_dict(data, source="issue13"), "rb")
    got = (tables.cost(frozenset()), tables.cost(frozenset([0])))
    assert got == pytest.approx(want)
    best = brute_force(data, "rb", ctx)
    assert (best[frozenset()], best[frozenset([0])]) == pytest.approx(want)  # the oracle agrees


def _eventualities(formula):
    """``[(eventuality, its goals)]`` of ``nnf(formula)``: ``F b``/``a U b`` -> ``[b]``, ``a M b`` -> ``[a, b]``."""
    f = nnf(parse(formula))
    return [(g, g.children if g.op == "M" else g.children[-1:]) for g in set(f.subformulas())
            if g.op in ("F", "U", "M")]


def witness_positions(formula, prefix, cycle):
    """Positions of ``prefix · cycle^ω`` where every eventuality of ``nnf(formula)`` that holds is fulfilled."""
    n = len(prefix) + len(cycle)
    ok = [True] * n
    for g, goals in EVENTUALITIES.setdefault(formula, _eventualities(formula)):
        now = satisfying_positions(g, prefix, cycle)
        sat = [satisfying_positions(c, prefix, cycle) for c in goals]
        for i in range(n):
            if now[i] and not all(x[i] for x in sat):
                ok[i] = False
    return ok


EVENTUALITIES: dict = {}


def kept(formula, prefix, cycle, first, last, memo={}):  # noqa: B006 (a cache)
    """The word satisfies ``formula`` and positions ``first..last`` (π) hold a witness of it."""
    f = PARSED.get(formula) or PARSED.setdefault(formula, parse(formula))
    atoms = f.atoms()
    key = (formula, tuple(x & atoms for x in prefix), tuple(x & atoms for x in cycle), first, last)
    hit = memo.get(key)
    if hit is None:
        hit = memo[key] = holds(f, prefix, cycle) and any(witness_positions(formula, prefix, cycle)[first:last + 1])
    return hit


PARSED: dict = {}


def brute_force(data, rid, ctx, max_paths=1000):
    """Cheapest kept lasso per subset of the sub-tasks (subsets without one are absent).

    Lassos are tried in increasing cost; the search stops once every subset has one.
    """
    states, label, succ = raw_robot(data, rid)
    st_ = ctx.exec_state
    cs = ctx.model.component_states(st_.robot_state)
    start = (cs["region"],) + tuple(cs[c] for c in data["robots"][rid]["capabilities"])
    hist = list(st_.history)
    h = len(hist)
    current = [str(parse(f)) for f in data["robots"][rid]["task"]]
    subs = [str(parse(f)) for f in data["new_task"]["subtasks"]]
    w = data["cost"]["suffix_weight"]
    paths, frontier = [[start]], [[start]]
    while frontier and len(paths) < max_paths:
        frontier = [p + [s2] for p in frontier for s2 in succ[p[-1]]][: max_paths - len(paths)]
        paths.extend(frontier)
    lassos = []
    for p in paths:
        costs = [0.0]
        for a, b in zip(p, p[1:], strict=False):
            costs.append(costs[-1] + succ[a][b])
        for loop in range(len(p)):
            back = succ[p[-1]].get(p[loop])
            if back is not None:
                total = costs[loop] + w * (costs[-1] - costs[loop] + back) if w else costs[loop]
                lassos.append((total, len(p), p, loop))
    lassos.sort(key=lambda x: (x[0], x[1]))
    best: dict[frozenset[int], float] = {}
    seen = set()
    every = 1 << len(subs)
    for total, _, p, loop in lassos:
        word = tuple(label(s) for s in p)
        if (word, loop) in seen:
            continue
        seen.add((word, loop))
        pre, cyc = list(word[:loop]), list(word[loop:])
        if not all(kept(f, hist + pre, cyc, h, h + loop) for f in current):
            continue
        okj = [j for j, g in enumerate(subs) if kept(g, pre, cyc, 0, loop)]
        for k in range(len(okj) + 1):
            for S in itertools.combinations(okj, k):
                best.setdefault(frozenset(S), total)
        if len(best) == every:
            break
    return best


REGIONS = ["r0", "r1", "r2"]
TEMPLATES = ["F {x}", "GF {x}", "{x} U {y}", "{x} W {y}", "G({x} -> F {y})", "!{x} U {y}", "F({x} & a)",
             "GF({x} & a)", "F {x} & F {y}", "(!{x} U {y}) & F a", "G !{x}", "GF {x} & GF {y}"]


@st.composite
def scenarios(draw):
    n = draw(st.integers(2, 3))
    regions = REGIONS[:n]
    cost = st.sampled_from([0.5, 1.0, 1.5, 2.0])
    moves = [[regions[i], regions[i + 1], draw(cost)] for i in range(n - 1)]
    if n == 3 and draw(st.booleans()):
        moves.append(["r0", "r2", draw(cost), {"directed": draw(st.booleans())}])
    with_cap = draw(st.booleans())
    caps = {"ca": {"initial": "off", "states": {"off": [], "on": ["a"]},
                   "transitions": [["off", "on", draw(st.sampled_from([0.0, 0.3]))], ["on", "off", 0.0]]}}

    def formula():
        t = draw(st.sampled_from(TEMPLATES if with_cap else [t for t in TEMPLATES if "a" not in t.replace("{", "")]))
        return t.format(x=draw(st.sampled_from(regions)), y=draw(st.sampled_from(regions)))

    return {"name": "bf", "cost": {"suffix_weight": draw(st.sampled_from([0.0, 0.5, 1.0]))},
            "workspace": {"regions": regions, "moves": moves, "stay_cost": draw(st.sampled_from([0.0, 0.1, 0.3]))},
            "capabilities": caps if with_cap else {},
            "robots": {"r": {"capabilities": ["ca"] if with_cap else [],
                             "start": {"region": draw(st.sampled_from(regions))},
                             "task": [formula() for _ in range(draw(st.integers(1, 2)))]}},
            "new_task": {"after_steps": draw(st.integers(0, 3)),
                         "subtasks": [formula() for _ in range(draw(st.integers(1, 3)))]}}


COMPARED = []


@pytest.mark.xdist_group("bruteforce")  # (with the check below, on one xdist worker: it reads what this collects)
@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_no_plan_costs_more_than_the_cheapest_lasso(data):
    sc = scenario_from_dict(data, source="bruteforce")
    tables, ctx = synthesize_robot(sc, "r")
    if ctx.exec_state is None:
        return
    best = brute_force(data, "r", ctx)
    m = len(data["new_task"]["subtasks"])
    for k in range(m + 1):
        for S in map(frozenset, itertools.combinations(range(m), k)):
            want = best.get(S, INF)
            got = tables.cost(S) if S in tables.costs else INF
            assert got <= want + 1e-9, (S, got, want, data)
            if math.isfinite(want):
                COMPARED.append(S)


@pytest.mark.xdist_group("bruteforce")  # (on the worker that ran the test above: it checks what that collected)
def test_the_oracle_compared_often():
    if not COMPARED:
        pytest.skip("run together with test_no_plan_costs_more_than_the_cheapest_lasso")
    assert len(COMPARED) >= 60
