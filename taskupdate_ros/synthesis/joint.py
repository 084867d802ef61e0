"""The shared joint search of Alg. 2: Γ for many subsets of sub-tasks at once.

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

:class:`JointContext` holds what the searches of one table computation share (automaton views, run
sets, cycle oracles); :meth:`JointContext.search` runs one search for the sub-tasks ``Y`` and a list of
target subsets of them: Γ(∅) (``Y = []``), Γ({j}) (``Y = [j]``) and every subset of two or more
feasible sub-tasks (:func:`joint_search`).

This is the hot path, so it keeps its own Dijkstra over flat arrays (a joint state is an integer
code ``part * N + s``; run sets and tuples of them are interned) instead of :func:`~.search.dijkstra`.
The loop has two implementations with the same semantics, step for step: :meth:`JointSearch.run_python`
(the reference, and the fallback) and the compiled kernel of :mod:`._jointc` (C, built where a compiler
is present; :mod:`.kernel` loads it).  Both settle joint states in the same order (least distance,
ties to the least code), intern parts in the same order and call the same Python code for the
candidates, so their tables and plans are identical (test/test_synthesis_fast.py).
"""

from __future__ import annotations

import heapq
import itertools
import math
from array import array
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from taskupdate_ros.budget import checkpoint
from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis import kernel
from taskupdate_ros.synthesis.cycles import Cycle, CycleCache, lift
from taskupdate_ros.synthesis.execution import ExecutionState
from taskupdate_ros.synthesis.lasso import build_plan, lasso_cost
from taskupdate_ros.synthesis.plan import Plan
from taskupdate_ros.synthesis.product import DEAD, AutomatonView, view
from taskupdate_ros.synthesis.search import rebuild_path

INF = math.inf
Record = Callable[[frozenset[int], Plan | None], None]  # stores Γ(T) and the plan of subset T
RunSet = tuple[int, ...]  # sorted codes 2·z + visited


def joint_search(ctx: JointContext, Y: Sequence[int], budget: int, st: dict[str, Any]) -> JointSearch | None:
    """Every subset of two or more of ``Y`` in one search; None over ``budget``.

    The search is compacted (:meth:`JointSearch.compact`): its :meth:`~JointSearch.results` give the costs
    and :meth:`~JointSearch.plan` builds a subset's plan when asked (:class:`Behaviors`).
    """
    targets = [t for t in range(1 << len(Y)) if t.bit_count() >= 2]
    js = ctx.search(Y, targets, budget)
    st["joint_states"] = js.reached
    if not js.ok:
        return None
    st["joint_settled"] = js.pops
    st["joint_edges"] = js.edges
    st["joint_automaton_parts"] = len(js.parts)
    st["joint_kernel"] = js.kernel
    st["searches"] += 1
    js.compact()
    return js


class Behaviors(Mapping[frozenset[int], Plan]):
    """Subset -> plan, the joint search's plans built on first access (then kept).

    Pricing 2^m subsets needs their costs only; a robot follows the plan of the one subset it is
    allocated, so plans are not built (nor held: thousands of steps each) until asked for.  Iterating keys
    or testing membership builds nothing; ``values()``, ``items()`` and ``dict(...)`` build them all.
    Pickling keeps them lazy: the compacted search travels instead (:meth:`JointSearch.__getstate__`, ~4 MiB
    and 0.1 s for robots-0-0:robot4's 65,536 subsets against 69 MiB and 20 s of CPU for the plans), so a
    synthesis worker process hands its tables back at the cost of the table path.
    """

    def __init__(self) -> None:
        self._built: dict[frozenset[int], Plan] = {}
        self._lazy: dict[frozenset[int], tuple[JointSearch, int]] = {}
        self._back: dict[int, int] | None = None  # sub-task renumbering applied to the lazy plans' roles

    def add(self, subset: frozenset[int], plan: Plan) -> None:
        self._built[subset] = plan

    def add_lazy(self, subset: frozenset[int], js: JointSearch, target: int) -> None:
        self._lazy[subset] = (js, target)

    def relabeled(self, back: Mapping[int, int]) -> Behaviors:
        """The same behaviours with sub-task ``i`` renamed ``back[i]`` (in the keys and in the plans' roles),
        still built on demand."""
        out = Behaviors()
        out._built = {frozenset(back[i] for i in s): _relabel(p, back) for s, p in self._built.items()}
        out._lazy = {frozenset(back[i] for i in s): e for s, e in self._lazy.items()}
        prior = self._back
        out._back = dict(back) if prior is None else {i: back[j] for i, j in prior.items()}
        return out

    def __getitem__(self, subset: frozenset[int]) -> Plan:
        hit = self._built.get(subset)
        if hit is None:
            js, t = self._lazy[subset]  # KeyError: no plan (infeasible or never computed)
            hit = js.plan(t)
            if self._back is not None:
                hit = _relabel(hit, self._back)
            self._built[subset] = hit
            self._lazy.pop(subset, None)
        return hit

    def __iter__(self) -> Iterator[frozenset[int]]:
        yield from list(self._built)
        yield from list(self._lazy)

    def __len__(self) -> int:
        return len(self._built) + len(self._lazy)

    def __contains__(self, subset: object) -> bool:
        return subset in self._built or subset in self._lazy

    def __getstate__(self) -> dict[str, Any]:
        return {"built": self._built, "lazy": self._lazy, "back": self._back}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._built, self._lazy, self._back = state["built"], state["lazy"], state["back"]

    def __repr__(self) -> str:
        return f"Behaviors({len(self._built)} built, {len(self._lazy)} on demand)"


