"""Tableau from an NNF formula to a transition-based generalized Büchi automaton (Couvreur FM'99 / GPVW).

A state is a set of NNF formulas that must hold now (their conjunction).  Each formula expands into
*transitions* ``(cube, next, pending)``: a conjunction of literals over the current letter, the set of
formulas that must hold from the next letter on, and the eventualities (``U``, ``F``, ``M``
subformulas) that this transition *postpones*::

    F b   = b | X F b                  (postponing F b when taking X F b)
    a U b = b | (a & X(a U b))         (postponing a U b)
    a M b = b & (a | X(a M b))         (postponing a M b)
    G b   = b & X G b
    a R b = b & (a | X(a R b))
    a W b = b | (a & X(a W b))

The expansions of a state's formulas are multiplied (contradictory cubes dropped), transitions with the
same ``(next, pending)`` are merged (their cubes or-ed) and a transition is dropped when another one has
a weaker guard, fewer obligations and no more postponements.  There is one acceptance set per
eventuality ``φ``: a transition is in it iff it does not postpone ``φ``.  A run is accepting iff it
stops postponing every eventuality infinitely often, i.e. every promise is eventually kept.

Sets of atoms, obligations and eventualities are bit masks (:class:`_Closure` numbers them); the
products are memoized per obligation set.
"""

from __future__ import annotations

from collections.abc import Iterator

from taskupdate_ros.budget import checkpoint

from .buchi import Cube, Guard
from .formula import Formula
from .tgba import Tgba

Trans = tuple[int, int, int, int]  # (positive atoms, negative atoms, next obligations, postponed eventualities)

_EVENTUALITY = ("U", "F", "M")
_DOMINATION_MAX = 32  # transitions per state up to which pairwise domination is checked
_RESTRICT_MAX = 256  # transitions per state up to which letter-by-letter domination is applied ...
_RESTRICT_BUDGET = 400_000  # ... while the pairs examined so far (the sum of their squares) stay within this


def _bits(x: int) -> Iterator[int]:
    """The positions of the set bits of ``x``, lowest first."""
    while x:
        low = x & -x
        yield low.bit_length() - 1
        x ^= low


class _Closure:
    """Bit numbering of the formula's subformulas (obligation sets), atoms and eventualities."""

    def __init__(self, f: Formula):
        self.forms = f.subformulas()
        self.fid = {g: i for i, g in enumerate(self.forms)}
        self.atoms = sorted(f.atoms())
        self.aid = {a: i for i, a in enumerate(self.atoms)}
        evs = sorted((g for g in self.forms if g.op in _EVENTUALITY), key=str)
        self.eid = {g: i for i, g in enumerate(evs)}
        self.k = len(evs)
        # implied[i]: obligations made redundant by formula i (see _Closure.reduce)
        self.implied = [0] * len(self.forms)
        for g, i in self.fid.items():
            if g.op == "G":
                self.implied[i] = 1 << self.fid[g.children[0]]
            elif g.op in ("R", "M"):
                self.implied[i] = 1 << self.fid[g.children[1]]
        self.impliers = sum(1 << i for i, m in enumerate(self.implied) if m)

    def conj_mask(self, f: Formula) -> int:
        if f.op == "true":
            return 0
        if f.op == "&":
            return sum(1 << self.fid[c] for c in set(f.children) if c.op != "true")
        return 1 << self.fid[f]

    def reduce(self, x: int) -> int:
        """Drop ``ψ`` when ``G ψ``, ``φ R ψ`` or ``φ M ψ`` is also an obligation.

        Each of those expands as ``exp(ψ) x (...)``, so the product with ``exp(ψ)`` only adds
        transitions dominated by the ones it already has: the state is the same after pruning.
        """
        if not x & self.impliers:
            return x
        imp = 0
        for i in _bits(x & self.impliers):
            imp |= self.implied[i]
        return x & ~imp

    def cube(self, p: int, n: int) -> Cube:
        return (frozenset(self.atoms[i] for i in _bits(p)), frozenset(self.atoms[i] for i in _bits(n)))

    def name(self, x: int) -> str:
        return "{" + ", ".join(sorted(str(self.forms[i]) for i in _bits(x))) + "}" if x else "{1}"


