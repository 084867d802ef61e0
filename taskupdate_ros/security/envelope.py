"""The signed envelope of every message: canonical encoding, signing, verification, replay protection.

A signed message carries ``auth = {"boot": <16 hex digits, random per process start>, "seq": <int,
strictly increasing per sender and boot>, "sig": <base64 Ed25519 signature>}``.  The signature covers the
**canonical encoding** of the whole message with ``auth.sig`` removed (sender, boot, seq, stamp, type and
body): ``json.dumps(msg, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)`` in
UTF-8.  The message stays readable JSON (``ros2 topic echo`` shows everything).

:meth:`Verifier.verify` drops, with an :class:`AuthError` whose ``reason`` is one of

* ``unsigned``: no (well-formed) ``auth``;
* ``unknown_sender``: the claimed sender is not in the team file;
* ``bad_signature``;
* ``role``: the sender's role may not send that type (robots: every type; operators: new_task only);
* ``replay``: a (boot, seq) already accepted from that sender, or older than the last ``replay_window``
  sequence numbers of that boot (messages of one sender on different topics may arrive out of order, so
  the check is a sliding window, as in IPsec/DTLS);
* ``stale``: a volatile message (token, robot_state, event) whose stamp is more than ``window`` seconds away
  from the receiver's clock, or a durable one (new_task, allocation, tables) older than ``max_age``.

Durable messages are redelivered by design (transient-local history to late joiners, the coordinator's
byte-for-byte catch-up): a copy of one already accepted is a ``duplicate`` (reason), which the node drops
silently; they are idempotent by task_id.
"""

from __future__ import annotations

import base64
import binascii
import json
import secrets
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from taskupdate_ros.errors import MessageError
from taskupdate_ros.security.keys import DEFAULT_MAX_AGE, DEFAULT_WINDOW, Team

AUTH_FIELD = "auth"
ROLE_TYPES: dict[str, frozenset[str]] = {
    "robot": frozenset({"token", "allocation", "robot_state", "tables", "event", "new_task", "task_order",
                        "order_request", "step_command"}),
    "operator": frozenset({"new_task"}),
    # a robot's body (its robot stack, or `taskupdate simulate`): member <robot_id>.body, answers only the steps
    # of that robot (nodes/topic_executor.py checks the name); never holds a robot's key
    "body": frozenset({"step_feedback"}),
}
DURABLE = frozenset({"new_task", "allocation", "tables", "task_order"})
REPLAY_WINDOW = 4096
MAX_BOOTS = 8  # boots remembered per sender


class AuthError(MessageError):
    """A message that fails authentication; ``reason`` is a short code, ``sender`` the claimed sender."""

    def __init__(self, reason: str, sender: str, detail: str) -> None:
        self.reason, self.sender, self.detail = reason, sender, detail
        super().__init__(f"{reason}: {detail}")


def canonical(msg: dict[str, Any]) -> bytes:
    """The signed bytes: the message without ``auth.sig``, keys sorted, compact, UTF-8."""
    body = dict(msg)
    auth = body.get(AUTH_FIELD)
    if isinstance(auth, dict):
        body[AUTH_FIELD] = {k: v for k, v in auth.items() if k != "sig"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False).encode("utf-8")


class Signer:
    """Signs every outgoing message of one process (one boot id, one sequence)."""

    def __init__(self, member: str, key: Ed25519PrivateKey, boot: str | None = None) -> None:
        self.member = member
        self.key = key
        self.boot = boot or secrets.token_hex(8)
        self._seq = 0
        self._lock = threading.Lock()  # publish may be called from any thread

    def sign(self, msg: dict[str, Any]) -> dict[str, Any]:
        """``msg`` with its ``auth`` set (in place; returned for convenience)."""
        if msg.get("sender") != self.member:
            raise MessageError(f"refusing to sign a message whose sender is {msg.get('sender')!r}, "
                               f"not this key's member {self.member!r}")
        with self._lock:
            self._seq += 1
            msg[AUTH_FIELD] = {"boot": self.boot, "seq": self._seq}
            try:
                sig = self.key.sign(canonical(msg))
            except (TypeError, ValueError):  # not JSON (NaN, a set ...): the caller reports it
                del msg[AUTH_FIELD]
                raise
        msg[AUTH_FIELD]["sig"] = base64.b64encode(sig).decode("ascii")
        return msg


class _Seen:
    """Accepted sequence numbers of one (sender, boot): the highest and a window below it."""

    __slots__ = ("top", "recent", "last_used")

    def __init__(self) -> None:
        self.top = 0
        self.recent: set[int] = set()
        self.last_used = 0.0


