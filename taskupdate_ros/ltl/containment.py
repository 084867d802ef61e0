"""Reductions checked by language containment against an automaton of the negated formula.

Both build a candidate automaton whose language *contains* the language of the automaton ``b`` of a
formula ``f`` by construction, and keep it only when it accepts no word of ``!f``: the product of the
candidate with an automaton ``neg`` of ``!f`` has no accepting cycle.  Then ``L(b) ⊆ L(candidate) ⊆ L(f) =
L(b)``: the language is exact whatever the candidate's shape (Spot checks its powerset determinization the
same way).  The check relies on ``neg`` accepting every word of ``!f`` (the translator's own automaton of
``!f``, which the WDBA check of :mod:`.wdba` relies on too; test/slow/test_ltl_language.py checks both
stages' results against unoptimized reference automata).

* :func:`powerset_dba`: the subset construction of ``b`` (:func:`.wdba.subset_construction`, the kernel
  the WDBA stage uses too, here over the union of both automata's atoms and without the empty subset), a
  subset accepting when it holds an accepting state of ``b``.  Every accepting run of ``b`` lies inside
  the subsets' run, so the candidate contains ``L(b)``; where ``f``'s language is recognized by such a
  deterministic automaton (response chains under ``G`` with ``X``: ``G((p0 & XFp1) -> XF(p1 & Fp2))``,
  4 states where the tableau has 7), the result is deterministic.
* :func:`merge_states`: merge two states into one (edges into either go to the merged state, which has
  the edges of both and is accepting when either is): every run of ``b`` is a run of the merged automaton,
  so it contains ``L(b)``; pairs are tried once each, in order, and each merge that passes the check is kept
  (the words of ``!f`` that refused earlier merges are tried first: most refusals cost no product).  This
  is language-containment-based state merging: it joins states that no simulation relates
  (``G(p0 -> Fp1) & ((Xp0 U p1) | !X(p0 U (p0 & p1)))``: 2 states, was 6).

Letters are enumerated (small alphabets only).  Each call has a work budget: the pairs of edges (one per
target, labelled by a set of letters) its product checks examine, plus the letters of the words it tries
(``WORK_MAX``).  At the budget the stage stops, keeps the merges done so far
(the powerset candidate is given up) and logs one debug line naming the formula and the budget.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from taskupdate_ros.graph import strongly_connected_components

from .boolmin import mask_to_guard
from .buchi import Buchi, Guard
from .wdba import bits, letter_successors, subset_construction

log = logging.getLogger("taskupdate_ros.ltl")

ATOMS_MAX = 6  # letters = 2**atoms over the union of both automata's atoms
POWERSET_MAX = 128  # subsets of the powerset candidate
MERGE_STATES_MAX = 64  # states of an automaton whose pairs of states are tried
WORK_MAX = 400_000  # pairs of product edges examined (+ word letters tried) by the checks of one call


class _Work:
    """The work budget of one call (see ``WORK_MAX``)."""

    def __init__(self, limit: int) -> None:
        self.left = limit

    def spend(self, amount: int) -> bool:
        self.left -= amount
        return self.left >= 0


def _union_atoms(b: Buchi, neg: Buchi) -> tuple[str, ...] | None:
    union = tuple(sorted(set(b.atoms) | set(neg.atoms)))
    return union if len(union) <= ATOMS_MAX else None


Lasso = tuple[list[int], list[int]]  # a word prefix · cycle^ω, letters over the union of the atoms
Edges = list[list[tuple[int, int]]]  # per state: (set of letters as a mask, target), one edge per target


def _edges(tables: list[list[int]]) -> Edges:
    """Per-letter successor masks to one (letters, target) edge per target."""
    out = []
    for row in tables:
        by_target: dict[int, int] = {}
        for letter, ts in enumerate(row):
            for t in bits(ts):
                by_target[t] = by_target.get(t, 0) | 1 << letter
        out.append([(m, t) for t, m in sorted(by_target.items())])
    return out


def _accepts_none(edges: Edges, init: int, acc: set[int], neg_edges: Edges, neg_init: int,
                  neg_acc: frozenset[int], work: _Work) -> bool | Lasso | None:
    """Is the product of the candidate (``edges``, ``init``, ``acc``) with ``neg`` free of accepting cycles
    (the candidate accepts no word of the negation)?  ``True``, or a word accepted by both (a lasso),
    or ``None``: the budget (pairs of edges examined) ran out."""
    start = (init, neg_init)
    graph: dict[tuple[int, int], dict[tuple[int, int], int]] = {}  # node -> successor -> a letter
    parent: dict[tuple[int, int], tuple[tuple[int, int], int] | None] = {start: None}
    stack = [start]
    while stack:
        node = stack.pop()
        ex, ey = edges[node[0]], neg_edges[node[1]]
        if not work.spend(len(ex) * len(ey) + 1):
            return None
        out: dict[tuple[int, int], int] = {}
        for mx, x2 in ex:
            for my, y2 in ey:
                both = mx & my
                if both and (x2, y2) not in out:
                    out[(x2, y2)] = (both & -both).bit_length() - 1
        graph[node] = out
        for m, letter in out.items():
            if m not in parent:
                parent[m] = (node, letter)
                stack.append(m)
    for comp in strongly_connected_components(list(graph), {v: list(e) for v, e in graph.items()}):
        if len(comp) == 1 and comp[0] not in graph[comp[0]]:
            continue
        anchors = [v for v in comp if v[0] in acc]
        if anchors and any(v[1] in neg_acc for v in comp):
            return _lasso(graph, parent, set(comp), anchors[0], neg_acc)
    return True


def _path(graph: dict[tuple[int, int], dict[tuple[int, int], int]], inside: set[tuple[int, int]],
          src: tuple[int, int], goal: Callable[[tuple[int, int]], bool]) -> tuple[list[int], tuple[int, int]]:
    """Letters of a shortest non-empty path inside ``inside`` from ``src`` to a node for which ``goal`` holds."""
    back: dict[tuple[int, int], tuple[tuple[int, int], int]] = {}
    frontier = [src]
    while frontier:
        nxt = []
        for v in frontier:
            for w, letter in graph[v].items():
                if w in inside and w not in back:
                    back[w] = (v, letter)
                    if goal(w):
                        letters = []
                        u = w
                        while True:  # back to src (which may itself be in ``back`` when w == src)
                            u, lt = back[u]
                            letters.append(lt)
                            if u == src:
                                return letters[::-1], w
                    nxt.append(w)
        frontier = nxt
    raise AssertionError("no path inside a strongly connected component")  # pragma: no cover


def _lasso(graph: dict[tuple[int, int], dict[tuple[int, int], int]],
           parent: dict[tuple[int, int], tuple[tuple[int, int], int] | None], comp: set[tuple[int, int]],
           anchor: tuple[int, int], neg_acc: frozenset[int]) -> Lasso:
    """A word of both automata: the letters to ``anchor`` (accepting on the candidate's side), then a cycle
    through a node accepting on the negation's side and back to ``anchor``."""
    prefix = []
    v = anchor
    while (pv := parent[v]) is not None:
        v, letter = pv
        prefix.append(letter)
    prefix.reverse()
    if anchor[1] in neg_acc:
        to_neg: list[int] = []
        mid = anchor
    else:
        to_neg, mid = _path(graph, comp, anchor, lambda w: w[1] in neg_acc)
    back, _ = _path(graph, comp, mid, lambda w: w == anchor)
    return prefix, to_neg + back


def _accepts_lasso(edges: Edges, init: int, acc: set[int], word: Lasso) -> bool:
    """Does the candidate accept ``prefix · cycle^ω``?  (An accepting node on a cycle of the run graph.)"""
    prefix, cycle = word
    letters = prefix + cycle
    n, loop = len(letters), len(prefix)
    start = (init, 0)
    graph: dict[tuple[int, int], list[tuple[int, int]]] = {}
    seen = {start}
    stack = [start]
    while stack:
        node = stack.pop()
        x, i = node
        j = i + 1 if i + 1 < n else loop
        letter = letters[i]
        out = [(x2, j) for m, x2 in edges[x] if m >> letter & 1]
        graph[node] = out
        for m in out:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    for comp in strongly_connected_components(list(graph), graph):
        if (len(comp) > 1 or comp[0] in graph[comp[0]]) and any(x in acc for x, _ in comp):
            return True
    return False


def _to_buchi(edges: Edges, keep: list[int], init: int, acc: set[int], union: tuple[str, ...],
              atoms: tuple[str, ...], formula: str | None) -> Buchi:
    """The automaton of the edges over ``atoms`` (a subset of ``union``: the letters with the other atoms
    false), states ``keep`` renumbered with ``init`` first."""
    pos = {a: i for i, a in enumerate(union)}
    lift = [sum(1 << pos[a] for j, a in enumerate(atoms) if letter >> j & 1) for letter in range(1 << len(atoms))]
    order = [init] + [q for q in keep if q != init]
    num = {q: i for i, q in enumerate(order)}
    out: list[list[tuple[Guard, int]]] = []
    for q in order:
        row = []
        for m, t in edges[q]:
            projected = sum(1 << letter for letter, u in enumerate(lift) if m >> u & 1)
            if projected:
                row.append((num[t], projected))
        out.append([(mask_to_guard(m, atoms), t) for t, m in sorted(row)])
    return Buchi(atoms, len(order), 0, frozenset(num[q] for q in acc), out, formula, None)


def powerset_dba(b: Buchi, neg: Buchi, work_max: int = WORK_MAX) -> Buchi | None:
    """The powerset candidate of the module docstring when it has ``b``'s language, else ``None`` (also
    beyond the limits).  The result is deterministic (not complete: the empty subset is left out)."""
    union = _union_atoms(b, neg)
    if union is None:
        return None
    built = subset_construction(letter_successors(b, union), b.initial, 1 << len(union), POWERSET_MAX,
                                empty=False)
    if built is None:
        return None
    subsets, numbers = built
    delta = [[1 << j if j >= 0 else 0 for j in row] for row in numbers]  # successor masks; none on the empty subset
    acc_mask = sum(1 << z for z in b.accepting)
    acc = {j for j, s in enumerate(subsets) if s & acc_mask}
    dedges = _edges(delta)
    ok = _accepts_none(dedges, 0, acc, _edges(letter_successors(neg, union)), neg.initial, neg.accepting,
                       _Work(work_max))
    if ok is None:
        log.debug("powerset_dba(%s): gave up at its work budget of %d (pairs of product edges examined)",
                  b.formula, work_max)
    if ok is not True:
        return None
    return _to_buchi(dedges, list(range(len(subsets))), 0, acc, union, b.atoms, b.formula)


def merge_states(b: Buchi, neg: Buchi, work_max: int = WORK_MAX) -> Buchi:
    """``b`` with the merges of the module docstring applied (``b`` itself when none passes or beyond the
    limits).  Pairs ``(q, p)``, ``q < p``, are tried once each in order of ``p`` then ``q``; once ``p`` is
    merged into some ``q`` the scan goes on with ``p + 1``."""
    n = b.num_states
    union = _union_atoms(b, neg)
    if union is None or n <= 1 or n > MERGE_STATES_MAX:
        return b
    edges = _edges(letter_successors(b, union))
    neg_edges = _edges(letter_successors(neg, union))
    acc = set(b.accepting)
    init = b.initial
    alive = list(range(n))
    work = _Work(work_max)
    merged = 0
    words: list[Lasso] = []  # words of the negation found by failed checks: tried first on later candidates
    for p in range(1, n):
        for q in alive:
            if q >= p:
                break
            cand = _merged(edges, p, q)
            cacc = acc - {p} | ({q} if p in acc else set())
            cinit = q if init == p else init
            hit = next((i for i, w in enumerate(words) if work.spend(len(w[0]) + len(w[1]))
                        and _accepts_lasso(cand, cinit, cacc, w)), None)
            if hit is not None:  # refused by a known word (moved to the front: it may refuse the next one too)
                words.insert(0, words.pop(hit))
                continue
            ok = _accepts_none(cand, cinit, cacc, neg_edges, neg.initial, neg.accepting, work)
            if isinstance(ok, tuple):
                words.append(ok)
                continue
            if ok is None:
                log.debug("merge_states(%s): stopped at its work budget of %d (pairs of product edges examined) "
                          "after %d merges", b.formula, work_max, merged)
                return _result(b, edges, alive, init, acc, union, merged)
            if ok is True:
                edges, acc, init = cand, cacc, cinit
                alive.remove(p)
                merged += 1
                break
    return _result(b, edges, alive, init, acc, union, merged)


def _merged(edges: Edges, p: int, q: int) -> Edges:
    """``p`` merged into ``q``: edges into ``p`` go to ``q``, which gets ``p``'s edges too (``p`` keeps none)."""
    out: Edges = []
    for x, row in enumerate(edges):
        if x == p:
            out.append([])
        elif x == q or any(t == p for _, t in row):
            by_target: dict[int, int] = {}
            for m, t in row + edges[p] if x == q else row:
                t = q if t == p else t
                by_target[t] = by_target.get(t, 0) | m
            out.append([(m, t) for t, m in by_target.items()])
        else:
            out.append(row)
    return out


def _result(b: Buchi, edges: Edges, alive: list[int], init: int, acc: set[int], union: tuple[str, ...],
            merged: int) -> Buchi:
    if not merged:
        return b
    return _to_buchi(edges, alive, init, acc, union, b.atoms, b.formula)


__all__ = ["merge_states", "powerset_dba"]
