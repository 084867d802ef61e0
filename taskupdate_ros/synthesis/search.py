"""The one shortest-path kernel of synthesis: Dijkstra over an implicit graph, and the path rebuild.

Every search in :mod:`taskupdate_ros.synthesis` is :func:`dijkstra` over a successor function (the
graph is never built): the reference solver's prefix search (:mod:`.lasso`) and the cycle searches
(:mod:`.cycles`).  The joint search of :mod:`.joint` keeps its own flat-array loop (integer codes, no
dictionaries: it is the hot path) and shares :func:`rebuild_path`.

Ties between equal distances are broken by insertion order (a counter in the heap), so a search
is deterministic given the order in which ``successors`` yields.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Hashable, Iterable
from typing import Protocol, TypeVar

from taskupdate_ros.budget import checkpoint

N = TypeVar("N", bound=Hashable)
K = TypeVar("K", contravariant=True)
V = TypeVar("V", covariant=True)

INF = math.inf


class Predecessors(Protocol[K, V]):
    """``pred[node]``: a dict ``node -> node | None`` or a flat list ``code -> code | -1``."""

    def __getitem__(self, key: K, /) -> V: ...


def dijkstra(sources: Iterable[tuple[N, float]], successors: Callable[[N], Iterable[tuple[N, float]]], *,
             goal: Callable[[N, float], bool] | None = None, restrict: Callable[[N], bool] | None = None
             ) -> tuple[dict[N, float], dict[N, N | None], N | None]:
    """Dijkstra from ``sources`` (``(node, distance)`` pairs) over ``successors(node) -> (node, cost)``.

    ``goal(node, distance)`` is called once per settled node, in order of distance (it may record
    what it sees); the search stops at the first node where it returns true, before expanding it.
    ``restrict(node)`` false keeps a node out of the search (sources included).

    Returns ``(dist, pred, stop)``: tentative distances (final for settled nodes), predecessors
    (``None`` at a source; see :func:`rebuild_path`) and the node the goal stopped at, or None if
    the search ran out of nodes.
    """
    dist: dict[N, float] = {}
    pred: dict[N, N | None] = {}
    heap: list[tuple[float, int, N]] = []
    counter = itertools.count()
    get = dist.get
    push, pop = heapq.heappush, heapq.heappop
    for n, d0 in sources:
        if (restrict is None or restrict(n)) and d0 < get(n, INF):
            dist[n] = d0
            pred[n] = None
            push(heap, (d0, next(counter), n))
    done: set[N] = set()
    while heap:
        d, _, n = pop(heap)
        if n in done:
            continue
        done.add(n)
        if not len(done) & 1023:
            checkpoint("time")  # wall time and memory of the active budget
        if goal is not None and goal(n, d):
            return dist, pred, n
        for n2, c in successors(n):
            nd = d + c
            if nd < get(n2, INF) and (restrict is None or restrict(n2)):
                dist[n2] = nd
                pred[n2] = n
                push(heap, (nd, next(counter), n2))
    return dist, pred, None


def rebuild_path(pred: Predecessors[N, N | None], target: N, root: N | None = None) -> list[N]:
    """The path from a source to ``target``, following ``pred`` until ``root`` (``None``; ``-1`` for codes)."""
    path: list[N] = []
    n: N | None = target
    while n != root:
        assert n is not None
        path.append(n)
        n = pred[n]
    path.reverse()
    return path
