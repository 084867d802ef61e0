"""LTL to state-based Büchi automata.

Built-in backend (``backend="builtin"``), in four steps:

1. **Formula rewriting**: ``simplify(nnf(simplify(f)))``; the automaton's atoms are the
   atoms of this simplified formula (``a | !a`` has none).
2. **Tableau to a transition-based generalized Büchi automaton (TGBA)**, in the style of
   Couvreur (FM'99) / GPVW.  A state is a set of NNF formulas that must hold now (their
   conjunction).  Each formula expands into *transitions* ``(cube, next, pending)``:
   a conjunction of literals over the current letter, the set of formulas that must hold
   from the next letter on, and the eventualities (``U``, ``F``, ``M`` subformulas) that
   this transition *postpones*::

       F b   = b | X F b                  (postponing F b when taking X F b)
       a U b = b | (a & X(a U b))         (postponing a U b)
       a M b = b & (a | X(a M b))         (postponing a M b)
       G b   = b & X G b
       a R b = b & (a | X(a R b))
       a W b = b | (a & X(a W b))

   The expansions of a state's formulas are multiplied (contradictory cubes dropped),
   transitions with the same ``(next, pending)`` are merged (their cubes or-ed) and a
   transition is dropped when another one has a weaker guard, fewer obligations and no
   more postponements.  There is one acceptance set per eventuality ``φ``: a transition is
   in it iff it does not postpone ``φ``.  A run is accepting iff it stops postponing every
   eventuality infinitely often, i.e. every promise is eventually kept.
3. **Reductions on the TGBA** (bisimulation merge: states with the same outgoing
   ``(guard, class, marks)`` collapse) and **SCC-aware degeneralization** to a
   state-based Büchi automaton: in an SCC whose internal transitions do not see every
   acceptance set no run can be accepting there, so its states get no level counter; in an
   SCC where some sets are on every internal transition those sets are ignored; the
   remaining ones get the usual level counter (a state ``(q, L)`` of the last level is
   accepting).  Leaving an accepting copy the counter either restarts at level 0 counting the
   edge's marks, or returns to level 0 without counting them (as Spin's never claims do); for
   small TGBAs both are built and reduced and the smaller automaton is kept.
4. **Reductions on the Büchi automaton**: removal of unreachable and *dead* states (states
   from which no accepting cycle is reachable), bisimulation quotient, then quotient by
   direct-simulation equivalence, pruning of transitions to "little brothers" (an edge into
   ``t1`` is dropped on the letters where the same state also goes to ``t2`` and ``t1`` is
   strictly direct-simulated by ``t2``), merging of an initial state without incoming edges
   into a state that simulates it both ways one step deep (its acceptance never matters), and
   minimization of each guard to a small DNF.  Direct simulation and guard minimization
   enumerate letters, so they run only when ``states x 2^atoms`` is small (see the limits
   below); larger automata get the bisimulation quotient only.

Label convention (docs/ARCHITECTURE.md, decision 1): a run on ``w0 w1 ...`` is
``z0 -w0-> z1 -w1-> ...``: the guards of the edges leaving the initial state read the first
letter.  The result has one initial state and no false guards.

Spot backend (``backend="spot"``): ``spot.translate(f, 'Buchi', 'state-based', 'small')``,
converted through HOA.  ``backend="auto"`` uses Spot when ``import spot`` works.
"""

from __future__ import annotations

import gc
from functools import lru_cache

from taskupdate_ros.graph import strongly_connected_components as _sccs

from .buchi import Buchi, Guard
from .formula import Formula
from .parser import parse
from .rewrite import nnf, simplify

Trans = tuple[int, int, int, int]  # (positive atoms, negative atoms, next obligations, postponed eventualities)

_EVENTUALITY = ("U", "F", "M")
_SIM_LIMIT = 16_000  # states * 2**atoms up to which letters are enumerated
_SIM_MAX_STATES = 120
_SIM_MAX_ATOMS = 8
_TRY_BOTH_MAX = 200  # TGBA states up to which both degeneralization variants are tried
_DOMINATION_MAX = 32  # transitions per state up to which pairwise domination is checked


# ----------------------------------------------------------------------------------------
# public entry point
# ----------------------------------------------------------------------------------------

