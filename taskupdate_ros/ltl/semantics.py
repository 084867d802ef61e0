"""Direct LTL semantics on ultimately periodic words ``prefix · cycle^ω``.

The word has ``n = len(prefix) + len(cycle)`` distinct positions; position ``n-1`` is
followed by position ``len(prefix)``.  Each subformula is evaluated bottom-up to the set
of positions where it holds; ``U``/``M``/``F`` are least fixpoints and ``R``/``W``/``G``
greatest fixpoints of their one-step unfoldings over this finite successor graph, which
is exactly the standard semantics on the infinite word (Baier and Katoen, ch. 5).

This module is independent of the automaton construction on purpose: the tests compare
``holds(f, u, v)`` with ``translate(f).accepts_lasso(u, v)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from collections.abc import Set as AbstractSet

from .formula import Formula
from .parser import parse


def holds(formula: Formula | str, prefix: Sequence[AbstractSet[str]], cycle: Sequence[AbstractSet[str]]) -> bool:
    """Does ``prefix · cycle^ω`` satisfy ``formula``?  Letters are sets of true atom names."""
    return satisfying_positions(formula, prefix, cycle)[0]


def satisfying_positions(formula: Formula | str, prefix: Sequence[AbstractSet[str]],
                         cycle: Sequence[AbstractSet[str]]) -> list[bool]:
    """Truth value of ``formula`` at each of the ``len(prefix)+len(cycle)`` positions."""
    f = parse(formula) if isinstance(formula, str) else formula
    if not cycle:
        raise ValueError("the cycle of a lasso word must be non-empty")
    word = [frozenset(x) for x in prefix] + [frozenset(x) for x in cycle]
    n, loop = len(word), len(prefix)
    nxt = [i + 1 if i + 1 < n else loop for i in range(n)]
    val: dict[Formula, list[bool]] = {}

    def fixpoint(start: bool, a: list[bool], b: list[bool], release: bool) -> list[bool]:
        """Iterate from all-``start`` until stable: ``v = b | (a & X v)`` (until-like), or
        ``v = b & (a | X v)`` (``release``); ``start`` False gives the least, True the greatest fixpoint."""
        v = [start] * n
        for _ in range(n + 1):
            if release:
                new = [b[i] and (a[i] or v[nxt[i]]) for i in range(n)]
            else:
                new = [b[i] or (a[i] and v[nxt[i]]) for i in range(n)]
            if new == v:
                break
            v = new
        return v

    always, never = [True] * n, [False] * n
    for g in f.subformulas():
        op = g.op
        c = [val[k] for k in g.children]
        if op == "ap":
            r = [g.name in w for w in word]
        elif op == "true":
            r = [True] * n
        elif op == "false":
            r = [False] * n
        elif op == "!":
            r = [not x for x in c[0]]
        elif op == "&":
            r = [all(k[i] for k in c) for i in range(n)]
        elif op == "|":
            r = [any(k[i] for k in c) for i in range(n)]
        elif op == "->":
            r = [(not a) or b for a, b in zip(c[0], c[1], strict=True)]
        elif op == "<->":
            r = [a == b for a, b in zip(c[0], c[1], strict=True)]
        elif op == "xor":
            r = [a != b for a, b in zip(c[0], c[1], strict=True)]
        elif op == "X":
            r = [c[0][nxt[i]] for i in range(n)]
        elif op == "F":  # F a = a | X F a, least
            r = fixpoint(False, always, c[0], release=False)
        elif op == "G":  # G a = a & X G a, greatest
            r = fixpoint(True, never, c[0], release=True)
        elif op == "U":  # a U b = b | (a & X(a U b)), least
            r = fixpoint(False, c[0], c[1], release=False)
        elif op == "W":  # same unfolding, greatest
            r = fixpoint(True, c[0], c[1], release=False)
        elif op == "R":  # a R b = b & (a | X(a R b)), greatest
            r = fixpoint(True, c[0], c[1], release=True)
        elif op == "M":  # same unfolding, least
            r = fixpoint(False, c[0], c[1], release=True)
        else:  # pragma: no cover
            raise ValueError(f"unknown operator {op!r}")
        val[g] = r
    return val[f]
