"""Exact language checks of automata by products against *reference* automata built with no optimization: the
tableau of the negation normal form, degeneralized with the plain level counter, unreachable and dead states
removed (``trim``).  Used by test/slow/test_ltl_language.py (Spot's corpus) and the unit tests of single
formulas.  Products are built letter by letter over every valuation of the given atoms; each guard is
evaluated once per letter (a table), so 8 atoms (256 letters) stay affordable."""

from __future__ import annotations

import itertools

from taskupdate_ros.graph import strongly_connected_components
from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.ltl.degeneralize import degeneralize
from taskupdate_ros.ltl.formula import Formula
from taskupdate_ros.ltl.reduce import trim
from taskupdate_ros.ltl.rewrite import nnf
from taskupdate_ros.ltl.tableau import tableau


def reference(f: Formula) -> Buchi:
    return trim(degeneralize(tableau(nnf(f))))


def letters(atoms: list[str]) -> list[frozenset[str]]:
    return [frozenset(c) for k in range(len(atoms) + 1) for c in itertools.combinations(atoms, k)]


def successors(b: Buchi, q: int, letter: frozenset[str]) -> list[int]:
    return [t for g, t in b.edges[q] if g.evaluate(letter)]


def _table(b: Buchi, sigma: list[frozenset[str]]) -> list[list[list[int]]]:
    """``table[q][i]``: the successors of ``q`` on ``sigma[i]``."""
    return [[successors(b, q, letter) for letter in sigma] for q in range(b.num_states)]


def product_has_accepting_cycle(a: Buchi, b: Buchi, sigma: list[frozenset[str]], *, b_avoid: bool = False) -> bool:
    """Some word has a run of ``a`` visiting its accepting states infinitely often together with a run of ``b``
    that does so too, or (``b_avoid``, ``b`` deterministic, completed with a rejecting sink) whose run visits
    ``b``'s accepting states only finitely often."""
    sink = b.num_states
    ta, tb = _table(a, sigma), _table(b, sigma)

    def b_succ(y: int, i: int) -> list[int]:
        if y == sink:
            return [sink]
        ys = tb[y][i]
        return ys if ys or not b_avoid else [sink]

    start = (a.initial, b.initial)
    succ: dict[tuple[int, int], list[tuple[int, int]]] = {}
    stack, seen = [start], {start}
    while stack:
        x, y = node = stack.pop()
        out = {(x2, y2) for i in range(len(sigma)) for x2 in ta[x][i] for y2 in b_succ(y, i)}
        succ[node] = list(out)
        for m in out - seen:
            seen.add(m)
            stack.append(m)
    if b_avoid:  # only the part where b's run is out of its accepting states
        keep = {n for n in seen if n[1] == sink or n[1] not in b.accepting}
        sub = {n: [m for m in succ[n] if m in keep] for n in keep}
        for comp in strongly_connected_components(sorted(keep), sub):
            if (len(comp) > 1 or comp[0] in sub[comp[0]]) and any(x in a.accepting for x, _ in comp):
                return True
        return False
    for comp in strongly_connected_components(sorted(seen), succ):
        if (len(comp) > 1 or comp[0] in succ[comp[0]]) and any(x in a.accepting for x, _ in comp) \
                and any(y in b.accepting for _, y in comp):
            return True
    return False
