"""The shared joint search of Alg. 2: Γ for every subset of two or more feasible sub-tasks at once.

A joint state is ``(robot state, one *run set* per automaton)`` (PAPER_NOTES 11): automaton i's run
set is every ``(z, visited)`` its runs can be in after the robot's path so far, ``visited`` telling
whether that run has met an accepting state on the prefix (the subset construction, with the
prefix's acceptance bit inside it).  Every robot path thus has exactly one joint state per step: a
nondeterministic automaton (``GF a`` guessing when it accepts, several runs consistent with the
history) does not multiply the joint space, and the current task starts from its history-consistent
states in one joint state.  A sub-task whose run set is empty is DEAD (it can never be in a candidate
again, and the joint states that differ only in how it died are one).

Subset T is a prefix candidate at a joint state iff every automaton of the current task and of T has
a visited run there; the first candidates in increasing distance whose choice of automaton states
(one visited run each) lies on a valid cycle of P_T (:class:`~.cycles.CycleCache`) give Γ(T).  A
product lasso of P_T is a robot path with one run per automaton, and conversely, so the costs equal
the per-subset searches' (tested against them and against exhaustive oracles).  The plan's run is
read back along the path: each automaton picks, step by step from q*, a predecessor in its run set.

This is the hot path, so it keeps its own Dijkstra over flat arrays (a joint state is an integer
code ``part * N + s``; run sets and tuples of them are interned) instead of :func:`~.search.dijkstra`;
plans are rebuilt with the shared :func:`~.search.rebuild_path`.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

from taskupdate_ros.budget import checkpoint
from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.cycles import Cycle, CycleCache
from taskupdate_ros.synthesis.execution import ExecutionState
from taskupdate_ros.synthesis.lasso import build_plan
from taskupdate_ros.synthesis.plan import Plan
from taskupdate_ros.synthesis.product import DEAD, AutomatonView, view
from taskupdate_ros.synthesis.search import rebuild_path

INF = math.inf
Record = Callable[[frozenset[int], Plan | None], None]  # stores Γ(T) and the plan of subset T
RunSet = tuple[int, ...]  # sorted codes 2·z + visited


def joint_search(model: RobotModel, exec_state: ExecutionState, subs: Sequence[Buchi], Y: Sequence[int], w: float,
                 budget: int, record: Record, st: dict[str, Any]) -> bool:
    """The shared search.  Returns False (nothing recorded) if the joint space exceeds ``budget``."""
    js = JointSearch(model, exec_state, subs, Y, w)
    if not js.run(budget):
        st["joint_states"] = js.reached
        return False
    st["joint_states"] = js.reached
    st["joint_settled"] = js.pops
    st["joint_automaton_parts"] = len(js.parts)
    st["searches"] += 1
    js.record_all(record)
    return True


class RunSets:
    """Interned run sets of one automaton seen from one robot model, with their memoized moves."""

    __slots__ = ("view", "sets", "ids", "visited", "moves")

    def __init__(self, v: AutomatonView):
        self.view = v
        self.sets: list[RunSet] = []
        self.ids: dict[RunSet, int] = {}
        self.visited: list[bool] = []  # some run of the set has met acceptance
        self.moves: list[list[int | None]] = []  # moves[set][letter] -> set id or DEAD (None: not yet)

    def intern(self, codes: RunSet) -> int:
        if not codes:
            return DEAD
        i = self.ids.get(codes)
        if i is None:
            i = self.ids[codes] = len(self.sets)
            self.sets.append(codes)
            self.visited.append(any(c & 1 for c in codes))
            self.moves.append([None] * len(self.view.letters))
        return i

    def start(self, states: Sequence[int]) -> int:
        """The set of runs that are in ``states`` now (each visited iff its state accepts)."""
        acc = self.view.accepting
        return self.intern(tuple(sorted({2 * z + acc[z] for z in states})))

    def step(self, sid: int, letter: int) -> int:
        row = self.moves[sid]
        hit = row[letter]
        if hit is None:
            v = self.view
            acc = v.accepting
            out = set()
            for c in self.sets[sid]:
                bit = c & 1
                for z2 in v.step_letter(c >> 1, letter):
                    out.add(2 * z2 + (bit or acc[z2]))
            hit = row[letter] = self.intern(tuple(sorted(out)))
        return hit

    def chosen(self, sid: int) -> list[int]:
        """Automaton states of the visited runs (candidates for q*)."""
        return sorted({c >> 1 for c in self.sets[sid] if c & 1})


class JointSearch:
    """One joint search (module docstring); :meth:`run`, then :meth:`record_all`."""

    def __init__(self, model: RobotModel, exec_state: ExecutionState, subs: Sequence[Buchi], Y: Sequence[int],
                 w: float):
        self.model = model
        self.Y = list(Y)
        self.w = w
        self.autos = list(exec_state.automata) + [subs[j] for j in Y]
        self.rc, self.ry = len(exec_state.automata), len(Y)
        self.views = [view(model, b) for b in self.autos]
        self.runsets = [RunSets(v) for v in self.views]
        self.N = model.num_states
        self.sig_letters, self.groups = _signature_groups(model, self.views)
        self.s0 = exec_state.robot_state
        self.start_sets = [rs.start(zs) for rs, zs in zip(self.runsets, exec_state.consistent(), strict=False)]
        self.start_sets += [rs.start(rs.view.first(self.s0)) for rs in self.runsets[self.rc:]]
        # parts: tuples of run-set ids, interned; per part its successor part per signature (-1: the
        # current task died) and its candidate mask (sub-tasks with a visited run, -1 if the current
        # task has none yet)
        self.parts: list[tuple[int, ...]] = []
        self.part_id: dict[tuple[int, ...], int] = {}
        self.valid: list[int] = []
        self.trans: list[list[int | None]] = []
        self.dist: list[float] = []
        self.pred: list[int] = []
        self.reached = 0
        self.pops = 0
        self.best: dict[int, tuple[float, int, tuple[int, ...], Cycle]] = {}
        self.cycles = CycleCache(model, self.views, w)

    # -- interning -------------------------------------------------------------------------------
    def part(self, sets: tuple[int, ...]) -> int:
        p = self.part_id.get(sets)
        if p is None:
            p = self.part_id[sets] = len(self.parts)
            self.parts.append(sets)
            self.trans.append([None] * len(self.sig_letters))
            self.dist.extend([INF] * self.N)
            self.pred.extend([-1] * self.N)
            rs, rc = self.runsets, self.rc
            if all(rs[i].visited[sets[i]] for i in range(rc)):
                m = 0
                for l_ in range(self.ry):
                    sid = sets[rc + l_]
                    if sid != DEAD and rs[rc + l_].visited[sid]:
                        m |= 1 << l_
                self.valid.append(m)
            else:
                self.valid.append(-1)
        return p

    def successor(self, p: int, sig: int) -> int:
        """The part after reading signature ``sig`` (-1 if the current task has no run left)."""
        letters = self.sig_letters[sig]
        out = []
        for i, sid in enumerate(self.parts[p]):
            if sid == DEAD:
                out.append(DEAD)
                continue
            rs = self.runsets[i]
            row = rs.moves[sid]
            sid2 = row[letters[i]]
            if sid2 is None:
                sid2 = rs.step(sid, letters[i])
            if sid2 == DEAD and i < self.rc:
                self.trans[p][sig] = -1
                return -1
            out.append(sid2)
        hit = self.trans[p][sig] = self.part(tuple(out))
        return hit

    def indices(self, t: int) -> list[int]:
        return list(range(self.rc)) + [self.rc + l_ for l_ in range(self.ry) if t >> l_ & 1]

    # -- the search ------------------------------------------------------------------------------
    def run(self, budget: int) -> bool:
        N, w = self.N, self.w
        p0 = self.part(tuple(self.start_sets))
        code0 = p0 * N + self.s0
        self.dist[code0] = 0.0
        self.reached = 1
        heap: list[tuple[float, int]] = [(0.0, code0)]
        targets = [t for t in range(1 << self.ry) if t.bit_count() >= 2]
        unresolved: set[int] = set(targets)
        done_masks: set[int] = set()
        settled = bytearray(len(self.dist))
        dist, pred, groups, valid, best = self.dist, self.pred, self.groups, self.valid, self.best
        successor = self.successor
        push, pop = heapq.heappush, heapq.heappop
        while heap and unresolved:
            d, code = pop(heap)
            if settled[code]:
                continue
            settled[code] = 1
            p, s = divmod(code, N)
            self.pops += 1
            if not self.pops & 1023:
                checkpoint("time")  # wall time and memory of the active budget
            M = valid[p]
            if M > 0 and M not in done_masks:
                if w:  # close subsets whose best total cannot be beaten any more
                    for t in [t for t in unresolved if t in best and best[t][0] <= d]:
                        unresolved.discard(t)
                self._candidates(code, d, M, unresolved)
                if not w and not _submasks_in(M, unresolved):
                    done_masks.add(M)
            if w and self.pops % 256 == 0 and all(t in best for t in unresolved):
                if d >= max(best[t][0] for t in unresolved):
                    break
            trans_row = self.trans[p]
            for sig, targets_ in groups[s]:
                p2 = trans_row[sig]
                if p2 is None:
                    p2 = successor(p, sig)
                if p2 < 0:
                    continue
                base = p2 * N
                if base >= len(settled):
                    settled.extend(bytes(len(dist) - len(settled)))
                for s2, c in targets_:
                    code2 = base + s2
                    nd = d + c
                    if nd < dist[code2]:
                        if dist[code2] == INF:
                            self.reached += 1
                        dist[code2] = nd
                        pred[code2] = code
                        push(heap, (nd, code2))
            if self.reached > budget or len(self.parts) * N > 8 * budget:
                return False
        return True

    def _candidates(self, code: int, d: float, M: int, unresolved: set[int]) -> None:
        """Price every unresolved subset of ``M`` at the settled joint state ``code``."""
        p, s = divmod(code, self.N)
        sets = self.parts[p]
        w, best = self.w, self.best
        choices = [rs.chosen(sid) if sid != DEAD else [] for rs, sid in zip(self.runsets, sets, strict=True)]
        for t in _submasks_in(M, unresolved):
            idx = self.indices(t)
            zs = [0] * len(sets)
            for combo in itertools.product(*(choices[i] for i in idx)):
                for i, z in zip(idx, combo, strict=True):
                    zs[i] = z
                cyc = self.cycles.cycle(s, zs, idx)
                if cyc is None:
                    continue
                total = d + w * cyc[0] if w else d
                if t not in best or total < best[t][0]:
                    best[t] = (total, code, tuple(zs), cyc)
                if not w:
                    break  # prefix-only cost: any valid cycle will do
            if not w and t in best:
                unresolved.discard(t)

    # -- results ---------------------------------------------------------------------------------
    def record_all(self, record: Record) -> None:
        N = self.N
        for t in range(1 << self.ry):
            if t.bit_count() < 2:
                continue
            T = frozenset(self.Y[l_] for l_ in range(self.ry) if t >> l_ & 1)
            hit = self.best.get(t)
            if hit is None:
                record(T, None)
                continue
            _, code, zs_end, cyc = hit
            idx = self.indices(t)
            path = rebuild_path(self.pred, code, -1)
            runs = [self._run_back(path, i, zs_end[i]) for i in idx]
            states = [(c % N, tuple(r[k] for r in runs)) for k, c in enumerate(path)]
            roles: list[Any] = ["current"] * self.rc + sorted(T)
            plan = build_plan(self.model, states, [self.dist[c] for c in path], cyc,
                              [self.autos[i] for i in idx], roles, self.w)
            record(T, plan)

    def _run_back(self, path: Sequence[int], i: int, z_end: int) -> list[int]:
        """A run of automaton ``i`` along ``path`` that ends in ``z_end`` having visited acceptance."""
        N, rs = self.N, self.runsets[i]
        v = self.views[i]
        acc = v.accepting
        out = [z_end]
        code_now = 2 * z_end + 1  # (z, visited) at the last step
        for k in range(len(path) - 1, 0, -1):
            s_now = path[k] % N
            prev = rs.sets[self.parts[path[k - 1] // N][i]]
            z_now, bit_now = code_now >> 1, code_now & 1
            for c in prev:
                if z_now in v.step(c >> 1, s_now) and bit_now == ((c & 1) or acc[z_now]):
                    code_now = c
                    break
            else:  # pragma: no cover - the run sets were built from exactly these moves
                raise AssertionError("joint: no predecessor run")
            out.append(code_now >> 1)
        out.reverse()
        return out


def _signature_groups(model: RobotModel, views: Sequence[AutomatonView]
                      ) -> tuple[list[tuple[int, ...]], list[list[tuple[int, list[tuple[int, float]]]]]]:
    """Robot successors grouped by the targets' letter signature (one letter id per automaton).

    Returns ``(letters of each signature, groups[s] = [(signature, [(s2, cost), ..]), ..])``.
    """
    sig_ids: dict[tuple[int, ...], int] = {}
    sig_of = []
    for s in range(model.num_states):
        key = tuple(v.letter_of[s] for v in views)
        sig_of.append(sig_ids.setdefault(key, len(sig_ids)))
    groups: list[list[tuple[int, list[tuple[int, float]]]]] = []
    for s in range(model.num_states):
        g: dict[int, list[tuple[int, float]]] = {}
        for s2, c in model.succ[s]:
            g.setdefault(sig_of[s2], []).append((s2, c))
        groups.append(list(g.items()))
    return list(sig_ids), groups  # in id order: ids are given in insertion order


def _submasks_in(M: int, pool: set[int]) -> list[int]:
    """Members of ``pool`` that are subsets of ``M`` (enumerating whichever side is smaller)."""
    k = M.bit_count()
    if (1 << k) <= len(pool):
        out = []
        sub = M
        while sub:
            if sub in pool:
                out.append(sub)
            sub = (sub - 1) & M
        return out
    return [t for t in pool if t & ~M == 0]
