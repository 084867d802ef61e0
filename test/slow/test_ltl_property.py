"""Property tests: the built-in translator agrees with direct LTL semantics on random lasso words.

Random formulas have depth up to 5 over 3 or 4 atoms and use every operator
(``! & | -> <-> xor X F G U R W M``); every formula is checked on several random lasso words
``u · v^ω``.  Runs are derandomized so CI is deterministic; the number of (formula, word)
pairs is counted and must reach 5,000 with 0 disagreements.
"""

import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskupdate_ros.ltl import holds, parse, translate
from taskupdate_ros.ltl.formula import FALSE, TRUE, ap, make
from taskupdate_ros.ltl.rewrite import nnf, simplify

UNARY = ["!", "X", "F", "G"]
BINARY = ["&", "|", "->", "<->", "xor", "U", "R", "W", "M"]
ALL_OPS = UNARY + BINARY
ATOM_POOLS = [("a", "b", "c"), ("a", "b", "c", "d")]
WORDS_PER_FORMULA = 8
FORMULA_EXAMPLES = 700  # x 8 words = 5,600 pairs


@st.composite
def formulas(draw, atoms=("a", "b", "c"), depth=5):
    if depth == 0 or draw(st.integers(0, 4)) == 0:
        r = draw(st.integers(0, 19))
        if r == 0:
            return TRUE
        if r == 1:
            return FALSE
        return ap(draw(st.sampled_from(atoms)))
    op = draw(st.sampled_from(ALL_OPS))
    if op in UNARY:
        return make(op, draw(formulas(atoms, depth - 1)))
    return make(op, draw(formulas(atoms, depth - 1)), draw(formulas(atoms, depth - 1)))


def letters(atoms):
    return st.frozensets(st.sampled_from(atoms))


def lassos(atoms):
    return st.tuples(st.lists(letters(atoms), max_size=4), st.lists(letters(atoms), min_size=1, max_size=4))


@st.composite
def cases(draw):
    atoms = draw(st.sampled_from(ATOM_POOLS))
    f = draw(formulas(atoms))
    words = draw(st.lists(lassos(atoms), min_size=WORDS_PER_FORMULA, max_size=WORDS_PER_FORMULA))
    return f, words


def _ops(f):
    return {g.op for g in f.subformulas()}


