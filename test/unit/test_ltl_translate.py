"""Translation: the paper's formulas as fixed cases, automaton shape, exhaustive small-word checks, timing."""

import gc
import time
from pathlib import Path

import pytest
from helpers.lassos import all_lassos

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.ltl import Buchi, holds, parse, translate
from taskupdate_ros.ltl.translate import spot_available

ROOT = Path(__file__).resolve().parents[2]
PAPER = [line.strip() for line in (ROOT / "config" / "paper_formulas.ltl").read_text().splitlines()
         if line.strip() and not line.startswith("#")]

EQ1 = "(!drop_off U (room2 & pick_up)) & (!drop_off U (room3 & drop_off))"
EQ2 = "F(room3 & pull_lever)"
EQ3 = "GF(room1 & scan & use_camera)"
EQ10 = "(!(room1 & scan) U (room4 & scan)) & F(room1 & scan)"
EQ11 = "GF(room2 & scan) & GF(room5 & scan)"
EQ12 = "F(room1 & use_camera) & F(room4 & pick_up)"


def L(*atoms):
    return frozenset(atoms)


def test_paper_formula_file_has_the_six_formulas():
    assert [parse(f) for f in PAPER] == [parse(f) for f in (EQ1, EQ2, EQ3, EQ10, EQ11, EQ12)]


# (formula, prefix, cycle, expected): hand-checked against the English of the paper
PAPER_CASES = [
    (EQ1, [L("room1"), L("room2", "pick_up"), L("room3", "drop_off")], [L("room3")], True),
    (EQ1, [L("room2", "pick_up", "drop_off")], [L()], False),  # would need room3 & drop_off too
    (EQ1, [L("room1", "drop_off"), L("room2", "pick_up")], [L("room3", "drop_off")], False),  # dropped early
    (EQ1, [L("room2", "pick_up")], [L("room1")], False),  # never dropped off in room3
    (EQ2, [L("room1"), L("room3")], [L("room3", "pull_lever"), L("room2")], True),
    (EQ2, [L("room3"), L("pull_lever")], [L()], False),
    (EQ3, [L()], [L("room1", "scan", "use_camera"), L("room2")], True),
    (EQ3, [L("room1", "scan", "use_camera")], [L("room1", "scan")], False),  # only once
    (EQ10, [L("room2"), L("room4", "scan"), L("room1", "scan")], [L("room1")], True),
    (EQ10, [L("room1", "scan"), L("room4", "scan")], [L("room1", "scan")], False),  # room1 scanned first
    (EQ10, [L("room4", "scan")], [L("room2")], False),  # never scans room1 afterwards
    (EQ10, [], [L("room4", "scan", "room1")], True),  # room4&scan at once; room1&scan holds too
    (EQ11, [], [L("room2", "scan"), L("room5", "scan")], True),
    (EQ11, [L("room5", "scan")], [L("room2", "scan")], False),
    (EQ12, [L("room4", "pick_up")], [L("room1", "use_camera")], True),
    (EQ12, [L("room1", "use_camera")], [L("room4")], False),
]


@pytest.mark.parametrize("text, prefix, cycle, expected", PAPER_CASES)
def test_paper_formulas_fixed_cases(text, prefix, cycle, expected):
    assert holds(text, prefix, cycle) is expected
    assert translate(text, backend="builtin").accepts_lasso(prefix, cycle) is expected


@pytest.mark.parametrize("text", [EQ1, EQ10, EQ12, "G(a -> F b)", "GF a & GF b", "a U (b R c)", "X(a W !b)"])
def test_exhaustive_short_lassos_over_the_formula_atoms(text):
    """Every lasso with prefix <= 2 and cycle <= 2 letters over the formula's own atoms."""
    b = translate(text, backend="builtin")
    atoms = sorted(parse(text).atoms())
    assert len(atoms) <= 4
    n = 0
    for u, v in all_lassos(atoms, 2 if len(atoms) <= 3 else 1, 2 if len(atoms) <= 3 else 1):
        assert b.accepts_lasso(u, v) == holds(text, u, v), (u, v)
        n += 1
    assert n > 0


