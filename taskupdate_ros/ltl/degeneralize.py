"""SCC-aware degeneralization of a TGBA to a state-based Büchi automaton.

In an SCC whose internal transitions do not see every acceptance set no run can be accepting there,
so its states get no level counter; in an SCC where some sets are on every internal transition those
sets are ignored; the remaining ones get the usual level counter (a state ``(q, L)`` of the last level
is accepting; an SCC with no acceptance set left has all its states accepting).  Leaving an accepting
copy the counter either restarts at level 0 counting the edge's marks, or (``reset``) returns to level
0 without counting them, as Spin's never claims do: the two variants win on different formulas.
"""

from __future__ import annotations

import operator

from taskupdate_ros.budget import checkpoint
from taskupdate_ros.graph import strongly_connected_components

from .buchi import Buchi, Guard
from .quotient import join_edges
from .tgba import Tgba


def _levels(t: Tgba) -> tuple[list[int], list[list[int] | None]]:
    """(SCC of each state, per SCC: None = not accepting, [] = every state accepting, [sets...] = counted)."""
    n, k = len(t.edges), t.k
    comps = strongly_connected_components(range(n), {q: [s for _, s, _ in t.edges[q]] for q in range(n)})
    comp_of = [0] * n
    for ci, comp in enumerate(comps):
        for q in comp:
            comp_of[q] = ci
    relevant: list[list[int] | None] = []
    for ci, comp in enumerate(comps):
        internal = [m for q in comp for _, s, m in t.edges[q] if comp_of[s] == ci]
        if not internal:
            relevant.append([] if k == 0 else None)
            continue
        seen = 0
        always = ~0
        for m in internal:
            seen |= m
            always &= m
        if seen != (1 << k) - 1:
            relevant.append(None)
            continue
        relevant.append([i for i in range(k) if not always >> i & 1])
    return comp_of, relevant


def degeneralize(t: Tgba, reset: bool = False, rotate: int = 0, entry: bool = False) -> Buchi:
    """State-based Büchi automaton of ``t`` (initial state 0, states in discovery order); ``rotate`` turns
    the order in which each SCC's level counter expects its acceptance sets (any order is sound).  With
    ``entry`` an edge entering an SCC counts its marks for that SCC's counter (it starts at the level they
    reach instead of 0: ``G(!p0 | G(!p1 | F p2))`` gets 3 states instead of 4).  Sound and complete like the
    other variants: the counter only advances on sets seen, and a run stays in its last SCC forever, where
    every set must be seen infinitely often."""
    comp_of, relevant = _levels(t)
    if rotate:
        relevant = [r[rotate % len(r):] + r[:rotate % len(r)] if r else r for r in relevant]
    start = (t.init, 0)
    ids = {start: 0}
    order = [start]
    out_edges: list[list[tuple[Guard, int]]] = []
    acc: set[int] = set()
    i = 0
    guards = t.guards
    while i < len(order):
        checkpoint("automaton_states", len(order))
        q, lvl = order[i]
        rel = relevant[comp_of[q]]
        if rel is not None and (not rel or lvl == len(rel)):
            acc.add(i)
        row: list[tuple[Guard, int]] = []
        for g, s, m in t.edges[q]:
            if comp_of[s] != comp_of[q]:  # entering an SCC
                nrel = relevant[comp_of[s]]
                j = 0
                if entry and nrel:
                    while j < len(nrel) and m >> nrel[j] & 1:
                        j += 1
                nxt = (s, j)
            elif not rel or (lvl == len(rel) and reset):
                nxt = (s, 0)  # no counter, or (reset) leaving an accepting copy
            else:
                j = 0 if lvl == len(rel) else lvl
                while j < len(rel) and m >> rel[j] & 1:
                    j += 1
                nxt = (s, j)
            tid = ids.get(nxt)
            if tid is None:
                tid = ids[nxt] = len(order)
                order.append(nxt)
            row.append((guards[g], tid))
        out_edges.append([(g, s) for g, s in join_edges(row, operator.or_) if not g.is_false])
        i += 1
    names = [t.names[q] + (f"/{lvl}" if relevant[comp_of[q]] else "") for q, lvl in order]
    return Buchi(t.atoms, len(order), 0, frozenset(acc), out_edges, None, names)