def translate(formula: Formula | str, backend: str = "auto") -> Buchi:
    """Translate an LTL formula (object or Spot text) into a state-based :class:`Buchi`."""
    f = parse(formula) if isinstance(formula, str) else formula
    if not isinstance(f, Formula):
        raise TypeError(f"expected a Formula or a string, got {type(formula).__name__}")
    if backend not in ("auto", "builtin", "spot"):
        raise ValueError(f"unknown backend {backend!r} (auto, builtin or spot)")
    if backend in ("auto", "spot"):
        spot = _import_spot()
        if spot is not None:
            return _translate_spot(spot, f)
        if backend == "spot":
            from ..errors import TaskUpdateError

            raise TaskUpdateError("backend 'spot' requested but the Python module 'spot' does not import")
    return translate_builtin(f)


def spot_available() -> bool:
    return _import_spot() is not None


@lru_cache(maxsize=1)
def _import_spot():
    try:
        import spot  # type: ignore[import-not-found]
    except Exception:  # pragma: no cover - depends on the machine
        return None
    return spot


def _translate_spot(spot, f: Formula) -> Buchi:  # pragma: no cover - needs Spot
    from .hoa import from_hoa

    aut = spot.translate(str(f), "Buchi", "state-based", "small")
    b = from_hoa(aut.to_str("hoa"))
    b.formula = str(f)
    b.atoms = tuple(sorted(b.atoms))  # guards name their atoms: the order is only cosmetic
    return b


# ----------------------------------------------------------------------------------------
# built-in translator
# ----------------------------------------------------------------------------------------

def translate_builtin(f: Formula) -> Buchi:
    """The built-in translator (see the module docstring); the cyclic GC is paused meanwhile."""
    enabled = gc.isenabled()
    gc.disable()  # many small tuples, no cycles: the collector only costs time here
    try:
        return _translate_builtin(f)
    finally:
        if enabled:
            gc.enable()


def _translate_builtin(f: Formula) -> Buchi:
    g = simplify(nnf(simplify(f)))
    atoms = tuple(sorted(g.atoms()))
    tgba = _Tgba.build(g)
    tgba.merge_bisimilar()
    b = _reduce_sba(*tgba.degeneralize(), atoms)
    if tgba.has_levels() and len(tgba.edges) <= _TRY_BOTH_MAX:
        # the two degeneralization variants win on different formulas (G(p -> F s) vs GF p): keep the smaller
        b2 = _reduce_sba(*tgba.degeneralize(reset=True), atoms)
        if (b2.num_states, b2.num_edges()) < (b.num_states, b.num_edges()):
            b = b2
    b.formula = str(f)
    return b


def _bits(x: int):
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
        # implied[i]: obligations made redundant by formula i (see reduce)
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

    def cube(self, p: int, n: int) -> tuple[frozenset[str], frozenset[str]]:
        return (frozenset(self.atoms[i] for i in _bits(p)), frozenset(self.atoms[i] for i in _bits(n)))

    def name(self, x: int) -> str:
        return "{" + ", ".join(sorted(str(self.forms[i]) for i in _bits(x))) + "}" if x else "{1}"


def _product(xs: list[Trans], ys: list[Trans]) -> list[Trans]:
    out: list[Trans] = []
    for p1, n1, x1, e1 in xs:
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
            return [(1 << cl.aid[f.name], 0, 0, 0)]
        if op == "!":
            return [(0, 1 << cl.aid[f.children[0].name], 0, 0)]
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


