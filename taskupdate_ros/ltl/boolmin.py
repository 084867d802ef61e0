"""Boolean minimization of edge guards: a guard as the set of letters it reads, and back to a small DNF.

A letter over ``atoms`` is an int (bit ``i``: ``atoms[i]`` is true); a set of letters is an int mask
(bit ``l``: letter ``l`` is in the set), so that unions, intersections and differences of guards are
``|``, ``&`` and ``& ~``.  Both directions enumerate the ``2^len(atoms)`` letters: for small alphabets only.
"""

from __future__ import annotations

from functools import lru_cache

from .buchi import Cube, Guard


def letters_mask(g: Guard, atoms: tuple[str, ...]) -> int:
    """The set of letters (over ``atoms``) on which ``g`` holds."""
    idx = {a: i for i, a in enumerate(atoms)}
    k = len(atoms)
    mask = 0
    for p, n in g.cubes:
        pm = sum(1 << idx[a] for a in p)
        nm = sum(1 << idx[a] for a in n)
        fixed = pm | nm
        free = [i for i in range(k) if not fixed >> i & 1]
        for bits in range(1 << len(free)):
            letter = pm
            for j, i in enumerate(free):
                if bits >> j & 1:
                    letter |= 1 << i
            mask |= 1 << letter
    return mask


@lru_cache(maxsize=65536)
def mask_to_guard(mask: int, atoms: tuple[str, ...]) -> Guard:
    """Minimal-ish DNF of the letters in ``mask`` (prime implicants + greedy cover; memoized: guards are
    immutable)."""
    k = len(atoms)
    full = (1 << (1 << k)) - 1
    if mask == 0:
        return Guard.false()
    if mask == full:
        return Guard.true()
    minterms = [m for m in range(1 << k) if mask >> m & 1]
    # implicants as (value, care) over k bits; merge pairwise (Quine-McCluskey)
    current = {(m, (1 << k) - 1) for m in minterms}
    primes: set[tuple[int, int]] = set()
    while current:
        nxt: set[tuple[int, int]] = set()
        used: set[tuple[int, int]] = set()
        by_care: dict[int, set[int]] = {}
        for v, c in current:
            by_care.setdefault(c, set()).add(v)
        for c, vals in by_care.items():
            for v in vals:
                for i in range(k):
                    bit = 1 << i
                    if c & bit and not v & bit and (v | bit) in vals:
                        nxt.add((v, c & ~bit))
                        used.add((v, c))
                        used.add((v | bit, c))
        primes |= current - used
        current = nxt

    def covers(imp: tuple[int, int]) -> set[int]:
        v, c = imp
        return {m for m in minterms if m & c == v}

    cov = {p: covers(p) for p in primes}
    left = set(minterms)
    chosen = []
    while left:
        best = max(cov, key=lambda p: (len(cov[p] & left), -bin(p[1]).count("1")))
        chosen.append(best)
        left -= cov[best]
    cubes: list[Cube] = []
    for v, c in chosen:
        pos = [atoms[i] for i in range(k) if c >> i & 1 and v >> i & 1]
        neg = [atoms[i] for i in range(k) if c >> i & 1 and not v >> i & 1]
        cubes.append((frozenset(pos), frozenset(neg)))
    return Guard.from_cubes(cubes)
