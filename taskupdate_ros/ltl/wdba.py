"""Minimal weak deterministic Büchi automata for obligation properties (Dax, Eisinger and Klaedtke 2007).

For an *obligation* language (a Boolean combination of safety and guarantee properties: ``F a & G b``,
``Xc -> F Xc``, ``a U b``, ...) the powerset construction of any Büchi automaton, with an SCC of subsets
accepting iff it holds an accepting cycle of the original automaton, is a weak deterministic Büchi
automaton (WDBA) of the same language.  Such an automaton is minimized like a DFA (Löding 2001): each
SCC gets a colour, even when accepting and odd when not, as large as its successors' colours allow, and
Moore's partition refinement starts from the colours' parities.  The result is the unique minimal WDBA:
deterministic, usually smaller than the nondeterministic automaton, and with accepting self-loops
wherever the language allows them.

Whether the language is an obligation is not decided syntactically: :func:`minimize_wdba` checks that the
WDBA and the original automaton accept the same words, by two emptiness checks of products (with the
complement of the WDBA, which is the WDBA with its colours' parities flipped, and with an automaton of the
negated formula).  When either product is non-empty the language is not an obligation and ``None`` is
returned.  The powerset construction is :func:`subset_construction` (over the automaton's own atoms, the
empty subset the rejecting sink), which :mod:`.containment` uses too.  Letters are enumerated: for
small alphabets and automata only (the limits below).
"""

from __future__ import annotations

from collections.abc import Callable

from taskupdate_ros.graph import strongly_connected_components

from .boolmin import letters_mask, mask_to_guard
from .buchi import Buchi, Guard

ATOMS_MAX = 6  # letters = 2**atoms
POWERSET_MAX = 96  # subsets explored
PRODUCT_MAX = 400_000  # (states of one side) * (states of the other) * letters, per emptiness check


def letter_successors(b: Buchi, atoms: tuple[str, ...]) -> list[list[int]]:
    """``succ[z][letter]``: the successors of ``z`` on ``letter`` (over ``atoms``) as a bit mask of states."""
    nl = 1 << len(atoms)
    out = []
    for row in b.edges:
        s = [0] * nl
        for g, t in row:
            m = letters_mask(g, atoms)
            while m:
                low = m & -m
                s[low.bit_length() - 1] |= 1 << t
                m ^= low
        out.append(s)
    return out


def _project(letter: int, src: tuple[str, ...], dst: tuple[str, ...]) -> int:
    """The letter over ``dst`` of the letter ``letter`` over ``src`` (atoms of ``dst`` not in ``src``: false)."""
    pos = {a: i for i, a in enumerate(src)}
    return sum(1 << j for j, a in enumerate(dst) if a in pos and letter >> pos[a] & 1)


def bits(x: int) -> list[int]:
    """The indices of the set bits of ``x``, lowest first."""
    out = []
    while x:
        low = x & -x
        out.append(low.bit_length() - 1)
        x ^= low
    return out


def subset_construction(succ: list[list[int]], initial: int, nl: int, limit: int,
                        empty: bool) -> tuple[list[int], list[list[int]]] | None:
    """The powerset construction of the automaton of ``succ`` (``letter_successors`` over ``nl`` letters) from
    ``{initial}``: ``(subsets, delta)``, ``subsets[j]`` a mask of states (``subsets[0]`` the initial one, the
    others in breadth-first order, letters in increasing order) and ``delta[j][letter]`` the number of the
    successor subset.  With ``empty`` the empty subset is a state like the others (a rejecting sink: the
    automaton is complete); without, it is left out and ``delta`` holds ``-1`` there.  ``None`` when more than
    ``limit`` subsets would be needed."""
    ids = {1 << initial: 0}
    subsets = [1 << initial]
    delta: list[list[int]] = []
    i = 0
    while i < len(subsets):
        row = []
        members = bits(subsets[i])
        for letter in range(nl):
            t = 0
            for z in members:
                t |= succ[z][letter]
            if not t and not empty:
                row.append(-1)
                continue
            j = ids.get(t)
            if j is None:
                if len(subsets) >= limit:
                    return None
                j = ids[t] = len(subsets)
                subsets.append(t)
            row.append(j)
        delta.append(row)
        i += 1
    return subsets, delta


