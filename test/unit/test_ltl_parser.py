"""Parser: Spot's precedence and associativity, aliases, quoted atoms, constants, errors with columns."""

import pytest

from taskupdate_ros.errors import LTLSyntaxError, TaskUpdateError
from taskupdate_ros.ltl import parse
from taskupdate_ros.ltl.formula import (
    FALSE,
    TRUE,
    And,
    Equiv,
    F,
    G,
    Implies,
    M,
    Not,
    Or,
    R,
    U,
    W,
    X,
    Xor,
    ap,
)

a, b, c, d = ap("a"), ap("b"), ap("c"), ap("d")


@pytest.mark.parametrize(
    "text, expected",
    [
        # & binds tighter than xor, xor tighter than |, | tighter than -> and <->
        ("a | b & c", Or(a, And(b, c))),
        ("a & b | c", Or(And(a, b), c)),
        ("a | b xor c", Or(a, Xor(b, c))),
        ("a xor b & c", Xor(a, And(b, c))),
        ("a xor b | c", Or(Xor(a, b), c)),
        ("a -> b | c", Implies(a, Or(b, c))),
        ("a | b -> c", Implies(Or(a, b), c)),
        # -> and <-> share a level and are right associative
        ("a -> b -> c", Implies(a, Implies(b, c))),
        ("a <-> b -> c", Equiv(a, Implies(b, c))),
        ("a -> b <-> c", Implies(a, Equiv(b, c))),
        ("(a -> b) -> c", Implies(Implies(a, b), c)),
        # xor is left associative
        ("a xor b xor c", Xor(Xor(a, b), c)),
        # U R W M: tighter than &, right associative, one level
        ("a U b & c", And(U(a, b), c)),
        ("a & b U c", And(a, U(b, c))),
        ("a U b U c", U(a, U(b, c))),
        ("a U b R c", U(a, R(b, c))),
        ("a W b M c", W(a, M(b, c))),
        ("(a U b) U c", U(U(a, b), c)),
        # prefix operators bind tightest
        ("!a U b", U(Not(a), b)),
        ("F a U b", U(F(a), b)),
        ("X a & b", And(X(a), b)),
        ("G F a", G(F(a))),
        ("GF a", G(F(a))),
        ("XXF a", X(X(F(a)))),
        ("!F a", Not(F(a))),
        ("F(a U b)", F(U(a, b))),
        ("G(a -> F b)", G(Implies(a, F(b)))),
        # n-ary & and | are flat
        ("a & (b & c)", And(a, b, c)),
        ("(a | b) | c", Or(a, b, c)),
    ],
)
def test_precedence_and_associativity(text, expected):
    assert parse(text) == expected


@pytest.mark.parametrize(
    "text, expected",
    [
        ("[] <> a", G(F(a))),
        ("[]<>a", G(F(a))),
        ("a && b || c", Or(And(a, b), c)),
        ("a /\\ b \\/ c", Or(And(a, b), c)),
        ("a => b", Implies(a, b)),
        ("a --> b", Implies(a, b)),
        ("a <=> b", Equiv(a, b)),
        ("a <--> b", Equiv(a, b)),
        ("a ^ b", Xor(a, b)),
        ("~a", Not(a)),
        ("a V b", R(a, b)),
        ("a + b", Or(a, b)),
    ],
)
def test_aliases(text, expected):
    assert parse(text) == expected


@pytest.mark.parametrize(
    "text, expected",
    [("true", TRUE), ("false", FALSE), ("1", TRUE), ("0", FALSE), ("TRUE", TRUE), ("F 1", F(TRUE)),
     ("a U 0", U(a, FALSE))],
)
def test_constants(text, expected):
    assert parse(text) == expected


def test_atoms_identifiers_and_quoted():
    f = parse('F("pick up" & room1) & G use_camera & "a b" U x_2')
    assert f.atoms() == {"pick up", "room1", "use_camera", "a b", "x_2"}
    assert parse('"F"') == ap("F")  # a quoted operator name is an atom
    assert parse('"true"') == ap("true")
    assert parse('"Foo"') == ap("Foo")
    assert parse("a\n&\tb") == And(a, b)  # any whitespace


def test_error_column_and_message_for_missing_operand():
    with pytest.raises(LTLSyntaxError) as e:
        parse("F(room1 & )")
    assert e.value.column == 11
    assert "expected a formula" in str(e.value)
    assert "column 11" in str(e.value)
    assert isinstance(e.value, TaskUpdateError)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "text, column, fragment",
    [
        ("", 1, "expected a formula"),
        ("   ", 4, "expected a formula"),
        ("a &", 4, "expected a formula"),
        ("a U", 4, "expected a formula"),
        ("!", 2, "expected a formula"),
        ("(a", 3, "expected ')'"),
        ("a)", 2, "unexpected ')'"),
        ("a b", 3, "unexpected 'b'"),
        ('"abc', 1, "unterminated"),
        ("a # b", 3, "unexpected character"),
        ("F 2", 3, "number"),
        ("()", 3, "expected a formula"),  # () is Spot's X
        ("( )", 3, "expected a formula"),
    ],
)
def test_errors(text, column, fragment):
    with pytest.raises(LTLSyntaxError) as e:
        parse(text)
    assert e.value.column == column, str(e.value)
    assert fragment in str(e.value)


