"""Deterministic automata where Spot's are, on the patterns.tsv rows where the translator's used not to be
(194, 370; 354, eight F-goals, in test/slow/test_ltl_language.py), each checked exactly against the reference
automata of the formula and of its negation (test/helpers/ltl_reference.py: the unoptimized tableau,
degeneralized and trimmed): it accepts no word of the negation and, being deterministic, rejects no word of
the formula."""

from __future__ import annotations

import pytest
from helpers.ltl_reference import letters, product_has_accepting_cycle, reference

from taskupdate_ros.ltl import parse, translate
from taskupdate_ros.ltl.formula import Not


def check_language(text: str) -> None:
    f = parse(text)
    a = translate(f, backend="builtin")
    assert a.is_deterministic(), text
    sigma = letters(sorted(f.atoms()))
    assert not product_has_accepting_cycle(a, reference(Not(f)), sigma), f"accepts a word of !({text})"
    assert not product_has_accepting_cycle(reference(f), a, sigma, b_avoid=True), f"rejects a word of {text}"


@pytest.mark.parametrize("text, states", [
    ("GF(!(p1 <-> Xp1) | !(p0 <-> Xp0))", 5),  # row 194: GF !v for each letter v (ltl.rewrite.gf_changes)
    ("GF(a xor Xa)", 3),
    ("GFp1 & GFp2 & GFp3 & GFp4 & GFp5 & GFp6 & GFp7 & GFp8", 9),  # row 370
])
def test_deterministic_and_exact(text, states):
    assert translate(text, backend="builtin").num_states == states
    check_language(text)


def test_the_changes_rule_applies_only_to_changes():
    """``GF ψ`` is rewritten only where ψ holds exactly on two different consecutive letters."""
    from taskupdate_ros.ltl.rewrite import gf_changes, nnf

    changed = gf_changes(nnf(parse("GF(a xor Xa)")))
    assert changed.op == "&" and set(changed.children) == {parse("GF a"), parse("GF !a")}
    for text in ("GF(a & X!a)", "GF(a xor Xb)", "GF(a | Xa)", "GF((a xor Xa) & b)", "GF(a xor XXa)"):
        f = nnf(parse(text))
        assert gf_changes(f) == f, text
