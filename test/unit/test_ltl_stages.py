"""The translator's stage helpers: quotient numbering, bisimulation refinement, edge joining, trim, boolmin."""

import operator

import pytest

from taskupdate_ros.ltl.boolmin import letters_mask, mask_to_guard
from taskupdate_ros.ltl.buchi import Buchi, Guard
from taskupdate_ros.ltl.quotient import join_edges, quotient, refine
from taskupdate_ros.ltl.reduce import bisimulation_quotient, trim

A, B = Guard.literal("a"), Guard.literal("b")


def test_quotient_numbers_the_initial_class_first_then_by_first_member():
    new, members = quotient([7, 3, 7, 5, 3], init=3)
    assert members == [[3], [0, 2], [1, 4]]
    assert new == [1, 2, 1, 0, 2]


def test_refine_is_the_coarsest_bisimulation():
    # 0 -a-> 1, 0 -a-> 2, 1 -b-> 1, 2 -b-> 2, 3 -a-> 3: 1 and 2 are bisimilar, 3 is not like 0
    edges = [[(0, 1), (0, 2)], [(1, 1)], [(1, 2)], [(0, 3)]]
    cls = refine([0, 0, 0, 0], edges)
    assert cls[1] == cls[2] and len({cls[0], cls[1], cls[3]}) == 3
    assert len(set(refine([0, 1, 0, 0], edges))) == 4  # an initial split is kept


def test_join_edges_keeps_the_first_order_and_joins_labels():
    assert join_edges([(1, "x"), (2, "y"), (4, "x")], operator.or_) == [(5, "x"), (2, "y")]


def test_trim_removes_dead_states_and_keeps_a_clean_automaton_as_it_is():
    live = Buchi(("a",), 2, 0, frozenset({1}), [[(A, 1)], [(Guard.true(), 1)]], None, ["s0", "s1"])
    assert trim(live) is live
    dead = Buchi(("a",), 3, 0, frozenset({1}), [[(A, 1), (A, 2)], [(Guard.true(), 1)], [(A, 2)]], None,
                 ["s0", "s1", "s2"])
    t = trim(dead)
    assert (t.num_states, t.edges, t.accepting, t.state_names) == (2, [[(A, 1)], [(Guard.true(), 1)]],
                                                                   frozenset({1}), ["s0", "s1"])
    empty = trim(Buchi(("a",), 2, 0, frozenset(), [[(A, 1)], [(A, 1)]], None, ["s0", "s1"]))
    assert (empty.num_states, empty.edges, empty.accepting) == (1, [[]], frozenset())


def test_bisimulation_quotient_joins_guards_into_the_merged_class():
    b = Buchi(("a", "b"), 3, 0, frozenset({1, 2}), [[(A, 1), (B, 2)], [(A, 1)], [(A, 2)]], None, None)
    q = bisimulation_quotient(b)
    assert q.num_states == 2 and q.accepting == frozenset({1})
    assert q.edges[0] == [(A | B, 1)] and q.edges[1] == [(A, 1)]


def test_boolmin_round_trip_keeps_the_letters():
    atoms = ("a", "b", "c")
    for mask in range(0, 1 << 8, 7):  # letter l: atoms[i] true iff bit i of l
        g = mask_to_guard(mask, atoms)
        assert letters_mask(g, atoms) == mask
        for letter in range(8):
            assert g({a for i, a in enumerate(atoms) if letter >> i & 1}) == bool(mask >> letter & 1)
    assert str(mask_to_guard(letters_mask(Guard.cube(["a"]) | Guard.cube(["a"], ["b"]), atoms), atoms)) == "a"


def test_gf_is_two_state_deterministic_with_an_accepting_self_loop():
    """The planning shape of GF a: 0 -!a-> 0, 0 -a-> 1 (accepting), 1 -a-> 1, 1 -!a-> 0."""
    from taskupdate_ros.ltl import translate

    b = translate("GF r1", backend="builtin")
    assert b.num_states == 2 and b.is_deterministic()
    (acc,) = b.accepting
    loops = [g for g, t in b.edges[acc] if t == acc]
    assert [str(g) for g in loops] == ["r1"]
    for src in range(2):
        assert {str(g) for g, _ in b.edges[src]} == {"r1", "!r1"}


