"""The reductions checked by language containment (taskupdate_ros.ltl.containment): the powerset candidate and
state merging, each result checked on every lasso up to 2 + 2 letters against the direct semantics, the checks
shown to refuse a wrong candidate, and the work budget shown to stop a stage."""

from __future__ import annotations

import logging

import pytest
from helpers.lassos import all_lassos

from taskupdate_ros.ltl import holds, parse, translate
from taskupdate_ros.ltl.containment import merge_states, powerset_dba
from taskupdate_ros.ltl.formula import Not
from taskupdate_ros.ltl.translate import _pipeline


def automata(text: str):
    f = parse(text)
    return f, _pipeline(f), _pipeline(Not(f))


def same_language_on_lassos(b, f) -> None:
    atoms = sorted(f.atoms())
    for u, v in all_lassos(atoms, 2, 2):
        assert b.accepts_lasso(u, v) == holds(f, u, v), (str(f), u, v)


@pytest.mark.parametrize("text, states", [
    ("G((p0 & XFp1) -> XF(p1 & Fp2))", 4),  # corpus patterns.tsv row 82: Spot's 4-state DBA (the tableau: 7)
    ("G(p0 -> Fp1) & ((Xp0 U p1) | !X(p0 U (p0 & p1)))", 4),  # row 160 (merging then gets 2)
])
def test_powerset_candidate_is_a_deterministic_automaton_of_the_language(text, states):
    f, b, neg = automata(text)
    assert not b.is_deterministic() and b.num_states > states
    d = powerset_dba(b, neg)
    assert d is not None and d.is_deterministic()
    from taskupdate_ros.ltl.translate import _reduce

    assert _reduce(d).num_states == states
    same_language_on_lassos(d, f)


@pytest.mark.parametrize("text", ["FG a", "FG a | GF b", "(GF a | FG b) & GF c"])
def test_powerset_candidate_is_refused_where_it_accepts_more(text):
    """For FG a the subsets {wait} and {wait, G a} alternate on a and !a: the candidate would accept GF a too."""
    f, b, neg = automata(text)
    assert powerset_dba(b, neg) is None


def test_merging_joins_states_no_simulation_relates():
    f, b, neg = automata("G(p0 -> Fp1) & ((Xp0 U p1) | !X(p0 U (p0 & p1)))")  # row 160: Spot has 2 states
    m = merge_states(b, neg)
    assert m.num_states == 2 < b.num_states
    same_language_on_lassos(m, f)
    assert translate(f, backend="builtin").num_states == 2


@pytest.mark.parametrize("text, states", [("a U b", 2), ("F a & F b", 4), ("GF a & GF b", 3), ("a U (b U c)", 3)])
def test_merging_keeps_states_whose_merge_would_change_the_language(text, states):
    f, b, neg = automata(text)
    assert b.num_states == states
    m = merge_states(b, neg)
    assert m.num_states == states
    same_language_on_lassos(m, f)


def test_stages_stop_at_their_work_budget_with_a_log_line(caplog):
    f, b, neg = automata("G(p0 -> Fp1) & ((Xp0 U p1) | !X(p0 U (p0 & p1)))")
    b.formula = str(f)  # as translate_builtin names it
    with caplog.at_level(logging.DEBUG, logger="taskupdate_ros.ltl"):
        assert merge_states(b, neg, work_max=10) is b
        assert powerset_dba(b, neg, work_max=10) is None
    messages = [r.getMessage() for r in caplog.records]
    assert any(m.startswith(f"merge_states({f}): stopped at its work budget of 10 ") for m in messages), messages
    assert any(m.startswith(f"powerset_dba({f}): gave up at its work budget of 10 ") for m in messages), messages


def test_a_refused_check_names_a_word_of_both_automata():
    """The word a failed check returns (tried first on later candidates) is accepted by the candidate and by the
    automaton of the negation: here GF a's automaton against F G !a's."""
    from taskupdate_ros.ltl.containment import _accepts_lasso, _accepts_none, _edges, _Work
    from taskupdate_ros.ltl.wdba import letter_successors as _tables

    gf, fg = translate("GF a", backend="builtin"), translate("FG !a", backend="builtin")
    bigger = merge_states(gf, fg)  # nothing to merge: GF a and FG !a share no word
    assert bigger is gf
    atoms = ("a",)
    merged = _edges([[row[0] | row[1], row[0] | row[1]] for row in _tables(gf, atoms)])  # both letters everywhere
    word = _accepts_none(merged, gf.initial, set(gf.accepting), _edges(_tables(fg, atoms)), fg.initial,
                         fg.accepting, _Work(10_000))
    assert isinstance(word, tuple) and _accepts_lasso(merged, gf.initial, set(gf.accepting), word)
    prefix, cycle = ([frozenset({"a"}) if letter else frozenset() for letter in part] for part in word)
    assert cycle and fg.accepts_lasso(prefix, cycle) and holds(parse("FG !a"), prefix, cycle)


def test_the_subset_construction_with_and_without_the_empty_subset():
    """The kernel of both powerset stages (wdba, containment): the same subsets in the same order, the empty one
    a sink state with ``empty`` and absent (-1) without."""
    from taskupdate_ros.ltl.wdba import letter_successors, subset_construction

    b = _pipeline(parse("a U b"))  # two states; on !a & !b no successor: the empty subset
    succ = letter_successors(b, b.atoms)
    subsets, delta = subset_construction(succ, b.initial, 1 << len(b.atoms), 16, empty=False)
    with_sink, delta_sink = subset_construction(succ, b.initial, 1 << len(b.atoms), 16, empty=True)
    assert 0 not in subsets and -1 in (j for row in delta for j in row)
    assert [s for s in with_sink if s] == subsets and with_sink.count(0) == 1
    sink = with_sink.index(0)
    assert delta_sink[sink] == [sink] * (1 << len(b.atoms))
    for j, row in enumerate(delta):  # the same successor subsets, numbered in both
        row_sink = delta_sink[with_sink.index(subsets[j])]
        assert [subsets[t] if t >= 0 else 0 for t in row] == [with_sink[t] for t in row_sink]
    assert subset_construction(succ, b.initial, 1 << len(b.atoms), 1, empty=False) is None  # over the limit


@pytest.mark.parametrize("text, states, was", [
    ("G((Ga <-> F(b & X!Fb)) M (G(a M 1) M c))", 5, 9),  # random.tsv 1206: the automaton a powerset came from
    ("G(X((Xd & !Xc) -> (b M Fc)) -> !((Xa U b) W b))", 9, 15),  # 926: the automaton the WDBA replaced, merged
    ("(!a M 1) R Xd", 5, 6),  # 899 (Spot's 5)
])
def test_stage_5_starts_from_other_automata_than_the_preferred_one(text, states, was):
    """The translator merges other automata of its pipeline than the one it keeps (translate_builtin); the result
    accepts no word of the negation (exact product with the reference automaton) and agrees with the semantics
    on every lasso up to 2 + 2 letters over 3 atoms (2 + 1 over 4)."""
    from helpers.ltl_reference import letters, product_has_accepting_cycle, reference

    f = parse(text)
    b = translate(f, backend="builtin")
    assert b.num_states == states < was
    assert not product_has_accepting_cycle(b, reference(Not(f)), letters(sorted(f.atoms())))
    atoms = sorted(f.atoms())
    for u, v in all_lassos(atoms, 2, 2 if len(atoms) <= 3 else 1):
        assert b.accepts_lasso(u, v) == holds(f, u, v), (text, u, v)
