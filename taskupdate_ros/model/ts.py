"""Weighted transition systems: capabilities and the motion model (paper Sec. III-B).

A capability is ``(AP, S, s0, R, L, W)``: named states, one initial state, a transition
relation with non-negative costs and a label (set of atomic propositions) per state.
Every state may stay put: capabilities at cost 0, the motion model at the workspace's
``stay_cost``, so ``R`` is always total as the paper requires.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from taskupdate_ros.errors import InputError


@dataclass(frozen=True)
class WTS:
    """A weighted transition system with named states.

    ``succ[i]`` lists ``(j, cost)`` for state index ``i`` (at most one entry per target:
    the cheapest).  ``labels[i]`` is the frozenset of propositions true in state ``i``.
    """

    name: str
    states: tuple[str, ...]
    initial: int
    labels: tuple[frozenset[str], ...]
    succ: tuple[tuple[tuple[int, float], ...], ...]
    index: Mapping[str, int] = field(compare=False, repr=False, default_factory=dict)

    @property
    def atoms(self) -> frozenset[str]:
        out: set[str] = set()
        for lab in self.labels:
            out |= lab
        return frozenset(out)

    def state_index(self, name: str) -> int:
        return self.index[name]

    def num_transitions(self) -> int:
        return sum(len(r) for r in self.succ)

    @staticmethod
    def build(
        name: str,
        states: Mapping[str, Iterable[str]],
        initial: str,
        transitions: Iterable[tuple[str, str, float]],
        stay_cost: float = 0.0,
    ) -> WTS:
        """Build from ``state -> propositions`` and ``(from, to, cost)`` triples; adds stays at ``stay_cost``."""
        names = tuple(states)
        index = {s: i for i, s in enumerate(names)}
        if initial not in index:
            raise InputError(f"initial state {initial!r} is not a state of {name!r}")
        best: list[dict[int, float]] = [dict() for _ in names]
        for i in range(len(names)):
            best[i][i] = float(stay_cost)
        for a, b, c in transitions:
            i, j = index[a], index[b]
            c = float(c)
            if c < 0:
                raise InputError(f"negative cost {c} on {a}->{b} in {name!r}")
            if j not in best[i] or c < best[i][j]:
                best[i][j] = c
        succ = tuple(tuple(sorted(row.items())) for row in best)
        labels = tuple(frozenset(states[s]) for s in names)
        return WTS(name, names, index[initial], labels, succ, index)


def motion_model(
    regions: Sequence[str],
    moves: Iterable[tuple[str, str, float, bool]],
    stay_cost: float = 0.0,
    initial: str | None = None,
) -> WTS:
    """The motion capability: one state per region labelled with the region's name.

    ``moves`` are ``(a, b, cost, directed)``; an undirected move adds both directions.
    """
    trans: list[tuple[str, str, float]] = []
    for a, b, c, directed in moves:
        trans.append((a, b, c))
        if not directed:
            trans.append((b, a, c))
    states = {r: [r] for r in regions}
    return WTS.build("motion", states, initial if initial is not None else regions[0], trans, stay_cost)
