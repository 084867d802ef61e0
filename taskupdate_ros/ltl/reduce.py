"""Language-preserving reductions of a state-based Büchi automaton that need no letter enumeration.

:func:`trim` removes unreachable states and *dead* ones (no accepting cycle reachable from them);
:func:`bisimulation_quotient` merges the states with the same acceptance and the same guards into the
same classes.  The automata of the translator have at most one edge per (source, target); both keep it so.
"""

from __future__ import annotations

import operator

from taskupdate_ros.graph import strongly_connected_components

from .buchi import Buchi, Guard
from .quotient import join_edges, quotient, refine


def trim(b: Buchi) -> Buchi:
    """Keep the states reachable from the initial one that can reach an accepting cycle; renumber
    (initial state 0, the others in increasing order).  Nothing left: one state without edges."""
    init, acc, edges, names = b.initial, b.accepting, b.edges, b.state_names
    reach = {init}
    stack = [init]
    while stack:
        q = stack.pop()
        for _, t in edges[q]:
            if t not in reach:
                reach.add(t)
                stack.append(t)
    succ = {q: [t for _, t in edges[q] if t in reach] for q in reach}
    good: set[int] = set()
    for comp in strongly_connected_components(sorted(reach), succ):
        cs = set(comp)
        nontrivial = len(comp) > 1 or comp[0] in succ[comp[0]]
        if nontrivial and cs & acc:
            good |= cs
    # backwards closure
    pred: dict[int, list[int]] = {q: [] for q in reach}
    for q in reach:
        for t in succ[q]:
            pred[t].append(q)
    stack = list(good)
    while stack:
        q = stack.pop()
        for p in pred[q]:
            if p not in good:
                good.add(p)
                stack.append(p)
    if init not in good:
        return Buchi(b.atoms, 1, 0, frozenset(), [[]], b.formula, [names[init]] if names else None)
    keep = [init] + sorted(q for q in good if q != init)
    if len(keep) == b.num_states and init == 0 and all(len({t for _, t in row}) == len(row) for row in edges):
        return b  # nothing to remove, renumber or join: no copy of the edges
    new = {q: i for i, q in enumerate(keep)}
    out = [join_edges(((g, new[t]) for g, t in edges[q] if t in new), operator.or_) for q in keep]
    return Buchi(b.atoms, len(keep), 0, frozenset(new[q] for q in acc if q in new), out, b.formula,
                 [names[q] for q in keep] if names else None)


def bisimulation_quotient(b: Buchi) -> Buchi:
    """Quotient by the coarsest bisimulation that separates accepting from other states (guards
    compared as they are written); the initial state's class becomes state 0."""
    n = b.num_states
    gid: dict[Guard, int] = {}
    numbered = [[(gid.setdefault(g, len(gid)), t) for g, t in row] for row in b.edges]
    cls = refine([1 if q in b.accepting else 0 for q in range(n)], numbered)
    init = b.initial
    if all(t != init for row in b.edges for _, t in row):
        # an initial state without incoming edges is visited once: its acceptance does not matter, so it
        # joins a state with the same guards into the same classes (the others' classes do not change)
        sig = frozenset((g, cls[t]) for g, t in numbered[init])
        for q in range(n):
            if q != init and cls[q] != cls[init] and frozenset((g, cls[t]) for g, t in numbered[q]) == sig:
                cls = [cls[q] if p == init else c for p, c in enumerate(cls)]
                break
    new, members = quotient(cls, init)
    if len(members) == n:
        return b
    edges = [join_edges(((g, new[t]) for q in qs for g, t in b.edges[q]), operator.or_) for qs in members]
    names = [b.state_names[qs[0]] for qs in members] if b.state_names else None
    acc = frozenset(new[q] for q in b.accepting if q != init or len(members[new[q]]) == 1)
    return Buchi(b.atoms, len(members), 0, acc, edges, b.formula, names)


RELAX_MAX = 300  # states up to which relax_acceptance runs (one graph search per state)


def relax_acceptance(b: Buchi) -> Buchi:
    """Change the acceptance of the states whose acceptance does not matter, keeping the language.

    A state ``p`` whose every cycle passes through another accepting state (``p`` is on no cycle of the
    automaton without those states) can be accepting or not: a run through ``p`` infinitely often goes
    round such cycles infinitely often.  Used to make the classes of the bisimulation that ignores acceptance
    uniform, so that the quotient merges them: in a class with both kinds, the non-accepting members become
    accepting if each of them is free (adding acceptance only widens the others' condition, so all at once
    is sound), otherwise the free accepting members lose their acceptance, one at a time, each re-checked
    against the current set (removing it narrows the others' condition)."""
    n = b.num_states
    if n <= 1 or n > RELAX_MAX:
        return b
    succ = [[t for _, t in row] for row in b.edges]
    acc = set(b.accepting)

    def on_cycle_avoiding(p: int, blocked: set[int]) -> bool:
        seen = {p}
        stack = [p]
        while stack:
            q = stack.pop()
            for t in succ[q]:
                if t == p:
                    return True
                if t not in seen and t not in blocked:
                    seen.add(t)
                    stack.append(t)
        return False

    gid: dict[Guard, int] = {}
    numbered = [[(gid.setdefault(g, len(gid)), t) for g, t in row] for row in b.edges]
    cls = refine([0] * n, numbered)
    members: dict[int, list[int]] = {}
    for q in range(n):
        members.setdefault(cls[q], []).append(q)
    for qs in members.values():
        if len({q in acc for q in qs}) < 2:
            continue
        others = [q for q in qs if q not in acc]
        if not any(on_cycle_avoiding(p, acc) for p in others):
            acc.update(others)  # every non-accepting member free: all accepting
            continue
        for q in qs:
            if q in acc and not on_cycle_avoiding(q, acc - {q}):
                acc.discard(q)
    if acc == b.accepting:
        return b
    return Buchi(b.atoms, n, b.initial, frozenset(acc), b.edges, b.formula, b.state_names)
