"""Immutable, hashable LTL formulas, printed in Spot's textual syntax.

A :class:`Formula` is a node ``(op, children, name)``.  ``&`` and ``|`` are n-ary
and kept flat (``a & (b & c)`` is the same object as ``a & b & c``); operand order is
kept as written, so ``parse(str(f)) == f`` holds for every formula (the printer puts
parentheses exactly where Spot's precedence needs them).

Operators (``op``): ``ap`` (atomic proposition, ``name``), ``true``, ``false``,
``!``, ``&``, ``|``, ``->``, ``<->``, ``xor``, ``X``, ``F``, ``G``, ``U``, ``R``,
``W``, ``M``.

The rewrites :func:`nnf` and :func:`simplify` live in :mod:`taskupdate_ros.ltl.rewrite`;
they stay importable from this module.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

UNARY = ("!", "X", "F", "G")
BINARY = ("->", "<->", "xor", "U", "R", "W", "M")
NARY = ("&", "|")
TEMPORAL_BINARY = ("U", "R", "W", "M")

# printing levels: higher binds tighter (Spot's parser priorities)
_LEVEL = {"->": 1, "<->": 1, "|": 2, "xor": 3, "&": 4, "U": 5, "R": 5, "W": 5, "M": 5}
_UNARY_LEVEL = 6
_ATOM_LEVEL = 7

_IDENT = re.compile(r"[A-Za-z_.][A-Za-z0-9_.]*\Z")
_RESERVED = frozenset({"U", "R", "W", "M", "V", "xor", "first_match"})  # Spot's operator words (and F, G, X)


class Formula:
    """An LTL formula node.  Build with the module's constructors (:func:`ap`, :func:`And`, ...)."""

    __slots__ = ("op", "children", "name", "_hash", "_str")
    op: str
    children: tuple[Formula, ...]
    name: str | None  # the atom's name (``op == "ap"``), None for the other nodes
    _hash: int
    _str: str | None

    def __init__(self, op: str, children: tuple[Formula, ...] = (), name: str | None = None):
        object.__setattr__(self, "op", op)
        object.__setattr__(self, "children", tuple(children))
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "_hash", hash((op, self.children, name)))
        object.__setattr__(self, "_str", None)

    def __setattr__(self, key: str, value: object) -> None:  # immutable
        raise AttributeError("Formula objects are immutable")

    def __delattr__(self, key: str) -> None:
        raise AttributeError("Formula objects are immutable")

    def __reduce__(self) -> tuple[type[Formula], tuple[str, tuple[Formula, ...], str | None]]:
        return (Formula, (self.op, self.children, self.name))

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, Formula):
            return NotImplemented
        return (self._hash == other._hash and self.op == other.op and self.name == other.name
                and self.children == other.children)

    def __lt__(self, other: Formula) -> bool:  # a total order, used for canonical sorting
        return _key(self) < _key(other)

    # -- convenience operators ---------------------------------------------------
    def __and__(self, other: Formula) -> Formula:
        return And(self, other)

    def __or__(self, other: Formula) -> Formula:
        return Or(self, other)

    def __invert__(self) -> Formula:
        return Not(self)

    def __rshift__(self, other: Formula) -> Formula:
        return Implies(self, other)

    # -- queries -------------------------------------------------------------------
    @property
    def is_atom(self) -> bool:
        return self.op == "ap"

    @property
    def is_constant(self) -> bool:
        return self.op in ("true", "false")

    @property
    def atom_name(self) -> str:
        """The name of an atomic proposition (``ValueError`` for any other node)."""
        if self.name is None:
            raise ValueError(f"{self} is not an atomic proposition")
        return self.name

    def atoms(self) -> frozenset[str]:
        """Names of the atomic propositions occurring in the formula."""
        out: set[str] = set()
        stack = [self]
        while stack:
            f = stack.pop()
            if f.op == "ap":
                out.add(f.atom_name)
            stack.extend(f.children)
        return frozenset(out)

    def subformulas(self) -> list[Formula]:
        """All distinct subformulas, children before parents."""
        seen: dict[Formula, None] = {}

        def walk(f: Formula) -> None:
            if f in seen:
                return
            for c in f.children:
                walk(c)
            seen[f] = None

        walk(self)
        return list(seen)

    def size(self) -> int:
        return 1 + sum(c.size() for c in self.children)

    def depth(self) -> int:
        return 1 + max((c.depth() for c in self.children), default=0)

    # -- printing --------------------------------------------------------------------
    def __str__(self) -> str:
        s = self._str
        if s is None:
            s = _print(self)
            object.__setattr__(self, "_str", s)
        return s

    def __repr__(self) -> str:
        return f"Formula({str(self)!r})"