def test_translation_agrees_with_semantics_on_random_lassos():
    stats = {"pairs": 0, "disagreements": [], "ops": set(), "accepted": 0}

    @settings(max_examples=FORMULA_EXAMPLES, derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(cases())
    def check(case):
        f, words = case
        b = translate(f, backend="builtin")
        assert b.initial in range(b.num_states)
        assert all(not g.is_false for row in b.edges for g, _ in row)
        stats["ops"] |= _ops(f)
        for u, v in words:
            expected = holds(f, u, v)
            got = b.accepts_lasso(u, v)
            stats["pairs"] += 1
            stats["accepted"] += got
            if expected != got:
                stats["disagreements"].append((str(f), u, v, expected))
        assert not stats["disagreements"], stats["disagreements"][:3]

    check()
    assert stats["disagreements"] == []
    assert stats["pairs"] >= 5000, stats["pairs"]
    assert set(ALL_OPS) <= stats["ops"], set(ALL_OPS) - stats["ops"]
    # both outcomes occur often enough for the comparison to mean something
    assert 0.15 < stats["accepted"] / stats["pairs"] < 0.85


@settings(max_examples=200, derandomize=True, deadline=None, database=None)
@given(formulas(("a", "b", "c", "d")))
def test_print_parse_round_trip(f):
    assert parse(str(f)) == f
    assert hash(parse(str(f))) == hash(f)


@settings(max_examples=150, derandomize=True, deadline=None, database=None)
@given(formulas(("a", "b", "c")), st.lists(lassos(("a", "b", "c")), min_size=4, max_size=4))
def test_nnf_and_simplify_keep_the_meaning(f, words):
    n = nnf(f)
    assert _ops(n) <= {"ap", "true", "false", "!", "&", "|", "X", "F", "G", "U", "R", "W", "M"}
    assert all(g.children[0].op == "ap" for g in n.subformulas() if g.op == "!")
    s = simplify(f)
    for u, v in words:
        expected = holds(f, u, v)
        assert holds(n, u, v) == expected
        assert holds(s, u, v) == expected
        assert holds(make("!", f), u, v) == (not expected)


def _seeded_formula(rng, atoms, depth):
    if depth == 0 or rng.random() < 0.2:
        r = rng.random()
        return TRUE if r < 0.04 else FALSE if r < 0.08 else ap(rng.choice(atoms))
    op = rng.choice(ALL_OPS)
    if op in UNARY:
        return make(op, _seeded_formula(rng, atoms, depth - 1))
    return make(op, _seeded_formula(rng, atoms, depth - 1), _seeded_formula(rng, atoms, depth - 1))


def test_seeded_random_formulas_agree_with_semantics():
    """A second, cheaper generator (plain seeded random): 800 formulas x 4 words, and for every other
    formula the automaton of its negation on the same words (it must accept exactly the others)."""
    rng = random.Random(20261213)
    pairs = 0
    for i in range(800):
        atoms = ATOM_POOLS[i % 2]
        f = _seeded_formula(rng, atoms, 5)
        b = translate(f, backend="builtin")
        nb = translate(make("!", f), backend="builtin") if i % 2 == 0 else None
        for _ in range(4):
            u = [frozenset(x for x in atoms if rng.random() < 0.5) for _ in range(rng.randint(0, 4))]
            v = [frozenset(x for x in atoms if rng.random() < 0.5) for _ in range(rng.randint(1, 4))]
            expected = holds(f, u, v)
            assert b.accepts_lasso(u, v) == expected, (str(f), u, v)
            pairs += 1
            if nb is not None:
                assert nb.accepts_lasso(u, v) == (not expected), ("!", str(f), u, v)
                pairs += 1
    assert pairs == 3200 + 1600


def test_regression_initial_state_merge():
    """G(a M (F b R c)) once collapsed to one accepting state (an unsound merge of the initial state)."""
    f = parse('G(a M (F b R (a <-> "pick up")))')
    b = translate(f, backend="builtin")
    for u, v in [([], [frozenset({"b"})]), ([], [frozenset({"a", "b", "pick up"})]), ([], [frozenset()])]:
        assert b.accepts_lasso(u, v) == holds(f, u, v)


@settings(max_examples=200, derandomize=True, deadline=None, database=None)
@given(formulas(("a", "b", "c")), st.lists(lassos(("a", "b", "c")), min_size=6, max_size=6))
def test_temporal_reduce_keeps_the_meaning(f, words):
    """Spot's eventual/universal rewrites (both variants) against the direct semantics."""
    from taskupdate_ros.ltl.rewrite import temporal_reduce

    n = nnf(f)
    variants = [temporal_reduce(n), temporal_reduce(n, or_next=False)]
    for g in variants:
        assert all(h.children[0].op == "ap" for h in g.subformulas() if h.op == "!")  # still NNF
    for u, v in words:
        expected = holds(f, u, v)
        for g in variants:
            assert holds(g, u, v) == expected, (str(f), str(g), u, v)


def test_seeded_wdba_and_merged_edges_agree_with_semantics():
    """The minimal WDBA (obligations) and the TGBA edge merge, each on its own, against the semantics:
    the automata are built directly from the stages, so a wrong WDBA cannot hide behind the preference."""
    from taskupdate_ros.ltl.translate import _pipeline
    from taskupdate_ros.ltl.wdba import minimize_wdba

    rng = random.Random(1313)
    pairs = built = 0
    for i in range(300):
        atoms = ATOM_POOLS[i % 2]
        f = _seeded_formula(rng, atoms, 4)
        b = _pipeline(f)
        w = minimize_wdba(b, lambda f=f: _pipeline(make("!", f)))
        for aut in (b, w):
            if aut is None:
                continue
            built += aut is w
            for _ in range(4):
                u = [frozenset(x for x in atoms if rng.random() < 0.5) for _ in range(rng.randint(0, 4))]
                v = [frozenset(x for x in atoms if rng.random() < 0.5) for _ in range(rng.randint(1, 4))]
                assert aut.accepts_lasso(u, v) == holds(f, u, v), (str(f), aut is w, u, v)
                pairs += 1
        if w is not None:
            assert w.is_deterministic()
    assert built > 60  # many random formulas are obligations: the WDBA is really exercised
    assert pairs >= 1200 + 4 * built