def _product(xs: list[Trans], ys: list[Trans]) -> list[Trans]:
    out: list[Trans] = []
    for p1, n1, x1, e1 in xs:
        checkpoint("automaton_edges", len(out))
        for p2, n2, x2, e2 in ys:
            p = p1 | p2
            n = n1 | n2
            if p & n:
                continue
            out.append((p, n, x1 | x2, e1 | e2))
    return _prune(out)


def _prune(ts: list[Trans], dom_max: int = 16) -> list[Trans]:
    """Drop duplicates, cubes subsumed within the same (next, pending), and dominated transitions."""
    groups: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for p, n, x, e in ts:
        groups.setdefault((x, e), []).append((p, n))
    out: list[Trans] = []
    for (x, e), cubes in groups.items():
        if len(cubes) == 1:
            out.append((cubes[0][0], cubes[0][1], x, e))
            continue
        kept: list[tuple[int, int]] = []
        for c in sorted(set(cubes), key=lambda c: (c[0].bit_count() + c[1].bit_count(), c)):
            if not any(not o[0] & ~c[0] and not o[1] & ~c[1] for o in kept):
                kept.append(c)
        out.extend((p, n, x, e) for p, n in kept)
    if 1 < len(out) <= dom_max:
        # t1 is dominated by t2 when t2 has a weaker cube, fewer obligations and no more
        # postponements (no two are equal after the grouping above); the four masks are
        # packed into one integer so that the test is one ``&~``
        w = max(max(t[0] | t[1] for t in out).bit_length(), 1)
        v = max(max(t[2] for t in out).bit_length(), 1)
        keys = [p | n << w | x << 2 * w | e << (2 * w + v) for p, n, x, e in out]
        out = [t1 for t1, k1 in zip(out, keys, strict=True) if not any(k2 != k1 and not k2 & ~k1 for k2 in keys)]
    return out


def _restrict_dominated(ts: list[Trans]) -> list[Trans]:
    """Letter by letter domination: where ``t2`` also holds, drop ``t1`` when ``t2`` has a subset of its
    obligations and of its postponements (not both equal).

    This is :func:`_prune`'s domination applied to the letters on which both cubes hold (splitting the
    cubes into letters changes nothing in its proof), so it keeps the language; ``t1``'s cube becomes a
    disjoint union of cubes without those letters.  It is what makes ``F p1 & F p2`` deterministic: the
    transition that postpones ``F p1`` no longer reads the letters with ``p1``.
    """
    out: list[Trans] = []
    for i, (p1, n1, x1, e1) in enumerate(ts):
        cubes = [(p1, n1)]
        for j, (p2, n2, x2, e2) in enumerate(ts):
            if i == j or x2 & ~x1 or e2 & ~e1 or (x2 == x1 and e2 == e1):
                continue
            nxt: list[tuple[int, int]] = []
            for p, n in cubes:
                if p & n2 or n & p2:  # disjoint from t2's cube: nothing to remove
                    nxt.append((p, n))
                    continue
                # cube minus t2's cube: a disjoint union, one cube per literal of t2 the cube lacks
                fixed_p, fixed_n = p, n
                for bit in _bits(p2 & ~p):
                    nxt.append((fixed_p, fixed_n | 1 << bit))
                    fixed_p |= 1 << bit
                for bit in _bits(n2 & ~n):
                    nxt.append((fixed_p | 1 << bit, fixed_n))
                    fixed_n |= 1 << bit
            cubes = nxt
            if not cubes:
                break
        out.extend((p, n, x1, e1) for p, n in cubes)
    return out