class SignatureMemo:
    """The received texts whose signature already checked, for the nodes of one process (``taskupdate team``).

    Twenty-five nodes on one transport receive every sample once each; an Ed25519 check of the same bytes
    against the same public key gives the same answer, so it is done once.  The key is (the claimed sender's
    public key, the exact text received): a text that differs in one byte, or a team file with another key
    for that sender, is checked afresh.  Freshness and replay stay each node's own (:meth:`Verifier.verify`).
    Bounded: the oldest entries go first."""

    def __init__(self, size: int = 4096) -> None:
        self.size = size
        self._seen: OrderedDict[tuple[bytes, str], None] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0

    def checked(self, key: tuple[bytes, str]) -> bool:
        with self._lock:
            if key in self._seen:
                self._seen.move_to_end(key)
                self.hits += 1
                return True
            return False

    def add(self, key: tuple[bytes, str]) -> None:
        with self._lock:
            self._seen[key] = None
            while len(self._seen) > self.size:
                self._seen.popitem(last=False)


class Verifier:
    """Checks the envelope of incoming messages against the team file (see the module docstring)."""

    def __init__(self, team: Team, clock: Callable[[], float], window: float = DEFAULT_WINDOW,
                 max_age: float = DEFAULT_MAX_AGE, replay_window: int = REPLAY_WINDOW) -> None:
        self.team = team
        self.clock = clock
        self.window = window
        self.max_age = max_age
        self.replay_window = replay_window
        self._seen: dict[str, dict[str, _Seen]] = {}  # sender -> boot -> accepted seqs

    def verify(self, kind: str, msg: dict[str, Any], text: str | None = None,
               memo: SignatureMemo | None = None) -> None:
        """Raise :class:`AuthError` unless ``msg`` is a fresh, correctly signed message its sender may send;
        on success the (boot, seq) is recorded.  ``text``: the received text ``msg`` was parsed from, whose
        signature ``memo`` may already have seen checked."""
        sender_raw = msg.get("sender")
        sender = sender_raw if isinstance(sender_raw, str) else repr(sender_raw)
        auth = msg.get(AUTH_FIELD)
        if not isinstance(auth, dict) or not isinstance(auth.get("sig"), str) or not isinstance(
                auth.get("boot"), str) or type(auth.get("seq")) is not int:
            raise AuthError("unsigned", sender, f"{kind} message claimed by {sender[:80]} carries no valid auth "
                            "(boot, seq, sig)")
        member = self.team.members.get(sender)
        if member is None:
            raise AuthError("unknown_sender", sender, f"{kind} message from {sender[:80]}, not a member of the team")
        memo_key = (member.public_raw(), text) if text is not None else None
        if memo is None or memo_key is None or not memo.checked(memo_key):
            try:
                sig = base64.b64decode(auth["sig"], validate=True)
                member.public_key.verify(sig, canonical(msg))
            except (binascii.Error, ValueError, InvalidSignature, UnicodeEncodeError):
                raise AuthError("bad_signature", sender,
                                f"{kind} message claimed by {sender} has a bad signature") from None
            if memo is not None and memo_key is not None:
                memo.add(memo_key)
        if kind not in ROLE_TYPES.get(member.role, frozenset()):
            raise AuthError("role", sender, f"{sender} is a {member.role} and may not send {kind} messages")
        stamp = msg.get("stamp")
        now = self.clock()
        if not isinstance(stamp, (int, float)) or isinstance(stamp, bool):
            raise AuthError("stale", sender, f"{kind} message from {sender} has no numeric stamp")
        if kind in DURABLE:
            if now - stamp > self.max_age or stamp - now > self.window:
                raise AuthError("stale", sender, f"{kind} message from {sender} stamped {now - stamp:+.1f} s ago, "
                                f"outside [-{self.window:g}, {self.max_age:g}] s")
        elif abs(now - stamp) > self.window:
            raise AuthError("stale", sender, f"{kind} message from {sender} stamped {now - stamp:+.1f} s ago, "
                            f"outside the {self.window:g} s window")
        self._check_replay(kind, sender, auth["boot"], auth["seq"], now)

    def _check_replay(self, kind: str, sender: str, boot: str, seq: int, now: float) -> None:
        boots = self._seen.setdefault(sender, {})
        seen = boots.get(boot)
        if seen is None:
            if len(boots) >= MAX_BOOTS:  # forget the boot used least recently
                del boots[min(boots, key=lambda b: boots[b].last_used)]
            seen = boots[boot] = _Seen()
        if seq in seen.recent or seq <= seen.top - self.replay_window:
            reason = "duplicate" if kind in DURABLE else "replay"
            raise AuthError(reason, sender, f"{kind} message from {sender} replays boot {boot[:16]} seq {seq} "
                            f"(last accepted {seen.top})")
        seen.recent.add(seq)
        seen.last_used = now
        if seq > seen.top:
            seen.top = seq
            if len(seen.recent) > 2 * self.replay_window:
                floor = seen.top - self.replay_window
                seen.recent = {s for s in seen.recent if s > floor}