class _Tgba:
    """Transition-based generalized Büchi automaton: edges[q] = [(Guard, target, marks bitmask)]."""

    def __init__(self, k: int):
        self.k = k
        self.names: list[str] = []
        self.edges: list[list[tuple[Guard, int, int]]] = []
        self.init = 0

    @staticmethod
    def build(f: Formula) -> _Tgba:
        cl = _Closure(f)
        all_marks = (1 << cl.k) - 1
        t = _Tgba(cl.k)
        ex = _Expander(cl)
        start = cl.reduce(cl.conj_mask(f))
        ids: dict[int, int] = {start: 0}
        order = [start]
        t.edges.append([])
        cubes_memo: dict[tuple[int, int], tuple[frozenset[str], frozenset[str]]] = {}
        i = 0
        while i < len(order):
            state = order[i]
            trans = ex.state(state)
            if len(trans) > 16:
                trans = _prune(trans, _DOMINATION_MAX)
            grouped: dict[tuple[int, int], list] = {}
            for p, n, x, e in trans:
                x = cl.reduce(x)
                tid = ids.get(x)
                if tid is None:
                    tid = ids[x] = len(order)
                    order.append(x)
                    t.edges.append([])
                c = cubes_memo.get((p, n))
                if c is None:
                    c = cubes_memo[(p, n)] = cl.cube(p, n)
                grouped.setdefault((tid, all_marks & ~e), []).append(c)
            t.edges[i] = [(Guard(frozenset(cubes)) if len(cubes) == 1 else Guard.from_cubes(cubes), tid, marks)
                          for (tid, marks), cubes in grouped.items()]
            i += 1
        t.names = [cl.name(x) for x in order]
        return t

    def merge_bisimilar(self, max_edges: int = 20_000) -> None:
        n = len(self.edges)
        if n <= 1 or sum(len(r) for r in self.edges) > max_edges:
            return  # large automata: the (cheaper) state-based merge after degeneralization only
        gid: dict[Guard, int] = {}
        for row in self.edges:
            for g, _, _ in row:
                gid.setdefault(g, len(gid))
        cls = [0] * n
        num = 1
        while True:
            sigs: dict[tuple, int] = {}
            new = []
            for q in range(n):
                sig = (cls[q], frozenset((gid[g], cls[t], m) for g, t, m in self.edges[q]))
                new.append(sigs.setdefault(sig, len(sigs)))
            if len(sigs) == num:
                break
            cls, num = new, len(sigs)
        if num == n:
            return
        # renumber so that the initial state's class comes first in discovery order
        rep: dict[int, int] = {}
        for q in range(n):
            rep.setdefault(cls[q], q)
        order = sorted(rep, key=lambda c: (c != cls[self.init], rep[c]))
        newid = {c: i for i, c in enumerate(order)}
        edges = []
        names = []
        for c in order:
            q = rep[c]
            seen = {}
            for g, t, m in self.edges[q]:
                key = (newid[cls[t]], m)
                seen[key] = seen[key] | g if key in seen else g
            edges.append([(g, t, m) for (t, m), g in seen.items()])
            names.append(self.names[q])
        self.edges, self.names, self.init = edges, names, 0

    def has_levels(self) -> bool:
        """Does degeneralization need a level counter somewhere (a generalized-accepting SCC)?"""
        return self.k > 1 or any(m != (1 << self.k) - 1 for row in self.edges for _, _, m in row)

    def degeneralize(self, reset: bool = False) -> tuple[list[str], int, set[int], list[list[tuple[Guard, int]]]]:
        """State-based Büchi automaton.  ``reset``: an accepting copy's edges go back to level 0
        without counting their own marks (fewer distinct targets, sometimes more states)."""
        n, k = len(self.edges), self.k
        succ = {q: [t for _, t, _ in self.edges[q]] for q in range(n)}
        comps = _sccs(range(n), succ)
        comp_of = {}
        for ci, comp in enumerate(comps):
            for q in comp:
                comp_of[q] = ci
        # per SCC: None = not accepting, [] = every state accepting, [sets...] = level counter
        relevant: list[list[int] | None] = []
        for ci, comp in enumerate(comps):
            internal = [m for q in comp for _, t, m in self.edges[q] if comp_of[t] == ci]
            if not internal:
                relevant.append([] if k == 0 else None)
                continue
            seen = always = 0
            for m in internal:
                seen |= m
            always = ~0
            for m in internal:
                always &= m
            if seen != (1 << k) - 1:
                relevant.append(None)
                continue
            relevant.append([i for i in range(k) if not always >> i & 1])

        def entry(t: int) -> tuple[int, int]:
            return (t, 0)

        start = entry(self.init)
        ids = {start: 0}
        order = [start]
        out_edges: list[list[tuple[Guard, int]]] = []
        acc: set[int] = set()
        i = 0
        while i < len(order):
            q, lvl = order[i]
            rel = relevant[comp_of[q]]
            if rel is not None and (not rel or lvl == len(rel)):
                acc.add(i)
            row: dict[int, Guard] = {}
            for g, t, m in self.edges[q]:
                if comp_of[t] != comp_of[q] or not rel:
                    nxt = entry(t)
                else:
                    if lvl == len(rel) and reset:  # leaving an accepting copy: back to level 0 (as Spin)
                        nxt = (t, 0)
                    else:
                        j = 0 if lvl == len(rel) else lvl
                        while j < len(rel) and m >> rel[j] & 1:
                            j += 1
                        nxt = (t, j)
                tid = ids.get(nxt)
                if tid is None:
                    tid = ids[nxt] = len(order)
                    order.append(nxt)
                row[tid] = row[tid] | g if tid in row else g
            out_edges.append([(g, t) for t, g in row.items() if not g.is_false])
            i += 1
        names = [self.names[q] + (f"/{lvl}" if relevant[comp_of[q]] else "") for q, lvl in order]
        return names, 0, acc, out_edges


