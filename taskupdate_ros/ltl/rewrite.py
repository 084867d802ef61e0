"""Language-preserving rewrites of :class:`~taskupdate_ros.ltl.formula.Formula`: NNF and simplification.

:func:`nnf` pushes negations down to atoms (using the dual pairs U/R, W/M, F/G, X/X);
:func:`simplify` applies cheap rewrites that keep the language (constants, idempotence and
complements in ``&``/``|``, ``F F a = F a``, ``G G a = G a``, ``G F G a = F G a``, ...).
Neither changes meaning.  Both are also importable from ``taskupdate_ros.ltl.formula``.
"""

from __future__ import annotations

from collections.abc import Callable

from .formula import FALSE, NARY, TRUE, And, Equiv, F, Formula, G, Implies, M, Not, Or, R, U, W, X, Xor, flatten, make
from .formula import ap as atom

# -- negation normal form -----------------------------------------------------------------

_DUAL = {"&": "|", "|": "&", "U": "R", "R": "U", "W": "M", "M": "W", "F": "G", "G": "F", "X": "X"}


def nnf(f: Formula, negate: bool = False) -> Formula:
    """Negation normal form: only ``! atom``, ``& | X F G U R W M`` and constants remain."""
    op = f.op
    if op == "ap":
        return Not(f) if negate else f
    if op == "true":
        return FALSE if negate else TRUE
    if op == "false":
        return TRUE if negate else FALSE
    if op == "!":
        return nnf(f.children[0], not negate)
    if op == "->":
        a, b = f.children
        return nnf(Or(Not(a), b), negate)
    if op == "<->":
        a, b = f.children
        if negate:  # !(a <-> b) = (a & !b) | (!a & b)
            return Or(And(nnf(a), nnf(b, True)), And(nnf(a, True), nnf(b)))
        return Or(And(nnf(a), nnf(b)), And(nnf(a, True), nnf(b, True)))
    if op == "xor":
        a, b = f.children
        return nnf(Equiv(a, b), not negate)
    new_op = _DUAL[op] if negate else op
    kids = tuple(nnf(c, negate) for c in f.children)
    return make(new_op, *kids)


# -- simplification -----------------------------------------------------------------------

def simplify(f: Formula) -> Formula:
    """Cheap rewrites that keep the language (bottom-up, memoized per call).

    Constants (``a & 1 = a``, ``F 1 = 1``, ``a U 0 = 0``, ...), idempotence and
    complements in ``&``/``|`` (``a & a = a``, ``a & !a = 0``), ``F F a = F a``,
    ``G G a = G a``, ``X 1 = 1``, ``F G F a = G F a``, ``G F G a = F G a``,
    ``a U a = a``, ``a U F b = F b`` style absorption for U/R/W/M with ``1``/``0``,
    ``!!a = a``, De Morgan is *not* applied (that is :func:`nnf`'s job).
    """
    memo: dict[Formula, Formula] = {}

    def s(g: Formula) -> Formula:
        hit = memo.get(g)
        if hit is None:
            hit = _simp_node(g, tuple(s(c) for c in g.children))
            memo[g] = hit
        return hit

    return s(f)


def _simp_node(g: Formula, kids: tuple[Formula, ...]) -> Formula:
    op = g.op
    if not kids:
        return g
    if op == "!":
        (a,) = kids
        if a.op == "true":
            return FALSE
        if a.op == "false":
            return TRUE
        if a.op == "!":
            return a.children[0]
        return Not(a)
    if op in NARY:
        absorbing, neutral = (FALSE, TRUE) if op == "&" else (TRUE, FALSE)
        out: list[Formula] = []
        seen: set[Formula] = set()
        for k in flatten(op, kids):
            if k == absorbing:
                return absorbing
            if k == neutral or k in seen:
                continue
            seen.add(k)
            out.append(k)
        for k in out:
            if k.op == "!" and k.children[0] in seen:
                return absorbing
        return And(*out) if op == "&" else Or(*out)
    if op in ("X", "F", "G"):
        (a,) = kids
        if a.is_constant:
            return a
        if op == "F":
            if a.op == "F":
                return a
            if a.op == "G" and a.children[0].op == "F":  # F G F a = G F a
                return a
            return F(a)
        if op == "G":
            if a.op == "G":
                return a
            if a.op == "F" and a.children[0].op == "G":  # G F G a = F G a
                return a
            return G(a)
        return X(a)
    if op in ("->", "<->", "xor"):
        a, b = kids
        if op == "->":
            if a.op == "true":
                return b
            if a.op == "false" or b.op == "true":
                return TRUE
            if b.op == "false":
                return _simp_node(Not(a), (a,))
            if a == b:
                return TRUE
            return Implies(a, b)
        if op == "<->":
            if a == b:
                return TRUE
            if a.op == "true":
                return b
            if b.op == "true":
                return a
            if a.op == "false":
                return _simp_node(Not(b), (b,))
            if b.op == "false":
                return _simp_node(Not(a), (a,))
            return Equiv(a, b)
        if a == b:
            return FALSE
        if a.op == "false":
            return b
        if b.op == "false":
            return a
        if a.op == "true":
            return _simp_node(Not(b), (b,))
        if b.op == "true":
            return _simp_node(Not(a), (a,))
        return Xor(a, b)
    a, b = kids
    if op == "U":
        if b.is_constant or a == b:
            return b
        if a.op == "false":
            return b
        if a.op == "true":
            return _simp_node(F(b), (b,))
        if b.op == "F":  # a U F b = F b
            return b
        return U(a, b)
    if op == "R":
        if b.is_constant or a == b:
            return b
        if a.op == "true":
            return b
        if a.op == "false":
            return _simp_node(G(b), (b,))
        if b.op == "G":  # a R G b = G b
            return b
        return R(a, b)
    if op == "W":
        if b.op == "true" or a == b:
            return b
        if a.op == "true":
            return TRUE
        if a.op == "false":
            return b
        if b.op == "false":
            return _simp_node(G(a), (a,))
        return W(a, b)
    # M: a M b = b U (a & b)
    if b.op == "false" or a == b:
        return b
    if a.op == "false":
        return FALSE
    if a.op == "true":
        return b
    if b.op == "true":
        return _simp_node(F(a), (a,))
    return M(a, b)


