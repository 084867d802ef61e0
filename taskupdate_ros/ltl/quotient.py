"""Quotients of automata by a partition of their states: the helpers every reduction of the translator uses.

:func:`refine` computes a bisimulation (the coarsest refinement of a partition in which the states of
a class have the same labelled edges into the same classes), :func:`quotient` numbers the classes of a
partition as the states of the quotient automaton, and :func:`join_edges` merges the edges that end up
parallel (same target) by joining their labels.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Sequence
from typing import TypeVar

L = TypeVar("L")  # an edge label: a Guard, or a set of letters as an int mask
K = TypeVar("K", bound=Hashable)  # what makes edges parallel: the target, or (target, marks)


def refine(cls: list[int], edges: Sequence[Iterable[tuple[int, int]]]) -> list[int]:
    """Coarsest refinement of the partition ``cls`` (``cls[q]``: the class of state ``q``) that is a
    bisimulation: two states stay together iff they have the same set of (label, class of the target)
    pairs.  ``edges[q]`` lists ``q``'s edges as (label number, target).  The result is a partition
    (class numbers are arbitrary)."""
    n = len(cls)
    num = len(set(cls))
    while True:
        base = max(cls, default=0) + 1  # (label, class) pairs encoded as one int: no tuple per edge and round
        sigs: dict[tuple[int, frozenset[int]], int] = {}
        new = [sigs.setdefault((cls[q], frozenset([lab * base + cls[t] for lab, t in edges[q]])), len(sigs))
               for q in range(n)]
        if len(sigs) == num:
            return cls
        cls, num = new, len(sigs)


def quotient(cls: Sequence[int], init: int) -> tuple[list[int], list[list[int]]]:
    """Number the classes of the partition ``cls`` as the states of a quotient: the class of ``init``
    is 0, the others follow in the order of their first state.

    Returns ``(new, members)``: ``new[q]`` is the quotient state of ``q`` and ``members[i]`` lists the
    states of quotient state ``i`` in increasing order (``members[i][0]`` is its representative).
    """
    first: dict[int, int] = {}
    for q, c in enumerate(cls):
        first.setdefault(c, q)
    number = {c: i for i, c in enumerate(sorted(first, key=lambda c: (c != cls[init], first[c])))}
    new = [number[c] for c in cls]
    members: list[list[int]] = [[] for _ in number]
    for q, i in enumerate(new):
        members[i].append(q)
    return new, members


def join_edges(edges: Iterable[tuple[L, K]], join: Callable[[L, L], L]) -> list[tuple[L, K]]:
    """One edge per key (``(label, key)`` pairs), the labels of parallel edges joined with ``join``,
    in the order of each key's first edge."""
    row: dict[K, L] = {}
    for label, key in edges:
        old = row.get(key)
        row[key] = label if old is None else join(old, label)
    return [(label, key) for key, label in row.items()]