def test_parse_accepts_formula_objects():
    f = parse("a U b")
    assert parse(f) is f


@pytest.mark.parametrize("text", ["(" * 5000 + "a" + ")" * 5000, "!" * 5000 + "a", " U ".join(["a"] * 5000)])
def test_absurd_nesting_is_a_syntax_error_not_a_crash(text):
    with pytest.raises(LTLSyntaxError) as e:
        parse(text)
    assert "nested too deeply" in str(e.value)


def test_deep_but_reasonable_nesting_parses():
    f = parse("(" * 60 + "a" + ")" * 60 + " & " + "X" * 60 + " b")
    assert f.depth() == 62
    assert parse(" & ".join(f"F p{i}" for i in range(2000))).atoms() == {f"p{i}" for i in range(2000)}


@pytest.mark.parametrize(
    "text, expected",
    [
        # Spot's lexer: an identifier starting with F, G or X (not followed by a digit) starts with an operator
        ("GFa", G(F(a))),
        ("XXp", X(X(ap("p")))),
        ("Fa & Xb", And(F(a), X(b))),
        ("Foo", F(ap("oo"))),
        ("FGXa", F(G(X(a)))),
        ("GFroom1", G(F(ap("room1")))),
        ("F1", ap("F1")),
        ("X0a", ap("X0a")),
        ("XF1", X(ap("F1"))),
        ("Gate", G(ap("ate"))),
        ("room1", ap("room1")),
        ("pick_up", ap("pick_up")),
        ("a.b", ap("a.b")),
        # other letters start atoms (aUb is one atom) except right after an atom or ')'
        ("aUb", ap("aUb")),
        ("Ua", ap("Ua")),
        ("a Ub", U(a, b)),
        ("(a)Ub", U(a, b)),
        ("a Wb", W(a, b)),
        ("a Mb", M(a, b)),
        ("a Rb", R(a, b)),
        ("a Vb", R(a, b)),
        ("a UFXb", U(a, F(X(b)))),
        ("a U Gb", U(a, G(b))),
        ("xorb", ap("xorb")),
        ("trueish", ap("trueish")),
        ("TRUE", TRUE),
        ("False", FALSE),
        # Spin's syntax
        ("[]<>a && !b || c", Or(And(G(F(a)), Not(b)), c)),
        ("a V b", R(a, b)),
        ("()a", X(a)),
        # Spot's UTF-8 operators and postfix negation
        ("□◇a", G(F(a))),
        ("○a ∧ ¬b ∨ c", Or(And(X(a), Not(b)), c)),
        ("a → b ↔ c", Implies(a, Equiv(b, c))),
        ("a ⊕ b", Xor(a, b)),
        ("a\u0305 U b", U(Not(a), b)),
        ("◇a\u0305", F(Not(a))),
        ("a=0 U b=1", U(Not(a), b)),
        ("p=0UFXq=1", U(Not(ap("p")), F(X(ap("q"))))),
        # quoted atoms stay atoms, with escapes
        ('"GFa"', ap("GFa")),
        ('X"F"', X(ap("F"))),
        ('"a\\"b"', ap('a"b')),
    ],
)
def test_spot_lexer(text, expected):
    assert parse(text) == expected


@pytest.mark.parametrize("name", ["F", "GX", "Foo", "X1", "F1a", "a.b", "xor", "U", "true", "FALSE", 'q"x', "a\\b",
                                  "first_match", "M1", "room1", "Room", "_x", ".x", "a b", "trueish"])
def test_printing_round_trips_every_atom_name(name):
    from taskupdate_ros.ltl.buchi import Guard
    from taskupdate_ros.ltl.formula import quote_atom

    f = And(ap(name), X(ap(name)), U(ap(name), F(ap(name))))
    assert parse(str(f)) == f
    g = Guard.cube([name], ["other"])
    assert quote_atom(name) in str(g).split(" & ")
    assert set(parse(str(g)).children) == {ap(name), Not(ap("other"))}


@pytest.mark.parametrize("text, word", [("F & a", "F"), ("GX", "GX"), ("a U X", "X"), ("(G) | a", "G")])
def test_operator_letters_used_as_a_name_get_a_hint(text, word):
    with pytest.raises(LTLSyntaxError) as e:
        parse(text)
    assert "expected a formula" in str(e.value)
    assert f'quoted: "{word}"' in str(e.value)
    assert "\n" not in str(e.value)
