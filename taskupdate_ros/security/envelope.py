"""The signed envelope of every message: canonical encoding, signing, verification, replay protection.

A signed message carries ``auth = {"boot": <16 hex digits>, "seq": <int, strictly increasing per sender and
boot>, "sig": <base64 Ed25519 signature>}``.  The signature covers the **canonical encoding** of the whole
message with ``auth.sig`` removed (sender, boot, seq, stamp, type and body): ``json.dumps(msg, sort_keys=True,
separators=(",", ":"), ensure_ascii=False, allow_nan=False)`` in UTF-8.  The message stays readable JSON
(``ros2 topic echo`` shows everything).  Every signature is made and checked by :mod:`.ed25519` (libsodium where
PyNaCl imports, else OpenSSL under the same rules: one verdict per message whatever library a robot has).

**Boot epochs.**  ``boot`` is the sender process's *epoch*, a 64-bit integer in hex that increases across the
sender's restarts: ``max(the epoch persisted in its state directory + 1, its wall clock in ms at start)``
(:func:`issue_boot`; nodes/state.py persists it), so it increases even when the wall clock went back, as long
as the state directory is kept.  No acceptance depends on a message's ``stamp`` or on the receiver's clock:
freshness is (sender, boot, seq).

:meth:`Verifier.verify` drops, with an :class:`AuthError` whose ``reason`` is one of

* ``unsigned``: no (well-formed) ``auth``;
* ``unknown_sender``: the claimed sender is not in the team file;
* ``bad_signature``;
* ``role``: the sender's role may not send that type (``senders`` of its kind in kinds.py: robots every type but
  step_feedback, operators new_task, bodies step_feedback);
* ``old_boot``: a volatile message (heartbeat, token, event, ...) of a boot older than the newest this
  receiver has seen from that robot (a robot has one live boot: its newest fences the older ones; durable
  messages of an older boot of this run stay valid history, a table or an allocation resent byte for byte),
  or any message of a boot older than the newest the receiver's previous run saw from that sender (``known``:
  a recording of an earlier run replayed into this one); operators may run several processes at once (a
  dashboard and `inject` commands), so up to MAX_BOOTS boots of one sender are tracked side by side, the one
  used least recently forgotten first (a task id is bound to its content, so a replayed task of a forgotten
  boot changes nothing);
* ``replay``: a (boot, seq) already accepted from that sender, or older than the last ``replay_window``
  sequence numbers of that boot (messages of one sender on different topics may arrive out of order, so
  the check is a sliding window, as in IPsec/DTLS), or one the receiver's previous run already accepted
  (except an operator's durable message of the newest boot that run knew: it may be a live inject's task whose
  admission died with the receiver's previous process; the team's log dedupes it by task id);
* ``unconfirmed``: a durable message of the robot's boot that the receiver's previous run knew last: it may
  be the live boot's history (the receiver restarted, the sender did not) or a recording of an earlier run.
  The caller keeps it until that boot proves it is live (:meth:`Verifier.confirmed`), then decodes it again;
  a newer boot drops it.  A heartbeat of that boot is ``unconfirmed`` too (dropped, not kept: the next ones say
  the same, newer) until it echoes the receiver's own boot: the receiver asks for it in its heartbeats
  (``confirm``: the robots it awaits, :meth:`Verifier.awaiting`), the sender answers in its own (``hello``:
  robot -> the boot of each robot that asks it, nodes/heartbeat.py).  Only a live process can echo a boot
  issued after the recording was made, so the tail of a recording of the earlier run (heartbeats the sender
  sent after the receiver stopped, whose seqs the receiver never stored) never passes for a live robot, however
  it is paced (a receiver without a boot of its own, which no robot is, counts CONFIRM_BEATS heartbeats).

Durable messages are redelivered by design (transient-local history to late joiners, the coordinator's
byte-for-byte catch-up): a copy of one already accepted is a ``duplicate`` (reason), which the node drops
silently; they are idempotent by task_id.
"""

from __future__ import annotations

import base64
import binascii
import json
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import Any

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from taskupdate_ros.errors import MessageError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.security import ed25519
from taskupdate_ros.security.keys import Team

