"""Plan gap 0 against other correct automata (issue 23, item 4): on random scenarios (regions, directed moves,
two capabilities, current tasks, 2-4 new sub-tasks over the reach / recurrence / until / response / next /
persistence / avoid templates, suffix weight 0 and 0.5), no Γ(S) computed with the translator's automata of the
sub-tasks exceeds the Γ(S) computed with any of a set of other automata of the same formulas: each rewriting
variant without the later stages' choices, every degeneralization variant (reset, entry marks) with and without
the reductions.  Each of those is a correct automaton (the language tests check the stages), so a cheaper plan
with one of them would be a cost the translator's choice adds.  (A regression guard: the cost definition
already makes plans robust to most choices, such as an accepting state without a self-loop or the run taken
on the history; on these scenarios no gap was found before or after the changes of issue 23.)"""

from __future__ import annotations

import math

from helpers.synth_random_helpers import random_scenario

from taskupdate_ros.ltl import parse
from taskupdate_ros.ltl.degeneralize import degeneralize
from taskupdate_ros.ltl.reduce import trim
from taskupdate_ros.ltl.rewrite import lift_suspended, nnf, simplify, temporal_reduce
from taskupdate_ros.ltl.tableau import tableau
from taskupdate_ros.ltl.translate import _reduce, _stages
from taskupdate_ros.model import scenario_from_dict
from taskupdate_ros.synthesis.api import initial_execution, translate_cached
from taskupdate_ros.synthesis.tables import compute_tables

SEEDS = range(150)


def other_automata(text: str) -> list:
    g = simplify(nnf(simplify(parse(text))))
    out = []
    rewritings = [temporal_reduce(g), temporal_reduce(g, or_next=False), g, lift_suspended(temporal_reduce(g))]
    for g2 in dict.fromkeys(rewritings):
        out.append(_stages(g2))
        t = tableau(g2)
        t.merge_parallel()
        t.merge_bisimilar()
        for reset in (False, True):
            for entry in (False, True):
                d = degeneralize(t, reset=reset, entry=entry)
                out += [trim(d), _reduce(d)]
    return out


def test_no_plan_costs_more_than_with_another_correct_automaton():
    compared = 0
    for seed in SEEDS:
        sc = scenario_from_dict(random_scenario(seed), source=f"gap{seed}")
        model, _, _, state = initial_execution(sc, "r")
        if state is None:
            continue
        formulas, w = list(sc.new_task.subtasks), sc.suffix_weight
        ours = compute_tables(model, state, [translate_cached(f) for f in formulas], w).costs
        others = [other_automata(f) for f in formulas]
        for k in range(max(len(o) for o in others)):
            theirs = compute_tables(model, state, [o[min(k, len(o) - 1)] for o in others], w).costs
            for S, c in theirs.items():
                if math.isfinite(c):
                    compared += 1
                    assert ours.get(S, math.inf) <= c + 1e-9, (seed, sorted(S), ours.get(S), c, formulas)
    assert compared >= 2000, compared
