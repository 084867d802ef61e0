"""Reductions of a state-based Büchi automaton by direct simulation (Somenzi and Bloem 2000).

``p`` is direct-simulated by ``q`` when ``q`` is accepting if ``p`` is and every edge of ``p`` is
matched, letter by letter, by edges of ``q`` into states that simulate its target.  Then:
the quotient by simulation equivalence; pruning of edges to *little brothers* (an edge into ``t1`` loses
the letters on which the same state also goes to ``t2``, when ``t1`` is strictly simulated by ``t2``);
merging of an initial state without incoming edges into a state that simulates it both ways one step
deep (the initial state's acceptance never matters); each guard rewritten as a small DNF.  All keep the
language.  Guards are handled as sets of letters (:mod:`.boolmin`), so this runs only on automata for
which :func:`affordable` holds.
"""

from __future__ import annotations

import operator

from .boolmin import letters_mask, mask_to_guard
from .buchi import Buchi, Guard
from .quotient import join_edges, quotient

LETTERS_MAX = 16_000  # states * 2**atoms up to which letters are enumerated
STATES_MAX = 120
ATOMS_MAX = 8


def affordable(b: Buchi) -> bool:
    """Small enough for the letter-by-letter simulation (see the limits above)."""
    n, k = b.num_states, len(b.atoms)
    return k <= ATOMS_MAX and n * (1 << k) <= LETTERS_MAX and n <= STATES_MAX


def _matched(medges: list[list[tuple[int, int]]], sim: list[set[int]], p: int, q: int) -> bool:
    """Is every edge of ``p`` matched, letter by letter, by edges of ``q`` into states of ``sim[target]``?"""
    for mp, tp in medges[p]:
        cov = 0
        targets = sim[tp]
        for mq, tq in medges[q]:
            if tq in targets:
                cov |= mq
        if mp & ~cov:
            return False
    return True


def _greatest_simulation(medges: list[list[tuple[int, int]]], acc: frozenset[int]) -> list[set[int]]:
    """``sim[p]``: the states ``q`` that direct-simulate ``p`` (``medges``: edges with letter masks)."""
    n = len(medges)
    sim = [{q for q in range(n) if p not in acc or q in acc} for p in range(n)]
    changed = True
    while changed:
        changed = False
        for p in range(n):
            for q in list(sim[p]):
                if q != p and not _matched(medges, sim, p, q):
                    sim[p].discard(q)
                    changed = True
    return sim


def simulation_reduce(b: Buchi) -> Buchi:
    """The reductions of the module docstring; the initial state's class becomes state 0."""
    atoms, init, acc, edges = b.atoms, b.initial, b.accepting, b.edges
    n = len(edges)
    medges = [[(letters_mask(g, atoms), t) for g, t in edges[q]] for q in range(n)]
    sim = _greatest_simulation(medges, acc)
    # equivalence classes
    cls = list(range(n))
    for p in range(n):
        for q in sim[p]:
            if q < p and p in sim[q]:
                cls[p] = cls[q]
                break
    # An initial state without incoming edges is visited once, so its acceptance does not matter:
    # if it and some q simulate each other one step deep (targets compared by the simulation above,
    # acceptance of the pair ignored) they have the same language and the initial state joins q's class.
    free_init = all(t != init for row in edges for _, t in row)
    if free_init and all(cls[q] != cls[init] for q in range(n) if q != init):
        for q in range(n):
            if q != init and _matched(medges, sim, init, q) and _matched(medges, sim, q, init):
                cls[init] = cls[q]
                break
    # little brothers: at each state, drop the letters of an edge into t1 that an edge into
    # t2 also reads, when t1 is strictly simulated by t2
    pruned = []
    for q in range(n):
        row = medges[q]
        new_row = []
        for i, (m1, t1) in enumerate(row):
            m = m1
            for j, (m2, t2) in enumerate(row):
                if i != j and cls[t1] != cls[t2] and t2 in sim[t1] and t1 not in sim[t2]:
                    m &= ~m2
            if m:
                new_row.append((m, t1))
        pruned.append(new_row)
    # quotient: a class member's edges are all valid for the class
    new, members = quotient(cls, init)
    new_edges: list[list[tuple[Guard, int]]] = []
    for qs in members:
        row = sorted(join_edges(((m, new[t]) for q in qs for m, t in pruned[q]), operator.or_), key=lambda e: e[1])
        new_edges.append([(mask_to_guard(m, atoms), t) for m, t in row if m])
    new_acc = set()
    for i, qs in enumerate(members):
        others = [q for q in qs if q != init] if free_init and len(qs) > 1 else qs
        if any(q in acc for q in others):
            new_acc.add(i)
    names = [b.state_names[qs[0]] for qs in members] if b.state_names else None
    return Buchi(atoms, len(members), 0, frozenset(new_acc), new_edges, b.formula, names)