AUTH_FIELD = "auth"
# Which role may send which kind, and which kinds are durable (transient-local), is the registry's (kinds.py,
# KINDS.may_send and MessageKind.durable, read at each check).  A body (its robot stack, or `taskupdate simulate`:
# member <robot_id>.body) answers only the steps of its robot (nodes/topic_executor.py checks the name) and never
# holds a robot's key
# the reasons only a forger produces (a real member's message may be stale, a replay or a duplicate, but is never
# unsigned where the team runs secure, from a name outside the team file or badly signed): a transport may stop
# spending time on the writer that sent it (transport.base.Transport.reject_sample)
FORGED = frozenset({"bad_signature", "unsigned", "unknown_sender"})
REPLAY_WINDOW = 4096
MAX_BOOTS = 8  # boots of one sender whose messages are tracked (an operator's consoles side by side)
MAX_FENCED = 1024
CONFIRM_BEATS = 3  # heartbeats with new seqs that confirm a known boot to a receiver without a boot of its own
AWAIT_S = 60.0  # a robot asks a known boot to echo it this long after the last heartbeat it dropped unconfirmed
BOOT_DIGITS = 16
_issued = 0  # the last boot issued in this process
_issued_lock = threading.Lock()


def issue_boot(wall_ms: int | None = None, floor: int = 0) -> int:
    """A new boot epoch: ``max(floor, wall_ms, the last one issued in this process + 1)``; ``wall_ms``:
    the wall clock in ms (default: now), ``floor``: the persisted epoch of the previous run + 1."""
    global _issued
    ms = int(time.time() * 1000) if wall_ms is None else int(wall_ms)
    with _issued_lock:
        _issued = max(floor, ms, _issued + 1)
        return _issued


def boot_text(boot: int) -> str:
    return f"{boot:0{BOOT_DIGITS}x}"


