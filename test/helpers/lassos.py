"""Every lasso word ``u · v^ω`` over ``atoms`` up to a length: the exhaustive oracle of the LTL tests."""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence


def all_lassos(atoms: Sequence[str], max_prefix: int = 2,
               max_cycle: int = 2) -> Iterator[tuple[list[frozenset[str]], list[frozenset[str]]]]:
    """(prefix, cycle) for every prefix of 0..max_prefix letters and cycle of 1..max_cycle letters, each letter
    a set of true atoms (all 2^|atoms| of them)."""
    letters = [frozenset(c) for r in range(len(atoms) + 1) for c in itertools.combinations(atoms, r)]
    for lp in range(max_prefix + 1):
        for lc in range(1, max_cycle + 1):
            for u in itertools.product(letters, repeat=lp):
                for v in itertools.product(letters, repeat=lc):
                    yield list(u), list(v)
