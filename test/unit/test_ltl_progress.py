"""Formula progression (ltl/progress.py) against the direct semantics (ltl/semantics.py): for a finite word u and
a lasso v, u·v ⊨ f iff v ⊨ progress(f, u); "complete" (progressed to true) means every continuation satisfies f."""

from __future__ import annotations

import random

from taskupdate_ros.ltl import holds, parse
from taskupdate_ros.ltl.formula import FALSE, TRUE, ap, make
from taskupdate_ros.ltl.progress import complete, progress_word

UNARY = ("!", "X", "F", "G")
BINARY = ("&", "|", "->", "<->", "xor", "U", "R", "W", "M")
ATOMS = ("a", "b", "c")


def _formula(rng, depth):
    if depth == 0 or rng.random() < 0.2:
        r = rng.random()
        return TRUE if r < 0.04 else FALSE if r < 0.08 else ap(rng.choice(ATOMS))
    op = rng.choice(UNARY + BINARY)
    if op in UNARY:
        return make(op, _formula(rng, depth - 1))
    return make(op, _formula(rng, depth - 1), _formula(rng, depth - 1))


def _letter(rng):
    return frozenset(a for a in ATOMS if rng.random() < 0.5)


def test_progression_agrees_with_the_semantics_on_random_formulas_and_words():
    rng = random.Random(25)
    checked = completes = violations = 0
    for _ in range(600):
        f = _formula(rng, 4)
        u = [_letter(rng) for _ in range(rng.randint(0, 4))]
        g = progress_word(f, u)
        assert g is not None
        for _ in range(4):
            p = [_letter(rng) for _ in range(rng.randint(0, 3))]
            v = [_letter(rng) for _ in range(rng.randint(1, 3))]
            assert holds(f, u + p, v) == holds(g, p, v), (str(f), u, p, v, str(g))
            checked += 1
        if g == TRUE:
            completes += 1
        if g == FALSE:
            violations += 1
    assert checked == 2400
    assert completes > 30 and violations > 30  # both verdicts are exercised


def test_reach_tasks_complete_once_their_letter_was_executed():
    f = "F(room3 & pull_lever)"
    assert not complete(f, [frozenset({"room2"}), frozenset({"room3"})])
    assert complete(f, [frozenset({"room2"}), frozenset({"room3", "pull_lever"}), frozenset({"room1"})])
    assert complete("(!(room1 & scan) U (room4 & scan)) & F(room1 & scan)",
                    [frozenset({"room4", "scan"}), frozenset({"room1", "scan"})])
    assert not complete("(!(room1 & scan) U (room4 & scan)) & F(room1 & scan)", [frozenset({"room4", "scan"})])


def test_recurrent_and_safety_tasks_never_complete():
    word = [frozenset({"room2", "scan"}), frozenset({"room5", "scan"})] * 5
    assert progress_word("GF(room2 & scan) & GF(room5 & scan)", word) not in (TRUE, FALSE)
    assert not complete("G !room4", word)
    assert progress_word("G !room2", word) == FALSE
    assert progress_word(parse("F a"), [frozenset()] * 3) == parse("F a")
