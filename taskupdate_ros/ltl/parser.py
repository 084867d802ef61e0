"""Parser for Spot's textual LTL syntax (also Spin's and Spot's UTF-8 operators).

Grammar and priorities follow Spot's ``parsetl.yy`` (lowest to highest)::

    ->  <->          right associative      (aliases =>  -->  →  ⟶  ⇒  ⟹ ;  <=>  <-->  ↔  ⇔)
    |                left (n-ary)           (aliases ||  \\/  +  ∨  ∪)
    xor              left                   (aliases ^  ⊕)
    &                left (n-ary)           (aliases &&  /\\  ∧  ∩)
    U  R  W  M       right associative      (alias V for R)
    !  X  F  G       prefix                 (aliases ~ ¬ ; () ○ ◯ Ⓧ ; <> ◇ ⋄ ♢ ; [] □ ⬜ ◻)
    =0  =1           postfix on an atom     (and a combining overline or macron: a̅ is !a)

Tokens are read as Spot's lexer (``scantl.ll``) reads them, longest match first, a constant or an
operator winning a tie against an atomic proposition:

* An atomic proposition is ``[A-Za-z_.][A-Za-z0-9_.]*`` that does not start with ``F``, ``G`` or
  ``X`` unless that letter is followed by a digit (``F1`` is an atom).  So a run of prefix operators
  may be written together with its operand: ``GFa`` is ``G(F(a))``, ``XXp`` is ``X(X(p))``, ``Foo``
  is ``F(oo)``, ``GX`` is two operators.  ``room1``, ``scan``, ``pick_up`` are atoms; ``aUb`` is one.
* Right after an atomic proposition or ``)``, an identifier starting with ``M``, ``R``, ``U``, ``V``
  or ``W`` is that binary operator followed by the rest (``a Ub`` is ``a U b``), and one whose second
  letter is ``F``, ``G`` or ``X`` is cut after its first letter (only an error can follow there).
* A double-quoted name is always one atomic proposition (``"pick up"``, ``"F"``, ``"GFa"``); ``\\"``
  and ``\\\\`` inside the quotes stand for ``"`` and ``\\``.
* ``true``/``false`` (any case), ``1``/``0`` are the constants; other numbers are errors.

Errors raise :class:`~taskupdate_ros.errors.LTLSyntaxError` with a 1-based column.
"""

from __future__ import annotations

import re

from ..errors import LTLSyntaxError
from .formula import (
    FALSE,
    TRUE,
    And,
    Equiv,
    Formula,
    Implies,
    Not,
    Or,
    Xor,
    ap,
    make,
)

_SYMBOLS = sorted([
    ("<-->", "<->"), ("-->", "->"), ("<=>", "<->"), ("<->", "<->"), ("=>", "->"), ("->", "->"),
    ("&&", "&"), ("||", "|"), ("/\\", "&"), ("\\/", "|"), ("[]", "G"), ("<>", "F"), ("()", "X"),
    ("&", "&"), ("|", "|"), ("+", "|"), ("^", "xor"), ("!", "!"), ("~", "!"), ("(", "("), (")", ")"),
    ("=0", "=0"), ("=1", "=1"),
    # Spot's UTF-8 operators
    ("\u2192", "->"), ("\u27f6", "->"), ("\u21d2", "->"), ("\u27f9", "->"),   # → ⟶ ⇒ ⟹
    ("\u2194", "<->"), ("\u21d4", "<->"),                                 # ↔ ⇔
    ("\u2228", "|"), ("\u222a", "|"), ("\u2227", "&"), ("\u2229", "&"),     # ∨ ∪ ∧ ∩
    ("\u2295", "xor"), ("\u00ac", "!"),                                    # ⊕ ¬
    ("\u25a1", "G"), ("\u2b1c", "G"), ("\u25fb", "G"),                       # □ ⬜ ◻
    ("\u25c7", "F"), ("\u22c4", "F"), ("\u2662", "F"),                       # ◇ ⋄ ♢
    ("\u25cb", "X"), ("\u25ef", "X"), ("\u24cd", "X"),                       # ○ ◯ Ⓧ
    ("\u0305", "\u0305"), ("\u0304", "\u0304"),                                 # combining overline, macron
], key=lambda s: -len(s[0]))  # longest first
_LETTER_OPS = {"U": "U", "R": "R", "V": "R", "W": "W", "M": "M", "X": "X", "F": "F", "G": "G"}
_WORD = re.compile(r"[A-Za-z0-9_.]*")
_CONST = re.compile(r"(true|false)", re.IGNORECASE)
_IDENT_START = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_.")
_NOT_AFTER_ATOM = frozenset("FGMRUVWX")  # cannot start an atom right after an atom or ')'
_FGX = frozenset("FGX")
_BINARY = {"->": (1, "right"), "<->": (1, "right"), "|": (2, "left"), "xor": (3, "left"), "&": (4, "left"),
           "U": (5, "right"), "R": (5, "right"), "W": (5, "right"), "M": (5, "right")}
