"""Every Ed25519 signature the package makes or checks: :func:`verify` and :func:`signer`, one place.

Two paths, one verdict.  Where PyNaCl imports (a dependency: manylinux wheels, no compiler), libsodium signs
and verifies (a verify of a 700-byte heartbeat 60-80 us of CPU on this 2-core machine against 115-175 us with
OpenSSL, a signature 23-30 against 35-42 us: docs/results/security_cost.md).  Where it does not (or
``TASKUPDATE_NO_SODIUM=1`` asks for the reference path), ``cryptography`` (OpenSSL) does, and one log line
says why at the first use.

Ed25519 signatures are deterministic (RFC 8032 5.1.6): both paths sign byte for byte alike.  Their verification
rules differ on edge cases no honest signer produces (Chalkias, Garillot, Nikolaenko, "Taming the many EdDSAs",
SSR 2020): both check S < L and the cofactorless equation [S]B = R + [k]A, but libsodium also refuses, before
the equation (crypto_sign/ed25519/ref10/open.c, ``ED25519_COMPAT`` off, as PyNaCl builds it), a public key A
whose y coordinate is not canonical (y >= p) and an A or an R of small order (one of the eight points whose
order divides 8, by their y coordinate with the sign bit ignored, the two non-canonical y = p and y = p + 1
included: ge25519_has_small_order's list).  OpenSSL accepts some of those (a small-order key admits forgeries
of every message with it).  A team must never split on a message (one robot accepting what another drops), so
the OpenSSL path refuses the same encodings first (:func:`refused_by_encoding`): the stricter rule on both.
test/unit/test_ed25519.py checks the two verdicts equal on random, bit-flipped and hand-built edge cases.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from types import ModuleType
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

log = logging.getLogger("taskupdate_ros.security")
ENV = "TASKUPDATE_NO_SODIUM"  # set (not "" or "0"): the OpenSSL path even where PyNaCl imports
MODULE = "nacl.bindings"

P = 2**255 - 19
L = 2**252 + 27742317777372353535851937790883648493  # the order of the base point
Y_MASK = (1 << 255) - 1  # an encoded point: y little-endian in bits 0..254, the sign of x in bit 255
# y (mod p) of the eight points of order 1, 2, 4 and 8: 0 (order 4), 1 (the identity), p - 1 (order 2) and two
# of order 8 (libsodium's ge25519_has_small_order list, ed25519_ref10.c, whose comments give these numbers)
SMALL_ORDER_Y = frozenset({0, 1, P - 1,
                           2707385501144840649318225287225658788936804267575313519463743609750303402022,
                           55188659117513257062467267217118295137698188065244968500265048394206261417927})

_lock = threading.Lock()
_state: dict[str, Any] = {}  # "lib": nacl.bindings or None (OpenSSL), "bad": its BadSignatureError


def _load() -> ModuleType | None:
    """nacl.bindings, or None (the OpenSSL path; the reason logged once per process)."""
    with _lock:
        if "lib" in _state:
            return _state["lib"]  # type: ignore[no-any-return]
        lib: ModuleType | None = None
        if os.environ.get(ENV, "") not in ("", "0"):
            reason = f"{ENV} is set"
        else:
            try:
                import nacl.bindings as lib
                from nacl.exceptions import BadSignatureError
                _state["bad"] = BadSignatureError
                reason = ""
            except ImportError as exc:
                lib, reason = None, f"PyNaCl not installed ({MODULE} does not import: {exc})"
        if lib is None:
            log.warning("security: libsodium unavailable: %s; Ed25519 through cryptography (OpenSSL), "
                        "same verdicts, about twice the CPU per signature check", reason)
        _state["lib"] = lib
        return lib


def backend() -> str:
    """``"libsodium"`` or ``"openssl"``: the path this process signs and verifies with."""
    return "libsodium" if _load() is not None else "openssl"


def reset() -> None:
    """Forget the chosen path (tests: choose again under another environment)."""
    with _lock:
        _state.clear()


def weak_public_key(public: bytes) -> bool:
    """A public key libsodium refuses every signature of: y >= p or of small order (module docstring)."""
    a_y = int.from_bytes(public, "little") & Y_MASK
    return a_y >= P or a_y in SMALL_ORDER_Y


def refused_by_encoding(public: bytes, signature: bytes) -> bool:
    """What libsodium refuses before the equation and OpenSSL may not: A with y >= p, A or R of small order
    (module docstring; R's y = p and p + 1 are the non-canonical 0 and 1).  S >= L both refuse (OpenSSL checks
    it itself)."""
    return weak_public_key(public) or (int.from_bytes(signature[:32], "little") & Y_MASK) % P in SMALL_ORDER_Y


def verify_openssl(public: bytes, signature: bytes, message: bytes, key: Ed25519PublicKey | None = None) -> bool:
    """The reference path: cryptography, behind :func:`refused_by_encoding`; ``key``: ``public`` loaded."""
    if len(public) != 32 or len(signature) != 64 or refused_by_encoding(public, signature):
        return False
    try:
        (key or Ed25519PublicKey.from_public_bytes(public)).verify(signature, message)
    except InvalidSignature:
        return False
    return True


def verify_libsodium(public: bytes, signature: bytes, message: bytes) -> bool:
    """libsodium's crypto_sign_open, whatever path this process chose (raises ImportError without PyNaCl)."""
    import nacl.bindings
    from nacl.exceptions import BadSignatureError

    if len(public) != 32 or len(signature) != 64:
        return False
    try:
        nacl.bindings.crypto_sign_open(signature + message, public)
    except BadSignatureError:
        return False
    return True


def verify(public: bytes, signature: bytes, message: bytes, key: Ed25519PublicKey | None = None) -> bool:
    """``signature`` (64 bytes) is ``public``'s (32 raw bytes) Ed25519 signature of ``message``: the one check
    of the package (libsodium where it imports, else OpenSSL with libsodium's refusals; ``key``: ``public``
    already loaded, saves the fallback a parse)."""
    lib = _state["lib"] if "lib" in _state else _load()
    if lib is None:
        return verify_openssl(public, signature, message, key)
    if len(public) != 32 or len(signature) != 64:
        return False
    try:
        lib.crypto_sign_open(signature + message, public)
    except _state["bad"]:
        return False
    return True


def public_bytes(key: Ed25519PublicKey) -> bytes:
    """The 32 raw bytes of ``key`` (RFC 8032's encoding of A)."""
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def seed(key: Ed25519PrivateKey) -> bytes:
    """The 32-byte private seed of ``key`` (RFC 8032's private key)."""
    return key.private_bytes(serialization.Encoding.Raw, serialization.PrivateFormat.Raw,
                             serialization.NoEncryption())


def signer_libsodium(key: Ed25519PrivateKey) -> Callable[[bytes], bytes]:
    """Signing with libsodium, whatever path this process chose (raises ImportError without PyNaCl); the
    expanded secret is made once per key."""
    import nacl.bindings

    _public, secret = nacl.bindings.crypto_sign_seed_keypair(seed(key))
    sign = nacl.bindings.crypto_sign

    def sign_detached(message: bytes) -> bytes:
        return sign(message, secret)[:64]

    return sign_detached


def signer(key: Ed25519PrivateKey) -> Callable[[bytes], bytes]:
    """``message -> the 64-byte signature`` by ``key``: libsodium where it imports, else ``key.sign``
    (the same bytes: Ed25519 is deterministic)."""
    return key.sign if _load() is None else signer_libsodium(key)
