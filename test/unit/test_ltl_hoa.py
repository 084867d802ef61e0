"""HOA v1: exporter output against hand-checked texts, the specification's examples, round trips."""

import random

import pytest
from helpers.lassos import all_lassos

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.ltl import Buchi, Guard, from_hoa, holds, parse, to_hoa, translate
from taskupdate_ros.ltl.formula import ap, make
from taskupdate_ros.ltl.hoa import HOAError, split_hoa

# -- examples copied from the HOA specification (adl.github.io/hoaf, section "Examples") -----------

SPEC_WRING_GFA = """HOA: v1
name: "GFa"
States: 2
Start: 0
Start: 1
acc-name: Buchi
Acceptance: 1 Inf(0)
AP: 1 "a"
--BODY--
State: [0] 0 {0}
  0 1
State: [!0] 1
  0 1
--END--
"""

SPEC_TBA_GFA = """HOA: v1
States: 3
Start: 0
acc-name: Buchi
Acceptance: 1 Inf(0)
AP: 1 "a"
--BODY--
State: 0
 [0] 1
 [!0]  2
State: 1  /* former state 0 */
 [0] 1 {0}
 [!0] 2 {0}
State: 2  /* former state 1 */
 [0] 1
 [!0] 2
--END--
"""

SPEC_MIXED = """HOA: v1
name: "GFa | G(b <-> Xa)"
Start: 0
acc-name: Buchi
Acceptance: 1 Inf(0)
AP: 2 "a" "b"
properties: explicit-labels trans-labels
--BODY--
State: 0
 [t] 1
 [1] 2
 [!1] 3
State: 1 "GFa"
 [0] 1 {0}
 [!0] 1
State: 2 "a & G(b <-> Xa)" {0}
 [0&1] 2
 [0&!1] 3
State: 3 "!a & G(b <-> Xa)" {0}
 [!0&1] 2
 [!0&!1] 3
--END--
"""

SPEC_MIXED_TRANS = """HOA: v1
name: "GFa | G(b <-> Xa)"
Start: 0
acc-name: Buchi
Acceptance: 1 Inf(0)
AP: 2 "a" "b"
properties: explicit-labels trans-labels trans-acc
--BODY--
State: 0
 [t] 1
 [1] 2
 [!1] 3
State: 1 "GFa"
 [0] 1 {0}
 [!0] 1
State: 2 "a & G(b <-> Xa)"
 [0&1] 2 {0}
 [0&!1] 3 {0}
State: 3 "!a & G(b <-> Xa)"
 [!0&1] 2 {0}
 [!0&!1] 3 {0}
--END--
"""

SPEC_TGBA_ALIASES = """HOA: v1
name: "GFa & GF(b & c)"
States: 1
Start: 0
acc-name: generalized-Buchi 2
Acceptance: 2 (Inf(0) & Inf(1))
AP: 3 "a" "b" "c"
Alias: @a 0
Alias: @bc 1 & 2
--BODY--
State: 0
[!@a & !@bc] 0
[@a & !@bc]  0 {0}
[!@a & @bc]  0 {1}
[@a & @bc]   0 {0 1}
--END--
"""

SPEC_ALTERNATING = """HOA: v1
name: "(Fa & G(b&Xc)) | c"
States: 4
Start: 0&2
Start: 3
acc-name: co-Buchi
Acceptance: 1 Fin(0)
AP: 3 "a" "b" "c"
properties: univ-branch
--BODY--
State: 0 "Fa"
[t] 0 {0}
[0] 1
State: 1 "true"
[t] 1
State: 2 "G(b&Xc)"
[1] 2&3
State: 3 "c"
[2] 1
--END--
"""

# What our exporter must print for the Wring example once read: the two initial states become a fresh
# initial state 2 with the union of their edges, and the state labels move onto the outgoing edges, exactly
# the transformation the specification describes next to that example (checked by hand).
EXPECTED_WRING_EXPORT = """HOA: v1
name: "GFa"
States: 3
Start: 2
AP: 1 "a"
acc-name: Buchi
Acceptance: 1 Inf(0)
properties: trans-labels explicit-labels state-acc
--BODY--
State: 0 {0}
[0] 0
[0] 1
State: 1
[!0] 0
[!0] 1
State: 2
[0] 0
[0] 1
[!0] 0
[!0] 1
--END--
"""