# ----------------------------------------------------------------------------------------
# state-based reductions
# ----------------------------------------------------------------------------------------

def _trim(names: list[str], init: int, acc: set[int], edges: list[list[tuple[Guard, int]]]):
    """Keep states reachable from init that can reach an accepting cycle; renumber (init -> 0)."""
    n = len(edges)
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
    for comp in _sccs(sorted(reach), succ):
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
        return [names[init]], 0, set(), [[]]
    keep = [init] + sorted(q for q in good if q != init and q < n)
    new = {q: i for i, q in enumerate(keep)}
    out = []
    for q in keep:
        row: dict[int, Guard] = {}
        for g, t in edges[q]:
            if t in new:
                row[new[t]] = row[new[t]] | g if new[t] in row else g
        out.append([(g, t) for t, g in row.items()])
    return [names[q] for q in keep], 0, {new[q] for q in acc if q in new}, out


def _letters_mask(g: Guard, atoms: tuple[str, ...]) -> int:
    idx = {a: i for i, a in enumerate(atoms)}
    k = len(atoms)
    mask = 0
    for p, n in g.cubes:
        pm = sum(1 << idx[a] for a in p)
        nm = sum(1 << idx[a] for a in n)
        fixed = pm | nm
        free = [i for i in range(k) if not fixed >> i & 1]
        for bits in range(1 << len(free)):
            letter = pm
            for j, i in enumerate(free):
                if bits >> j & 1:
                    letter |= 1 << i
            mask |= 1 << letter
    return mask


def _mask_to_guard(mask: int, atoms: tuple[str, ...]) -> Guard:
    """Minimal-ish DNF of the letters in ``mask`` (prime implicants + greedy cover)."""
    k = len(atoms)
    full = (1 << (1 << k)) - 1
    if mask == 0:
        return Guard.false()
    if mask == full:
        return Guard.true()
    minterms = [m for m in range(1 << k) if mask >> m & 1]
    # implicants as (value, care) over k bits; merge pairwise (Quine-McCluskey)
    current = {(m, (1 << k) - 1) for m in minterms}
    primes: set[tuple[int, int]] = set()
    while current:
        nxt: set[tuple[int, int]] = set()
        used: set[tuple[int, int]] = set()
        by_care: dict[int, set[int]] = {}
        for v, c in current:
            by_care.setdefault(c, set()).add(v)
        for c, vals in by_care.items():
            for v in vals:
                for i in range(k):
                    bit = 1 << i
                    if c & bit and not v & bit and (v | bit) in vals:
                        nxt.add((v, c & ~bit))
                        used.add((v, c))
                        used.add((v | bit, c))
        primes |= current - used
        current = nxt

    def covers(imp: tuple[int, int]) -> set[int]:
        v, c = imp
        return {m for m in minterms if m & c == v}

    cov = {p: covers(p) for p in primes}
    left = set(minterms)
    chosen = []
    while left:
        best = max(cov, key=lambda p: (len(cov[p] & left), -bin(p[1]).count("1")))
        chosen.append(best)
        left -= cov[best]
    cubes = []
    for v, c in chosen:
        pos = [atoms[i] for i in range(k) if c >> i & 1 and v >> i & 1]
        neg = [atoms[i] for i in range(k) if c >> i & 1 and not v >> i & 1]
        cubes.append((frozenset(pos), frozenset(neg)))
    return Guard.from_cubes(cubes)


def _reduce_sba(names, init, acc, edges, atoms) -> Buchi:
    names, init, acc, edges = _trim(names, init, acc, edges)
    names, init, acc, edges = _bisim_reduce(names, init, acc, edges)
    n = len(edges)
    if len(atoms) <= _SIM_MAX_ATOMS and n * (1 << len(atoms)) <= _SIM_LIMIT and n <= _SIM_MAX_STATES:
        names, init, acc, edges = _simulation_reduce(names, init, acc, edges, atoms)
        names, init, acc, edges = _trim(names, init, acc, edges)
    return Buchi(atoms, len(edges), init, frozenset(acc), edges, None, names)


def _bisim_reduce(names, init, acc, edges):
    n = len(edges)
    cls = [1 if q in acc else 0 for q in range(n)]
    num = len(set(cls))
    gid: dict[Guard, int] = {}
    iedges = [[(gid.setdefault(g, len(gid)), t) for g, t in row] for row in edges]  # guards as ints
    while True:
        sigs: dict[tuple, int] = {}
        new = []
        for q in range(n):
            sig = (cls[q], frozenset((g, cls[t]) for g, t in iedges[q]))
            new.append(sigs.setdefault(sig, len(sigs)))
        if len(sigs) == num:
            break
        cls, num = new, len(sigs)
    if num == n:
        return names, init, acc, edges
    return _quotient(names, init, acc, edges, cls)


