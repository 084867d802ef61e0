"""HOA v1 (Hanoi Omega-Automata, adl.github.io/hoaf) export and import for :class:`Buchi`.

Export writes state-based Büchi acceptance (``Acceptance: 1 Inf(0)``, accepting states
carry ``{0}``) and explicit transition labels over the automaton's atoms, numbered in
the order of ``Buchi.atoms``.

Import reads what Spot and the specification's examples produce for Büchi automata:
explicit transition labels, state labels, implicit labels (ltl2dstar order), aliases,
several ``Start:`` lines (a fresh initial state with the union of their edges is added),
``Acceptance: 1 Inf(0)`` with state-based or transition-based marks (transition-based marks
are turned into state-based acceptance by splitting states on "entered through a marked
edge"), and ``Acceptance: 0 t`` / ``0 f``.  Alternation and other acceptance conditions are
rejected with :class:`HOAError`.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

from ..errors import TaskUpdateError
from .buchi import Buchi, Guard


class HOAError(TaskUpdateError):
    """Malformed or unsupported HOA input."""


# ----------------------------------------------------------------------------------------
# export
# ----------------------------------------------------------------------------------------

def _hoa_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_hoa(buchi: Buchi, name: str | None = None) -> str:
    """HOA v1 text of ``buchi`` (state-based Büchi acceptance, explicit labels)."""
    index = {a: i for i, a in enumerate(buchi.atoms)}
    title = name if name is not None else buchi.formula
    lines = ["HOA: v1"]
    if title is not None:
        lines.append(f"name: {_hoa_string(title)}")
    lines.append(f"States: {buchi.num_states}")
    lines.append(f"Start: {buchi.initial}")
    lines.append(f"AP: {len(buchi.atoms)}" + "".join(" " + _hoa_string(a) for a in buchi.atoms))
    lines.append("acc-name: Buchi")
    lines.append("Acceptance: 1 Inf(0)")
    lines.append("properties: trans-labels explicit-labels state-acc")
    lines.append("--BODY--")
    for z in range(buchi.num_states):
        lines.append(f"State: {z}" + (" {0}" if z in buchi.accepting else ""))
        for g, t in buchi.edges[z]:
            if not g.is_false:
                lines.append(f"[{g.to_hoa(index)}] {t}")
    lines.append("--END--")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------
# import
# ----------------------------------------------------------------------------------------

_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<comment>/\*.*?\*/)
  | (?P<string>"(?:[^"\\]|\\.)*")
  | (?P<sep>--BODY--|--END--|--ABORT--)
  | (?P<header>[A-Za-z_][A-Za-z0-9_-]*:)
  | (?P<int>[0-9]+)
  | (?P<alias>@[A-Za-z0-9_-]+)
  | (?P<ident>[A-Za-z_][A-Za-z0-9_-]*)
  | (?P<punct>[\[\]{}()&|!])
""", re.VERBOSE | re.DOTALL)


def _tokens(text: str) -> Iterator[tuple[str, str]]:
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            line = text.count("\n", 0, pos) + 1
            raise HOAError(f"HOA: unexpected character {text[pos]!r} on line {line}")
        pos = m.end()
        kind = m.lastgroup or ""  # every alternative of _TOKEN is a named group
        if kind in ("ws", "comment"):
            continue
        val = m.group()
        if kind == "string":
            val = re.sub(r"\\(.)", r"\1", val[1:-1])
        yield kind, val


class _Stream:
    def __init__(self, toks: list[tuple[str, str]]):
        self.toks, self.i = toks, 0

    def peek(self) -> tuple[str, str]:
        return self.toks[self.i] if self.i < len(self.toks) else ("eof", "")

    def take(self) -> tuple[str, str]:
        t = self.peek()
        self.i += 1
        return t

    def expect(self, kind: str, val: str | None = None) -> str:
        k, v = self.take()
        if k != kind or (val is not None and v != val):
            raise HOAError(f"HOA: expected {val or kind}, got {v or k!r}")
        return v


def _negate(g: Guard) -> Guard:
    out = Guard.true()
    for p, n in g.cubes:
        lits = [Guard.literal(a, False) for a in p] + [Guard.literal(a, True) for a in n]
        clause = Guard.false()
        for lit in lits:
            clause = clause | lit
        out = out & clause
    return out


