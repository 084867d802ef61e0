"""The translator's stage helpers: quotient numbering, bisimulation refinement, edge joining, trim, boolmin."""

import operator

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