_PREFIX = ("!", "X", "F", "G")
_POSTFIX = ("=0", "=1", "\u0305", "\u0304")  # after an atom: =1 keeps it, the others negate it

MAX_DEPTH = 200  # nesting levels (parentheses, prefix operators, right-associative chains)

Token = tuple[str, str, int]  # (kind, value, column); kind in {"op", "post", "atom", "const", "end"}


def _atom_length(word: str, after_atom: bool) -> int:
    """Length of the atomic proposition Spot's lexer reads at the start of ``word`` (0: none)."""
    if not word or word[0] not in _IDENT_START:
        return 0
    if not after_atom:
        if word[0] not in _FGX:
            return len(word)
        return len(word) if len(word) > 1 and word[1].isdigit() else 0
    if word[0] in _NOT_AFTER_ATOM:
        return 0
    if len(word) > 1 and word[1] not in _FGX:
        return len(word)
    return 1


def _read_quoted(text: str, i: int) -> tuple[str, int]:
    """The name of the quoted atom starting at ``text[i] == '"'`` and the index after it."""
    out: list[str] = []
    j = i + 1
    while j < len(text):
        c = text[j]
        if c == '"':
            name = "".join(out)
            if not name:
                raise LTLSyntaxError("empty quoted atomic proposition", text, i + 1)
            return name, j + 1
        if c == "\\" and j + 1 < len(text):
            out.append(text[j + 1])
            j += 2
            continue
        out.append(c)
        j += 1
    raise LTLSyntaxError("unterminated quoted atomic proposition", text, i + 1)