class AuthError(MessageError):
    """A message that fails authentication; ``reason`` is a short code, ``sender`` the claimed sender.

    For ``old_boot`` from a robot in this run: ``boot``, ``newest`` (the boot that fenced it), ``fresh``
    (a seq above any seen from that old boot: that process still sends) and ``fenced_for`` (seconds on the
    verifier's clock since the newer boot appeared): two live boots of one key."""

    def __init__(self, reason: str, sender: str, detail: str, **info: Any) -> None:
        self.reason, self.sender, self.detail = reason, sender, detail
        self.boot: int | None = info.get("boot")
        self.newest: int | None = info.get("newest")
        self.fresh: bool = bool(info.get("fresh", False))
        self.fenced_for: float = float(info.get("fenced_for", 0.0))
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
    """Signs every outgoing message of one process (one boot epoch, one sequence)."""

    def __init__(self, member: str, key: Ed25519PrivateKey, boot: int | None = None) -> None:
        """``boot``: this process's epoch (:func:`issue_boot`; default: a new one from the wall clock)."""
        self.member = member
        self.key = key
        self.epoch = issue_boot() if boot is None else int(boot)
        self.boot = boot_text(self.epoch)
        self._seq = 0
        self._lock = threading.Lock()  # publish may be called from any thread
        self._signs: tuple[Ed25519PrivateKey, Callable[[bytes], bytes]] | None = None  # (key, its signer)

    def sign(self, msg: dict[str, Any]) -> dict[str, Any]:
        """``msg`` with its ``auth`` set (in place; returned for convenience)."""
        if msg.get("sender") != self.member:
            raise MessageError(f"refusing to sign a message whose sender is {msg.get('sender')!r}, "
                               f"not this key's member {self.member!r}")
        with self._lock:
            self._seq += 1
            msg[AUTH_FIELD] = {"boot": self.boot, "seq": self._seq}
            if self._signs is None or self._signs[0] is not self.key:  # (made once; again if the key is swapped)
                self._signs = (self.key, ed25519.signer(self.key))
            try:
                sig = self._signs[1](canonical(msg))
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
    for that sender, is checked afresh.  Boot and replay checks stay each node's own (:meth:`Verifier.verify`).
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
    """Checks the envelope of incoming messages against the team file (see the module docstring).

    ``clock``: a monotonic clock (LRU and the age of a fence only; nothing is refused by time).  ``known``:
    sender -> (newest boot, its top seq) as the receiver's previous run left them (nodes/state.py), so a
    recording of that run replayed into this one is refused; :meth:`progress` gives what to persist."""

    def __init__(self, team: Team, clock: Callable[[], float], replay_window: int = REPLAY_WINDOW,
                 known: Mapping[str, tuple[int, int]] | None = None, me: Signer | None = None) -> None:
        """``me``: this receiver's signer: its member id and boot, which a known boot's heartbeat must echo
        (``hello``) to be taken as live (read at each check: the simulator sets a signer's boot after the start)."""
        self.team = team
        self.me = me
        self.clock = clock
        self.replay_window = replay_window
        self.known: dict[str, tuple[int, int]] = dict(known or {})
        self._seen: dict[str, dict[int, _Seen]] = {}  # sender -> boot -> accepted seqs
        self._fenced: dict[tuple[str, int], int] = {}  # (robot, older boot) -> top volatile seq seen from it
        self._fenced_at: dict[str, float] = {}  # robot -> when its newest boot fenced the older ones
        self._beats: dict[str, int] = {}  # robot -> heartbeats of its known boot with new seqs, until confirmed
        # (only without ``me``: a robot's receiver confirms a known boot on its echo, never by counting)
        self._awaiting: dict[str, float] = {}  # robot -> when a heartbeat of its known boot was last dropped
        self._confirmed: set[str] = set()
        self._dirty: set[str] = set()

    def confirmed(self, sender: str) -> bool:
        """The boot of ``sender`` that the previous run knew is heard live, or a newer one was: its kept
        ``unconfirmed`` messages can be decided."""
        k = self.known.get(sender)
        if k is None or sender in self._confirmed:
            return True
        boots = self._seen.get(sender) or {}
        return bool(boots) and max(boots) > k[0]

    def awaiting(self) -> list[str]:
        """The robots whose boot this receiver's previous run knew and which it heard since without an echo of its
        own boot (the ``confirm`` field of its heartbeats), for AWAIT_S after the last such heartbeat."""
        now = self.clock()
        for sender in [s for s, t in self._awaiting.items() if now - t > AWAIT_S or self.confirmed(s)]:
            del self._awaiting[sender]
        return sorted(self._awaiting)

    def newest_boot(self, sender: str) -> int | None:
        boots = self._seen.get(sender)
        return max(boots) if boots else None

    def progress(self) -> dict[str, tuple[int, int]]:
        """Sender -> (newest boot, its top seq) for the senders that changed since the last call."""
        out = {}
        for sender in self._dirty:
            boots = self._seen.get(sender)
            if boots:
                b = max(boots)
                out[sender] = (b, boots[b].top)
        self._dirty.clear()
        return out

    def signed_by(self, kind: str, msg: dict[str, Any]) -> bool:
        """``msg`` carries a good signature of its sender, a member whose role may send ``kind`` (a message
        quoted inside another, e.g. an allocation's hand-over; no replay state is touched)."""
        member = self.team.members.get(msg.get("sender"))  # type: ignore[arg-type]
        auth = msg.get(AUTH_FIELD)
        if member is None or not isinstance(auth, dict) or not isinstance(auth.get("sig"), str):
            return False
        if not KINDS.may_send(member.role, kind):
            return False
        try:
            return ed25519.verify(member.public_raw(), base64.b64decode(auth["sig"], validate=True), canonical(msg),
                                  member.public_key)
        except (binascii.Error, ValueError, UnicodeEncodeError, TypeError):
            return False

    def verify(self, kind: str, msg: dict[str, Any], text: str | None = None,
               memo: SignatureMemo | None = None) -> None:
        """Raise :class:`AuthError` unless ``msg`` is a correctly signed message its sender may send, of a
        boot not fenced and a seq not seen; on success the (boot, seq) is recorded.  ``text``: the received
        text ``msg`` was parsed from, whose signature ``memo`` may already have seen checked."""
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
                good = ed25519.verify(member.public_raw(), base64.b64decode(auth["sig"], validate=True),
                                      canonical(msg), member.public_key)
            except (binascii.Error, ValueError, UnicodeEncodeError):
                good = False
            if not good:
                raise AuthError("bad_signature", sender, f"{kind} message claimed by {sender} has a bad signature")
            if memo is not None and memo_key is not None:
                memo.add(memo_key)
        if not KINDS.may_send(member.role, kind):
            raise AuthError("role", sender, f"{sender} is a {member.role} and may not send {kind} messages")
        try:
            boot = int(auth["boot"], 16)
        except ValueError:
            raise AuthError("unsigned", sender, f"{kind} message from {sender} has a malformed boot") from None
        self._check_boot(kind, sender, member.role == "robot", boot, auth["seq"],
                         msg.get("hello") if kind == "robot_state" else None)

    def _echoes(self, hello: Any) -> bool:
        return self.me is not None and isinstance(hello, dict) and hello.get(self.me.member) == self.me.boot

    def _check_boot(self, kind: str, sender: str, robot: bool, boot: int, seq: int, hello: Any = None) -> None:
        now = self.clock()
        durable = kind in KINDS and KINDS[kind].durable
        # a robot's tables, named by digest in the token that carries them: the history of a boot this robot's
        # previous run knew as much as this run's (a token in flight when that boot died needs them; a restarted
        # robot refused its own earlier tables for good and the task never allocated: the simulator, seed 23)
        known = None if kind in KINDS and KINDS[kind].addressed else self.known.get(sender)
        boots = self._seen.setdefault(sender, {})
        newest = max(boots) if boots else None
        if known is not None:
            kb, ktop = known
            if boot < kb:
                raise AuthError("old_boot", sender, f"{kind} message from {sender} of boot {boot_text(boot)}, "
                                f"older than boot {boot_text(kb)} this robot saw in an earlier run (a replay)")
            if boot == kb and sender not in self._confirmed:
                if newest is not None and newest > kb:
                    raise AuthError("old_boot", sender, f"{kind} message from {sender} of boot {boot_text(boot)}"
                                    f" seq {seq}, the boot this robot knew before it restarted; its boot now is "
                                    f"{boot_text(newest)} (a replay)")
                if robot and durable:
                    raise AuthError("unconfirmed", sender, f"{kind} message from {sender} of boot "
                                    f"{boot_text(boot)} seq {seq}, the boot this robot knew before it restarted: "
                                    "kept until that boot is heard live")
                if seq <= ktop and (robot or not durable):
                    raise AuthError("replay", sender, f"{kind} message from {sender} replays boot "
                                    f"{boot_text(boot)} seq {seq}, accepted before this robot restarted (last {ktop})")
                # (an operator's durable message of its newest boot this robot knew, accepted before it restarted,
                # is taken again: that boot may be live, an inject waiting for its answer, and what this robot did
                # with it may not have reached the team's log, a leader killed before it proposed the task; the log
                # binds a task id to its content, so a task it decided is answered, never run again)
                if robot and kind == "robot_state" and self.me is not None and not self._echoes(hello):
                    self._awaiting[sender] = now
                    raise AuthError("unconfirmed", sender, f"heartbeat from {sender} of boot {boot_text(boot)} seq "
                                    f"{seq}, the boot this robot knew before it restarted: not taken as live until "
                                    f"one echoes {self.me.member}'s boot {self.me.boot} (a recording's tail cannot)")
        if robot and newest is not None and boot < newest and not durable:
            # a robot has one live boot: its newest fences the older ones (durable messages of an older boot
            # of this run stay valid history: a table, an allocation resent byte for byte)
            old = boots.get(boot)
            top = max(old.top if old is not None else 0, self._fenced.get((sender, boot), 0))
            fresh = seq > top
            if fresh:
                self._fenced[(sender, boot)] = seq
                while len(self._fenced) > MAX_FENCED:
                    del self._fenced[next(iter(self._fenced))]
            raise AuthError("old_boot", sender, f"{kind} message from {sender} of boot {boot_text(boot)}, "
                            f"older than its boot {boot_text(newest)}", boot=boot, newest=newest, fresh=fresh,
                            fenced_for=now - self._fenced_at.setdefault(sender, now))
        seen = boots.get(boot)
        if seen is None:
            if len(boots) >= MAX_BOOTS:  # forget the boot used least recently (never the newest: it fences)
                newest_now = max(boots)
                lru = min((b for b in boots if b != newest_now), key=lambda b: boots[b].last_used)
                del boots[lru]
            if robot and newest is not None and boot > newest:  # a restart: the newer boot fences the older
                self._fenced_at[sender] = now
            seen = boots[boot] = _Seen()
        if seq in seen.recent or seq <= seen.top - self.replay_window:
            reason = "duplicate" if durable else "replay"
            raise AuthError(reason, sender, f"{kind} message from {sender} replays boot {boot_text(boot)} "
                            f"seq {seq} (last accepted {seen.top})")
        seen.recent.add(seq)
        seen.last_used = now
        self._dirty.add(sender)
        if (known is not None and boot == known[0] and seq > known[1] and kind == "robot_state"
                and sender not in self._confirmed):
            # a heartbeat of the boot the previous run knew, not confirmed yet: with ``me`` it got here only by
            # echoing this receiver's boot (above), which confirms it at once; ``_beats`` is the count of a
            # receiver without a boot of its own (``me`` None) and nothing else (it was also counted with ``me``
            # and after the confirmation, on every heartbeat for good: never read there, only wasted)
            if self.me is None:
                self._beats[sender] = self._beats.get(sender, 0) + 1
            if self.me is not None or self._beats[sender] >= CONFIRM_BEATS:
                self._confirmed.add(sender)
                self._awaiting.pop(sender, None)
                self._beats.pop(sender, None)
        if seq > seen.top:
            seen.top = seq
            if len(seen.recent) > 2 * self.replay_window:
                floor = seen.top - self.replay_window
                seen.recent = {s for s in seen.recent if s > floor}