def test_exporter_hand_checked_gfa():
    a = "a"
    b = Buchi(("a",), 2, 0, frozenset({1}),
              [[(Guard.literal(a, False), 0), (Guard.literal(a), 1)],
               [(Guard.literal(a, False), 0), (Guard.literal(a), 1)]], formula="GF a")
    assert to_hoa(b) == (
        'HOA: v1\nname: "GF a"\nStates: 2\nStart: 0\nAP: 1 "a"\nacc-name: Buchi\nAcceptance: 1 Inf(0)\n'
        "properties: trans-labels explicit-labels state-acc\n--BODY--\n"
        "State: 0\n[!0] 0\n[0] 1\nState: 1 {0}\n[!0] 0\n[0] 1\n--END--\n")
    assert to_hoa(b, name='say "hi"').splitlines()[1] == 'name: "say \\"hi\\""'


def test_exporter_labels_true_and_conjunctions():
    b = Buchi(("p", "q"), 1, 0, frozenset({0}),
              [[(Guard.true(), 0), (Guard.cube(["q"], ["p"]) | Guard.cube(["p", "q"]), 0)]])
    body = to_hoa(b).split("--BODY--\n")[1]
    assert body == "State: 0 {0}\n[t] 0\n[0&1 | !0&1] 0\n--END--\n"  # '&' binds tighter than '|' in HOA
    b2 = Buchi(("p", "q"), 1, 0, frozenset(), [[(Guard.cube(["q"], ["p"]) | Guard.literal("p", False), 0)]])
    assert "[!0] 0" in to_hoa(b2)
    b3 = Buchi(("p", "q"), 1, 0, frozenset(), [[(Guard.cube(["q"], ["p"]), 0)]])
    assert "[!0&1] 0" in to_hoa(b3)


def test_spec_wring_example_import_and_export():
    b = from_hoa(SPEC_WRING_GFA)
    assert b.num_states == 3 and b.initial == 2 and b.accepting == {0}
    assert to_hoa(b) == EXPECTED_WRING_EXPORT
    for u, v in all_lassos(["a"], 3, 3):
        assert b.accepts_lasso(u, v) == holds("GF a", u, v)


@pytest.mark.parametrize("text, formula", [(SPEC_WRING_GFA, "GF a"), (SPEC_TBA_GFA, "GF a"),
                                           (SPEC_MIXED, "GF a | G(b <-> X a)"),
                                           (SPEC_MIXED_TRANS, "GF a | G(b <-> X a)")])
def test_spec_buchi_examples_accept_the_language_of_their_name(text, formula):
    b = from_hoa(text)
    atoms = sorted(parse(formula).atoms())
    for u, v in all_lassos(atoms):
        assert b.accepts_lasso(u, v) == holds(formula, u, v), (u, v)
    # and survive a round trip through our exporter
    b2 = from_hoa(to_hoa(b))
    for u, v in all_lassos(atoms):
        assert b2.accepts_lasso(u, v) == b.accepts_lasso(u, v)


def test_implicit_labels_follow_ltl2dstar_order():
    text = 'HOA: v1\nStates: 2\nStart: 0\nAcceptance: 1 Inf(0)\nAP: 1 "a"\n--BODY--\n' \
           "State: 0\n 0 1\nState: 1 {0}\n 0 1\n--END--\n"
    b = from_hoa(text)  # letter 0 = {} -> 0, letter 1 = {a} -> 1: this is GF a
    for u, v in all_lassos(["a"]):
        assert b.accepts_lasso(u, v) == holds("GF a", u, v)