def _relabel(plan: Plan, back: Mapping[int, int]) -> Plan:
    import dataclasses

    return dataclasses.replace(plan, roles=[r if r == "current" else back[r] for r in plan.roles])


class RunSets:
    """Interned run sets of one automaton seen from one robot model, with their memoized moves."""

    __slots__ = ("view", "sets", "ids", "visited", "moves", "lb", "_to_accept")

    def __init__(self, v: AutomatonView):
        self.view = v
        self.lb: list[list[float] | None] = []  # per set: lower bound of the cost to a visited run, per s
        self._to_accept: list[list[float]] | None = None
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
            self.lb.append(None)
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

    def step_code(self, sid: int, letter: int) -> int:
        """:meth:`step` for the compiled kernel: ``-1`` (DEAD) or ``2 * set id + visited``."""
        hit = self.step(sid, letter)
        return DEAD if hit == DEAD else 2 * hit + self.visited[hit]

    def lb_row(self, sid: int, model: RobotModel) -> list[float]:
        """Per robot state s: a lower bound of the cost of any path from ``(s, this run set)`` to a joint
        state where the set has a visited run (0 if it has one now; inf: never).  Consistent: it drops by
        at most a move's cost along the move."""
        row = self.lb[sid]
        if row is None:
            dz = self._to_accept
            if dz is None:
                dz = self._to_accept = _to_acceptance(model, self.view)
            n = model.num_states
            row = [INF] * n
            for c in self.sets[sid]:
                if c & 1:
                    row = [0.0] * n
                    break
                dr = dz[c >> 1]
                row = [a if a <= b else b for a, b in zip(row, dr, strict=True)]
            self.lb[sid] = row
        return row

    def lb_bytes(self, sid: int, model: RobotModel) -> bytes:
        """:meth:`lb_row` for the compiled kernel (doubles)."""
        return array("d", self.lb_row(sid, model)).tobytes()

    def chosen(self, sid: int) -> list[int]:
        """Automaton states of the visited runs (candidates for q*)."""
        return sorted({c >> 1 for c in self.sets[sid] if c & 1})


class JointContext:
    """What the searches of one table computation share: views, run sets and cycle oracles.

    Automata are numbered globally: the current task's components first, then the sub-tasks.
    """

    def __init__(self, model: RobotModel, exec_state: ExecutionState, subs: Sequence[Buchi], w: float,
                 use_kernel: bool | None = None):
        self.model = model
        self.w = w
        self.use_kernel = use_kernel  # None: the compiled kernel where it loads; False: pure Python; True: C
        self.rc = len(exec_state.automata)
        self.autos = list(exec_state.automata) + list(subs)
        self.views = [view(model, b) for b in self.autos]
        self.runsets = [RunSets(v) for v in self.views]
        self.cycles = CycleCache(model, self.views, w)
        self.s0 = exec_state.robot_state
        self.start_sets = [rs.start(zs) for rs, zs in zip(self.runsets, exec_state.consistent(), strict=False)]
        self.start_sets += [rs.start(rs.view.first(self.s0)) for rs in self.runsets[self.rc:]]

    def search(self, Y: Sequence[int], targets: Sequence[int], budget: int) -> JointSearch:
        """One search over the sub-tasks ``Y`` for the ``targets`` (masks over positions in ``Y``)."""
        js = JointSearch(self, Y, targets)
        js.run(budget, self.use_kernel)
        return js