@pytest.mark.parametrize("text", PAPER)
def test_automaton_shape_is_what_synthesis_expects(text):
    b = translate(text, backend="builtin")
    assert isinstance(b, Buchi)
    assert b.formula == str(parse(text))
    assert b.atoms == tuple(sorted(parse(text).atoms()))
    assert 0 <= b.initial < b.num_states
    assert b.accepting
    for row in b.edges:
        for g, t in row:
            assert not g.is_false
            assert g.atoms() <= set(b.atoms)
            assert 0 <= t < b.num_states
    assert b.reachable_states() == set(range(b.num_states))  # trimmed
    sub, mapping = b.restrict(b.initial)
    assert sub.num_states == b.num_states and mapping[b.initial] == 0


def test_paper_sizes_are_small():
    sizes = {f: translate(f, backend="builtin").num_states for f in (EQ1, EQ2, EQ3, EQ10, EQ11, EQ12)}
    assert sizes == {EQ1: 3, EQ2: 2, EQ3: 2, EQ10: 3, EQ11: 3, EQ12: 4}


@pytest.mark.parametrize(
    "text, states",
    [("1", 1), ("0", 1), ("a & !a", 1), ("G a", 1), ("F a", 2), ("GF a", 2), ("a U b", 2), ("G(a -> F b)", 2)],
)
def test_small_known_sizes(text, states):
    b = translate(text, backend="builtin")
    assert b.num_states == states
    if parse(text) in (parse("0"), parse("a & !a")):
        assert not b.accepting and b.num_edges() == 0  # empty language: one state, no edges


def test_atoms_are_those_of_the_simplified_formula():
    assert translate("a | !a", backend="builtin").atoms == ()
    assert translate("F room1 & G(scan | !scan)", backend="builtin").atoms == ("room1",)


def _cpu_best_of(n, fn):
    best = float("inf")
    for _ in range(n):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


@pytest.mark.parametrize("text", PAPER)
def test_each_paper_formula_translates_in_under_50_ms(text):
    # CPU time of this process (the machine is shared), best of 3
    seconds, _ = _cpu_best_of(3, lambda: translate(text, backend="builtin"))
    assert seconds < 0.050, f"{text}: {seconds * 1000:.1f} ms"


def test_conjunction_of_ten_f_goals_in_seconds_not_minutes():
    # a guard against the blow-up (the 22-goal conjunction once ran 31 s into a MemoryError), not a benchmark:
    # 0.46 s CPU when docs/results/ltl_size.md was measured, 1.0-1.2 s on this kind of machine on 2026-12-17
    # (session 4's code too), when a 1 s bound failed CI; one goal more doubles the states and triples the edges
    text = " & ".join(f"F p{i}" for i in range(10))
    seconds, b = _cpu_best_of(2, lambda: translate(text, backend="builtin"))
    assert seconds < 2.5, f"10 F-goals: {b.num_states} states, {b.num_edges()} edges, {seconds:.3f} s CPU"
    assert b.num_states == 1024  # one state per set of goals still to reach
    assert b.accepts_lasso([frozenset({f"p{i}"}) for i in range(10)], [frozenset()])
    assert not b.accepts_lasso([frozenset({f"p{i}"}) for i in range(9)], [frozenset()])


def test_translation_leaves_the_garbage_collector_alone(monkeypatch):
    # gc.disable() is process-wide: in a node it would also stop the collection for the other threads
    def forbidden():
        raise AssertionError("the translator must not switch the cyclic garbage collector")

    monkeypatch.setattr(gc, "disable", forbidden)
    monkeypatch.setattr(gc, "enable", forbidden)
    assert translate(" & ".join(f"F p{i}" for i in range(6)), backend="builtin").num_states == 64


def test_conjunction_of_ten_gf_goals_is_small():
    b = translate(" & ".join(f"GF p{i}" for i in range(10)), backend="builtin")
    assert b.num_states == 11


def test_spot_backend_when_unavailable_is_a_clean_error():
    if spot_available():
        b = translate(EQ3, backend="spot")
        assert b.accepts_lasso([], [L("room1", "scan", "use_camera")])
    else:
        with pytest.raises(TaskUpdateError):
            translate(EQ3, backend="spot")
        assert translate(EQ3, backend="auto").num_states == translate(EQ3, backend="builtin").num_states


def test_bad_backend_and_bad_text():
    with pytest.raises(ValueError):
        translate("a", backend="ltl3ba")
    with pytest.raises(TaskUpdateError):
        translate("F(room1 & )")
