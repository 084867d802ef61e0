"""Formula progression: what a formula still demands after a finite word was executed (direct LTL semantics).

``progress(f, letter)`` is the formula ``f'`` such that ``σ0 σ1 ... ⊨ f`` iff ``σ1 σ2 ... ⊨ f'`` whenever
``σ0 = letter`` (Bacchus and Kabanza's progression, on the formula's NNF, with constants folded).  Over a
finite word ``u`` it gives ``f_u`` with ``u · w ⊨ f`` iff ``w ⊨ f_u`` for every infinite ``w``; so

* ``f_u`` is ``true``: every continuation satisfies ``f``; ``u`` is a good prefix, the task is *complete*
  (``F(room3 & pull_lever)`` after the robot pulled the lever in room 3);
* ``f_u`` is ``false``: ``u`` already violates ``f``;
* otherwise something is still owed (``GF a`` never progresses to ``true``: it stays as long as the task lives).

Constant folding is syntactic (``a & 1 = a``, ``a | 1 = 1``, ``X 1 = 1``, ...), so a good prefix of a formula
whose remainder is a tautology only semantically (``F a | !F a``) is not recognised: "complete" is never
claimed where it does not hold (the converse may be missed).  Shares no code with the translator or the
automata; tested against :func:`~taskupdate_ros.ltl.semantics.holds` (test/unit/test_ltl_progress.py).
Pure; the work per letter is linear in the size of the (progressed) formula, which :func:`progress_word`
bounds by ``max_size``.
"""

from __future__ import annotations

from collections.abc import Iterable
from collections.abc import Set as AbstractSet

from taskupdate_ros.ltl.formula import FALSE, TRUE, Formula
from taskupdate_ros.ltl.rewrite import nnf

MAX_SIZE = 10_000  # nodes of a progressed formula (progress_word stops with None beyond it)


def _and(a: Formula, b: Formula) -> Formula:
    if a is FALSE or b is FALSE or a == FALSE or b == FALSE:
        return FALSE
    if a == TRUE:
        return b
    if b == TRUE:
        return a
    if a == b:
        return a
    return Formula("&", _flat("&", (a, b)))


def _or(a: Formula, b: Formula) -> Formula:
    if a == TRUE or b == TRUE:
        return TRUE
    if a == FALSE:
        return b
    if b == FALSE:
        return a
    if a == b:
        return a
    return Formula("|", _flat("|", (a, b)))


def _flat(op: str, fs: Iterable[Formula]) -> tuple[Formula, ...]:
    out: list[Formula] = []
    for f in fs:
        for g in (f.children if f.op == op else (f,)):
            if g not in out:
                out.append(g)
    return tuple(out)


def _step(f: Formula, letter: AbstractSet[str], memo: dict[Formula, Formula]) -> Formula:
    """Progression of ``f`` (in NNF) through one letter."""
    hit = memo.get(f)
    if hit is not None:
        return hit
    op, c = f.op, f.children
    if op in ("true", "false"):
        out = f
    elif op == "ap":
        out = TRUE if f.name in letter else FALSE
    elif op == "!":  # NNF: only on atoms
        out = FALSE if c[0].name in letter else TRUE
    elif op == "&":
        out = TRUE
        for g in c:
            out = _and(out, _step(g, letter, memo))
            if out == FALSE:
                break
    elif op == "|":
        out = FALSE
        for g in c:
            out = _or(out, _step(g, letter, memo))
            if out == TRUE:
                break
    elif op == "X":
        out = c[0]
    elif op in _TEMPORAL:
        out = _TEMPORAL[op](f, [_step(g, letter, memo) for g in c])
    else:  # nnf leaves none of -> <-> xor
        raise ValueError(f"progress: unexpected operator {op!r} in NNF")
    memo[f] = out
    return out


_TEMPORAL = {  # op -> progressed formula, from the node itself and its children progressed through the letter
    "F": lambda f, p: _or(p[0], f),  # F b = b | X F b
    "G": lambda f, p: _and(p[0], f),  # G b = b & X G b
    "U": lambda f, p: _or(p[1], _and(p[0], f)),  # a U b = b | (a & X(a U b))
    "W": lambda f, p: _or(p[1], _and(p[0], f)),  # a W b = b | (a & X(a W b))
    "R": lambda f, p: _and(p[1], _or(p[0], f)),  # a R b = b & (a | X(a R b))
    "M": lambda f, p: _and(p[1], _or(p[0], f)),  # a M b = b & (a | X(a M b))
}


def progress(f: Formula, letter: AbstractSet[str]) -> Formula:
    """``f`` progressed through one letter (the set of atoms true in it); ``f`` is first put in NNF."""
    return _step(nnf(f), letter, {})


def progress_word(f: Formula | str, word: Iterable[AbstractSet[str]], max_size: int = MAX_SIZE) -> Formula | None:
    """``f`` progressed through every letter of ``word`` (None: the formula grew over ``max_size`` nodes)."""
    if isinstance(f, str):
        from taskupdate_ros.ltl.parser import parse

        f = parse(f)
    g = nnf(f)
    for letter in word:
        if g == TRUE or g == FALSE:
            return g
        g = _step(g, letter, {})
        if g.size() > max_size:
            return None
    return g


def complete(f: Formula | str, word: Iterable[AbstractSet[str]]) -> bool:
    """``word`` is a good prefix of ``f``: every infinite continuation satisfies it (see the module docstring)."""
    return progress_word(f, word) == TRUE
