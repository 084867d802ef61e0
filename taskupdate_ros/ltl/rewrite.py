"""Language-preserving rewrites of :class:`~taskupdate_ros.ltl.formula.Formula`: NNF and simplification.

:func:`nnf` pushes negations down to atoms (using the dual pairs U/R, W/M, F/G, X/X);
:func:`simplify` applies cheap rewrites that keep the language (constants, idempotence and
complements in ``&``/``|``, ``F F a = F a``, ``G G a = G a``, ``G F G a = F G a``, ...).
Neither changes meaning.  Both are also importable from ``taskupdate_ros.ltl.formula``.
"""

from __future__ import annotations

from .formula import FALSE, NARY, TRUE, And, Equiv, F, Formula, G, Implies, M, Not, Or, R, U, W, X, Xor, flatten, make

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