# -- eventual / universal rewrites (Spot's "suspendable" rules) ---------------------------------

def is_eventual(f: Formula) -> bool:
    """Syntactically *eventual* (prefix-invariant: ``F f ≡ f``): ``F _``, constants, and ``X``, ``&``,
    ``|``, ``G`` of eventual formulas.  If it holds at a position it holds at every earlier one."""
    op = f.op
    if op in ("F", "true", "false"):
        return True
    if op in ("X", "&", "|", "G"):
        return all(is_eventual(c) for c in f.children)
    return False


def is_universal(f: Formula) -> bool:
    """Syntactically *universal* (suffix-closed: ``G f ≡ f``): ``G _``, constants, and ``X``, ``&``,
    ``|``, ``F`` of universal formulas.  If it holds at a position it holds at every later one."""
    op = f.op
    if op in ("G", "true", "false"):
        return True
    if op in ("X", "&", "|", "F"):
        return all(is_universal(c) for c in f.children)
    return False


def is_suspendable(f: Formula) -> bool:
    """Both eventual and universal (``GF a``, ``FG a``, ...): its truth is the same at every position."""
    return is_eventual(f) and is_universal(f)


def _join(op: str, fs: list[Formula]) -> Formula:
    return And(*fs) if op == "&" else Or(*fs)


