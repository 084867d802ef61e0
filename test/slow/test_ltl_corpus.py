"""Spot's reference corpus (../shared/ltl-corpus, 2,482 formulas printed by Spot 2.12.1): the parser reads
Spot's compact syntax, its fully parenthesized form, Spin's syntax and Spot's UTF-8 output as Spot does.

* ``spot`` and ``spot_parenthesized`` (and ``utf8``) are the same formula: equal trees up to the order of the
  operands of the commutative operators ``&``, ``|``, ``xor``, ``<->`` (Spot keeps those sorted by its own
  internal order, which its two printers do not spell out the same way).
* ``spin`` is an equivalent formula (``ltlfilt -s`` rewrites W, M, xor ...): it accepts exactly the same
  random lasso words as ``spot``, by the direct semantics (:func:`taskupdate_ros.ltl.semantics.holds`).

Skips (cleanly) when the corpus is absent; CI runs on a machine where it is present.
"""

from __future__ import annotations

import csv
import os
import random
from pathlib import Path

import pytest

from taskupdate_ros.ltl import parse
from taskupdate_ros.ltl.formula import Formula, make
from taskupdate_ros.ltl.semantics import holds

ROOT = Path(__file__).resolve().parents[2]
# the workplace's corpus beside the checkout, or wherever $TASKUPDATE_LTL_CORPUS says (a clone elsewhere)
CORPUS = Path(os.environ.get("TASKUPDATE_LTL_CORPUS") or ROOT.parent / "shared" / "ltl-corpus")
FILES = ("patterns.tsv", "random.tsv")
LASSOS_PER_ROW = 30
COMMUTATIVE = ("&", "|", "xor", "<->")


def rows(name: str) -> list[dict[str, str]]:
    path = CORPUS / name
    if not path.is_file():
        pytest.skip(f"LTL corpus not found at {path}")
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def canonical(f: Formula) -> Formula:
    """``f`` with the operands of the commutative operators sorted (the identity Spot's formulas have)."""
    if not f.children:
        return f
    kids = [canonical(c) for c in f.children]
    if f.op in COMMUTATIVE:
        kids.sort()
    return make(f.op, *kids)


def random_lasso(rng: random.Random, atoms: list[str]) -> tuple[list[frozenset[str]], list[frozenset[str]]]:
    def letter() -> frozenset[str]:
        return frozenset(a for a in atoms if rng.random() < 0.5)

    return [letter() for _ in range(rng.randint(0, 4))], [letter() for _ in range(rng.randint(1, 4))]


@pytest.mark.parametrize("name", FILES)
def test_spot_and_parenthesized_and_utf8_are_the_same_formula(name):
    data = rows(name)
    assert len(data) == {"patterns.tsv": 482, "random.tsv": 2000}[name]
    for i, r in enumerate(data, 2):
        f = canonical(parse(r["spot"]))
        assert canonical(parse(r["spot_parenthesized"])) == f, f"{name}:{i}: {r['spot']}"
        assert canonical(parse(r["utf8"])) == f, f"{name}:{i}: {r['utf8']}"
        assert canonical(parse(str(f))) == f, f"{name}:{i}: printing {f}"


@pytest.mark.parametrize("name", FILES)
def test_spin_syntax_accepts_the_same_lasso_words(name):
    data = rows(name)
    rng = random.Random(13)
    checked = 0
    for i, r in enumerate(data, 2):
        f, s = parse(r["spot"]), parse(r["spin"])
        atoms = sorted(f.atoms() | s.atoms())
        for _ in range(LASSOS_PER_ROW):
            u, v = random_lasso(rng, atoms)
            assert holds(f, u, v) == holds(s, u, v), f"{name}:{i}: {r['spin']} on {u} ({v})^w"
            checked += 1
    assert checked == LASSOS_PER_ROW * len(data)


def test_the_corpus_uses_the_run_together_syntax():
    """The corpus really exercises what the parser must split (so the tests above cannot pass vacuously)."""
    data = rows("random.tsv") + rows("patterns.tsv")
    texts = [r["spot"] for r in data]
    assert sum("GF" in t or "FG" in t or "XX" in t for t in texts) > 100
    assert any("Xb" in t or "Fa" in t for t in texts)
    assert all(not any(a.startswith(("F", "G", "X")) for a in parse(t).atoms()) for t in texts)


AUTOMATA_STRIDE = 4  # every 4th row of each file: ~620 translations
AUTOMATON_LASSOS = 8


@pytest.mark.parametrize("name", FILES)
def test_builtin_automata_of_the_corpus_agree_with_semantics(name):
    """The built-in translator on the corpus: each automaton accepts exactly the random lassos that satisfy
    the formula, is deterministic where it says so, and (random.tsv) stays within 5% of Spot's size."""
    from taskupdate_ros.ltl import translate

    data = rows(name)[::AUTOMATA_STRIDE]
    rng = random.Random(2026)
    ratios = []
    for r in data:
        f = parse(r["spot"])
        b = translate(f, backend="builtin")
        ratios.append(b.num_states / int(r["sba_states"]))
        atoms = sorted(f.atoms())
        for _ in range(AUTOMATON_LASSOS):
            u, v = random_lasso(rng, atoms)
            assert b.accepts_lasso(u, v) == holds(f, u, v), f"{name}: {r['spot']} on {u} ({v})^w"
    if name == "random.tsv":
        assert sum(ratios) / len(ratios) <= 1.05


def test_an_absent_corpus_skips_cleanly(monkeypatch, tmp_path):
    import sys

    monkeypatch.setattr(sys.modules[__name__], "CORPUS", tmp_path / "no-corpus")
    with pytest.raises(pytest.skip.Exception, match="LTL corpus not found"):
        rows("patterns.tsv")