def _quotient(names, init, acc, edges, cls):
    n = len(edges)
    rep: dict[int, int] = {}
    for q in range(n):
        rep.setdefault(cls[q], q)
    order = sorted(rep, key=lambda c: (c != cls[init], rep[c]))
    newid = {c: i for i, c in enumerate(order)}
    rows: list[dict[int, Guard]] = [{} for _ in order]
    for q in range(n):
        row = rows[newid[cls[q]]]
        for g, t in edges[q]:
            tt = newid[cls[t]]
            row[tt] = row[tt] | g if tt in row else g
    new_edges = [[(g, t) for t, g in row.items()] for row in rows]
    new_acc = {newid[cls[q]] for q in acc}
    return [names[rep[c]] for c in order], 0, new_acc, new_edges


def _simulation_reduce(names, init, acc, edges, atoms):
    n = len(edges)
    medges = [[(_letters_mask(g, atoms), t) for g, t in edges[q]] for q in range(n)]
    # sim[p] = set of q with p <= q (q direct-simulates p), the greatest direct simulation
    sim = [{q for q in range(n) if p not in acc or q in acc} for p in range(n)]
    changed = True
    while changed:
        changed = False
        for p in range(n):
            for q in list(sim[p]):
                if q == p:
                    continue
                for mp, tp in medges[p]:
                    cov = 0
                    targets = sim[tp]
                    for mq, tq in medges[q]:
                        if tq in targets:
                            cov |= mq
                    if mp & ~cov:
                        sim[p].discard(q)
                        changed = True
                        break
    # equivalence classes
    cls = list(range(n))
    for p in range(n):
        for q in sim[p]:
            if q < p and p in sim[q]:
                cls[p] = cls[q]
                break
    # An initial state without incoming edges is visited once, so its acceptance does not matter:
    # if it and some q simulate each other one step deep (targets compared by the simulation above,
    # acceptance of the pair ignored) they have the same language and the initial state joins q's class.
    free_init = all(t != init for row in edges for _, t in row)

    def one_step_le(p: int, q: int) -> bool:
        for mp, tp in medges[p]:
            cov = 0
            for mq, tq in medges[q]:
                if tq in sim[tp]:
                    cov |= mq
            if mp & ~cov:
                return False
        return True

    if free_init and all(cls[q] != cls[init] for q in range(n) if q != init):
        for q in range(n):
            if q != init and one_step_le(init, q) and one_step_le(q, init):
                cls[init] = cls[q]
                break
    # little brothers: at each state, drop the letters of an edge into t1 that an edge into
    # t2 also reads, when t1 is strictly simulated by t2
    pruned = []
    for q in range(n):
        row = medges[q]
        new_row = []
        for i, (m1, t1) in enumerate(row):
            m = m1
            for j, (m2, t2) in enumerate(row):
                if i != j and cls[t1] != cls[t2] and t2 in sim[t1] and t1 not in sim[t2]:
                    m &= ~m2
            if m:
                new_row.append((m, t1))
        pruned.append(new_row)
    # quotient on masks
    rep: dict[int, int] = {}
    for q in range(n):
        rep.setdefault(cls[q], q)
    order = sorted(rep, key=lambda c: (c != cls[init], rep[c]))
    newid = {c: i for i, c in enumerate(order)}
    rows: list[dict[int, int]] = [{} for _ in order]
    for q in range(n):
        row = rows[newid[cls[q]]]
        for m, t in pruned[q]:
            tt = newid[cls[t]]
            row[tt] = row.get(tt, 0) | m
    # a class member's edges are all valid for the class; after little-brother pruning a
    # letter may now be covered twice; prune again inside the quotient (targets are classes)
    new_edges = []
    for row in rows:
        items = sorted(row.items())
        out = []
        for t, m in items:
            if m:
                out.append((_mask_to_guard(m, atoms), t))
        new_edges.append(out)
    members: dict[int, list[int]] = {}
    for q in range(n):
        members.setdefault(cls[q], []).append(q)
    new_acc = set()
    for c, qs in members.items():
        others = [q for q in qs if q != init] if free_init and len(qs) > 1 else qs
        if any(q in acc for q in others):
            new_acc.add(newid[c])
    return [names[rep[c]] for c in order], 0, new_acc, new_edges


__all__ = ["translate", "translate_builtin", "spot_available"]