def _temporal_node(g: Formula, or_next: bool = True) -> Formula:
    """One step of the eventual/universal rules at the root of ``g`` (children already rewritten).

    ``F e = e`` (e eventual), ``G u = u`` (u universal), ``X s = s`` (s suspendable); ``F X a = X F a``,
    ``G X a = X G a``; ``F(a | e) = F a | e``, ``G(a & u) = G a & u``, ``F(a & s) = F a & s`` and
    ``G(a | s) = G a | s`` (s suspendable); ``G(a & e) = G a & G e`` (e eventual); ``GF(a & e) = GF a & G e``
    and its dual ``FG(a | u) = FG a | F u``; ``F a | F b = F(a | b)``, ``GF a | GF b = GF(a | b)``,
    ``FG a & FG b = FG(a & b)``; ``X a ∘ X b = X(a ∘ b)`` for ``∘`` in ``& | U R W M`` (``|`` only with
    ``or_next``: one obligation ``a | b`` instead of two successors, which can be larger); ``a | F a = F a``,
    ``a & G a = G a``, ``a | G a = a``, ``a & F a = a``; ``a U e = e``, ``a M e = F(a & e)`` (e eventual),
    ``a R u = u``, ``a W u = G(a | u)`` (u universal); ``a | b = 1`` and ``a & b = 0`` when ``b`` is the
    negation of ``a``; absorption
    ``a & (a | b) = a`` and ``a & (a & b | c) = a & (b | c)`` (and their duals).
    Each keeps the language (an eventual formula true somewhere later is true now, so on ``GF`` words
    it holds everywhere; dually for universal ones).
    """
    op = g.op
    if op == "X":
        (a,) = g.children
        return a if is_suspendable(a) else g
    if op in ("F", "G"):
        (a,) = g.children
        if (op == "F" and is_eventual(a)) or (op == "G" and is_universal(a)):
            return a
        if a.op == "X":  # F X b = X F b, G X b = X G b
            return X(make(op, a.children[0]))
        if a.op in NARY:
            # extractable children: eventual under F(|), universal under G(&), suspendable otherwise
            same = (op == "F") == (a.op == "|")
            test = (is_eventual if op == "F" else is_universal) if same else is_suspendable
            out = [c for c in a.children if test(c)]
            if out and len(out) < len(a.children):
                rest = [c for c in a.children if not test(c)]
                return _join(a.op, [make(op, _join(a.op, rest)), *out])
            if op == "G" and a.op == "&":  # G(a & e) = G a & G e
                ev = [c for c in a.children if is_eventual(c)]
                if ev:
                    rest = [c for c in a.children if not is_eventual(c)]
                    return And(*([G(And(*rest))] if rest else []), *[G(e) for e in ev])
        inner_op, split, keep = ("&", is_eventual, "G") if op == "G" else ("|", is_universal, "F")
        if a.op == ("F" if op == "G" else "G") and a.children[0].op == inner_op:  # GF(a & e), FG(a | u)
            kids = a.children[0].children
            sel = [c for c in kids if split(c)]
            if sel and len(sel) < len(kids):
                rest = [c for c in kids if not split(c)]
                return _join(inner_op, [make(op, make(a.op, _join(inner_op, rest))), make(keep, _join(inner_op, sel))])
        return g
    if op in NARY:
        kids = g.children
        absorbing = TRUE if op == "|" else FALSE
        present = set(kids)
        for c in kids:
            if c.op not in ("ap", "!", "true", "false") and nnf(c, True) in present:
                return absorbing
        dual = "&" if op == "|" else "|"  # absorption: a & (a | b) = a, a & (a & b | c) = a & (b | c)
        for i, c in enumerate(kids):
            if c.op != dual:
                continue
            if present & set(c.children):
                return _join(op, [k for j, k in enumerate(kids) if j != i])
            absorbed = [_join(op, [x for x in d.children if x not in present]) if d.op == op else d
                     for d in c.children]
            if any(d.op == op and len(set(d.children) & present) for d in c.children):
                return _join(op, [*(k for j, k in enumerate(kids) if j != i), _join(dual, absorbed)])
        wrap = "F" if op == "|" else "G"  # a | F a = F a, a & G a = G a
        wrapped = {c.children[0] for c in kids if c.op == wrap}
        if wrapped & present:
            return _join(op, [c for c in kids if c not in wrapped])
        wrap = "G" if op == "|" else "F"  # a | G a = a, a & F a = a
        if any(c.op == wrap and c.children[0] in present for c in kids):
            return _join(op, [c for c in kids if not (c.op == wrap and c.children[0] in present)])
        outer, inner = ("G", "F") if op == "|" else ("F", "G")
        pairs = [c for c in kids if c.op == outer and c.children[0].op == inner]
        if len(pairs) > 1:  # GF a | GF b = GF(a | b), FG a & FG b = FG(a & b)
            rest = [c for c in kids if c not in pairs]
            merged = make(outer, make(inner, _join(op, [c.children[0].children[0] for c in pairs])))
            return _join(op, [*rest, merged])
        for merge_op in (("F", "X") if or_next and op == "|" else ("F",) if op == "|" else ("X",)):
            group = [c for c in kids if c.op == merge_op]
            if len(group) > 1:
                rest = [c for c in kids if c.op != merge_op]
                return _join(op, [*rest, make(merge_op, _join(op, [c.children[0] for c in group]))])
        return g
    if op in ("U", "R", "W", "M"):
        a, b = g.children
        if a.op == "X" and b.op == "X":
            return X(make(op, a.children[0], b.children[0]))
        if op in ("U", "M") and is_eventual(b):  # a U e = e, a M e = F(a & e)
            return b if op == "U" else F(And(a, b))
        if op in ("R", "W") and is_universal(b):  # a R u = u, a W u = G(a | u)
            return b if op == "R" else G(Or(a, b))
    return g


def _temporal_round(f: Formula, or_next: bool) -> Formula:
    """One bottom-up pass of :func:`simplify`'s node rules and :func:`_temporal_node` over ``f``."""
    memo: dict[Formula, Formula] = {}
    budget = [10_000]  # rule applications (the rules do not cycle; this only bounds the work)

    def r(g: Formula) -> Formula:
        hit = memo.get(g)
        if hit is None:
            kids = tuple(r(c) for c in g.children)
            node = _simp_node(g, kids) if kids else g
            node = _simp_node(node, node.children) if node.children else node
            t = _temporal_node(node, or_next)
            budget[0] -= 1
            if t != node and budget[0] > 0:  # a rule built new nodes: rewrite them too
                t = r(t)
            hit = memo[g] = t
        return hit

    return simplify(r(f))