class JointSearch:
    """One joint search (module docstring): :meth:`run`, then :meth:`results` and :meth:`plan`."""

    def __init__(self, ctx: JointContext, Y: Sequence[int], targets: Sequence[int]):
        self.ctx = ctx
        self.model = ctx.model
        self.Y = list(Y)
        self.w = ctx.w
        self.rc, self.ry = ctx.rc, len(self.Y)
        self.ids = list(range(self.rc)) + [self.rc + j for j in self.Y]  # local automaton -> global
        self.runsets = [ctx.runsets[g] for g in self.ids]
        self.cycles = ctx.cycles  # kept for the plans: with w = 0 a cycle is built with its plan
        self.views = [ctx.views[g] for g in self.ids]
        self.N = self.model.num_states
        self.sig_letters, self.groups = _signature_groups(self.model, self.views)
        self.s0 = ctx.s0
        self.start = tuple(ctx.start_sets[g] for g in self.ids)
        self.targets = list(targets)
        self.unresolved: set[int] = set(self.targets)
        self.done = bytearray(1 << self.ry)  # masks all of whose target submasks are resolved
        self.unres = bytearray(1 << self.ry)  # 1: an unresolved target
        for t in self.targets:
            self.unres[t] = 1
        self.closing: list[tuple[float, int]] = []  # (best total, target) when w > 0
        # parts: tuples of run-set ids, interned; per part its successor part per signature (-1: the
        # current task died) and its candidate mask (sub-tasks with a visited run, -1 if the current
        # task has none yet)
        self.parts: list[tuple[int, ...]] = []
        self.part_id: dict[tuple[int, ...], int] = {}
        self.valid: list[int] = []
        self.trans: list[list[int | None]] = []
        self.dist: Sequence[float] = []
        self.pred: Sequence[int] = []
        self.reached = 0
        self.pops = 0
        self.edges = 0
        self.ok = False
        self.kernel = ""
        # per target: (total, q*'s code, per automaton its sink state or None, (cycle cost, automata outside
        # sinks, their states at q*, their cycle; None with w = 0: built with the plan))
        self.best: dict[int, tuple[float, int, tuple[int | None, ...], tuple[float, tuple[int, ...],
                                                                               tuple[int, ...], Cycle | None]]] = {}
        self.tree: dict[int, tuple[int, float]] = {}
        self._back: dict[tuple[int, int, int, int], int] = {}

    # -- interning (the reference path) ---------------------------------------------------------
    def part(self, sets: tuple[int, ...]) -> int:
        p = self.part_id.get(sets)
        if p is None:
            p = self.part_id[sets] = len(self.parts)
            self.parts.append(sets)
            self.trans.append([None] * len(self.sig_letters))
            assert isinstance(self.dist, list) and isinstance(self.pred, list)
            self.dist.extend([INF] * self.N)
            self.pred.extend([-1] * self.N)
            rs, rc = self.runsets, self.rc
            if all(sets[i] != DEAD and rs[i].visited[sets[i]] for i in range(rc)):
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
            sid2 = rs.moves[sid][letters[i]]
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
    def run(self, budget: int, use_kernel: bool | None = None) -> bool:
        """The search; False if the joint space exceeds ``budget`` states (``8 * budget`` codes).

        ``use_kernel``: None takes the compiled kernel where it loads, True requires it, False runs
        the pure-Python reference.
        """
        if not self.unresolved or any(self.start[i] == DEAD for i in range(self.rc)):
            self.ok = True  # nothing to price, or the current task has no run: every target infeasible
            return True
        k = kernel.load() if use_kernel is not False else None
        if use_kernel and k is None:
            raise RuntimeError("the compiled joint-search kernel is not available")
        if k is not None and any(not 0 <= c < INF for row in self.model.succ for _, c in row):
            k = None  # the kernel's queue needs finite non-negative costs (robot models have them)
        if k is not None:
            self.ok = self._run_kernel(k, budget)
            self.kernel = "c"
        else:
            self.ok = self.run_python(budget)
            self.kernel = "python"
        return self.ok

    def run_python(self, budget: int) -> bool:
        """The reference loop (and the fallback); :mod:`._jointc` is the same loop in C.

        A* (:meth:`heuristic`) with lazy deletion: an entry ``(key, code, g)`` is expanded iff ``g`` is
        still the code's distance; a code the heuristic rules out for every unresolved target is never
        queued (its distance is marked ``-inf``).  Keys never fall below the key being expanded.
        """
        N = self.N
        self.dist, self.pred = [], []
        p0 = self.part(self.start)
        code0 = p0 * N + self.s0
        dist, pred = self.dist, self.pred
        assert isinstance(dist, list) and isinstance(pred, list)
        h0 = self.heuristic(p0, self.s0)
        if h0 == INF:
            self.ok = True
            return True
        dist[code0] = 0.0
        self.reached = 1
        heap: list[tuple[float, int, float]] = [(h0, code0, 0.0)]
        groups, valid, done, parts, trans = self.groups, self.valid, self.done, self.parts, self.trans
        successor, settle, periodic, heuristic = self.successor, self._settle, self._periodic, self.heuristic
        push, pop = heapq.heappush, heapq.heappop
        limit_codes = 8 * budget
        edges = 0
        while heap:
            f, code, g = pop(heap)
            if g != dist[code]:
                continue  # a better entry of this code was queued since
            self.pops += 1
            p, s = divmod(code, N)
            M = valid[p]
            if M >= 0 and not done[M] and settle(code, g, M, parts[p]):
                break
            if not self.pops & 255 and periodic(f):
                break
            trans_row = trans[p]
            for sig, targets_ in groups[s]:
                p2 = trans_row[sig]
                if p2 is None:
                    p2 = successor(p, sig)
                if p2 < 0:
                    continue
                base = p2 * N
                edges += len(targets_)
                for s2, c in targets_:
                    code2 = base + s2
                    nd = g + c
                    if nd < dist[code2]:
                        h = heuristic(p2, s2)
                        if h == INF:
                            dist[code2] = -INF  # no unresolved target from here, now or later
                            continue
                        if dist[code2] == INF:
                            self.reached += 1
                        dist[code2] = nd
                        pred[code2] = code
                        key = nd + h
                        push(heap, (key if key >= f else f, code2, nd))
            if self.reached > budget or len(parts) * N > limit_codes:
                self.edges = edges
                return False
        self.edges = edges
        return True

    def heuristic(self, p: int, s: int) -> float:
        """A lower bound of the cost from joint state ``(p, s)`` to a candidate of an unresolved target.

        Every automaton of the current task and of the target needs a visited run; automaton i cannot
        have one sooner than its :meth:`RunSets.lb_row`.  Over the unresolved targets (an up-set: a
        target is resolved no later than any subset of it), the least of the largest bound is found by
        adding sub-tasks in increasing bound until the set is an unresolved target.  inf: no unresolved
        target can be reached.  Consistent for a fixed set of unresolved targets, and it only grows as
        targets are resolved; the search re-expands a state reached again at a lower cost.
        """
        sets = self.parts[p]
        rs, rc, model, unres = self.runsets, self.rc, self.model, self.unres
        hc = 0.0
        for i in range(rc):
            v = rs[i].lb_row(sets[i], model)[s]
            if v > hc:
                hc = v
        if unres[0]:
            return hc
        vals = []
        for l_ in range(self.ry):
            sid = sets[rc + l_]
            vals.append((rs[rc + l_].lb_row(sid, model)[s] if sid != DEAD else INF, l_))
        vals.sort()
        S = 0
        for v, l_ in vals:
            if v == INF:
                return INF
            S |= 1 << l_
            if unres[S]:
                return v if v > hc else hc
        return INF

    def _run_kernel(self, k: Any, budget: int) -> bool:
        N, K = self.N, len(self.ids)
        grp_off, grp_sig, grp_eoff, e_s2, e_cost = array("i", [0]), array("i"), array("i", [0]), array("i"), \
            array("d")
        for s in range(N):
            for sig, targets_ in self.groups[s]:
                grp_sig.append(sig)
                for s2, c in targets_:
                    e_s2.append(s2)
                    e_cost.append(c)
                grp_eoff.append(len(e_s2))
            grp_off.append(len(grp_sig))
        sig_letters = array("i", [x for letters in self.sig_letters for x in letters])
        n_letters = array("i", [len(v.letters) for v in self.views])
        start_vis = bytes(int(sid != DEAD and rs.visited[sid]) for rs, sid in zip(self.runsets, self.start,
                                                                                     strict=True))
        steppers = [rs.step_code for rs in self.runsets]

        def step(i: int, sid: int, letter: int) -> int:
            return steppers[i](sid, letter)

        model = self.model
        runsets = self.runsets

        def lb(i: int, sid: int) -> bytes:
            return runsets[i].lb_bytes(sid, model)

        ok, reached, pops, edges, parts, dist, pred = k.search(
            N, K, self.rc, self.ry, self.s0, self.start, start_vis, n_letters, len(self.sig_letters), sig_letters,
            grp_off, grp_sig, grp_eoff, e_s2, e_cost, step, self._settle, self._periodic, lb, self.done, self.unres,
            budget)
        self.reached, self.pops, self.edges = reached, pops, edges
        flat = memoryview(parts).cast("i")
        self.parts = [tuple(flat[i:i + K]) for i in range(0, len(flat), K)]
        self.dist = memoryview(dist).cast("d")
        self.pred = memoryview(pred).cast("i")
        return bool(ok)

    # -- candidates (shared by both loops) -------------------------------------------------------
    def _settle(self, code: int, d: float, M: int, sets: tuple[int, ...]) -> bool:
        """Price every unresolved target within mask ``M`` at the settled state ``code``; true: all done."""
        unresolved = self.unresolved
        if self.w:
            self._close(d)
        subs = self._unresolved_within(M)
        if subs:
            self._candidates(code, d, sets, subs)
        if not subs or (not self.w and not any(t in unresolved for t in subs)):
            self.done[M] = 1
        return not unresolved

    def _unresolved_within(self, M: int) -> list[int]:
        """The unresolved targets that are subsets of ``M``.

        Subsets are enumerated by removing bits in decreasing order (each once), and a resolved one is
        not entered: its subsets are resolved too (the resolved targets are a down-set).
        """
        unres = self.unres
        if not unres[M]:
            return []
        out = []
        stack = [(M, M)]  # (subset, the bits that may still be removed)
        while stack:
            S, free = stack.pop()
            out.append(S)
            while free:
                low = free & -free
                free ^= low
                S2 = S ^ low
                if unres[S2]:
                    stack.append((S2, (low - 1) & S2))
        return out

    def _periodic(self, d: float) -> bool:
        """Every 256 settled states: the budget's clock and memory; with w > 0, close what cannot improve."""
        checkpoint("time")  # wall time and memory of the active budget
        if self.w:
            self._close(d)
            return not self.unresolved
        return False

    def _close(self, d: float) -> None:
        """With w > 0: a target whose best total is at most the distance now cannot be beaten any more."""
        closing, best, unresolved = self.closing, self.best, self.unresolved
        while closing and closing[0][0] <= d:
            _, t = heapq.heappop(closing)
            if t in unresolved and best[t][0] <= d:
                unresolved.discard(t)
                self.unres[t] = 0

    def _candidates(self, code: int, d: float, sets: tuple[int, ...], subs: list[int]) -> None:
        """Price the unresolved targets ``subs`` at the settled joint state ``code`` (run sets ``sets``).

        Automaton i's candidate states for q* are its visited runs' states.  One in an accepting sink is
        taken where there is one (the automaton then constrains no cycle, :class:`~.cycles.CycleCache`, so
        no other choice has a cheaper or more valid cycle); the cycle then depends only on the target's
        automata outside sinks, and targets that share them share the cycle check.
        """
        s = code % self.N
        w, best, unresolved, ids, rc, unres = self.w, self.best, self.unresolved, self.ids, self.rc, self.unres
        cycles = self.ctx.cycles
        sink = cycles.sink
        fixed: list[int | None] = []  # the sink state taken, per automaton (None: not in a sink, or dead)
        opts: list[list[int]] = []  # the visited runs' states of an automaton outside sinks
        free = 0  # sub-tasks (bits) outside sinks
        for i, sid in enumerate(sets):
            zs = self.runsets[i].chosen(sid) if sid != DEAD else []
            sk = sink[ids[i]]
            z_sink = next((z for z in zs if sk[z]), None)
            fixed.append(z_sink)
            opts.append([] if z_sink is not None else zs)
            if z_sink is None and i >= rc:
                free |= 1 << (i - rc)
        cur = tuple(i for i in range(rc) if fixed[i] is None)
        fixed_t = tuple(fixed)
        memo: dict[int, tuple[float, tuple[int, ...], tuple[int, ...], Cycle | None] | None] = {}
        for t in subs:
            km = t & free
            if km in memo:
                hit = memo[km]
            else:
                keep = cur + tuple(rc + l_ for l_ in range(self.ry) if km >> l_ & 1)
                gkeep = tuple(ids[i] for i in keep)
                hit = None
                for combo in itertools.product(*(opts[i] for i in keep)):
                    if not w:  # prefix-only cost: any valid cycle will do, built with the plan
                        if cycles.exists(s, gkeep, combo):
                            hit = (0.0, keep, combo, None)
                            break
                        continue
                    cyc = cycles.reduced(s, gkeep, combo)
                    if cyc is not None and (hit is None or cyc[0] < hit[0]):
                        hit = (cyc[0], keep, combo, cyc)
                memo[km] = hit
            if hit is None:
                continue
            if not w:  # the first candidate of an unresolved target is its best
                best[t] = (d, code, fixed_t, hit)
                unresolved.discard(t)
                unres[t] = 0
                continue
            assert hit[3] is not None
            total = lasso_cost(self.model, d, hit[3], w)
            if t not in best or total < best[t][0]:
                best[t] = (total, code, fixed_t, hit)
                heapq.heappush(self.closing, (total, t))

    # -- results ---------------------------------------------------------------------------------
    def results(self) -> list[tuple[int, frozenset[int], float | None]]:
        """``(target, subset, cost or None if infeasible)`` per target."""
        out = []
        for t in self.targets:
            T = frozenset(self.Y[l_] for l_ in range(self.ry) if t >> l_ & 1)
            hit = self.best.get(t)
            out.append((t, T, hit[0] if hit is not None else None))
        return out

    def record_all(self, record: Record) -> None:
        """``record(T, plan)`` for every target, the plans built now."""
        for t, T, cost in self.results():
            record(T, self.plan(t) if cost is not None else None)

    def compact(self) -> None:
        """Keep only what :meth:`plan` needs: the shortest-path tree of the targets' q*, not the search."""
        tree: dict[int, tuple[int, float]] = {}
        pred, dist = self.pred, self.dist
        for hit in self.best.values():
            c = hit[1]
            while c >= 0 and c not in tree:
                p = pred[c]
                tree[c] = (p, dist[c])
                c = p
        self.tree = tree
        self.pred, self.dist = [], []
        self.trans = []
        self.part_id = {}
        self.ctx_autos = self.ctx.autos
        self.ctx = None  # type: ignore[assignment]

    # fields :meth:`plan` does not read: not pickled (the search itself is over)
    _NOT_PICKLED = ("ctx", "targets", "unresolved", "done", "unres", "closing", "valid", "trans", "part_id",
                    "dist", "pred", "groups", "sig_letters")

    def __getstate__(self) -> dict[str, Any]:
        """What :meth:`plan` needs (the search compacted first): the targets' shortest-path tree, their
        candidates, the automaton parts on that tree, run sets, views and cycles."""
        if self.ctx is not None:
            self.compact()
        state = {k: v for k, v in self.__dict__.items() if k not in self._NOT_PICKLED}
        N = self.N
        parts = self.parts
        state["parts"] = {c // N: parts[c // N] for c in self.tree}  # plan() reads parts[code // N] on paths
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.ctx = None  # type: ignore[assignment]
        self.dist, self.pred = [], []

    def plan(self, t: int) -> Plan:
        """The plan of target ``t`` (which has a candidate)."""
        N = self.N
        total, code, fixed, (ccost, keep, combo, cyc) = self.best[t]
        T = sorted(self.Y[l_] for l_ in range(self.ry) if t >> l_ & 1)
        idx = self.indices(t)
        pos = {i: k for k, i in enumerate(keep)}
        z_end = {i: combo[pos[i]] if i in pos else fixed[i] for i in idx}
        assert all(z is not None for z in z_end.values())
        if self.tree:
            path, dists = [], []
            c = code
            while c >= 0:
                p_, dd = self.tree[c]
                path.append(c)
                dists.append(dd)
                c = p_
            path.reverse()
            dists.reverse()
        else:
            path = rebuild_path(self.pred, code, -1)
            dists = [self.dist[c] for c in path]
        if cyc is None:  # w = 0: the cycle was only known to exist
            cyc = self.cycles.reduced(code % N, tuple(self.ids[i] for i in keep), combo)
            assert cyc is not None
        runs = [self._run_back(path, i, z_end[i]) for i in idx]  # type: ignore[arg-type]
        states = [(c % N, tuple(r[k] for r in runs)) for k, c in enumerate(path)]
        roles: list[Any] = ["current"] * self.rc + T
        autos = self.ctx.autos if self.ctx is not None else self.ctx_autos
        return build_plan(self.model, states, dists, lift(cyc, keep, z_end, idx),  # type: ignore[arg-type]
                          [autos[self.ids[i]] for i in idx], roles, self.w)

    def _run_back(self, path: Sequence[int], i: int, z_end: int) -> list[int]:
        """A run of automaton ``i`` along ``path`` that ends in ``z_end`` having visited acceptance."""
        N, rs = self.N, self.runsets[i]
        v = self.views[i]
        acc = v.accepting
        memo = self._back  # (automaton, run set before, robot state now, run now) -> run before: plans share paths
        parts = self.parts
        out = [z_end]
        code_now = 2 * z_end + 1  # (z, visited) at the last step
        for k in range(len(path) - 1, 0, -1):
            s_now = path[k] % N
            sid = parts[path[k - 1] // N][i]
            key = (i, sid, s_now, code_now)
            hit = memo.get(key)
            if hit is None:
                z_now, bit_now = code_now >> 1, code_now & 1
                for c in rs.sets[sid]:
                    if z_now in v.step(c >> 1, s_now) and bit_now == ((c & 1) or acc[z_now]):
                        hit = memo[key] = c
                        break
                else:  # pragma: no cover - the run sets were built from exactly these moves
                    raise AssertionError("joint: no predecessor run")
            code_now = hit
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


def _to_acceptance(model: RobotModel, v: AutomatonView) -> list[list[float]]:
    """``D[z][s]``: the cheapest path cost from product state ``(s, z)`` of ``model x v`` to a state with an
    accepting automaton state (0 where ``z`` accepts; inf: none).  A backward Dijkstra over the product."""
    n, nz = model.num_states, v.buchi.num_states
    acc = v.accepting
    # inverse moves: (s2, z2) <- (s, z) iff s -> s2 and z2 in delta(z, L(s2))
    back_z: dict[tuple[int, int], list[int]] = {}  # (letter, z2) -> [z]
    for z in range(nz):
        for li in range(len(v.letters)):
            for z2 in v.step_letter(z, li):
                back_z.setdefault((li, z2), []).append(z)
    back_s: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for s in range(n):
        for s2, c in model.succ[s]:
            back_s[s2].append((s, c))
    D = [[INF] * n for _ in range(nz)]
    heap: list[tuple[float, int, int]] = []
    for z in range(nz):
        if acc[z]:
            for s in range(n):
                D[z][s] = 0.0
                heap.append((0.0, z, s))
    heapq.heapify(heap)
    letter_of = v.letter_of
    while heap:
        d, z2, s2 = heapq.heappop(heap)
        if d > D[z2][s2]:
            continue
        for z in back_z.get((letter_of[s2], z2), ()):
            row = D[z]
            for s, c in back_s[s2]:
                nd = d + c
                if nd < row[s]:
                    row[s] = nd
                    heapq.heappush(heap, (nd, z, s))
    return D
