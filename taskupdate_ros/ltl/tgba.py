"""Transition-based generalized Büchi automata (TGBA), the tableau's output, and their bisimulation merge.

``edges[q]`` lists ``(guard number, target, marks)``: the guard is ``guards[guard number]`` (each
distinct guard is stored once, and edges made only of ints are tuples the cyclic garbage collector
stops tracking) and ``marks`` is a bit mask over the ``k`` acceptance sets (bit ``i``: the edge is in
set ``i``).  A run is accepting iff it takes an edge of every set infinitely often.  States are
numbered from 0; ``init`` is the initial one.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field

from .buchi import Guard
from .quotient import join_edges, quotient, refine

MERGE_MAX_EDGES = 20_000  # larger TGBAs get only the (cheaper) state-based bisimulation after degeneralization
PARALLEL_ATOMS_MAX = 8  # atoms of a group of parallel edges up to which their letters are enumerated ...
PARALLEL_EDGES_MAX = 16  # ... and edges in the group (more: the letter-exact guards only slow the later stages)


@dataclass
class Tgba:
    atoms: tuple[str, ...]  # sorted; the guards mention no others
    k: int  # number of acceptance sets
    guards: list[Guard] = field(default_factory=list)
    edges: list[list[tuple[int, int, int]]] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    init: int = 0
    _number: dict[Guard, int] = field(default_factory=dict, repr=False)

    def guard_number(self, g: Guard) -> int:
        """The number of ``g`` in ``guards`` (appended if new)."""
        i = self._number.get(g)
        if i is None:
            i = self._number[g] = len(self.guards)
            self.guards.append(g)
        return i

    def has_levels(self) -> bool:
        """Does degeneralization need a level counter somewhere (a generalized-accepting SCC)?"""
        return self.k > 1 or any(m != (1 << self.k) - 1 for row in self.edges for _, _, m in row)

    def merge_bisimilar(self, max_edges: int = MERGE_MAX_EDGES) -> None:
        """Merge the states with the same (guard, class of the target, marks) edges; the initial state
        becomes 0, the others keep their discovery order."""
        n, k = len(self.edges), self.k
        if n <= 1 or sum(len(r) for r in self.edges) > max_edges:
            return
        cls = refine([0] * n, [[(g << k | m, t) for g, t, m in row] for row in self.edges])
        new, members = quotient(cls, self.init)
        if len(members) == n:
            return
        # bisimilar states have the same edges up to the partition: the representative's suffice
        guards = self.guards
        rows = [join_edges(((guards[g], (new[t], m)) for g, t, m in self.edges[qs[0]]), operator.or_)
                for qs in members]
        self.edges = [[(self.guard_number(g), t, m) for g, (t, m) in row] for row in rows]
        self.names = [self.names[qs[0]] for qs in members]
        self.init = 0

    def merge_parallel(self) -> None:
        """One edge per (source, target, marks), with disjoint guards: on each letter, parallel edges
        (same source and target) become one edge whose marks are the union of theirs.

        Sound and complete: a run that takes the merged edge infinitely often can take the original edges
        in turn and sees every one of those sets infinitely often; a run of the original is one of the new
        automaton with at least its marks.  This is what makes ``GF a`` a deterministic automaton whose
        accepting copy loops on ``a`` (``a`` marked, ``!a`` not, instead of ``a`` marked and ``1`` not).
        """
        from .boolmin import letters_mask, mask_to_guard

        guards = self.guards
        for q, row in enumerate(self.edges):
            by_target: dict[int, list[tuple[int, int]]] = {}
            for g, t, m in row:
                by_target.setdefault(t, []).append((g, m))
            if all(len({m for _, m in es}) == 1 for es in by_target.values()):
                continue
            new_row: list[tuple[int, int, int]] = []
            for t, es in by_target.items():
                if len({m for _, m in es}) == 1:
                    new_row.extend((g, t, m) for g, m in es)
                    continue
                atoms = tuple(sorted(set().union(*(guards[g].atoms() for g, _ in es))))
                if len(atoms) > PARALLEL_ATOMS_MAX or len(es) > PARALLEL_EDGES_MAX:
                    new_row.extend((g, t, m) for g, m in es)
                    continue
                masks = [(letters_mask(guards[g], atoms), m) for g, m in es]
                by_marks: dict[int, int] = {}
                for letter in range(1 << len(atoms)):
                    union, seen = 0, False
                    for lm, m in masks:
                        if lm >> letter & 1:
                            union |= m
                            seen = True
                    if seen:
                        by_marks[union] = by_marks.get(union, 0) | 1 << letter
                for m, lm in by_marks.items():
                    new_row.append((self.guard_number(mask_to_guard(lm, atoms)), t, m))
            self.edges[q] = new_row
