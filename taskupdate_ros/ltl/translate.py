"""LTL to state-based Büchi automata: the choice of backend, and the built-in translator's pipeline.

Built-in backend (``backend="builtin"``, :func:`translate_builtin`), one module per stage:

1. **Rewriting** (:mod:`.rewrite`): ``simplify(nnf(simplify(f)))``; the automaton's atoms are the
   atoms of this simplified formula (``a | !a`` has none).
2. **Tableau** (:mod:`.tableau`) to a transition-based generalized Büchi automaton (:mod:`.tgba`),
   whose bisimilar states are then merged.
3. **Degeneralization** (:mod:`.degeneralize`), SCC-aware, to a state-based Büchi automaton; for
   small TGBAs with level counters both variants are built and reduced and the smaller is kept.
4. **Reductions** of the Büchi automaton: removal of unreachable and dead states and the bisimulation
   quotient (:mod:`.reduce`), then, when letters can be enumerated, the direct-simulation reductions
   (:mod:`.simulation`, guards minimized by :mod:`.boolmin`) and a second trim.
5. For small automata over few atoms (after the minimal WDBA of :mod:`.wdba` for obligations): the
   reductions checked by language containment against the automaton of the negated formula
   (:mod:`.containment`): the powerset candidate of a nondeterministic automaton, then state merging,
   from the kept automaton and from a few other small candidates of stages 1-4 (``STARTS_MAX``).

All quotients go through :mod:`.quotient`.  Label convention (docs/ARCHITECTURE.md, decision 1): a
run on ``w0 w1 ...`` is ``z0 -w0-> z1 -w1-> ...``: the guards of the edges leaving the initial state
read the first letter.  The result has one initial state and no false guards.

Spot backend (``backend="spot"``): ``spot.translate(f, 'Buchi', 'state-based', 'small')``,
converted through HOA.  ``backend="auto"`` uses Spot when ``import spot`` works.
"""

from __future__ import annotations

from functools import lru_cache
from types import ModuleType

from ..errors import InputError, InputTypeError
from .buchi import Buchi
from .containment import ATOMS_MAX as CONTAINMENT_ATOMS_MAX
from .containment import MERGE_STATES_MAX, WORK_MAX, merge_states, powerset_dba
from .degeneralize import degeneralize
from .formula import Formula, Not
from .parser import parse
from .reduce import bisimulation_quotient, relax_acceptance, trim
from .rewrite import gf_changes, lift_suspended, nnf, simplify, temporal_reduce
from .simulation import affordable, simulation_reduce
from .tableau import tableau
from .wdba import ATOMS_MAX as WDBA_ATOMS_MAX
from .wdba import minimize_wdba

TRY_BOTH_MAX = 200  # TGBA states up to which both degeneralization variants are tried
ROTATIONS_MAX = 3  # orders of the acceptance sets tried by the degeneralization (rotations) ...
ROTATE_MAX = 40  # ... for TGBAs of up to this many states
ROTATE_SETS_MAX = 4  # ... and acceptance sets (5: random.tsv 1137 gets 5 states, was 7, at about +5 % CPU)
BACKENDS = ("auto", "builtin", "spot")
VARIANTS_MAX_STATES = 64  # automaton states up to which both rewritings of the formula are translated
EXTRA_VARIANTS: list[tuple[bool, int, bool]] = []  # (reset, rotate, entry) also tried for TGBAs small enough to
# rotate ([(False, 0, False)]: random.tsv 933 gets 3 states, was 4, at about +5 % CPU)
STARTS_MAX = 1  # automata stage 5 starts from: the kept one (and the pipeline's when a WDBA replaced it), then
# other candidates of stages 1-4 (preferred first, distinct); each start costs about as much as the first: 2
# (random.tsv 1206: 4 states, 1146: 2) cost about +20 % CPU on the corpus, 4 about +40 %
STARTS_SLACK = 4  # ... of at most this many states more than the pipeline's automaton ...
STARTS_STATES_MAX = 24  # ... and at most this many (random.tsv: every win seen came from <= 20 states)
STARTS_WORK_MAX = 100_000  # the work budget of stage 5 on each of the other starts (WORK_MAX on the kept one)
DET_MERGE_MAX = 8  # deterministic automata are given to merge_states up to this size (on random.tsv 1 of the
# 1,113 deterministic ones it saw got smaller, one of 4 states; an F-goals conjunction of 32 only costs time)


