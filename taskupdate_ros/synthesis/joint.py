"""The shared joint search of Alg. 2: Γ for every subset of two or more feasible sub-tasks at once.

A joint state is ``(robot state, current components' states, each feasible sub-task automaton's
state or DEAD, acceptance mask)`` (PAPER_NOTES 11).  Subset T is a prefix candidate at a joint
state iff the automata of T are alive and the mask covers the current components and T; the first
candidates in increasing distance whose projection onto P_T lies on a valid cycle
(:class:`~.cycles.CycleCache`) give Γ(T).  Every lasso of P_T lifts to a joint path of the same
cost and every joint path projects to one, so the costs equal the per-subset searches'.

This is the hot path, so it keeps its own Dijkstra over flat arrays (a joint state is an integer
code ``part * N + s``; automaton parts are interned) instead of :func:`~.search.dijkstra`; plans are
rebuilt with the shared :func:`~.search.rebuild_path`.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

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


def joint_search(model: RobotModel, exec_state: ExecutionState, subs: Sequence[Buchi], Y: Sequence[int], w: float,
                 budget: int, record: Record, st: dict[str, Any]) -> bool:
    """The shared search.  Returns False (nothing recorded) if the joint space exceeds ``budget``."""
    cur = list(exec_state.automata)
    rc, ry = len(cur), len(Y)
    autos = cur + [subs[j] for j in Y]
    views = [view(model, b) for b in autos]
    r = rc + ry
    cur_bits = (1 << rc) - 1
    N = model.num_states

    sig_letters, groups = _signature_groups(model, views)

    # distances, predecessors and settled flags, indexed by code = part * N + s (grown per part)
    dist: list[float] = []
    pred: list[int] = []
    settled = bytearray()
    inf_row, none_row, zero_row = [INF] * N, [-1] * N, bytes(N)
    reached = 0

    # interned automaton parts (zs, mask); zs alone is interned too, and the automata's moves are
    # computed once per (zs, signature): a part's transition only ORs and clears mask bits
    zid_of: dict[tuple[int, ...], int] = {}
    z_list: list[tuple[int, ...]] = []
    z_trans: list[list[tuple | None]] = []  # z_trans[zid][signature] -> ((zid2, set bits, kept bits), ...)
    aid_of: dict[tuple[int, int], int] = {}
    a_zs: list[tuple[int, ...]] = []
    a_zid: list[int] = []
    a_mask: list[int] = []
    a_valid: list[int] = []  # local mask of sub-tasks that are candidates here, -1 if the current task is not met
    accbit = [[(1 << i) if v.accepting[z] else 0 for z in range(v.buchi.num_states)] for i, v in enumerate(views)]
    steps = [v.step_letter for v in views]
    n_sigs = len(sig_letters)
    all_bits = (1 << r) - 1

    def zid(zs: tuple[int, ...]) -> int:
        z = zid_of.get(zs)
        if z is None:
            z = zid_of[zs] = len(z_list)
            z_list.append(zs)
            z_trans.append([None] * n_sigs)
        return z

    def intern(zs_id: int, mask: int) -> int:
        key = (zs_id, mask)
        a = aid_of.get(key)
        if a is None:
            zs = z_list[zs_id]
            a = aid_of[key] = len(a_zs)
            a_zs.append(zs)
            a_zid.append(zs_id)
            a_mask.append(mask)
            dist.extend(inf_row)
            pred.extend(none_row)
            settled.extend(zero_row)
            if mask & cur_bits == cur_bits:
                alive = 0
                for l_ in range(ry):
                    if zs[rc + l_] != DEAD:
                        alive |= 1 << l_
                a_valid.append(alive & (mask >> rc))
            else:
                a_valid.append(-1)
        return a

    def bits(zs2: tuple[int, ...]) -> tuple[int, int]:
        """(acceptance bits to set, bits to keep: a dead run forgets its acceptance so equivalent states merge)"""
        setb, keep = 0, all_bits
        for i in range(r):
            z2 = zs2[i]
            if z2 == DEAD:
                keep &= ~(1 << i)
            else:
                setb |= accbit[i][z2]
        return setb, keep

    def z_transition(zs_id: int, sig: int) -> tuple:
        zs = z_list[zs_id]
        letters = sig_letters[sig]
        choices: list[tuple[int, ...]] = []
        for i in range(r):
            z = zs[i]
            if z == DEAD:
                choices.append(_DEAD1)
                continue
            nxt = steps[i](z, letters[i])
            if not nxt:
                if i < rc:
                    return ()
                choices.append(_DEAD1)
            else:
                choices.append(nxt)
        out = []
        for zs2 in itertools.product(*choices):
            out.append((zid(zs2), *bits(zs2)))
        return tuple(dict.fromkeys(out))

    trans: list[list[tuple[int, ...] | None]] = []  # trans[part][signature] -> successor parts

    def transition(aid: int, sig: int) -> tuple[int, ...]:
        zs_id = a_zid[aid]
        zt = z_trans[zs_id][sig]
        if zt is None:
            zt = z_trans[zs_id][sig] = z_transition(zs_id, sig)
        mask = a_mask[aid]
        if len(zt) == 1:
            z2, setb, keep = zt[0]
            return (intern(z2, (mask | setb) & keep),)
        return tuple(dict.fromkeys(intern(z2, (mask | setb) & keep) for z2, setb, keep in zt))

    s0 = exec_state.robot_state
    first_choices = exec_state.consistent() + [views[rc + l_].first(s0) or (DEAD,) for l_ in range(ry)]
    heap: list[tuple[float, int]] = []
    for zs in itertools.product(*first_choices):
        setb, keep = bits(zs)
        a = intern(zid(zs), setb & keep)
        code = a * N + s0
        if dist[code] != 0.0:
            dist[code] = 0.0
            reached += 1
            heap.append((0.0, code))
    heapq.heapify(heap)

    full_local = (1 << ry) - 1
    targets = [t for t in range(full_local + 1) if bin(t).count("1") >= 2]
    unresolved: set[int] = set(targets)
    best: dict[int, tuple[float, int, Cycle]] = {}
    done_masks: set[int] = set()
    cycles = CycleCache(model, views, w)
    idx_of: dict[int, list[int]] = {}

    def indices(t: int) -> list[int]:
        hit = idx_of.get(t)
        if hit is None:
            hit = idx_of[t] = list(range(rc)) + [rc + l_ for l_ in range(ry) if t >> l_ & 1]
        return hit

    pops = 0
    push, pop = heapq.heappush, heapq.heappop
    while heap and unresolved:
        d, code = pop(heap)
        if settled[code]:
            continue
        settled[code] = 1
        aid, s = divmod(code, N)
        pops += 1
        M = a_valid[aid]
        if M > 0 and M not in done_masks:
            if w:
                # close subsets whose best total cannot be beaten any more
                for t in [t for t in unresolved if t in best and best[t][0] <= d]:
                    unresolved.discard(t)
            cands = _submasks_in(M, unresolved)
            zs = a_zs[aid]
            for t in cands:
                cyc = cycles.cycle(s, zs, indices(t))
                if cyc is None:
                    continue
                total = d + w * cyc[0] if w else d
                if t not in best or total < best[t][0]:
                    best[t] = (total, code, cyc)
                if not w:
                    unresolved.discard(t)
            if not w and not _submasks_in(M, unresolved):
                done_masks.add(M)
        if w and pops % 256 == 0 and all(t in best for t in unresolved):
            if d >= max(best[t][0] for t in unresolved):
                break
        while len(trans) < len(a_zs):
            trans.append([None] * n_sigs)
        row = trans[aid]
        for sig, targets_ in groups[s]:
            nxt = row[sig]
            if nxt is None:
                nxt = row[sig] = transition(aid, sig)
            for a2 in nxt:
                base = a2 * N
                for s2, c in targets_:
                    code2 = base + s2
                    nd = d + c
                    if nd < dist[code2]:
                        if dist[code2] == INF:
                            reached += 1
                        dist[code2] = nd
                        pred[code2] = code
                        push(heap, (nd, code2))
        if reached > budget or len(a_zs) * N > 8 * budget:
            st["joint_states"] = reached
            return False
    st["joint_states"] = reached
    st["joint_settled"] = pops
    st["joint_automaton_parts"] = len(a_zs)
    st["searches"] += 1
    for t in targets:
        T = frozenset(Y[l_] for l_ in range(ry) if t >> l_ & 1)
        hit = best.get(t)
        if hit is None:
            record(T, None)
            continue
        _, code, cyc = hit
        idx = indices(t)
        path = rebuild_path(pred, code, -1)
        states = []
        for c in path:
            a, s = divmod(c, N)
            zs = a_zs[a]
            states.append((s, tuple(zs[i] for i in idx)))
        roles: list[Any] = ["current"] * rc + sorted(T)
        plan = build_plan(model, states, [dist[c] for c in path], cyc, [autos[i] for i in idx], roles, w)
        record(T, plan)
    return True


_DEAD1 = (DEAD,)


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
    k = bin(M).count("1")
    if (1 << k) <= len(pool):
        out = []
        sub = M
        while sub:
            if sub in pool:
                out.append(sub)
            sub = (sub - 1) & M
        return out
    return [t for t in pool if t & ~M == 0]
