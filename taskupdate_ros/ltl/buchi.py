"""Büchi automata with propositional edge guards: the object every later layer consumes.

A :class:`Buchi` is a state-based Büchi automaton (one initial state, one set of
accepting states) whose edges carry :class:`Guard` objects, propositional formulas
in disjunctive normal form over the automaton's own atoms.  A guard is evaluated
against the set of atoms that are true; atoms outside the automaton's alphabet
are ignored, which is exactly the projection ``sigma ∩ AP^phi`` of the paper.

Convention (docs/ARCHITECTURE.md, "which label is read first"): a run on a word
``w0 w1 w2 ...`` is ``z0 -w0-> z1 -w1-> z2 ...``; the automaton reads the first
letter on leaving its initial state, so the word accepted is the robot's whole
label sequence, first label included.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field

from taskupdate_ros.graph import strongly_connected_components

from .formula import quote_atom

Cube = tuple[frozenset[str], frozenset[str]]  # (atoms that must be true, atoms that must be false)


@dataclass(frozen=True)
class Guard:
    """A propositional formula in DNF: true iff some cube holds.

    ``Guard(frozenset())`` is false, ``Guard.true()`` has one empty cube.
    Cubes are kept free of contradictions and of cubes subsumed by others.
    """

    cubes: frozenset[Cube]

    # -- construction -------------------------------------------------------
    @staticmethod
    def true() -> Guard:
        return _TRUE

    @staticmethod
    def false() -> Guard:
        return _FALSE

    @staticmethod
    def literal(atom: str, positive: bool = True) -> Guard:
        cube = (frozenset([atom]), frozenset()) if positive else (frozenset(), frozenset([atom]))
        return Guard(frozenset([cube]))

    @staticmethod
    def cube(pos: Iterable[str] = (), neg: Iterable[str] = ()) -> Guard:
        p, n = frozenset(pos), frozenset(neg)
        if p & n:
            return _FALSE
        return Guard(frozenset([(p, n)]))

    @staticmethod
    def from_cubes(cubes: Iterable[Cube]) -> Guard:
        kept = [(frozenset(p), frozenset(n)) for p, n in cubes if not (set(p) & set(n))]
        # drop cubes subsumed by a weaker cube (fewer literals, all contained)
        result: set[Cube] = set()
        for c in sorted(set(kept), key=lambda c: len(c[0]) + len(c[1])):
            if not any(o[0] <= c[0] and o[1] <= c[1] for o in result):
                result.add(c)
        return Guard(frozenset(result))

    # -- algebra ------------------------------------------------------------
    def __and__(self, other: Guard) -> Guard:
        return Guard.from_cubes((p1 | p2, n1 | n2) for p1, n1 in self.cubes for p2, n2 in other.cubes)

    def __or__(self, other: Guard) -> Guard:
        """``Guard.from_cubes(self.cubes | other.cubes)``, computed from the two sides only: each side is
        already free of subsumed cubes, so a cube of the result is one not subsumed by a cube of the other
        side (|self| * |other| tests instead of a sort and a quadratic scan of the union: joining n edges
        one at a time costs n^2, not n^3)."""
        a, b = self.cubes, other.cubes
        if not a or a <= b:
            return other
        if not b or b <= a:
            return self
        keep_a = [c for c in a if not any(o[0] <= c[0] and o[1] <= c[1] and o != c for o in b)]
        keep_b = [c for c in b if not any(o[0] <= c[0] and o[1] <= c[1] for o in a)]
        return Guard(frozenset(keep_a + keep_b))

    @property
    def is_true(self) -> bool:
        return (frozenset(), frozenset()) in self.cubes

    @property
    def is_false(self) -> bool:
        return not self.cubes

    def atoms(self) -> frozenset[str]:
        out: set[str] = set()
        for p, n in self.cubes:
            out |= p | n
        return frozenset(out)

    # -- evaluation ---------------------------------------------------------
    def evaluate(self, true_atoms: AbstractSet[str]) -> bool:
        """True iff the guard holds when exactly ``true_atoms`` are true (others false)."""
        for p, n in self.cubes:
            if p <= true_atoms and not (n & true_atoms):
                return True
        return False

    __call__ = evaluate

    # -- printing -----------------------------------------------------------
    def _sorted_cubes(self) -> list[Cube]:
        return sorted(self.cubes, key=lambda c: (len(c[0]) + len(c[1]), sorted(c[0]), sorted(c[1])))

    def __str__(self) -> str:
        if self.is_false:
            return "0"
        if self.is_true:
            return "1"
        parts = []
        for p, n in self._sorted_cubes():
            lits = sorted([(a, "") for a in p] + [(a, "!") for a in n])
            parts.append(" & ".join(neg + quote_atom(a) for a, neg in lits))
        if len(parts) == 1:
            return parts[0]
        return " | ".join(f"({x})" if " & " in x else x for x in parts)

    def to_hoa(self, index: Mapping[str, int]) -> str:
        """HOA label expression, atoms numbered by ``index`` (``t``/``f`` for constants)."""
        if self.is_false:
            return "f"
        if self.is_true:
            return "t"
        parts = []
        for p, n in self._sorted_cubes():
            lits = sorted([(index[a], "") for a in p] + [(index[a], "!") for a in n])
            parts.append("&".join(f"{neg}{i}" for i, neg in lits))
        return " | ".join(parts)


_TRUE = Guard(frozenset([(frozenset(), frozenset())]))
_FALSE = Guard(frozenset())




@dataclass
class Buchi:
    """State-based Büchi automaton over the atoms ``atoms``.

    States are the integers ``0..num_states-1``; ``edges[z]`` lists ``(guard, z')``.
    ``formula`` is the text it was translated from (if any), kept for printing.
    """

    atoms: tuple[str, ...]
    num_states: int
    initial: int
    accepting: frozenset[int]
    edges: list[list[tuple[Guard, int]]]
    formula: str | None = None
    state_names: list[str] | None = None
    _succ_cache: dict[tuple[int, frozenset[str]], tuple[int, ...]] = field(
        default_factory=dict, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        if len(self.edges) != self.num_states:
            raise ValueError(f"edges has {len(self.edges)} rows for {self.num_states} states")
        if not 0 <= self.initial < max(self.num_states, 1):
            raise ValueError(f"initial state {self.initial} out of range")
        self.atoms = tuple(self.atoms)
        self.accepting = frozenset(self.accepting)

    # -- queries --------------------------------------------------------------
    def successors(self, z: int, true_atoms: AbstractSet[str]) -> tuple[int, ...]:
        """States reachable from ``z`` reading the letter ``true_atoms`` (projected onto ``atoms``)."""
        letter = frozenset(a for a in self.atoms if a in true_atoms)
        key = (z, letter)
        hit = self._succ_cache.get(key)
        if hit is None:
            hit = tuple(sorted({t for g, t in self.edges[z] if g.evaluate(letter)}))
            self._succ_cache[key] = hit
        return hit

    def is_accepting(self, z: int) -> bool:
        return z in self.accepting

    def num_edges(self) -> int:
        return sum(len(row) for row in self.edges)

    def is_deterministic(self) -> bool:
        """At most one successor per state and letter (the guards leaving each state are disjoint)."""
        for row in self.edges:
            for i in range(len(row)):
                for j in range(i + 1, len(row)):
                    if not (row[i][0] & row[j][0]).is_false:
                        return False
        return True

    def stats(self) -> dict[str, int]:
        return {"states": self.num_states, "edges": self.num_edges(), "accepting": len(self.accepting)}

    def reachable_states(self, start: int | None = None) -> set[int]:
        start = self.initial if start is None else start
        seen, stack = {start}, [start]
        while stack:
            z = stack.pop()
            for g, t in self.edges[z]:
                if t not in seen and not g.is_false:
                    seen.add(t)
                    stack.append(t)
        return seen

    def restrict(self, start: int) -> tuple[Buchi, dict[int, int]]:
        """The part reachable from ``start`` (the paper's find_reachable_buchi), renumbered.

        Returns the new automaton (initial state = image of ``start``) and the map old -> new.
        """
        keep = sorted(self.reachable_states(start), key=lambda z: (z != start, z))
        new = {old: i for i, old in enumerate(keep)}
        edges = [[(g, new[t]) for g, t in self.edges[old] if t in new and not g.is_false] for old in keep]
        names = [self.state_names[o] for o in keep] if self.state_names else None
        b = Buchi(self.atoms, len(keep), 0, frozenset(new[z] for z in keep if z in self.accepting), edges,
                  self.formula, names)
        return b, new

    def accepts_lasso(self, prefix: Sequence[AbstractSet[str]], cycle: Sequence[AbstractSet[str]]) -> bool:
        """Does the automaton accept the ultimately periodic word ``prefix · cycle^ω``?"""
        if not cycle:
            raise ValueError("the cycle of a lasso word must be non-empty")
        word = list(prefix) + list(cycle)
        n, loop = len(word), len(prefix)

        def nxt(i: int) -> int:
            return i + 1 if i + 1 < n else loop

        # nodes (z, i): automaton in z, about to read word[i]
        start = (self.initial, 0)
        seen = {start}
        stack = [start]
        succ: dict[tuple[int, int], list[tuple[int, int]]] = {}
        while stack:
            z, i = node = stack.pop()
            out = [(t, nxt(i)) for t in self.successors(z, word[i])]
            succ[node] = out
            for m in out:
                if m not in seen:
                    seen.add(m)
                    stack.append(m)
        # accepting iff some node (z in F) in the loop part lies on a cycle
        for scc in strongly_connected_components(seen, succ):
            if len(scc) == 1:
                (v,) = scc
                if v not in succ[v]:
                    continue
            if any(z in self.accepting for z, _ in scc):
                return True
        return False

    # -- export ---------------------------------------------------------------
    def to_hoa(self, name: str | None = None) -> str:
        """HOA v1 text (state-based Büchi acceptance, explicit labels)."""
        from .hoa import to_hoa

        return to_hoa(self, name=name)

    def to_dot(self) -> str:
        lines = ["digraph buchi {", "  rankdir=LR;", '  node [shape=circle];', '  init [shape=point];']
        for z in range(self.num_states):
            shape = "doublecircle" if z in self.accepting else "circle"
            label = self.state_names[z] if self.state_names else str(z)
            lines.append(f'  {z} [shape={shape}, label="{label}"];')
        lines.append(f"  init -> {self.initial};")
        for z, row in enumerate(self.edges):
            for g, t in row:
                lines.append(f'  {z} -> {t} [label="{str(g).replace(chr(34), chr(92) + chr(34))}"];')
        lines.append("}")
        return "\n".join(lines) + "\n"

    def __str__(self) -> str:
        head = f"Buchi({self.formula!r}, {self.num_states} states, {self.num_edges()} edges)"
        rows = [head, f"  initial: {self.initial}", f"  accepting: {sorted(self.accepting)}"]
        for z, row in enumerate(self.edges):
            for g, t in row:
                rows.append(f"  {z} --[{g}]--> {t}")
        return "\n".join(rows)