def test_acceptance_t_and_f():
    t = from_hoa('HOA: v1\nStates: 1\nStart: 0\nAcceptance: 0 t\nAP: 1 "a"\n--BODY--\nState: 0\n[0] 0\n--END--\n')
    assert t.accepting == {0} and t.accepts_lasso([], [frozenset({"a"})])
    f = from_hoa('HOA: v1\nStates: 1\nStart: 0\nAcceptance: 0 f\nAP: 0\n--BODY--\nState: 0\n[t] 0\n--END--\n')
    assert not f.accepting and not f.accepts_lasso([], [frozenset()])


@pytest.mark.parametrize("text, fragment", [
    (SPEC_TGBA_ALIASES, "only Büchi acceptance"),
    (SPEC_ALTERNATING, "alternating"),
    ("HOA: v1\nStates: 1\n--BODY--\n--END--\n", "Acceptance"),
    ('HOA: v1\nStates: 1\nStart: 0\nAcceptance: 1 Inf(0)\nAP: 1 "a"\n--BODY--\nState: 0\n[3] 0\n--END--\n',
     "out of range"),
    ('HOA: v1\nStates: 1\nStart: 0\nAcceptance: 1 Inf(0)\nAP: 1 "a"\n--BODY--\nState: 0\n[0] 0\n', "--END--"),
    ("HOA: v1\nStart: 0\nAcceptance: 1 Inf(0)\nFrobnicate: 3\n--BODY--\n--END--\n", "unsupported header"),
    ("not hoa at all", "expected"),
])
def test_bad_hoa_is_a_clean_error(text, fragment):
    with pytest.raises(HOAError) as e:
        from_hoa(text)
    assert fragment in str(e.value)
    assert isinstance(e.value, TaskUpdateError)


def test_aliases_are_expanded():
    text = ('HOA: v1\nStates: 1\nStart: 0\nAcceptance: 1 Inf(0)\nAP: 2 "a" "b"\nAlias: @ab 0 & 1\n'
            "--BODY--\nState: 0 {0}\n[@ab] 0\n--END--\n")
    b = from_hoa(text)
    assert b.accepts_lasso([], [frozenset({"a", "b"})])
    assert not b.accepts_lasso([], [frozenset({"a"})])


def _random_formula(rng, atoms, depth):
    if depth == 0 or rng.random() < 0.2:
        return ap(rng.choice(atoms))
    op = rng.choice(["!", "X", "F", "G", "&", "|", "->", "<->", "xor", "U", "R", "W", "M"])
    if op in ("!", "X", "F", "G"):
        return make(op, _random_formula(rng, atoms, depth - 1))
    return make(op, _random_formula(rng, atoms, depth - 1), _random_formula(rng, atoms, depth - 1))


def test_round_trip_accepts_the_same_lasso_words():
    rng = random.Random(7)
    atoms = ["a", "b", "pick up"]
    formulas = [_random_formula(rng, atoms, 4) for _ in range(60)]
    formulas += [parse(t) for t in ("GF(room1 & scan & use_camera)", "F a & G !b", "1", "0", '"pick up" U b')]
    checked = 0
    for f in formulas:
        b = translate(f, backend="builtin")
        text = to_hoa(b)
        b2 = from_hoa(text)
        assert b2.num_states == b.num_states and b2.atoms == b.atoms and b2.formula == str(f)
        assert to_hoa(b2) == text  # the exporter is a fixpoint of import/export
        for _ in range(25):
            u = [frozenset(x for x in atoms if rng.random() < 0.5) for _ in range(rng.randint(0, 3))]
            v = [frozenset(x for x in atoms if rng.random() < 0.5) for _ in range(rng.randint(1, 3))]
            assert b2.accepts_lasso(u, v) == b.accepts_lasso(u, v) == holds(f, u, v)
            checked += 1
    assert checked == 65 * 25


def test_split_stream_of_automata():
    texts = [to_hoa(translate(f, backend="builtin")) for f in ("F a", "G b", "a U b")]
    parts = split_hoa("".join(texts))
    assert parts == texts
    assert [from_hoa(p).formula for p in parts] == ["F a", "G b", "a U b"]
