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
