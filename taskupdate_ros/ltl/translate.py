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
   (:mod:`.containment`): the powerset candidate of a nondeterministic automaton, then state merging.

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
from .containment import MERGE_STATES_MAX, merge_states, powerset_dba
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
ROTATE_SETS_MAX = 4  # ... and acceptance sets
BACKENDS = ("auto", "builtin", "spot")
VARIANTS_MAX_STATES = 64  # automaton states up to which both rewritings of the formula are translated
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
    b = _pipeline(f)
    b.formula = str(f)  # named in the log line of a stage that stops at its budget
    negations: list[Buchi] = []

    def negation() -> Buchi:  # an automaton of !f, built once and only when a stage needs it
        if not negations:
            negations.append(_negation(f))
        return negations[0]

    if len(b.atoms) <= WDBA_ATOMS_MAX and (b.num_states > 1 or not b.is_deterministic()):
        pref = _preference(b)
        w = minimize_wdba(b, negation, lambda w: _preference(w) < pref)
        if w is not None:
            b = w
    if 1 < b.num_states <= MERGE_STATES_MAX and len(b.atoms) <= CONTAINMENT_ATOMS_MAX \
            and (b.num_states <= DET_MERGE_MAX or not b.is_deterministic()):
        b = _containment_reduce(b, negation())
    b.formula = str(f)
    return b


def _negation(f: Formula) -> Buchi:
    """An automaton of ``!f`` for the checks of stages 5 and 6: the first rewriting and degeneralization
    variant of the pipeline only (any automaton of ``!f`` will do; a small one makes the checks cheaper)."""
    tgba = tableau(temporal_reduce(simplify(nnf(simplify(Not(f))))))
    tgba.merge_parallel()
    tgba.merge_bisimilar()
    return _reduce(degeneralize(tgba, entry=True))


def _containment_reduce(b: Buchi, neg: Buchi) -> Buchi:
    """Stage 5 (:mod:`.containment`): the powerset candidate (for a nondeterministic ``b``), then state
    merging (for a nondeterministic or small ``b``), each checked against the automaton ``neg`` of the
    negation and kept when preferred."""
    if not b.is_deterministic():
        d = powerset_dba(b, neg)
        if d is not None:
            d = _reduce(trim(d))
            if _preference(d) < _preference(b):
                b = d
    m = merge_states(b, neg) if b.num_states <= DET_MERGE_MAX or not b.is_deterministic() else b
    if m is not b:
        m = _reduce(trim(m))
        if _preference(m) < _preference(b):
            b = m
    return b


def _pipeline(f: Formula) -> Buchi:
    """Stages 1-4 (rewriting, tableau, degeneralization, reductions); for small automata the other
    rewritings (without ``X a | X b = X(a | b)``, without :func:`temporal_reduce`, with
    :func:`lift_suspended`, and with :func:`gf_changes`) are translated too
    and the preferred automaton is kept."""
    g = simplify(nnf(simplify(f)))
    g1 = temporal_reduce(g)
    b = _stages(g1)
    if b.num_states <= VARIANTS_MAX_STATES:
        tried = {g1}
        for g2 in (temporal_reduce(g, or_next=False), g, lift_suspended(g1), gf_changes(g1)):
            if g2 not in tried:
                tried.add(g2)
                b2 = _stages(g2)
                if _preference(b2) < _preference(b):
                    b = b2
    return b


def _stages(g: Formula) -> Buchi:
    """Stages 2-4 on the rewritten formula ``g``."""
    tgba = tableau(g)
    tgba.merge_parallel()
    tgba.merge_bisimilar()
    b = _reduce(degeneralize(tgba, entry=True))
    if tgba.has_levels() and len(tgba.edges) <= TRY_BOTH_MAX:
        # the degeneralization variants win on different formulas (G(p -> F s) vs GF p): keep the best
        small = len(tgba.edges) <= ROTATE_MAX and tgba.k <= ROTATE_SETS_MAX
        rotations = range(1, min(tgba.k, ROTATIONS_MAX)) if small else range(0)
        variants = [(True, 0, True)] + [(r, k, True) for k in rotations for r in (False, True)]
        for reset, rotate, entry in variants:
            b2 = _reduce(degeneralize(tgba, reset=reset, rotate=rotate, entry=entry))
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
