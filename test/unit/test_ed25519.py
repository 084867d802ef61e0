"""One Ed25519 verdict whatever library a robot has (taskupdate_ros.security.ed25519; issue 23 item 3).

libsodium (PyNaCl) and OpenSSL (cryptography) differ on edge cases no honest signer produces (Chalkias et al.,
"Taming the many EdDSAs", 2020): small-order A or R, non-canonical encodings.  The package's rule is libsodium's
(the stricter); its OpenSSL path refuses the same encodings first.  The corpus below is built here, from the
curve's arithmetic (RFC 8032 5.1), and each case's expected verdict is computed by a reference written from the
rule (:func:`expected`), not taken from either library: the OpenSSL path is checked against it everywhere, the
libsodium path where PyNaCl imports.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import logging
import random
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey
from hypothesis import given, settings
from hypothesis import strategies as st

from taskupdate_ros.security import Signer, Verifier, canonical, ed25519, generate_team
from taskupdate_ros.security.keys import KeyError_, Team

try:
    import nacl.bindings  # noqa: F401

    HAVE_SODIUM = True
except ImportError:
    HAVE_SODIUM = False
needs_sodium = pytest.mark.skipif(not HAVE_SODIUM, reason="PyNaCl does not import: the libsodium path is absent")

P, L = ed25519.P, ed25519.L
D = -121665 * pow(121666, P - 2, P) % P
SQRT_M1 = pow(2, (P - 1) // 4, P)
IDENTITY = (0, 1, 1, 0)  # the identity, extended coordinates (X, Y, Z, T) with x = X/Z, y = Y/Z, xy = T/Z


def add(p: tuple, q: tuple) -> tuple:
    """RFC 8032 5.1.4 (complete addition on extended coordinates)."""
    a = (p[1] - p[0]) * (q[1] - q[0]) % P
    b = (p[1] + p[0]) * (q[1] + q[0]) % P
    c = 2 * p[3] * q[3] * D % P
    d = 2 * p[2] * q[2] % P
    e, f, g, h = b - a, d - c, d + c, b + a
    return (e * f % P, g * h % P, f * g % P, e * h % P)


def mul(k: int, p: tuple) -> tuple:
    r = IDENTITY
    while k:
        if k & 1:
            r = add(r, p)
        p, k = add(p, p), k >> 1
    return r


def neg(p: tuple) -> tuple:
    return (-p[0] % P, p[1], p[2], -p[3] % P)


def affine(p: tuple) -> tuple[int, int]:
    zi = pow(p[2], P - 2, P)
    return p[0] * zi % P, p[1] * zi % P


def same(p: tuple, q: tuple) -> bool:
    return affine(p) == affine(q)


def x_of(y: int, sign: int) -> int | None:
    """RFC 8032 5.1.3: the x with sign ``sign`` of the point with this y (mod p), or None."""
    u, v = (y * y - 1) % P, (D * y * y + 1) % P
    x = u * pow(v, 3, P) * pow(u * pow(v, 7, P), (P - 5) // 8, P) % P
    if (v * x * x - u) % P:
        x = x * SQRT_M1 % P
    if (v * x * x - u) % P:
        return None
    return P - x if x & 1 != sign and x else x


def point(y: int, sign: int = 0) -> tuple:
    x = x_of(y, sign)
    assert x is not None
    return (x, y % P, 1, x * y % P)


def enc(p: tuple, y_offset: int = 0) -> bytes:
    """The encoding of ``p``; ``y_offset`` = p: its non-canonical alias y + p (where that is below 2^255)."""
    x, y = affine(p)
    return ((y + y_offset) | ((x & 1) << 255)).to_bytes(32, "little")


def decode(b: bytes) -> tuple | None:
    """The point an encoding names, y taken mod p (as both libraries read it); x = 0 ignores the sign bit."""
    n = int.from_bytes(b, "little")
    y, sign = (n & ed25519.Y_MASK) % P, n >> 255
    x = x_of(y, sign)
    if x is None:
        x = x_of(y, 0)
        if x != 0:
            return None
    return (x, y, 1, x * y % P)


B = point(4 * pow(5, P - 2, P))


def small_order_points() -> list[tuple]:
    """The eight points of order dividing 8: the multiples of a point of order 8 (an x of y = 5 is on the curve
    (RFC 8032's 5.1.3 finds it), its prime-order part killed by [L])."""
    rng = random.Random(8)
    while True:
        q = decode(rng.randbytes(32))
        if q is not None:
            t = mul(L, q)
            if not same(mul(4, t), IDENTITY):
                return [mul(i, t) for i in range(8)]


TORSION = small_order_points()


def is_small(p: tuple) -> bool:
    return same(mul(8, p), IDENTITY)


def k_of(r: bytes, a: bytes, m: bytes) -> int:
    return int.from_bytes(hashlib.sha512(r + a + m).digest(), "little") % L


def expected(a: bytes, sig: bytes, m: bytes) -> bool:
    """The package's rule, written from the spec (RFC 8032 5.1.7, cofactorless, k reduced mod L) and libsodium's
    refusals (taskupdate_ros/security/ed25519.py's docstring): S < L; A canonical, not of small order; R not of
    small order; encode([S]B - [k]A) equals R's 32 bytes."""
    if len(a) != 32 or len(sig) != 64:
        return False
    r, s = sig[:32], int.from_bytes(sig[32:], "little")
    if s >= L or int.from_bytes(a, "little") & ed25519.Y_MASK >= P:
        return False
    pa, pr = decode(a), decode(r)
    if pa is None or is_small(pa) or (pr is not None and is_small(pr)):
        return False
    return enc(add(mul(s, B), neg(mul(k_of(r, a, m), pa)))) == r


@dataclass
class Case:
    name: str
    a: bytes
    sig: bytes
    m: bytes


def forge(a: bytes, a_secret: int, r: bytes, r_secret: int, m: bytes) -> tuple[bytes, bytes, bytes]:
    """(A, R || S, M) with S = r + k a (mod L) over the given encodings: good where A and R have prime order."""
    s = (r_secret + k_of(r, a, m) * a_secret) % L
    return a, r + s.to_bytes(32, "little"), m


def small_order_cases(rng: random.Random, msgs: list[bytes]) -> Iterator[tuple[str, tuple[bytes, bytes, bytes]]]:
    # small-order A and R, S = 0: [0]B = R + [k]A holds for about one in eight (A, R, message)
    for i, ta in enumerate(TORSION):
        for j, tr in enumerate(TORSION):
            for m in msgs[:3]:
                yield f"A=T{i} R=T{j} S=0", (enc(ta), enc(tr) + bytes(32), m)
    for _trial in range(3):
        a_secret = rng.randrange(1, L)
        prime_a = mul(a_secret, B)
        for i, t in enumerate(TORSION):
            mixed = enc(add(prime_a, t))  # a key with a small-order component (i > 0)
            for m in msgs:
                r_secret = rng.randrange(1, L)
                # R = rB (prime order) or rB + T_j (mixed); T_j alone (small order, r = 0)
                for j in (0, rng.randrange(1, 8)):
                    yield f"A=aB+T{i} R=rB+T{j}", forge(mixed, a_secret, enc(add(mul(r_secret, B), TORSION[j])),
                                                        r_secret, m)
                    yield f"A=aB+T{i} R=T{j}", forge(mixed, a_secret, enc(TORSION[j]), 0, m)
                # small-order A, prime-order R: S = r holds where [k]T_i = 0
                yield f"A=T{i} R=rB S=r", forge(enc(t), 0, enc(mul(r_secret, B)), r_secret, m)


def encoding_cases(rng: random.Random, msgs: list[bytes]) -> Iterator[tuple[str, tuple[bytes, bytes, bytes]]]:
    # non-canonical encodings y >= p: y = p + k for k in 0..18 (both sign bits) as A and as R; then the negative
    # zeros (x = 0 with the sign bit set: y = 1 and y = p - 1)
    raws = [(f"y(p+{k}) s{sign}", ((P + k) | (sign << 255)).to_bytes(32, "little")) for k in range(19)
            for sign in (0, 1)]
    raws += [(f"-0(y={name})", (y | (1 << 255)).to_bytes(32, "little")) for name, y in (("1", 1), ("p-1", P - 1))]
    for name, raw in raws:
        point_of = decode(raw)
        for m in msgs[:2]:
            a_secret, r_secret = rng.randrange(1, L), rng.randrange(1, L)
            yield f"R={name} A=aB", forge(enc(mul(a_secret, B)), a_secret, raw, r_secret, m)
            for j, t in enumerate(TORSION):
                yield f"A={name} R=T{j} S=0", (raw, enc(t) + bytes(32), m)
                yield f"R={name} A=T{j} S=0", (enc(t), raw + bytes(32), m)
            if point_of is not None and is_small(point_of):  # y = p (0), p + 1 (1), the zeros: it can hold
                yield f"A={name} R=rB S=r", forge(raw, 0, enc(mul(r_secret, B)), r_secret, m)


def scalar_cases(rng: random.Random, msgs: list[bytes]) -> Iterator[tuple[str, tuple[bytes, bytes, bytes]]]:
    # honest signatures and their S + nL (non-canonical S)
    for m in msgs:
        a_secret, r_secret = rng.randrange(1, L), rng.randrange(1, L)
        a, sig, _ = forge(enc(mul(a_secret, B)), a_secret, enc(mul(r_secret, B)), r_secret, m)
        yield "honest", (a, sig, m)
        s = int.from_bytes(sig[32:], "little")
        for n in range(1, 16):
            if s + n * L < 2**256:
                yield f"S+{n}L", (a, sig[:32] + (s + n * L).to_bytes(32, "little"), m)


def edge_corpus() -> list[Case]:
    rng = random.Random(23)
    msgs = [rng.randbytes(rng.randrange(0, 80)) for _ in range(4)]
    return [Case(name, *abm) for part in (small_order_cases, encoding_cases, scalar_cases)
            for name, abm in part(rng, msgs)]


@functools.cache
def corpus() -> list[tuple[Case, bool]]:
    """The edge cases with the rule's verdict on each (built once per process: a few seconds of arithmetic)."""
    return [(c, expected(c.a, c.sig, c.m)) for c in edge_corpus()]


def openssl_alone(c: Case) -> bool:
    """cryptography's own verdict, without the package's refusals (what the rule must tighten)."""
    try:
        Ed25519PublicKey.from_public_bytes(c.a).verify(c.sig, c.m)
    except (InvalidSignature, ValueError):
        return False
    return True


@pytest.fixture
def fresh_choice():
    """The process's path chosen afresh in the test and again after it (the environment restored)."""
    ed25519.reset()
    yield
    ed25519.reset()


def test_corpus_spans_the_edge_cases():
    """The corpus holds signatures the rule accepts (mixed-order keys and R included) and ones that OpenSSL alone
    accepts but the rule refuses (so the refusals are exercised, not vacuous)."""
    verdicts = [(c.name, e, openssl_alone(c)) for c, e in corpus()]
    assert len(verdicts) > 1000
    assert sum(e for _, e, _ in verdicts) >= 20
    assert any(e for n, e, _ in verdicts if n.startswith("A=aB+T") and not n.startswith("A=aB+T0"))  # mixed keys
    tightened = {n.split()[0] for n, e, o in verdicts if o and not e}
    assert {"A=T1", "A=y(p+0)", "A=y(p+1)", "A=aB+T0"} <= tightened, tightened  # small A, non-canonical A, R = O
    assert not [n for n, e, o in verdicts if e and not o]  # the rule only ever refuses more than OpenSSL


def test_openssl_path_follows_the_rule():
    """The fallback's verdict is the rule's on every case (whether or not PyNaCl is installed)."""
    wrong = [(c.name, c.a.hex(), c.sig.hex(), c.m.hex()) for c, e in corpus()
             if ed25519.verify_openssl(c.a, c.sig, c.m) != e]
    assert not wrong, wrong[:5]


@needs_sodium
def test_libsodium_path_follows_the_rule():
    """libsodium's verdict is the rule's on every case: both paths agree, the team never splits."""
    wrong = [(c.name, c.a.hex(), c.sig.hex(), c.m.hex()) for c, e in corpus()
             if ed25519.verify_libsodium(c.a, c.sig, c.m) != e]
    assert not wrong, wrong[:5]


def both(a: bytes, sig: bytes, m: bytes) -> set[bool]:
    out = {ed25519.verify_openssl(a, sig, m)}
    if HAVE_SODIUM:
        out.add(ed25519.verify_libsodium(a, sig, m))
    return out


@settings(max_examples=12, deadline=None)
@given(seed=st.binary(min_size=32, max_size=32), m=st.binary(max_size=900))
def test_honest_signatures_and_every_bit_flip(seed, m):
    """An honest signature is accepted by both paths; every single-bit flip of the signature, of the message (its
    first 512 bits) and of the public key is refused by both."""
    key = Ed25519PrivateKey.from_private_bytes(seed)
    a = ed25519.public_bytes(key.public_key())
    sig = key.sign(m)
    assert both(a, sig, m) == {True}
    for i in range(512):
        assert both(a, flip(sig, i), m) == {False}, f"signature bit {i}"
    for i in range(min(512, 8 * len(m))):
        assert both(a, sig, flip(m, i)) == {False}, f"message bit {i}"
    for i in range(256):
        assert both(flip(a, i), sig, m) == {False}, f"public key bit {i}"


def flip(b: bytes, i: int) -> bytes:
    out = bytearray(b)
    out[i // 8] ^= 1 << (i % 8)
    return bytes(out)


@settings(max_examples=200, deadline=None)
@given(a=st.one_of(st.binary(min_size=32, max_size=32), st.sampled_from([enc(t) for t in TORSION])),
       r=st.one_of(st.binary(min_size=32, max_size=32), st.sampled_from([enc(t) for t in TORSION])),
       s=st.one_of(st.just(0), st.integers(0, 2**256 - 1)), m=st.binary(max_size=64))
def test_arbitrary_bytes_one_verdict(a, r, s, m):
    """Random keys and signatures (small-order points mixed in): the same verdict from both paths, the rule's."""
    sig = r + s.to_bytes(32, "little")
    assert both(a, sig, m) == {expected(a, sig, m)}


def test_lengths_refused():
    key = Ed25519PrivateKey.generate()
    a, sig = ed25519.public_bytes(key.public_key()), key.sign(b"x")
    for bad_a, bad_sig in ((a[:31], sig), (a + b"\0", sig), (a, sig[:63]), (a, sig + b"\0"), (b"", b"")):
        assert both(bad_a, bad_sig, b"x") == {False}
        assert ed25519.verify(bad_a, bad_sig, b"x") is False


@needs_sodium
@settings(max_examples=60, deadline=None)
@given(seed=st.binary(min_size=32, max_size=32), m=st.binary(max_size=2000))
def test_signatures_byte_identical(seed, m):
    """Ed25519 is deterministic: libsodium signs every message with the same 64 bytes as OpenSSL."""
    key = Ed25519PrivateKey.from_private_bytes(seed)
    assert ed25519.signer_libsodium(key)(m) == key.sign(m)


def test_fallback_when_pynacl_is_missing(monkeypatch, caplog, fresh_choice):
    """Without PyNaCl the OpenSSL path is taken, one log line at the first use says why, signing and checking
    work (a team whose robots have either library interoperates), and the process is left as it was."""
    monkeypatch.setitem(sys.modules, "nacl.bindings", None)  # `import nacl.bindings` raises ImportError
    monkeypatch.delenv(ed25519.ENV, raising=False)
    team, keys = generate_team(["robot1", "robot2"], [])
    with caplog.at_level(logging.WARNING, logger="taskupdate_ros.security"):
        assert ed25519.backend() == "openssl"
        msg = Signer("robot1", keys["robot1"]).sign({"sender": "robot1", "type": "event", "body": {"n": 1}})
        v = Verifier(team, lambda: 0.0)
        assert v.signed_by("event", msg)
        v.verify("event", msg)
        tampered = dict(msg, body={"n": 2})
        assert not v.signed_by("event", tampered)
    lines = [r.getMessage() for r in caplog.records if r.name == "taskupdate_ros.security"]
    assert len(lines) == 1 and "PyNaCl not installed" in lines[0], lines
    assert ed25519.verify_openssl(team.members["robot1"].public_raw(),
                                  base64.b64decode(msg["auth"]["sig"]), canonical(msg))
    if HAVE_SODIUM:  # the libsodium path (another robot's) accepts what the fallback signed, and the reverse
        monkeypatch.undo()
        monkeypatch.delenv(ed25519.ENV, raising=False)  # (undo put back the caller's, which may ask for OpenSSL)
        ed25519.reset()
        assert ed25519.backend() == "libsodium"
        assert Verifier(team, lambda: 0.0).signed_by("event", msg)
        again = Signer("robot1", keys["robot1"]).sign({"sender": "robot1", "type": "event", "body": {"n": 1}})
        ed25519.reset()
        monkeypatch.setenv(ed25519.ENV, "1")
        assert ed25519.backend() == "openssl" and Verifier(team, lambda: 0.0).signed_by("event", again)


def test_environment_asks_for_the_reference_path(monkeypatch, caplog, fresh_choice):
    monkeypatch.setenv(ed25519.ENV, "1")
    with caplog.at_level(logging.WARNING, logger="taskupdate_ros.security"):
        assert ed25519.backend() == "openssl"
        assert ed25519.backend() == "openssl"
    lines = [r.getMessage() for r in caplog.records if r.name == "taskupdate_ros.security"]
    assert len(lines) == 1 and ed25519.ENV in lines[0]
    key = Ed25519PrivateKey.generate()
    assert ed25519.signer(key) == key.sign  # the reference signs (a bound method: equal, not identical)


@needs_sodium
def test_libsodium_chosen_where_it_imports(monkeypatch, caplog, fresh_choice):
    monkeypatch.delenv(ed25519.ENV, raising=False)
    with caplog.at_level(logging.WARNING, logger="taskupdate_ros.security"):
        assert ed25519.backend() == "libsodium"
    assert not [r for r in caplog.records if r.name == "taskupdate_ros.security"]


@pytest.mark.parametrize("point", [0, 1, 2, 4, 7])
def test_team_file_refuses_a_weak_key(point):
    """A team file naming a small-order or non-canonical public key (which no key pair gives, and which OpenSSL
    alone would let anyone sign for) is refused with one line naming the member."""
    raws = [enc(TORSION[point]), enc(TORSION[point], P) if affine(TORSION[point])[1] < 19 else enc(TORSION[point])]
    for raw in raws:
        data = {"members": [{"id": "robot9", "role": "robot", "public_key": base64.b64encode(raw).decode()}]}
        with pytest.raises(KeyError_, match=r"robot9.*small order or not canonically encoded"):
            Team.from_dict(data)


def test_generated_keys_are_never_weak():
    for _ in range(50):
        assert not ed25519.weak_public_key(ed25519.public_bytes(Ed25519PrivateKey.generate().public_key()))
