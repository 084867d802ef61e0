"""Formula objects (immutability, hashing, printing, atoms, NNF, simplification) and the lasso semantics."""

import pytest

from taskupdate_ros.ltl import Formula, holds, nnf, parse, simplify
from taskupdate_ros.ltl.formula import And, F, G, Or, ap

A, B = frozenset({"a"}), frozenset({"b"})
AB, E = frozenset({"a", "b"}), frozenset()


def test_immutable_and_hashable():
    f = parse("G(a -> F b)")
    with pytest.raises(AttributeError):
        f.op = "F"  # type: ignore[misc]
    assert {f, parse("G(a -> F b)"), parse("G (a->F b)")} == {f}
    assert isinstance(f, Formula)
    assert f == parse(str(f))


@pytest.mark.parametrize(
    "text, printed",
    [
        ("a U (b U c)", "a U b U c"),
        ("(a U b) U c", "(a U b) U c"),
        ("a & (b | c)", "a & (b | c)"),
        ("(a -> b) -> c", "(a -> b) -> c"),
        ("a -> (b -> c)", "a -> b -> c"),
        ("(a xor b) xor c", "a xor b xor c"),
        ("a xor (b xor c)", "a xor (b xor c)"),
        ("G(F(room1 & scan))", "GF(room1 & scan)"),
        ("F room1", "F room1"),
        ("!(a U b)", "!(a U b)"),
        ("(!a) U b", "!a U b"),
        ("F(a) U b", "F a U b"),
        ('"pick up" & a', '"pick up" & a'),
        ('"F" | Fa', '"F" | F a'),
        ('"Fa" | F1', '"Fa" | F1'),
        ("true & false", "1 & 0"),
    ],
)
def test_printing_is_spot_syntax_with_minimal_parentheses(text, printed):
    f = parse(text)
    assert str(f) == printed
    assert parse(printed) == f


def test_atoms():
    assert parse("GF(room1 & scan) & !drop_off U x").atoms() == {"room1", "scan", "drop_off", "x"}
    assert parse("1 U 0").atoms() == frozenset()


def test_atom_name():
    assert ap("room1").atom_name == "room1"
    with pytest.raises(ValueError, match="not an atomic proposition"):
        _ = parse("F room1").atom_name


def test_rewrites_stay_importable_from_formula():
    from taskupdate_ros.ltl import formula, rewrite

    assert formula.nnf is rewrite.nnf is nnf and formula.simplify is rewrite.simplify is simplify
    with pytest.raises(AttributeError):
        _ = formula.no_such_name


def test_nnf():
    assert nnf(parse("!(a U b)")) == parse("!a R !b")
    assert nnf(parse("!(a W b)")) == parse("!a M !b")
    assert nnf(parse("!G F a")) == parse("FG !a")
    assert nnf(parse("!X a")) == parse("X !a")
    assert nnf(parse("a -> b")) == parse("!a | b")
    assert nnf(parse("!(a & !b)")) == parse("!a | b")
    assert nnf(parse("a <-> b")) == parse("(a & b) | (!a & !b)")
    assert nnf(parse("a xor b")) == parse("(a & !b) | (!a & b)")


@pytest.mark.parametrize(
    "text, simplified",
    [
        ("F F a", "F a"),
        ("G G a", "G a"),
        ("a & a", "a"),
        ("a | a | b", "a | b"),
        ("a & 1", "a"),
        ("a & 0", "0"),
        ("a | 1", "1"),
        ("a & !a", "0"),
        ("a | !a", "1"),
        ("!!a", "a"),
        ("X 1", "1"),
        ("F 0", "0"),
        ("G 1", "1"),
        ("a U 1", "1"),
        ("1 U a", "F a"),
        ("0 R a", "G a"),
        ("a U a", "a"),
        ("a W 0", "G a"),
        ("1 M a", "a"),
        ("a M 1", "F a"),
        ("F G F a", "GF a"),
        ("G F G a", "FG a"),
        ("b U F a", "F a"),
        ("b R G a", "G a"),
        ("1 -> a", "a"),
        ("a -> 0", "!a"),
        ("a <-> a", "1"),
        ("a xor a", "0"),
        ("F F (a & a)", "F a"),
    ],
)
def test_simplifications(text, simplified):
    assert simplify(parse(text)) == parse(simplified)


def test_constructors_flatten():
    a, b, c = ap("a"), ap("b"), ap("c")
    assert And(a, And(b, c)) == And(And(a, b), c) == parse("a & b & c")
    assert Or(a) is a
    assert str(F(G(a))) == "FG a"


# -- semantics hand cases -------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, prefix, cycle, expected",
    [
        ("a", [A], [E], True),
        ("a", [], [E, A], False),
        ("X a", [E], [A], True),
        ("X a", [E, E], [A], False),
        ("X X a", [], [E, A], False),  # positions 0 1 0 1 ...: a at 1, X X a looks at 2 = 0
        ("X X a", [], [A, E], True),
        ("F a", [], [E], False),
        ("F a", [E, E, E], [E, A], True),
        ("G a", [A, A], [A], True),
        ("G a", [A, A], [A, E], False),
        ("GF a", [A, A], [E], False),  # a only in the prefix
        ("GF a", [], [E, E, A], True),
        ("FG a", [E, E], [A], True),
        ("FG a", [], [A, E], False),
        ("a U b", [A, A], [B], True),
        ("a U b", [A, E], [B], False),
        ("a U b", [], [A], False),  # b never comes
        ("a W b", [], [A], True),  # weak: a forever is enough
        ("a W b", [A, E], [B], False),
        ("a R b", [], [B], True),  # b forever
        ("a R b", [B, AB], [E], True),  # released by a & b
        ("a R b", [B, A], [E], False),  # b must hold when a releases
        ("a M b", [], [B], False),  # strong release: a & b must come
        ("a M b", [B, AB], [E], True),
        ("G(a -> F b)", [], [A, E, B], True),
        ("G(a -> F b)", [B], [A, E], False),
        ("a xor b", [A], [E], True),
        ("a <-> b", [AB], [E], True),
        ("!(a U b) <-> (!a R !b)", [A], [E, B], True),
    ],
)
def test_semantics_hand_cases(text, prefix, cycle, expected):
    assert holds(text, prefix, cycle) is expected


def test_semantics_letters_may_carry_extra_atoms():
    assert holds("F a", [], [frozenset({"a", "unrelated"})])


def test_semantics_needs_a_cycle():
    with pytest.raises(ValueError):
        holds("a", [A], [])