_Key = tuple[str, str, tuple["_Key", ...]]


def _key(f: Formula) -> _Key:
    return (f.op, f.name or "", tuple(_key(c) for c in f.children))


# -- printing ----------------------------------------------------------------------------

def quote_atom(name: str) -> str:
    """``name`` as the parser reads it back: bare when Spot's lexer reads it as one atom, else quoted.

    Bare: ``[A-Za-z_.][A-Za-z0-9_.]*`` not starting with ``F``, ``G`` or ``X`` unless a digit follows
    (``GFa`` would be ``G(F(a))``), and not an operator or constant word.  Quoted: ``"..."`` with
    ``\\`` and ``"`` escaped by a backslash.
    """
    if _IDENT.match(name) and name not in _RESERVED and name.lower() not in ("true", "false") \
            and (name[0] not in "FGX" or name[1:2].isdigit()):
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _level(f: Formula) -> int:
    if f.op in ("ap", "true", "false"):
        return _ATOM_LEVEL
    if f.op in UNARY:
        return _UNARY_LEVEL
    return _LEVEL[f.op]


def _print(f: Formula) -> str:
    op = f.op
    if op == "ap":
        return quote_atom(f.atom_name)
    if op == "true":
        return "1"
    if op == "false":
        return "0"
    if op in UNARY:
        (c,) = f.children
        inner = str(c)
        if _level(c) < _UNARY_LEVEL:
            return f"{op}({inner})"
        if op == "!" or c.op in UNARY or inner.startswith('"'):
            return op + inner
        return f"{op} {inner}"
    lvl = _LEVEL[op]

    def wrap(c: Formula, need: int) -> str:
        return f"({c})" if _level(c) < need else str(c)

    if op in NARY:
        return f" {op} ".join(wrap(c, lvl + 1) for c in f.children)
    a, b = f.children
    if op == "xor":  # left associative
        return f"{wrap(a, lvl)} xor {wrap(b, lvl + 1)}"
    return f"{wrap(a, lvl + 1)} {op} {wrap(b, lvl)}"  # right associative


# -- constructors (no simplification beyond flattening & and |) ----------------------------

TRUE = Formula("true")
FALSE = Formula("false")


def ap(name: str) -> Formula:
    if not isinstance(name, str) or not name:
        raise ValueError("an atomic proposition needs a non-empty name")
    return Formula("ap", (), name)


def const(value: bool) -> Formula:
    return TRUE if value else FALSE


def Not(f: Formula) -> Formula:
    return Formula("!", (f,))


def flatten(op: str, fs: Iterable[Formula]) -> tuple[Formula, ...]:
    out: list[Formula] = []
    for f in fs:
        if f.op == op:
            out.extend(f.children)
        else:
            out.append(f)
    return tuple(out)


def And(*fs: Formula) -> Formula:
    kids = flatten("&", fs)
    if not kids:
        return TRUE
    if len(kids) == 1:
        return kids[0]
    return Formula("&", kids)


def Or(*fs: Formula) -> Formula:
    kids = flatten("|", fs)
    if not kids:
        return FALSE
    if len(kids) == 1:
        return kids[0]
    return Formula("|", kids)


def Implies(a: Formula, b: Formula) -> Formula:
    return Formula("->", (a, b))


def Equiv(a: Formula, b: Formula) -> Formula:
    return Formula("<->", (a, b))


def Xor(a: Formula, b: Formula) -> Formula:
    return Formula("xor", (a, b))


def X(f: Formula) -> Formula:
    return Formula("X", (f,))


def F(f: Formula) -> Formula:
    return Formula("F", (f,))


def G(f: Formula) -> Formula:
    return Formula("G", (f,))


def U(a: Formula, b: Formula) -> Formula:
    return Formula("U", (a, b))


def R(a: Formula, b: Formula) -> Formula:
    return Formula("R", (a, b))


def W(a: Formula, b: Formula) -> Formula:
    return Formula("W", (a, b))


def M(a: Formula, b: Formula) -> Formula:
    return Formula("M", (a, b))


_MAKE: dict[str, Callable[..., Formula]] = {"!": Not, "X": X, "F": F, "G": G, "->": Implies, "<->": Equiv, "xor": Xor,
         "U": U, "R": R, "W": W, "M": M, "&": And, "|": Or}


def make(op: str, *children: Formula) -> Formula:
    """Build a node by operator name."""
    return _MAKE[op](*children)


if TYPE_CHECKING:
    pass
else:
    def __getattr__(name: str) -> Any:  # nnf and simplify moved to rewrite.py (which imports this module)
        if name in ("nnf", "simplify"):
            from . import rewrite

            return getattr(rewrite, name)
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