def test_merge_parallel_unions_the_marks_letter_by_letter():
    from taskupdate_ros.ltl.buchi import Guard
    from taskupdate_ros.ltl.tgba import Tgba

    t = Tgba(("a", "b"), 2)
    t.edges = [[(t.guard_number(Guard.literal("a")), 0, 0b01), (t.guard_number(Guard.true()), 0, 0b00),
                (t.guard_number(Guard.literal("b")), 0, 0b10)]]
    t.names = ["q"]
    t.merge_parallel()
    got = {(str(t.guards[g]), m) for g, _, m in t.edges[0]}
    assert got == {("a & b", 0b11), ("a & !b", 0b01), ("!a & b", 0b10), ("!a & !b", 0b00)}


def test_merge_parallel_leaves_single_edges_and_equal_marks_alone():
    from taskupdate_ros.ltl.buchi import Guard
    from taskupdate_ros.ltl.tgba import Tgba

    t = Tgba(("a",), 1)
    t.edges = [[(t.guard_number(Guard.literal("a")), 0, 1), (t.guard_number(Guard.true()), 1, 0)], []]
    before = [list(r) for r in t.edges]
    t.merge_parallel()
    assert t.edges == before


@pytest.mark.parametrize("text, states", [
    ("Xc -> F X c", 1),  # valid: one accepting state with a true self-loop
    ("F a & F b", 4),
    ("a U b", 2),
    ("G a", 1),
    ("F(a & X !a)", 3),
    ("G(a -> X b) & F c", 4),
])
def test_obligations_get_their_minimal_weak_deterministic_automaton(text, states):
    from taskupdate_ros.ltl import holds, parse, translate
    from taskupdate_ros.ltl.translate import _pipeline
    from taskupdate_ros.ltl.wdba import minimize_wdba

    f = parse(text)
    b = translate(f, backend="builtin")
    assert b.is_deterministic() and b.num_states == states, str(b)
    w = minimize_wdba(_pipeline(f), lambda: _pipeline(parse(f"!({text})")))
    assert w is not None and w.num_states == states
    letters = [frozenset(), frozenset("a"), frozenset("b"), frozenset("c"), frozenset("abc")]
    for u in ([], [letters[1]], [letters[2], letters[0]]):
        for v in ([letters[0]], [letters[1], letters[2]], [letters[4]], [letters[3], letters[1]]):
            assert b.accepts_lasso(u, v) == holds(f, u, v)


@pytest.mark.parametrize("text", ["GF a", "FG a", "G(a -> F b)"])
def test_wdba_refuses_languages_that_are_not_obligations(text):
    from taskupdate_ros.ltl import parse
    from taskupdate_ros.ltl.translate import _pipeline
    from taskupdate_ros.ltl.wdba import minimize_wdba

    assert minimize_wdba(_pipeline(parse(text)), lambda: _pipeline(parse(f"!({text})"))) is None


@pytest.mark.parametrize("text, reduced", [
    ("G(p0 & XF(p1 & XF p2))", "G p0 & GF p1 & GF p2"),
    ("GF a | GF b", "GF(a | b)"),
    ("FG a & FG b", "FG(a & b)"),
    ("F a | F b", "F(a | b)"),
    ("X GF a", "GF a"),
    ("G(F a & F b)", "GF a & GF b"),
    ("F(a | GF b)", "F a | GF b"),
    ("X a U X b", "X(a U b)"),
    ("X(a U b) | X(!a R !b)", "1"),
    ("a | F a", "F a"),
    ("a & F a", "a"),
    ("a | G a", "a"),
    ("a U F b", "F b"),
    ("a M GF b", "F a & GF b"),
    ("a R G b", "G b"),
    ("a W FG b", "G a | FG b"),
    ("G X(d M F d)", "GF d"),  # corpus random.tsv row 828 (3 states, Spot's 2; now 2)
])
def test_temporal_reduce_rules(text, reduced):
    from taskupdate_ros.ltl import parse
    from taskupdate_ros.ltl.rewrite import nnf, temporal_reduce

    assert temporal_reduce(nnf(parse(text))) == parse(reduced)