def temporal_reduce(f: Formula, rounds: int = 8, or_next: bool = True) -> Formula:
    """:func:`simplify` and the eventual/universal rules of :func:`_temporal_node`, bottom-up, repeated until
    nothing changes (at most ``rounds`` times).  ``f`` must be in negation normal form; so is the result."""
    for _ in range(rounds):
        g = _temporal_round(f, or_next)
        if g == f:
            break
        f = g
    return f


def lift_suspended(f: Formula) -> Formula:
    """The reverse of two of :func:`_temporal_node`'s rules, bottom-up: ``F a | e = F(a | e)`` (``e``
    eventual, so ``e = F e``) and ``G a & u = G(a & u)`` (``u`` universal, so ``u = G u``), for every ``F``
    (``G``) operand and every eventual (universal) operand of a ``|`` (``&``) at once (also with no ``F``
    (``G``) operand: ``e1 | e2 = F(e1 | e2)``).  Keeps the language;
    the tableau of ``F(G !p0 | GF p1)`` waits in one state where that of ``FG !p0 | GF p1`` has two."""

    def lift(node: Formula) -> Formula:
        if node.op in NARY:
            wrap, test = ("F", is_eventual) if node.op == "|" else ("G", is_universal)
            wrapped = [c for c in node.children if c.op == wrap]
            lifted = [c for c in node.children if c.op != wrap and test(c) and not c.is_constant]
            if lifted and (wrapped or len(lifted) > 1):
                rest = [c for c in node.children if c not in wrapped and c not in lifted]
                inner = _join(node.op, [c.children[0] for c in wrapped] + lifted)
                node = _join(node.op, [*rest, make(wrap, inner)]) if rest else make(wrap, inner)
        return node

    return _bottom_up(f, lift)


def _bottom_up(f: Formula, rule: Callable[[Formula], Formula]) -> Formula:
    """``rule`` applied to every node of ``f`` once its children are rewritten (memoized per node)."""
    memo: dict[Formula, Formula] = {}

    def r(g: Formula) -> Formula:
        hit = memo.get(g)
        if hit is None:
            kids = tuple(r(c) for c in g.children)
            hit = memo[g] = rule(make(g.op, *kids) if kids else g)
        return hit

    return r(f)


CHANGES_ATOMS_MAX = 3  # atoms of a ``GF`` operand up to which :func:`gf_changes` compares letter pairs


def _one_step(f: Formula, now: frozenset[str], nxt: frozenset[str], under_x: bool = False) -> bool | None:
    """The value of ``f`` (propositional, with ``X`` only over propositional operands) on a word whose first
    two letters are ``now`` and ``nxt``; ``None`` for any other formula."""
    op = f.op
    if op == "ap":
        return f.atom_name in (nxt if under_x else now)
    if op in ("true", "false"):
        return op == "true"
    if op == "!":
        v = _one_step(f.children[0], now, nxt, under_x)
        return None if v is None else not v
    if op in ("&", "|"):
        vs = [_one_step(c, now, nxt, under_x) for c in f.children]
        if any(v is None for v in vs):
            return None
        return all(vs) if op == "&" else any(vs)
    if op == "X" and not under_x:
        return _one_step(f.children[0], now, nxt, True)
    return None


def gf_changes(f: Formula) -> Formula:
    """``GF ψ = GF !v1 & ... & GF !vn`` where ``ψ`` holds on two consecutive letters exactly when they differ
    on ``ψ``'s atoms (``GF((a & X!a) | (!a & Xa))``, ``GF(!(p1 <-> Xp1) | !(p0 <-> Xp0))``) and ``v1 ... vn``
    are the letters over those atoms as cubes, bottom-up.  Keeps the language: infinitely many changes means
    the word is not constant from some point on, i.e. every letter ``v`` is followed infinitely often by
    another one.  Checked on every pair of letters, for at most ``CHANGES_ATOMS_MAX`` atoms.  The
    conjunction degeneralizes to the deterministic automaton with one level per letter (patterns.tsv 194:
    5 states, deterministic, as Spot's; the tableau of ``GF ψ`` guesses which atom will change)."""
    return _bottom_up(f, lambda node: (_changes(node.children[0].children[0]) or node)
                      if node.op == "G" and node.children[0].op == "F" else node)


def _changes(psi: Formula) -> Formula | None:
    """The conjunction of :func:`gf_changes` for ``GF psi``, or ``None`` where the rule does not apply."""
    atoms = sorted(psi.atoms())
    if not atoms or len(atoms) > CHANGES_ATOMS_MAX or "X" not in {g.op for g in psi.subformulas()}:
        return None
    letters = [frozenset(a for i, a in enumerate(atoms) if m >> i & 1) for m in range(1 << len(atoms))]
    for now in letters:
        for nxt in letters:
            if _one_step(psi, now, nxt) is not (now != nxt):
                return None
    return And(*(G(F(Or(*(Not(atom(a)) if a in v else atom(a) for a in atoms)))) for v in letters))