class _Expander:
    def __init__(self, cl: _Closure) -> None:
        self.cl = cl
        self.memo: dict[Formula, list[Trans]] = {}
        self.smemo: dict[int, list[Trans]] = {}

    def state(self, mask: int) -> list[Trans]:
        """Transitions of the conjunction of the obligations in ``mask`` (memoized by prefix)."""
        hit = self.smemo.get(mask)
        if hit is None:
            if not mask:
                return [(0, 0, 0, 0)]
            hi = mask.bit_length() - 1
            hit = self.smemo[mask] = _product(self.state(mask ^ (1 << hi)), self.exp(self.cl.forms[hi]))
        return hit

    def exp(self, f: Formula) -> list[Trans]:
        hit = self.memo.get(f)
        if hit is not None:
            return hit
        r = self._exp(f)
        self.memo[f] = r
        return r

    def _exp(self, f: Formula) -> list[Trans]:
        cl = self.cl
        op = f.op
        if op == "true":
            return [(0, 0, 0, 0)]
        if op == "false":
            return []
        if op == "ap":
            return [(1 << cl.aid[f.atom_name], 0, 0, 0)]
        if op == "!":
            return [(0, 1 << cl.aid[f.children[0].atom_name], 0, 0)]
        if op == "&":
            acc = [(0, 0, 0, 0)]
            for c in f.children:
                acc = _product(acc, self.exp(c))
            return acc
        if op == "|":
            out: list[Trans] = []
            for c in f.children:
                out.extend(self.exp(c))
            return _prune(out)
        if op == "X":
            return [(0, 0, cl.conj_mask(f.children[0]), 0)]
        me = 1 << cl.fid[f]
        ev = 1 << cl.eid[f] if f in cl.eid else 0
        if op == "F":
            return _prune(self.exp(f.children[0]) + [(0, 0, me, ev)])
        if op == "G":
            return _product(self.exp(f.children[0]), [(0, 0, me, 0)])
        a, b = f.children
        if op == "U":
            return _prune(self.exp(b) + _product(self.exp(a), [(0, 0, me, ev)]))
        if op == "W":
            return _prune(self.exp(b) + _product(self.exp(a), [(0, 0, me, 0)]))
        if op == "R":
            return _product(self.exp(b), _prune(self.exp(a) + [(0, 0, me, 0)]))
        if op == "M":
            return _product(self.exp(b), _prune(self.exp(a) + [(0, 0, me, ev)]))
        raise ValueError(f"not in negation normal form: {f}")  # pragma: no cover


def tableau(f: Formula) -> Tgba:
    """The TGBA of the NNF formula ``f``, built on the fly from the initial obligation set."""
    cl = _Closure(f)
    all_marks = (1 << cl.k) - 1
    t = Tgba(tuple(cl.atoms), cl.k)
    ex = _Expander(cl)
    start = cl.reduce(cl.conj_mask(f))
    ids: dict[int, int] = {start: 0}
    order = [start]
    t.edges.append([])
    cubes: dict[tuple[int, int], Cube] = {}
    singles: dict[tuple[int, int], int] = {}  # (p, n) -> number of the guard with that one cube
    restrict_budget = _RESTRICT_BUDGET
    i = 0
    while i < len(order):
        checkpoint("automaton_states", len(order))
        state = order[i]
        trans = ex.state(state)
        if len(trans) > 16:
            trans = _prune(trans, _DOMINATION_MAX)
        trans = [(p, n, cl.reduce(x), e) for p, n, x, e in trans]
        if restrict_budget > 0 and 1 < len(trans) <= _RESTRICT_MAX:
            restrict_budget -= len(trans) ** 2
            trans = _restrict_dominated(trans)
        grouped: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for p, n, x, e in trans:
            tid = ids.get(x)
            if tid is None:
                tid = ids[x] = len(order)
                order.append(x)
                t.edges.append([])
            grouped.setdefault((tid, all_marks & ~e), []).append((p, n))
        row = t.edges[i]
        for (tid, marks), pns in grouped.items():
            for pn in pns:
                if pn not in cubes:
                    cubes[pn] = cl.cube(*pn)
            if len(pns) == 1:  # the common case: one Guard object per cube, shared by all its edges
                g = singles.get(pns[0])
                if g is None:
                    g = singles[pns[0]] = t.guard_number(Guard(frozenset([cubes[pns[0]]])))
            else:
                g = t.guard_number(Guard.from_cubes([cubes[pn] for pn in pns]))
            row.append((g, tid, marks))
        i += 1
    t.names = [cl.name(x) for x in order]
    return t