def tokenize(text: str) -> list[Token]:
    """Spot's tokens of ``text``; an operator split out of an identifier keeps its own column."""
    toks: list[Token] = []
    i, n = 0, len(text)
    after_atom = False  # Spot's ``not_prop`` start condition: just read an atom or ')'
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
            continue
        col = i + 1
        if c == '"':
            name, i = _read_quoted(text, i)
            toks.append(("atom", name, col))
            after_atom = True
            continue
        if c.isdigit():
            m = re.compile(r"[0-9]+").match(text, i)
            assert m
            word = m.group()
            if word not in ("0", "1"):
                raise LTLSyntaxError(f"unexpected number {word!r} (only 0 and 1 are constants)", text, col)
            toks.append(("const", word, col))
            i = m.end()
            after_atom = False
            continue
        if c in _IDENT_START:
            word = _WORD.match(text, i).group()  # type: ignore[union-attr]
            alen = _atom_length(word, after_atom)
            m = _CONST.match(word)
            clen = m.end() if m else 0
            olen = 3 if word.startswith("xor") else 1 if word[0] in _LETTER_OPS else 0
            if clen and clen >= alen:
                toks.append(("const", "1" if word[:clen].lower() == "true" else "0", col))
                i += clen
                after_atom = False
            elif olen and olen >= alen:
                toks.append(("op", "xor" if olen == 3 else _LETTER_OPS[word[0]], col))
                i += olen
                after_atom = False
            elif alen:
                toks.append(("atom", word[:alen], col))
                i += alen
                after_atom = True
            else:
                raise LTLSyntaxError(f"unexpected character {c!r}", text, col)
            continue
        for sym, op in _SYMBOLS:
            if text.startswith(sym, i):
                toks.append(("post" if op in _POSTFIX else "op", op, col))
                i += len(sym)
                if op == ")":
                    after_atom = True
                elif op not in _POSTFIX:
                    after_atom = False
                break
        else:
            raise LTLSyntaxError(f"unexpected character {c!r}", text, col)
    toks.append(("end", "", n + 1))
    return toks


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.toks = tokenize(text)
        self.pos = 0
        self.depth = 0

    def peek(self) -> Token:
        return self.toks[self.pos]

    def take(self) -> Token:
        t = self.toks[self.pos]
        self.pos += 1
        return t

    def fail(self, msg: str, tok: Token) -> LTLSyntaxError:
        return LTLSyntaxError(msg, self.text, tok[2])

    def parse(self) -> Formula:
        if self.peek()[0] == "end":
            raise self.fail("empty input, expected a formula", self.peek())
        f = self.expr(1)
        t = self.peek()
        if t[0] != "end":
            what = "')'" if t[1] == ")" else repr(t[1])
            raise self.fail(f"unexpected {what} after a complete formula", t)
        return f

    def enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.fail(f"formula nested too deeply (more than {MAX_DEPTH} levels)", self.peek())

    def expr(self, min_level: int) -> Formula:
        self.enter()
        try:
            return self._expr(min_level)
        finally:
            self.depth -= 1

    def _expr(self, min_level: int) -> Formula:
        left = self.unary()
        while True:
            kind, val, _col = self.peek()
            if kind != "op" or val not in _BINARY:
                return left
            level, assoc = _BINARY[val]
            if level < min_level:
                return left
            self.take()
            right = self.expr(level if assoc == "right" else level + 1)
            left = _combine(val, left, right)

    def unary(self) -> Formula:
        kind, val, _col = self.peek()
        if kind == "op" and val in _PREFIX:
            self.take()
            self.enter()
            try:
                child = self.unary()
            finally:
                self.depth -= 1
            return Not(child) if val == "!" else make(val, child)
        return self.primary()

    def primary(self) -> Formula:
        tok = self.take()
        kind, val, _col = tok
        if kind == "atom":
            post = self.peek()
            if post[0] == "post":
                self.take()
                return ap(val) if post[1] == "=1" else Not(ap(val))
            return ap(val)
        if kind == "const":
            return TRUE if val == "1" else FALSE
        if kind == "op" and val == "(":
            f = self.expr(1)
            close = self.peek()
            if close[0] != "op" or close[1] != ")":
                got = "end of input" if close[0] == "end" else repr(close[1])
                raise self.fail(f"expected ')' (to close the '(' at column {tok[2]}), got {got}", close)
            self.take()
            return f
        got = "end of input" if kind == "end" else repr(val)
        raise self.fail(f"expected a formula, got {got}{self._operator_word_hint()}", tok)

    def _operator_word_hint(self) -> str:
        """A hint when the missing operand follows a word of F/G/X letters (``F``, ``GX``): Spot's operators."""
        if self.pos < 2:
            return ""
        prev = self.toks[self.pos - 2]
        start = end = prev[2] - 1
        if prev[0] != "op" or self.text[end:end + 1] not in _FGX:
            return ""
        while start > 0 and self.text[start - 1] in _FGX:
            start -= 1
        word = self.text[start:end + 1]
        return (f" ({word!r} is read as the operator{'s' if len(word) > 1 else ''} {' '.join(word)}; "
                f'an atomic proposition of that name must be quoted: "{word}")')


def _combine(op: str, a: Formula, b: Formula) -> Formula:
    if op == "&":
        return And(a, b)
    if op == "|":
        return Or(a, b)
    if op == "->":
        return Implies(a, b)
    if op == "<->":
        return Equiv(a, b)
    if op == "xor":
        return Xor(a, b)
    return make(op, a, b)


def parse(text: str) -> Formula:
    """Parse ``text`` (Spot syntax) into a :class:`Formula`; raises :class:`LTLSyntaxError`."""
    if isinstance(text, Formula):
        return text
    if not isinstance(text, str):
        raise LTLSyntaxError(f"expected a formula string, got {type(text).__name__}")
    return _Parser(text).parse()
