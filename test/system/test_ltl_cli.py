"""`taskupdate ltl2ba` through a real process: outputs, the paper's formula file, and clean errors."""

import subprocess
import sys
from pathlib import Path

import pytest

from taskupdate_ros.ltl import from_hoa, holds, parse
from taskupdate_ros.ltl.hoa import split_hoa
from taskupdate_ros.ltl.translate import spot_available

ROOT = Path(__file__).resolve().parents[2]
PAPER_FILE = ROOT / "config" / "paper_formulas.ltl"


def ltl2ba(*args, stdin=None):
    return subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "ltl2ba", *args], cwd=ROOT,
                          capture_output=True, text=True, input=stdin, timeout=60)


def assert_clean_error(p, *fragments):
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    for frag in fragments:
        assert frag in lines[0], lines[0]
    return lines[0]


def test_stats_on_the_paper_formulas_main_job():
    p = ltl2ba("--stats", "-F", str(PAPER_FILE))
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 6
    for line in lines:
        formula, states, edges, *_ = line.split("\t")
        parse(formula)
        assert states.endswith(" states") and int(states.split()[0]) >= 1
        assert edges.endswith(" edges") and int(edges.split()[0]) >= 1


def test_hoa_stream_from_file(tmp_path):
    src = tmp_path / "f.ltl"
    src.write_text("# a comment\n\nGF(room1 & scan)\n  F a & G !b  \n# another\na U b\n")
    p = ltl2ba("--hoa", "-F", str(src))
    assert p.returncode == 0, p.stderr
    parts = split_hoa(p.stdout)
    assert len(parts) == 3 and all(x.startswith("HOA: v1\n") for x in parts)
    auts = [from_hoa(x) for x in parts]
    assert [a.formula for a in auts] == ["GF(room1 & scan)", "F a & G!b", "a U b"]
    assert auts[2].accepts_lasso([frozenset({"a"})], [frozenset({"b"})])
    assert holds("a U b", [frozenset({"a"})], [frozenset({"b"})])


def test_hoa_from_stdin_and_positional():
    p = ltl2ba("--hoa", "-F", "-", stdin="F a\n")
    assert p.returncode == 0 and p.stdout.count("HOA: v1") == 1
    p = ltl2ba("--hoa", "GF a", "FG b")
    assert p.returncode == 0 and p.stdout.count("--END--") == 2


def test_default_and_dot_outputs():
    p = ltl2ba("G(a -> F b)")
    assert p.returncode == 0
    assert p.stdout.startswith("Buchi('G(a -> F b)', ")
    p = ltl2ba("--dot", "a U b")
    assert p.returncode == 0 and p.stdout.startswith("digraph buchi {") and "doublecircle" in p.stdout


def test_bad_formula_one_line_with_column_exit_2():
    p = ltl2ba("F(room1 & )")
    line = assert_clean_error(p, "column 11", "expected a formula")
    assert p.stdout == ""
    assert line.startswith("taskupdate: error: ")


@pytest.mark.parametrize("text", ["a U", '"unterminated', "a ∧ ∧ b", "a € b", "(((a)", "F 7", ""])
def test_other_bad_formulas(text):
    assert_clean_error(ltl2ba(text), "column")


def test_bad_line_in_file_names_file_and_line(tmp_path):
    src = tmp_path / "bad.ltl"
    src.write_text("F a\n# fine\nG(a -> )\n")
    p = ltl2ba("--hoa", "-F", str(src))
    assert_clean_error(p, "bad.ltl:3", "column 8", "expected a formula")
    assert p.stdout == ""  # nothing printed before the error


def test_missing_file_and_no_formula():
    assert_clean_error(ltl2ba("-F", "/nonexistent/formulas.ltl"), "cannot read")
    assert_clean_error(ltl2ba(), "FORMULA")


@pytest.mark.skipif(spot_available(), reason="Spot is installed here")
def test_spot_backend_unavailable_is_one_line():
    assert_clean_error(ltl2ba("--backend", "spot", "F a"), "spot")