def _nonempty_product(succ_a: list[list[int]], init_a: int, acc_a: set[int],
                      succ_b: list[list[int]], init_b: int, acc_b: set[int], nl: int) -> bool:
    """Is there a word accepted by both (Büchi x Büchi: an SCC of the product holding an accepting state of
    each side, on a cycle)?  Both successor tables are over the same ``nl`` letters."""
    start = (init_a, init_b)
    succ: dict[tuple[int, int], list[tuple[int, int]]] = {}
    stack = [start]
    seen = {start}
    while stack:
        node = stack.pop()
        x, y = node
        out: set[tuple[int, int]] = set()
        for letter in range(nl):
            xs, ys = succ_a[x][letter], succ_b[y][letter]
            if xs and ys:
                for x2 in bits(xs):
                    for y2 in bits(ys):
                        out.add((x2, y2))
        succ[node] = list(out)
        for m in out:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    for comp in strongly_connected_components(seen, succ):
        if len(comp) == 1 and comp[0] not in succ[comp[0]]:
            continue
        if any(x in acc_a for x, _ in comp) and any(y in acc_b for _, y in comp):
            return True
    return False


def minimize_wdba(b: Buchi, negation: Callable[[], Buchi | None],
                  better: Callable[[Buchi], bool] = lambda w: True) -> Buchi | None:
    """The minimal WDBA of ``b``'s language, or ``None``: not an obligation, beyond the limits, or not
    ``better`` than ``b`` (checked before the costly part).  ``negation()`` builds an automaton of the
    negated formula, used to check the result (called only when needed)."""
    atoms = b.atoms
    if len(atoms) > ATOMS_MAX:
        return None
    nl = 1 << len(atoms)
    succ = letter_successors(b, atoms)
    built = subset_construction(succ, b.initial, nl, POWERSET_MAX, empty=True)  # the empty subset: the sink
    if built is None:
        return None
    subsets, delta = built
    n = len(subsets)
    if n * b.num_states * nl > PRODUCT_MAX:
        return None
    comps = strongly_connected_components(range(n), {q: sorted(set(delta[q])) for q in range(n)})
    comp_of = [0] * n
    for ci, comp in enumerate(comps):
        for q in comp:
            comp_of[q] = ci
    accepting_comp = [_holds_accepting_cycle(comp, comp_of, ci, delta, subsets, succ, b.accepting, nl)
                      for ci, comp in enumerate(comps)]
    w = _minimize(delta, comps, comp_of, accepting_comp, atoms, b.formula)
    if not better(w):
        return None
    acc = {q for q in range(n) if accepting_comp[comp_of[q]]}
    wsucc = [[1 << delta[q][letter] for letter in range(nl)] for q in range(n)]
    # L(b) within L(W): b x complement(W) empty (W is weak and complete: complement = flipped acceptance)
    if _nonempty_product(succ, b.initial, set(b.accepting), wsucc, 0, set(range(n)) - acc, nl):
        return None
    # L(W) within L(b): W x (automaton of the negation) empty, letters over the union of the alphabets
    neg = negation()
    if neg is None:
        return None
    union = tuple(sorted(set(atoms) | set(neg.atoms)))
    if len(union) > ATOMS_MAX or n * neg.num_states * (1 << len(union)) > PRODUCT_MAX:
        return None
    nu = 1 << len(union)
    to_w = [_project(letter, union, atoms) for letter in range(nu)]
    wsucc_u = [[wsucc[q][to_w[letter]] for letter in range(nu)] for q in range(n)]
    nsucc = letter_successors(neg, union)
    if _nonempty_product(wsucc_u, 0, acc, nsucc, neg.initial, set(neg.accepting), nu):
        return None
    return w


