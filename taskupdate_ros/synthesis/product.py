"""Product of a robot model with several Büchi automata: its states and moves.

Conventions (docs/ARCHITECTURE.md, decisions 1-5):

* A product state is ``(s, zs)``: robot state ``s`` and one state per automaton, *after*
  the automata have read ``L(s)`` (projected onto each automaton's own atoms; atoms the
  robot lacks are simply never in ``L(s)``, i.e. always false for it).
* ``(s, zs) -> (s', zs')`` iff ``(s, s')`` is a robot move and ``zs'[i] ∈ δ_i(zs[i], L(s'))``;
  its cost is the robot move's cost.
* A *lasso* is a prefix path ``π`` from an initial product state to ``q*`` and a cycle of
  at least one step from ``q*`` back to ``q*``.  It is valid iff every automaton visits one
  of its accepting states along ``π`` (start and ``q*`` included) and the cycle visits an
  accepting state of every automaton.  ``cost = cost(π) + w · cost(cycle)``.

This module holds the product itself: :class:`AutomatonView` (an automaton as read by one robot
model), :func:`view` (cached per model) and :class:`Product` (initial states; successors, plain or
with an acceptance mask).  The searches through it are elsewhere, all on :mod:`.search`:
minimum-cost lassos in :mod:`.lasso` (reference solver), cycles in :mod:`.cycles`, the joint search
for all subsets in :mod:`.joint`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence

from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel

DEAD = -1

State = tuple[int, tuple[int, ...]]  # (robot state, automaton states)
Masked = tuple[State, int]  # (product state, mask of automata whose accepting set was visited)


class AutomatonView:
    """A Büchi automaton as seen from one robot model.

    ``letter_of[s]`` is the index of the projected label ``L(s) ∩ atoms`` of robot state
    ``s``; successors are memoized per ``(z, letter)`` in a dense table.
    """

    __slots__ = ("buchi", "letters", "letter_of", "accepting", "_table")

    def __init__(self, buchi: Buchi, model: RobotModel):
        self.buchi = buchi
        atoms = frozenset(buchi.atoms)
        ids: dict[frozenset[str], int] = {}
        self.letters: list[frozenset[str]] = []
        self.letter_of: list[int] = []
        for lab in model.labels:
            letter = lab & atoms
            i = ids.get(letter)
            if i is None:
                i = ids[letter] = len(self.letters)
                self.letters.append(letter)
            self.letter_of.append(i)
        self.accepting = [z in buchi.accepting for z in range(buchi.num_states)]
        self._table: list[list[tuple[int, ...] | None]] = [[None] * len(self.letters)
                                                           for _ in range(buchi.num_states)]

    def step_letter(self, z: int, letter: int) -> tuple[int, ...]:
        row = self._table[z]
        hit = row[letter]
        if hit is None:
            hit = row[letter] = self.buchi.successors(z, self.letters[letter])
        return hit

    def step(self, z: int, s: int) -> tuple[int, ...]:
        """Successors of ``z`` reading the label of robot state ``s``."""
        return self.step_letter(z, self.letter_of[s])

    def first(self, s: int) -> tuple[int, ...]:
        """States after reading ``L(s)`` from the initial state (a new task starting at ``s``)."""
        return self.step(self.buchi.initial, s)


def view(model: RobotModel, buchi: Buchi) -> AutomatonView:
    """The (cached) view of ``buchi`` from ``model``."""
    cache = model._cache.setdefault("views", {})
    hit = cache.get(id(buchi))
    if hit is None or hit[0] is not buchi:
        hit = (buchi, AutomatonView(buchi, model))  # keep a reference: ids stay unique
        cache[id(buchi)] = hit
    return hit[1]


class Product:
    """The on-the-fly product ``A_i x B_1 x ... x B_r`` (state = ``(s, zs)``)."""

    def __init__(self, model: RobotModel, views: Sequence[AutomatonView]):
        self.model = model
        self.views = list(views)
        self.r = len(self.views)
        self.full = (1 << self.r) - 1
        self._acc: dict[tuple[int, ...], int] = {}
        # robot moves with the letter signature of their target (one letter per automaton), and the
        # automaton moves per (automaton states, signature), memoized: robot states with the same letters
        # share them
        sig_ids: dict[tuple[int, ...], int] = {}
        sig_of = [sig_ids.setdefault(tuple(v.letter_of[t] for v in self.views), len(sig_ids))
                  for t in range(model.num_states)]
        self._sig_letters = list(sig_ids)
        self._moves = [[(s2, c, sig_of[s2]) for s2, c in row] for row in model.succ]
        self._groups: list[list[tuple[int, list[int]]]] = []  # per s: (signature, targets with it)
        for row in model.succ:
            g: dict[int, list[int]] = {}
            for s2, _ in row:
                g.setdefault(sig_of[s2], []).append(s2)
            self._groups.append(list(g.items()))
        self._next: dict[tuple[tuple[int, ...], int], list[tuple[int, ...]]] = {}

    def _automata_moves(self, zs: tuple[int, ...], sig: int) -> list[tuple[int, ...]]:
        """Every ``zs'`` with ``zs'[i] ∈ δ_i(zs[i], letter_i)`` for the letters of ``sig`` (in product order)."""
        hit = self._next.get((zs, sig))
        if hit is None:
            letters = self._sig_letters[sig]
            choices: list[tuple[int, ...]] = []
            for v, z, li in zip(self.views, zs, letters, strict=True):
                nxt = v.step_letter(z, li)
                if not nxt:
                    choices = []
                    break
                choices.append(nxt)
            if not choices and self.r:
                hit = []
            elif all(len(ch) == 1 for ch in choices):
                hit = [tuple(ch[0] for ch in choices)]
            else:
                hit = list(itertools.product(*choices))
            self._next[(zs, sig)] = hit
        return hit

    def acc_mask(self, zs: tuple[int, ...]) -> int:
        """Bit ``i`` set iff automaton ``i`` is in an accepting state (memoized per ``zs``)."""
        m = self._acc.get(zs)
        if m is None:
            m = 0
            for i, (v, z) in enumerate(zip(self.views, zs, strict=False)):
                if z != DEAD and v.accepting[z]:
                    m |= 1 << i
            self._acc[zs] = m
        return m

    def initial_states(self, s: int, continuing: Sequence[int | Sequence[int] | None]) -> list[State]:
        """Initial product states at robot state ``s``.

        ``continuing[i]`` is the state automaton ``i`` is already in (it has read ``L(s)``), or the
        set of states it may be in (every state consistent with the history it has read), or
        ``None`` for an automaton that starts now and reads ``L(s)`` first.
        """
        choices: list[Sequence[int]] = []
        for v, z in zip(self.views, continuing, strict=False):
            if z is None:
                choices.append(v.first(s))
            else:
                choices.append((z,) if isinstance(z, int) else tuple(z))
        return [(s, zs) for zs in itertools.product(*choices)]

    def successors(self, q: State) -> Iterator[tuple[State, float]]:
        """``(q', cost)`` for every product move from ``q`` (one per automaton-state combination)."""
        s, zs = q
        moves = self._automata_moves
        for s2, c, sig in self._moves[s]:
            for zs2 in moves(zs, sig):
                yield (s2, zs2), c

    def targets(self, q: State) -> list[State]:
        """The distinct states one move from ``q`` (:meth:`successors` without costs, grouped by letters)."""
        s, zs = q
        moves = self._automata_moves
        out: list[State] = []
        for sig, s2s in self._groups[s]:
            for zs2 in moves(zs, sig):
                out.extend([(s2, zs2) for s2 in s2s])
        return out

    def masked_successors(self, node: Masked) -> Iterator[tuple[Masked, float]]:
        """Moves over ``(q, mask)``: the mask gains the automata that accept in the target state."""
        q, m = node
        acc = self.acc_mask
        for q2, c in self.successors(q):
            yield (q2, m | acc(q2[1])), c
