"""Accepting cycles through product states: the suffix of a lasso.

:class:`CycleOracle` answers "is there a valid cycle through ``q``, and which one" for one
:class:`~.product.Product`: existence from strongly connected components, the cycle itself by
:func:`~.search.dijkstra` inside the component.  :class:`CycleCache` serves many automaton subsets of
one family of views (the per-subset solver and the joint search), dropping automata that sit in
accepting sinks so that subsets share oracles.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

from taskupdate_ros.graph import strongly_connected_components
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.product import AutomatonView, Product, State
from taskupdate_ros.synthesis.search import dijkstra, rebuild_path

Cycle = tuple[float, list[State], list[float]]  # (cost of one turn, states [q, c1, ..], cumulative costs)


class CycleCache:
    """Cycle checks for many automaton subsets of one family of views, sharing work.

    An automaton in an *accepting sink* (accepting, and able to stay there on every letter the
    robot can produce) constrains no cycle: it can stay put and is accepting all along.  Such
    automata are dropped before the cycle search, so subsets that differ only in satisfied
    reach-like sub-tasks share one :class:`CycleOracle`; the cycle found is lifted back with the
    dropped automata staying in their states.  Existence and cheapest cost are unchanged: every
    cycle of the full product projects onto the reduced one, and every reduced cycle lifts.
    """

    def __init__(self, model: RobotModel, views: Sequence[AutomatonView], suffix_weight: float):
        self.model = model
        self.views = list(views)
        self.suffix_weight = suffix_weight
        self.sink = [[v.accepting[z] and all(z in v.step_letter(z, li) for li in range(len(v.letters)))
                      for z in range(v.buchi.num_states)] for v in self.views]
        self.oracles: dict[tuple[int, ...], CycleOracle] = {}

    def cycle(self, s: int, zs: Sequence[int], idx: Sequence[int]) -> Cycle | None:
        """A valid cycle through ``(s, zs restricted to idx)`` in the product of ``views[idx]``."""
        sink = self.sink
        keep = tuple(i for i in idx if not sink[i][zs[i]])
        res = self.reduced(s, keep, tuple(zs[i] for i in keep))
        if res is None:
            return None
        return lift(res, keep, {i: zs[i] for i in idx}, idx)

    def reduced(self, s: int, keep: tuple[int, ...], zk: tuple[int, ...]) -> Cycle | None:
        """A valid cycle through ``(s, zk)`` in the product of ``views[keep]`` (automata not in a sink)."""
        return self._oracle(keep).cycle((s, zk))

    def exists(self, s: int, keep: tuple[int, ...], zk: tuple[int, ...]) -> bool:
        """Whether :meth:`reduced` has a cycle, without building it (its strongly connected component)."""
        return self._oracle(keep).exists((s, zk))

    def _oracle(self, keep: tuple[int, ...]) -> CycleOracle:
        orc = self.oracles.get(keep)
        if orc is None:
            orc = self.oracles[keep] = CycleOracle(Product(self.model, [self.views[i] for i in keep]),
                                                   self.suffix_weight)
        return orc


def lift(cyc: Cycle, keep: Sequence[int], fixed: dict[int, int], idx: Sequence[int]) -> Cycle:
    """A cycle of the automata ``keep`` (:meth:`CycleCache.reduced`) as one of ``idx``, the others staying
    in their accepting sinks ``fixed[i]``."""
    cost, states, costs = cyc
    pos = {i: k for k, i in enumerate(keep)}
    lifted = [(s2, tuple(zk[pos[i]] if i in pos else fixed[i] for i in idx)) for s2, zk in states]
    return cost, lifted, costs


class CycleOracle:
    """Accepting cycles through product states, memoized, decided by strongly connected components.

    A state has a valid cycle (one step or more, meeting every automaton's accepting set) iff
    its SCC is non-trivial and contains an accepting state of every automaton.  The SCCs are
    computed lazily (Tarjan) on the part reachable from the first state asked about in a
    region, and reused for every later state there.  The cycle returned is

    * ``suffix_weight == 0`` (cycle cost does not count): a one-step stay if it is valid,
      otherwise a chain of shortest paths inside the SCC (to the nearest state accepting for an
      automaton not yet met, until all are met, then back);
    * otherwise the cheapest one: Dijkstra over (state, mask of acceptance sets met on the
      cycle) restricted to the SCC (a zero-cost stay is taken at once); when that costs more
      than the robot's stay at ``s`` and the robot can stay at ``s`` for ever on a valid cycle
      (stays only, through whatever automaton states the automata need, e.g. ``GF a`` whose
      accepting state has no self-loop), that cycle of stays, priced at one stay: the robot's
      behaviour is ``L(s)^ω`` either way, so the automaton's shape does not change its cost.
    """

    def __init__(self, product: Product, suffix_weight: float | None = None):
        self.product = product
        self.suffix_weight = suffix_weight
        self.comp_of: dict[State, int] = {}
        self.comp_good: list[bool] = []
        self.memo: dict[State, Cycle | None] = {}

    def cycle(self, q: State) -> Cycle | None:
        """``(cost, states [q, c1, ..], cumulative costs)`` of a valid cycle through ``q``, or None."""
        if q in self.memo:
            return self.memo[q]
        res = self._self_loop(q)
        if res is None:
            if q not in self.comp_of:
                self._classify(q)
            cid = self.comp_of[q]
            if self.comp_good[cid]:
                res = self._greedy(q, cid) if self.suffix_weight == 0 else self._cheapest(q, cid)
                if res is not None and self.suffix_weight != 0:
                    c_stay = self._stay_cost(q[0])
                    if c_stay is not None and c_stay < res[0]:
                        res = self._stays(q, c_stay) or res
        self.memo[q] = res
        return res

    def exists(self, q: State) -> bool:
        """Whether :meth:`cycle` finds one: ``q``'s component is non-trivial and meets every acceptance set."""
        hit = self.memo.get(q, False)
        if hit is not False:
            return hit is not None
        if q not in self.comp_of:
            self._classify(q)
        return self.comp_good[self.comp_of[q]]

    def _stay_cost(self, s: int) -> float | None:
        for s2, c in self.product.model.succ[s]:
            if s2 == s:
                return c
        return None

    def _stays(self, q: State, c_stay: float) -> Cycle | None:
        """The shortest cycle of stays at ``q``'s robot state through ``q`` meeting every acceptance set.

        Priced as one stay (the robot's period); its steps keep their real cumulative costs.
        """
        prod = self.product
        s, zs0 = q
        full = prod.full

        def nxt(zs: tuple[int, ...]) -> list[tuple[int, ...]]:
            choices = [v.step(z, s) for v, z in zip(prod.views, zs, strict=True)]
            return [] if not all(choices) else list(itertools.product(*choices))

        start = (zs0, prod.acc_mask(zs0))
        pred: dict[tuple[tuple[int, ...], int], tuple[tuple[int, ...], int] | None] = {}
        frontier = []
        for zs in nxt(zs0):
            node = (zs, start[1] | prod.acc_mask(zs))
            if node not in pred:
                pred[node] = None
                frontier.append(node)
        target = (zs0, full)
        while frontier and target not in pred:
            new = []
            for node in frontier:
                for zs in nxt(node[0]):
                    n2 = (zs, node[1] | prod.acc_mask(zs))
                    if n2 not in pred:
                        pred[n2] = node
                        new.append(n2)
            frontier = new
        if target not in pred:
            return None
        path = rebuild_path(pred, target)[:-1]  # the stays after q, up to (not including) q again
        states = [q] + [(s, zs) for zs, _ in path]
        return c_stay, states, [c_stay * k for k in range(len(states))]

    def _self_loop(self, q: State) -> Cycle | None:
        """A one-step cycle q -> q when it is certainly good enough.

        Valid iff the robot can stay, every automaton can stay reading L(s) and q accepts for all.
        It is the answer when the cycle's cost does not matter (w = 0, costs are prefix-only) or costs
        nothing; otherwise (None) the general search runs.
        """
        prod = self.product
        s, zs = q
        c_self = None
        for s2, c in prod.model.succ[s]:
            if s2 == s:
                c_self = c
                break
        if c_self is None or (self.suffix_weight != 0 and c_self != 0):
            return None
        if prod.acc_mask(zs) != prod.full:
            return None
        for v, z in zip(prod.views, zs, strict=False):
            if z not in v.step(z, s):
                return None
        return c_self, [q], [0.0]

    def _classify(self, q: State) -> None:
        """Tarjan on the not yet classified part reachable from ``q``."""
        prod = self.product
        comp_of = self.comp_of
        succ: dict[State, list[State]] = {}
        stack = [q]
        while stack:
            p = stack.pop()
            if p in succ:
                continue
            row = [t for t in prod.targets(p) if t not in comp_of]
            succ[p] = row
            stack.extend(t for t in row if t not in succ)
        for comp in strongly_connected_components(list(succ), succ):
            nontrivial = len(comp) > 1 or comp[0] in succ[comp[0]]
            mask = 0
            for p in comp:
                mask |= prod.acc_mask(p[1])
            cid = len(self.comp_good)
            self.comp_good.append(nontrivial and mask == prod.full)
            for p in comp:
                comp_of[p] = cid

    def _inside(self, cid: int, start: State, goal: Callable[[State, float], bool],
                at_least_one: bool) -> tuple[list[State], list[float]] | None:
        """Shortest path inside SCC ``cid`` from ``start`` to the nearest state where ``goal`` holds.

        With ``at_least_one`` the path makes one move or more (``start`` itself is not on it then).
        """
        prod = self.product
        comp_of = self.comp_of
        sources = prod.successors(start) if at_least_one else [(start, 0.0)]
        dist, pred, end = dijkstra(sources, prod.successors, goal=goal, restrict=lambda n: comp_of.get(n) == cid)
        if end is None:
            return None  # unreachable inside a good SCC
        path = rebuild_path(pred, end)
        return path, [dist[p] for p in path]

    def _greedy(self, q: State, cid: int) -> Cycle | None:
        prod = self.product
        met = prod.acc_mask(q[1])
        states, costs = [q], [0.0]
        cur, base = q, 0.0
        while met != prod.full:

            def meets_new(n: State, _d: float, want: int = prod.full & ~met) -> bool:
                return (prod.acc_mask(n[1]) & want) != 0

            leg = self._inside(cid, cur, meets_new, False)
            if leg is None:
                return None
            path, dists = leg  # path[0] is cur, which meets nothing new
            for n, dd in zip(path[1:], dists[1:], strict=True):
                states.append(n)
                costs.append(base + dd)
                met |= prod.acc_mask(n[1])
            cur, base = states[-1], costs[-1]
        back = self._inside(cid, cur, lambda n, _d: n == q, True)
        if back is None:
            return None
        path, dists = back  # from cur's first successor to q
        for n, dd in zip(path[:-1], dists[:-1], strict=True):
            states.append(n)
            costs.append(base + dd)
        return base + dists[-1], states, costs

    def _cheapest(self, q: State, cid: int) -> Cycle | None:
        prod = self.product
        comp_of = self.comp_of
        target = (q, prod.full)
        dist, pred, end = dijkstra(prod.masked_successors((q, prod.acc_mask(q[1]))), prod.masked_successors,
                                   goal=lambda n, _d: n == target, restrict=lambda n: comp_of.get(n[0]) == cid)
        if end is None:
            return None
        path = rebuild_path(pred, end)[:-1]  # from q's first successor; the end is q again
        return dist[end], [q] + [p[0] for p in path], [0.0] + [dist[p] for p in path]