def _holds_accepting_cycle(comp: list[int], comp_of: list[int], ci: int, delta: list[list[int]],
                           subsets: list[int], succ: list[list[int]], accepting: frozenset[int], nl: int) -> bool:
    """Does the product of the subset SCC ``comp`` with the original automaton have an accepting cycle
    inside it?  (Dax et al.: then the SCC is accepting.)"""
    nodes = [(q, z) for q in comp for z in bits(subsets[q])]
    nset = set(nodes)
    graph: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for q, z in nodes:
        out = set()
        for letter in range(nl):
            q2 = delta[q][letter]
            if comp_of[q2] != ci:
                continue
            for z2 in bits(succ[z][letter]):
                if (q2, z2) in nset:
                    out.add((q2, z2))
        graph[(q, z)] = list(out)
    for scc in strongly_connected_components(nodes, graph):
        if len(scc) == 1 and scc[0] not in graph[scc[0]]:
            continue
        if any(z in accepting for _, z in scc):
            return True
    return False


def _minimize(delta: list[list[int]], comps: list[list[int]], comp_of: list[int], accepting_comp: list[bool],
              atoms: tuple[str, ...], formula: str | None) -> Buchi:
    """Löding's colouring and Moore's refinement; rejecting sink and dead states dropped."""
    n = len(delta)
    colour = [0] * len(comps)
    # components come out in reverse topological order: successors first
    for ci, comp in enumerate(comps):
        succ_colours = [colour[comp_of[t]] for q in comp for t in delta[q] if comp_of[t] != ci]
        m = max(succ_colours, default=0)
        trivial = len(comp) == 1 and comp[0] not in delta[comp[0]]
        if trivial:
            colour[ci] = m if succ_colours else (0 if accepting_comp[ci] else 1)
        else:
            want = 0 if accepting_comp[ci] else 1
            colour[ci] = m if m % 2 == want else m + 1
    final = [colour[comp_of[q]] % 2 == 0 for q in range(n)]
    cls = [1 if f else 0 for f in final]
    num = len(set(cls))
    while True:
        sigs: dict[tuple[int, tuple[int, ...]], int] = {}
        new = [sigs.setdefault((cls[q], tuple(cls[t] for t in delta[q])), len(sigs)) for q in range(n)]
        if len(sigs) == num:
            break
        cls, num = new, len(sigs)
    # quotient: class of the initial subset first
    order: dict[int, int] = {cls[0]: 0}
    for q in range(n):
        order.setdefault(cls[q], len(order))
    rep: dict[int, int] = {}
    for q in range(n):
        rep.setdefault(order[cls[q]], q)
    m = len(order)
    qdelta = [[order[cls[t]] for t in delta[rep[c]]] for c in range(m)]
    qfinal = [final[rep[c]] for c in range(m)]
    # live states: can reach a final state lying on a cycle (in a weak automaton: an accepting SCC)
    qcomps = strongly_connected_components(range(m), {c: sorted(set(qdelta[c])) for c in range(m)})
    live: set[int] = set()
    for comp in qcomps:  # successors first
        cyc = len(comp) > 1 or comp[0] in qdelta[comp[0]]
        if (cyc and qfinal[comp[0]]) or any(t in live for c in comp for t in qdelta[c]):
            live.update(comp)
    if 0 not in live:
        return Buchi(atoms, 1, 0, frozenset(), [[]], formula, None)
    keep = [c for c in range(m) if c in live]
    num_of = {c: i for i, c in enumerate(keep)}
    edges: list[list[tuple[Guard, int]]] = []
    for c in keep:
        by_target: dict[int, int] = {}
        for letter, t in enumerate(qdelta[c]):
            if t in num_of:
                by_target[num_of[t]] = by_target.get(num_of[t], 0) | 1 << letter
        edges.append([(mask_to_guard(lm, atoms), t) for t, lm in by_target.items()])
    accepting = frozenset(num_of[c] for c in keep if qfinal[c])
    return Buchi(atoms, len(keep), 0, accepting, edges, formula, None)