def translate(formula: Formula | str, backend: str = "auto") -> Buchi:
    """Translate an LTL formula (object or Spot text) into a state-based :class:`Buchi`."""
    if backend not in BACKENDS:  # every input mistake is one of the package's errors, found before any work
        raise InputError(f"translate: unknown backend {backend!r} ({', '.join(BACKENDS)})")
    if not isinstance(formula, (str, Formula)):
        raise InputTypeError(f"translate: expected a Formula or a string, got {type(formula).__name__}")
    f = parse(formula) if isinstance(formula, str) else formula  # LTLSyntaxError (a TaskUpdateError)
    if backend in ("auto", "spot"):
        spot = _import_spot()
        if spot is not None:
            return _translate_spot(spot, f)
        if backend == "spot":
            raise InputError("translate: backend 'spot' requested but the Python module 'spot' does not import")
    return translate_builtin(f)


def spot_available() -> bool:
    return _import_spot() is not None


@lru_cache(maxsize=1)
def _import_spot() -> ModuleType | None:
    try:
        import spot  # type: ignore[import-not-found]
    except Exception:  # pragma: no cover - depends on the machine
        return None
    return spot


def _translate_spot(spot: ModuleType, f: Formula) -> Buchi:  # pragma: no cover - needs Spot
    from .hoa import from_hoa

    aut = spot.translate(str(f), "Buchi", "state-based", "small")
    b = from_hoa(aut.to_str("hoa"))
    b.formula = str(f)
    b.atoms = tuple(sorted(b.atoms))  # guards name their atoms: the order is only cosmetic
    return b


def translate_builtin(f: Formula) -> Buchi:
    """The built-in translator (see the module docstring)."""
    pool: list[Buchi] = []
    b = _pipeline(f, pool)
    b.formula = str(f)  # named in the log line of a stage that stops at its budget
    negations: list[Buchi] = []

    def negation() -> Buchi:  # an automaton of !f, built once and only when a stage needs it
        if not negations:
            negations.append(_negation(f))
        return negations[0]

    pre = b
    if len(b.atoms) <= WDBA_ATOMS_MAX and (b.num_states > 1 or not b.is_deterministic()):
        pref = _preference(b)
        w = minimize_wdba(b, negation, lambda w: _preference(w) < pref)
        if w is not None:
            b = w
    # stage 5 from several automata: a smaller one is often a merge of an automaton that is not the preferred
    # one (random.tsv 926: the WDBA, deterministic with 15 states, replaced the pipeline's automaton, which
    # merges to 9; with STARTS_MAX = 2, 1206: one 12-state variant merges to 4, the preferred one to 5)
    limit = min(pre.num_states + STARTS_SLACK, STARTS_STATES_MAX)
    starts = [b]
    if pre is not b and not pre.is_deterministic() and pre.num_states <= limit:
        starts.append(pre)
    seen: set[str] = set()
    for c in sorted((c for c in pool if _containable(c)), key=_preference) if len(starts) < STARTS_MAX else ():
        if len(starts) >= STARTS_MAX or c.num_states > limit:
            break
        if not seen:
            seen.add(pre.to_hoa())
        text = c.to_hoa()
        if text not in seen:
            seen.add(text)
            starts.append(c)
    best = b
    for s0 in starts:
        if _containable(s0):
            s0.formula = str(f)
            c = _containment_reduce(s0, negation(), WORK_MAX if s0 is b else STARTS_WORK_MAX)
            if _preference(c) < _preference(best):
                best = c
    b = best
    b.formula = str(f)
    return b


def _containable(b: Buchi) -> bool:
    """Does stage 5 (:mod:`.containment`) run on ``b``?"""
    return 1 < b.num_states <= MERGE_STATES_MAX and len(b.atoms) <= CONTAINMENT_ATOMS_MAX \
        and (b.num_states <= DET_MERGE_MAX or not b.is_deterministic())