class _Reader:
    def __init__(self, text: str):
        self.s = _Stream(list(_tokens(text)))
        self.aps: list[str] = []
        self.aliases: dict[str, Guard] = {}

    # label-expr ::= BOOLEAN | INT | ANAME | "!" label-expr | "(" label-expr ")" | label-expr & label-expr | ...|...
    def label_expr(self) -> Guard:
        g = self.label_and()
        while self.s.peek() == ("punct", "|"):
            self.s.take()
            g = g | self.label_and()
        return g

    def label_and(self) -> Guard:
        g = self.label_not()
        while self.s.peek() == ("punct", "&"):
            self.s.take()
            g = g & self.label_not()
        return g

    def label_not(self) -> Guard:
        k, v = self.s.take()
        if (k, v) == ("punct", "!"):
            return _negate(self.label_not())
        if (k, v) == ("punct", "("):
            g = self.label_expr()
            self.s.expect("punct", ")")
            return g
        if k == "ident" and v in ("t", "f"):
            return Guard.true() if v == "t" else Guard.false()
        if k == "int":
            i = int(v)
            if i >= len(self.aps):
                raise HOAError(f"HOA: atomic proposition {i} out of range (AP: {len(self.aps)})")
            return Guard.literal(self.aps[i])
        if k == "alias":
            if v not in self.aliases:
                raise HOAError(f"HOA: undefined alias {v}")
            return self.aliases[v]
        raise HOAError(f"HOA: bad label expression near {v or k!r}")

    def acc_sig(self) -> set[int] | None:
        if self.s.peek() != ("punct", "{"):
            return None
        self.s.take()
        out = set()
        while self.s.peek()[0] == "int":
            out.add(int(self.s.take()[1]))
        self.s.expect("punct", "}")
        return out

    def read(self) -> Buchi:
        s = self.s
        s.expect("header", "HOA:")
        version = s.take()[1]
        if not version.startswith("v1"):
            raise HOAError(f"HOA: unsupported version {version!r}")
        num_states: int | None = None
        starts: list[int] = []
        acc_sets: int | None = None
        acc_cond: list[str] = []
        name = None
        while s.peek() != ("sep", "--BODY--"):
            k, h = s.take()
            if k == "eof":
                raise HOAError("HOA: missing --BODY--")
            if k != "header":
                raise HOAError(f"HOA: expected a header, got {h!r}")
            args: list[tuple[str, str]] = []
            while s.peek()[0] not in ("header", "sep", "eof"):
                args.append(s.take())
            if h == "States:":
                num_states = int(args[0][1])
            elif h == "Start:":
                if len(args) != 1 or args[0][0] != "int":
                    raise HOAError("HOA: alternating automata (Start: with '&') are not supported")
                starts.append(int(args[0][1]))
            elif h == "AP:":
                n = int(args[0][1])
                self.aps = [v for kk, v in args[1:] if kk == "string"]
                if len(self.aps) != n or len(set(self.aps)) != n:
                    raise HOAError(f"HOA: AP: announces {n} distinct propositions, got {self.aps}")
            elif h == "Alias:":
                alias = args[0][1]
                sub = _Reader.__new__(_Reader)
                sub.s, sub.aps, sub.aliases = _Stream(args[1:]), self.aps, self.aliases
                self.aliases[alias] = sub.label_expr()
            elif h == "Acceptance:":
                acc_sets = int(args[0][1])
                acc_cond = [v for _, v in args[1:]]
            elif h == "name:":
                name = args[0][1] if args else None
            elif h[0].isupper() and h not in ("HOA:",):
                raise HOAError(f"HOA: unsupported header {h}")
            # other lower-case headers (acc-name, tool, properties, ...) are informative
        s.take()
        cond = "".join(acc_cond)
        if acc_sets is None:
            raise HOAError("HOA: missing Acceptance:")
        if cond in ("Inf(0)", "(Inf(0))") and acc_sets >= 1:
            mode = "buchi"
        elif cond == "t":
            mode = "all"
        elif cond == "f":
            mode = "none"
        else:
            raise HOAError(f"HOA: only Büchi acceptance (Inf(0)), t or f is supported, got {cond!r}")
        # body
        state_acc: dict[int, bool] = {}
        edges: dict[int, list[tuple[Guard, int, bool]]] = {}
        highest = max(starts, default=0)
        num_aps = len(self.aps)
        while s.peek() != ("sep", "--END--"):
            if s.peek()[0] == "eof" or s.peek() == ("sep", "--ABORT--"):
                raise HOAError("HOA: missing --END--")
            s.expect("header", "State:")
            state_label = None
            if s.peek() == ("punct", "["):
                s.take()
                state_label = self.label_expr()
                s.expect("punct", "]")
            z = int(s.expect("int"))
            highest = max(highest, z)
            if s.peek()[0] == "string":
                s.take()
            sig = self.acc_sig()
            state_acc[z] = bool(sig and 0 in sig)
            row = edges.setdefault(z, [])
            implicit = 0
            while s.peek()[0] in ("int", "punct") and s.peek() != ("punct", "{"):
                label = state_label
                if s.peek() == ("punct", "["):
                    if state_label is not None:
                        raise HOAError(f"HOA: state {z} has a label and so must its edges not")
                    s.take()
                    label = self.label_expr()
                    s.expect("punct", "]")
                elif label is None:  # implicit label: the implicit-th letter
                    if implicit >= 1 << num_aps:
                        raise HOAError(f"HOA: too many implicitly labelled edges in state {z}")
                    label = Guard.cube([self.aps[j] for j in range(num_aps) if implicit >> j & 1],
                                       [self.aps[j] for j in range(num_aps) if not implicit >> j & 1])
                    implicit += 1
                t = int(s.expect("int"))
                if s.peek() == ("punct", "&"):
                    raise HOAError("HOA: alternating automata (conjunctive destinations) are not supported")
                highest = max(highest, t)
                esig = self.acc_sig()
                row.append((label, t, bool(esig and 0 in esig)))
        s.take()
        n = num_states if num_states is not None else highest + 1
        if highest >= n:
            raise HOAError(f"HOA: state {highest} out of range (States: {n})")
        if not starts:
            raise HOAError("HOA: no Start: state")
        trans_based = any(m for row in edges.values() for _, _, m in row)
        rows: list[list[tuple[Guard, int, bool]]] = [edges.get(z, []) for z in range(n)]
        if mode == "all":
            acc = set(range(n))
            trans_based = False
        elif mode == "none":
            acc = set()
            trans_based = False
        else:
            acc = {z for z, a in state_acc.items() if a}
        if len(starts) > 1:  # fresh initial state with the union of the starts' edges (marks keep their meaning)
            rows.append([e for z in dict.fromkeys(starts) for e in rows[z]])
            init = n
            n += 1
        else:
            init = starts[0]
        if trans_based:
            return self._split(rows, init, acc, name)
        out = [[(g, t) for g, t, _ in row if not g.is_false] for row in rows]
        return Buchi(tuple(self.aps), n, init, frozenset(acc), out, name)

    def _split(self, rows: list[list[tuple[Guard, int, bool]]], init: int, state_acc: set[int],
               name: str | None) -> Buchi:
        """Transition-based Inf(0) to state-based: states (q, entered through a marked edge)."""
        ids = {(init, False): 0}
        order = [(init, False)]
        out: list[list[tuple[Guard, int]]] = []
        i = 0
        while i < len(order):
            q, _ = order[i]
            row = []
            for g, t, m in rows[q]:
                if g.is_false:
                    continue
                key = (t, m or q in state_acc)  # state marks belong to the outgoing edges
                if key not in ids:
                    ids[key] = len(order)
                    order.append(key)
                row.append((g, ids[key]))
            out.append(row)
            i += 1
        acc = frozenset(i for i, (_, m) in enumerate(order) if m)
        return Buchi(tuple(self.aps), len(order), 0, acc, out, name)


def from_hoa(text: str) -> Buchi:
    """Read one HOA automaton (see the module docstring for what is supported)."""
    return _Reader(text).read()


def split_hoa(text: str) -> list[str]:
    """Split a stream of HOA automata (as ``ltl2tgba -F`` prints them) into single texts."""
    parts = re.split(r"(?<=--END--)", text)
    return [p.strip() + "\n" for p in parts if p.strip()]