@pytest.mark.parametrize("text, states", [
    ("G(p0 -> G(p1 -> F p2))", 3),  # degeneralization counts the marks of the edge entering an SCC (was 4)
    ("GF p0 -> GF p1", 3),  # lift_suspended: F(G !p0 | GF p1) waits in one state (was 5), merge_states (was 4)
    ("!(GF p0 <-> GF p1)", 5),  # e1 | e2 = F(e1 | e2) (was 7)
    ("!(G p2 | G p0 | (G(p0 | GF p1) & G(p2 | GF !p1)))", 6),  # absorption (was 11)
    ("G(p0 -> (!p1 U (p1 U (!p1 U (p1 U (p1 & p2))))))", 5),  # relax_acceptance (was 6)
    ("G((!p0 & p1 & !p2 & !p3 & !p4) -> F(!p5 & !p6 & !p7 & !p8))", 2),  # free initial state merged (was 3)
])
def test_spot_sized_automata_keep_the_language(text, states):
    """Rows of Spot's pattern corpus where the translator had more states than Spot's ``ltl2tgba -B`` (now
    as many), each automaton checked on every lasso up to 2 + 2 letters against the direct semantics."""
    from helpers.lassos import all_lassos

    from taskupdate_ros.ltl import holds, parse, translate

    f = parse(text)
    b = translate(f, backend="builtin")
    assert b.num_states == states
    atoms = sorted(f.atoms())
    if len(atoms) > 3:  # letters over the atoms the automaton reads (the others only change irrelevant atoms)
        atoms = atoms[:2] + atoms[-2:]
    for u, v in all_lassos(atoms, 2, 2):
        assert b.accepts_lasso(u, v) == holds(f, u, v), (text, u, v)


def test_lift_suspended_and_absorption_rules():
    from taskupdate_ros.ltl import parse
    from taskupdate_ros.ltl.rewrite import lift_suspended, nnf, temporal_reduce

    assert lift_suspended(parse("FG a | GF b")) == parse("F(G a | GF b)")
    assert lift_suspended(parse("GF a & FG b | FG c")) == parse("F(G c | G(F a & FG b))")  # bottom-up
    assert lift_suspended(parse("G a & FG b & c")) == parse("c & G(a & FG b)")
    assert lift_suspended(parse("F a | b")) == parse("F a | b")  # b is not eventual
    assert temporal_reduce(nnf(parse("a & (a & b | c)"))) == parse("a & (b | c)")
    assert temporal_reduce(nnf(parse("a | (a | b) & c"))) == parse("a | (b & c)")
    assert temporal_reduce(nnf(parse("a & (a | c)"))) == parse("a")


def test_relax_acceptance_only_where_every_cycle_meets_another_accepting_state():
    from taskupdate_ros.ltl.reduce import relax_acceptance

    t = Guard.true()
    # 0 -a-> 1 (accepting) -1-> 2 -1-> 0, 2 -b-> 2 and 3 like 2 but accepting: 3's cycles (3 -1-> 0 -a-> 1 ..)
    # all pass 1, so it loses its acceptance; 1 keeps it (the cycle 0 1 2 0 has no other accepting state)
    b = Buchi(("a", "b"), 4, 0, frozenset({1, 3}), [[(A, 1)], [(t, 2), (t, 3)], [(t, 0), (B, 2)], [(t, 0), (B, 2)]],
              None, None)
    r = relax_acceptance(b)
    assert r.accepting == frozenset({1})
    assert bisimulation_quotient(r).num_states == 3
    # a self-loop is a cycle: an accepting state with one keeps its acceptance
    loop = Buchi(("a",), 2, 0, frozenset({1}), [[(A, 1), (A, 0)], [(A, 1)]], None, None)
    assert relax_acceptance(loop).accepting == frozenset({1})