def _negation(f: Formula) -> Buchi:
    """An automaton of ``!f`` for the checks of stages 5 and 6: the first rewriting and degeneralization
    variant of the pipeline only (any automaton of ``!f`` will do; a small one makes the checks cheaper)."""
    tgba = tableau(temporal_reduce(simplify(nnf(simplify(Not(f))))))
    tgba.merge_parallel()
    tgba.merge_bisimilar()
    return _reduce(degeneralize(tgba, entry=True))


def _containment_reduce(b: Buchi, neg: Buchi, work_max: int = WORK_MAX) -> Buchi:
    """Stage 5 (:mod:`.containment`): the powerset candidate (for a nondeterministic ``b``), then state
    merging of ``b`` and of the powerset candidate (of a nondeterministic or small one), each checked against
    the automaton ``neg`` of the negation; the preferred of all is kept.  (Merging the nondeterministic ``b``
    also where its powerset candidate is preferred to it: random.tsv 926, ``b`` and the candidate have 15
    states, ``b`` merged 9.)"""
    starts = [b]
    if not b.is_deterministic():
        d = powerset_dba(b, neg, work_max)
        if d is not None:
            starts.append(_reduce(trim(d)))
    best = min(starts, key=_preference)
    for s in starts:
        if s.num_states <= DET_MERGE_MAX or not s.is_deterministic():
            m = merge_states(s, neg, work_max)
            if m is not s:
                m = _reduce(trim(m))
                if _preference(m) < _preference(best):
                    best = m
    return best


def _pipeline(f: Formula, pool: list[Buchi] | None = None) -> Buchi:
    """Stages 1-4 (rewriting, tableau, degeneralization, reductions); for small automata the other
    rewritings (without ``X a | X b = X(a | b)``, without :func:`temporal_reduce`, with
    :func:`lift_suspended`, and with :func:`gf_changes`) are translated too
    and the preferred automaton is kept."""
    g = simplify(nnf(simplify(f)))
    g1 = temporal_reduce(g)
    b = _stages(g1, pool)
    if b.num_states <= VARIANTS_MAX_STATES:
        tried = {g1}
        for g2 in (temporal_reduce(g, or_next=False), g, lift_suspended(g1), gf_changes(g1)):
            if g2 not in tried:
                tried.add(g2)
                b2 = _stages(g2, pool)
                if _preference(b2) < _preference(b):
                    b = b2
    return b


def _stages(g: Formula, pool: list[Buchi] | None = None) -> Buchi:
    """Stages 2-4 on the rewritten formula ``g``."""
    tgba = tableau(g)
    tgba.merge_parallel()
    tgba.merge_bisimilar()
    b = _reduce(degeneralize(tgba, entry=True))
    if pool is not None:
        pool.append(b)
    if tgba.has_levels() and len(tgba.edges) <= TRY_BOTH_MAX:
        # the degeneralization variants win on different formulas (G(p -> F s) vs GF p): keep the best
        small = len(tgba.edges) <= ROTATE_MAX and tgba.k <= ROTATE_SETS_MAX
        rotations = range(1, min(tgba.k, ROTATIONS_MAX)) if small else range(0)
        variants = [(True, 0, True)] + [(r, k, True) for k in rotations for r in (False, True)]
        if small:
            variants += EXTRA_VARIANTS
        for reset, rotate, entry in variants:
            b2 = _reduce(degeneralize(tgba, reset=reset, rotate=rotate, entry=entry))
            if pool is not None:
                pool.append(b2)
            if _preference(b2) < _preference(b):
                b = b2
    return b


def _preference(b: Buchi) -> tuple[int, int, int, int]:
    """Order of preference between automata of one formula: fewer states, deterministic, more accepting
    self-loops (a plan's cycle can stay in one place), fewer edges."""
    loops = sum(1 for q in b.accepting for _, t in b.edges[q] if t == q)
    return (b.num_states, 0 if b.is_deterministic() else 1, -loops, b.num_edges())


def _reduce(b: Buchi) -> Buchi:
    b = bisimulation_quotient(relax_acceptance(trim(b)))
    if affordable(b):
        b = trim(simulation_reduce(b))
    return b


__all__ = ["translate", "translate_builtin", "spot_available"]
