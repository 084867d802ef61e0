"""The translator's automata have exactly the language of their formula, on Spot's corpus (../shared/ltl-corpus).

Exact checks by product automata (no sampling, test/helpers/ltl_reference.py), against a *reference*
automaton of the formula and of its negation built with no optimization at all: the tableau of the negation
normal form, degeneralized with the plain level counter, unreachable and dead states removed (``trim``).  The
tableau itself is checked against the direct semantics elsewhere (test_ltl_property.py); here every later
stage (rewriting, the rewriting variants, merges, degeneralization variants, quotients, simulation, WDBA)
must keep the language:

* sound: L(A_f) ∩ L(R_!f) = ∅ (A_f accepts no word of !f);
* complete, where A_f is deterministic: L(R_f) \\ L(A_f) = ∅ (a run of the reference that is accepting while
  A_f's only run stays out of A_f's accepting states from some point on: a co-Büchi product).

The products are built letter by letter over every valuation of the formula's atoms (rows with at most
``ATOMS`` atoms).  Skips cleanly when the corpus is absent.
"""

from __future__ import annotations

import pytest
from helpers.ltl_reference import letters, product_has_accepting_cycle, reference
from test_ltl_corpus import FILES, rows

from taskupdate_ros.ltl import parse, translate
from taskupdate_ros.ltl.containment import MERGE_STATES_MAX, merge_states, powerset_dba
from taskupdate_ros.ltl.formula import Not
from taskupdate_ros.ltl.translate import _pipeline

ATOMS = 4
STRIDE = {"patterns.tsv": 1, "random.tsv": 3}
REFERENCE_MAX = 400  # reference automata above this size are left out (counted)


@pytest.mark.parametrize("name", FILES)
def test_automata_of_the_corpus_have_the_formulas_language(name):
    checked = complete = 0
    for line, r in list(enumerate(rows(name), 2))[::STRIDE[name]]:
        f = parse(r["spot"])
        atoms = sorted(f.atoms())
        if len(atoms) > ATOMS:
            continue
        ref_pos, ref_neg = reference(f), reference(Not(f))
        if max(ref_pos.num_states, ref_neg.num_states) > REFERENCE_MAX:
            continue
        sigma = letters(atoms)
        a = translate(f, backend="builtin")
        assert not product_has_accepting_cycle(a, ref_neg, sigma), f"{name}:{line}: accepts a word of !({r['spot']})"
        checked += 1
        if a.is_deterministic():
            assert not product_has_accepting_cycle(ref_pos, a, sigma, b_avoid=True), \
                f"{name}:{line}: rejects a word of {r['spot']}"
            complete += 1
    # the checks really ran on most rows (so this test cannot pass vacuously)
    assert checked >= {"patterns.tsv": 300, "random.tsv": 550}[name], checked
    assert complete >= checked // 2, (complete, checked)


@pytest.mark.parametrize("name", FILES)
def test_containment_stages_keep_the_language(name):
    """The stages of ltl.containment on their own, on the automata of the pipeline (the translator
    keeps their results only where preferred, so the test above does not see every one): the powerset candidate
    (deterministic) exactly in both directions; the merged automaton accepts no word of the negation (it
    contains the automaton it merges by construction: each of its runs maps to one), and where it is
    deterministic it accepts every word of the formula."""
    powersets = merges = 0
    for line, r in list(enumerate(rows(name), 2))[::STRIDE[name]]:
        f = parse(r["spot"])
        atoms = sorted(f.atoms())
        if len(atoms) > ATOMS:
            continue
        b, neg = _pipeline(f), _pipeline(Not(f))
        if b.num_states > MERGE_STATES_MAX:
            continue
        ref_pos, ref_neg = reference(f), reference(Not(f))
        if max(ref_pos.num_states, ref_neg.num_states) > REFERENCE_MAX:
            continue
        sigma = letters(atoms)
        d = powerset_dba(b, neg) if not b.is_deterministic() else None
        if d is not None:
            assert d.is_deterministic()
            assert not product_has_accepting_cycle(d, ref_neg, sigma), f"{name}:{line}: powerset accepts a word of !f"
            assert not product_has_accepting_cycle(ref_pos, d, sigma, b_avoid=True), \
                f"{name}:{line}: powerset rejects a word of f"
            powersets += 1
        m = merge_states(b, neg)
        if m is not b:
            assert m.num_states < b.num_states
            assert not product_has_accepting_cycle(m, ref_neg, sigma), f"{name}:{line}: merged accepts a word of !f"
            if m.is_deterministic():
                assert not product_has_accepting_cycle(ref_pos, m, sigma, b_avoid=True), \
                    f"{name}:{line}: merged rejects a word of f"
            merges += 1
    assert powersets >= 20 and merges >= 20, (powersets, merges)  # the stages really ran


def test_the_products_find_a_wrong_automaton():
    """Both checks catch an automaton of another language: F a's automaton accepts words of !GF a (unsound for
    GF a); the words of F a that GF a's deterministic automaton rejects are found (F a is not within GF a)."""
    gf, fa = parse("GF a"), parse("F a")
    sigma = letters(["a"])
    a_fa, a_gf = translate(fa, backend="builtin"), translate(gf, backend="builtin")
    assert a_gf.is_deterministic()
    assert product_has_accepting_cycle(a_fa, reference(Not(gf)), sigma)
    assert not product_has_accepting_cycle(a_gf, reference(Not(gf)), sigma)
    assert product_has_accepting_cycle(reference(fa), a_gf, sigma, b_avoid=True)
    assert not product_has_accepting_cycle(reference(gf), a_gf, sigma, b_avoid=True)


def test_eight_f_goals_deterministic_and_exact():
    """patterns.tsv row 354 (test/unit/test_ltl_determinism.py has rows 194 and 370): 2^8 states, one per set
    of goals still to reach, deterministic as Spot's (the tableau's letter-by-letter domination reaches the
    initial state's 256 transitions); exact against the reference automata."""
    f = parse(" & ".join(f"F p{i}" for i in range(1, 9)))
    a = translate(f, backend="builtin")
    assert a.num_states == 256 and a.is_deterministic()
    sigma = letters(sorted(f.atoms()))
    assert not product_has_accepting_cycle(a, reference(Not(f)), sigma)
    assert not product_has_accepting_cycle(reference(f), a, sigma, b_avoid=True)
