"""Encode and decode the JSON messages of every topic, checked against their schemas on send and on receive.

Every message is one compact JSON object (``ros2 topic echo`` shows it on one line) with
``schema_version``, ``type``, ``sender``, ``stamp``, the signed envelope ``auth`` and, where it applies,
``task_id``.  Decoding checks, in order: size limit, UTF-8 JSON, an object, the right ``type``, the JSON
Schema.  :class:`Codec` is the one place where a node signs what it sends and verifies what it receives
(:mod:`taskupdate_ros.security`): every node (robot, injector, monitor) encodes and decodes through one.
Any failure raises
:class:`~taskupdate_ros.errors.MessageError` with a one-line reason that names the message type and,
for schema violations, the path of the offending field.
"""

from __future__ import annotations

import json
import math
from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from taskupdate_ros import kinds, resources
from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.kinds import KINDS, MessageKind
from taskupdate_ros.security import AuthError, Security, SignatureMemo, Signer, Verifier

T = TypeVar("T")

SCHEMA_VERSION = 2
# every kind's schema file and size bound come from the registry (taskupdate_ros/kinds.py); MAX_MESSAGE_BYTES is the
# bound they share today
MAX_MESSAGE_BYTES = kinds.MAX_MESSAGE_BYTES


schema_dir = resources.schema_dir  # where the ``*.schema.json`` files are (see taskupdate_ros.resources)


def kind_of(kind: str) -> MessageKind:
    """The registry's entry of ``kind`` (:class:`MessageError` for a kind that is not one)."""
    try:
        return KINDS[kind]
    except KeyError:
        raise MessageError(f"unknown message type {str(kind)[:40]!r}") from None


def _check(kind: str, obj: Any, direction: str) -> None:
    violation = resources.first_violation(kind_of(kind).schema, obj)
    if violation is not None:
        raise MessageError(f"{direction} {kind} message violates its schema {violation}"[:500])


def _limit(kind: str, max_bytes: int | None) -> int:
    return kind_of(kind).max_bytes if max_bytes is None else max_bytes


def bind(handler: str, callbacks: Mapping[str, T]) -> list[tuple[MessageKind, T]]:
    """The kinds the registry names ``handler`` a receiver of, each with its callback from ``callbacks`` (kind
    name -> callback), in the registry's order: what the node subscribes to.  A node that gives a callback for a
    kind it does not handle, or none for one it does, is a bug the registry and the node disagree on
    (:class:`~taskupdate_ros.errors.TaskUpdateError` at construction, before anything is subscribed)."""
    wanted = [k.name for k in KINDS.handled_by(handler)]
    if set(callbacks) != set(wanted):
        missing, extra = sorted(set(wanted) - set(callbacks)), sorted(set(callbacks) - set(wanted))
        raise TaskUpdateError(f"the {handler} node's callbacks disagree with the message-kind registry (kinds.py):"
                              f" missing {missing or 'none'}, not its kinds {extra or 'none'}")
    return [(KINDS[name], callbacks[name]) for name in wanted]


def make(kind: str, sender: str, stamp: float, /, **fields: Any) -> dict[str, Any]:
    """The message object: the envelope (version, type, sender, stamp) plus ``fields``."""
    msg: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "type": kind, "sender": sender, "stamp": float(stamp)}
    msg.update(fields)
    return msg


def encode(kind: str, msg: dict[str, Any], max_bytes: int | None = None) -> str:
    """Validate ``msg`` against ``kind``'s schema and return its compact JSON text (at most ``max_bytes``, default
    the kind's bound)."""
    _check(kind, msg, "outgoing")
    max_bytes = _limit(kind, max_bytes)
    try:
        text = json.dumps(msg, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"outgoing {kind} message is not JSON-serializable: {exc}") from None
    try:
        size = len(text.encode("utf-8"))
    except UnicodeEncodeError:  # a lone surrogate: not representable on the wire
        raise MessageError(f"outgoing {kind} message is not valid UTF-8 text") from None
    if size > max_bytes:
        raise MessageError(f"outgoing {kind} message is {size} bytes, over the {max_bytes} limit")
    return text


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON")


def decode(kind: str, data: str | bytes, max_bytes: int | None = None) -> dict[str, Any]:
    """Parse and validate one incoming message of type ``kind``; raises :class:`MessageError`."""
    max_bytes = _limit(kind, max_bytes)
    if not isinstance(data, (str, bytes)):
        raise MessageError(f"incoming {kind} message is {type(data).__name__}, not text")
    size = len(data) if isinstance(data, bytes) else len(data.encode("utf-8", "surrogatepass"))
    if size > max_bytes:
        raise MessageError(f"incoming {kind} message is {size} bytes, over the {max_bytes} limit")
    try:
        obj = json.loads(data, parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise MessageError(f"incoming {kind} message is not valid JSON: {str(exc)[:200]}") from None
    if not isinstance(obj, dict):
        raise MessageError(f"incoming {kind} message is a JSON {type(obj).__name__}, not an object")
    if obj.get("type") != kind:
        raise MessageError(f"incoming message on the {kind} topic has type {str(obj.get('type'))[:40]!r}")
    if obj.get("schema_version") != SCHEMA_VERSION:
        raise MessageError(f"incoming {kind} message has schema_version {str(obj.get('schema_version'))[:20]!r},"
                           f" this node speaks {SCHEMA_VERSION}")
    try:
        _check(kind, obj, "incoming")
    except RecursionError:
        raise MessageError(f"incoming {kind} message is nested too deeply") from None
    stamp = obj.get("stamp")
    if isinstance(stamp, float) and not math.isfinite(stamp):
        raise MessageError(f"incoming {kind} message has a non-finite stamp")
    return obj


MAX_UNCONFIRMED = 512  # durable messages kept until their sender's boot is confirmed live, per node


class Codec:
    """Encode (sign, then check) and decode (parse, verify, check) the messages of one node.

    ``security``: the node's key and the team (``None`` or ``insecure``: nothing is signed or verified,
    every message is accepted as far as its schema goes).  Verification raises
    :class:`~taskupdate_ros.security.AuthError` (a MessageError) with its ``reason``; ``duplicate`` is
    a durable message already accepted (transient-local replay, catch-up): the caller drops it silently;
    ``unconfirmed`` is kept here (:meth:`keep`) until :meth:`released` hands it back."""

    def __init__(self, security: Security | None, clock: Callable[[], float],
                 parse: Callable[[str, Any], dict[str, Any]] | None = None,
                 memo: SignatureMemo | None = None, boot: int | None = None,
                 known: Mapping[str, tuple[int, int]] | None = None,
                 shared: Callable[[str, Any], dict[str, Any]] | None = None) -> None:
        """``clock``: monotonic.  ``parse``: size, JSON and schema checks (default :func:`decode`; ``taskupdate
        team`` shares one per sample among its nodes: nodes.decode_cache); ``memo``: signature checks shared
        the same way; ``shared``: as ``parse`` but may give every node of the process the same object, read-only
        (:meth:`decode` with ``shared=True``; nodes.decode_cache.shared: the heartbeats).  ``boot``: this node's
        boot epoch (default: from the wall clock); ``known``: the senders' newest boots and seqs of this node's
        previous run (nodes/state.py)."""
        self.security = security
        self._parse = parse
        self._shared = shared
        self._memo = memo
        self.insecure = security is None or security.insecure
        self.signer: Signer | None = None
        self.verifier: Verifier | None = None
        if security is not None and not security.insecure:
            if security.team is None:
                raise MessageError("a secure codec needs the team file")
            if security.key is not None and security.member is not None:
                self.signer = Signer(security.member, security.key, boot)
            self.verifier = Verifier(security.team, clock, known=known, me=self.signer)
        self.duplicates = 0
        self._unconfirmed: OrderedDict[int, tuple[str, str, Any]] = OrderedDict()  # n -> (sender, kind, data)
        self._n = 0

    def keep(self, sender: str, kind: str, data: Any) -> None:
        """An ``unconfirmed`` message: kept (bounded, the oldest dropped) until its sender's boot is known."""
        self._n += 1
        self._unconfirmed[self._n] = (sender, kind, data)
        while len(self._unconfirmed) > MAX_UNCONFIRMED:
            self._unconfirmed.popitem(last=False)

    def released(self, sender: str) -> list[tuple[str, Any]]:
        """The kept messages of ``sender`` once its boot is confirmed live or fenced by a newer one: (kind,
        data) to decode again (they now pass, or fail as ``old_boot``)."""
        if not self._unconfirmed or self.verifier is None or not self.verifier.confirmed(sender):
            return []
        out = [(n, kind, data) for n, (s, kind, data) in self._unconfirmed.items() if s == sender]
        for n, _, _ in out:
            del self._unconfirmed[n]
        return [(kind, data) for _, kind, data in out]

    @property
    def team(self) -> Any:
        return None if self.security is None or self.insecure else self.security.team

    def encode(self, kind: str, msg: dict[str, Any], max_bytes: int | None = None) -> str:
        if self.signer is not None:
            try:
                self.signer.sign(msg)
            except (TypeError, ValueError) as exc:  # NaN, a set, ...: the schema check below names it
                _check(kind, msg, "outgoing")
                raise MessageError(f"outgoing {kind} message is not JSON-serializable: {exc}") from None
        elif not self.insecure:
            raise MessageError(f"outgoing {kind} message: this node has the team file but no private key")
        return encode(kind, msg, max_bytes)

    def decode(self, kind: str, data: str | bytes, max_bytes: int | None = None,
               shared: bool = False) -> dict[str, Any]:
        """The message, parsed, checked and verified (its seq recorded as accepted by this node).  ``shared``: the
        caller only reads it (it may be the object every node of the process gets: see ``shared`` above)."""
        if shared and self._shared is not None:
            obj = self._shared(kind, data)
        else:
            obj = self._parse(kind, data) if self._parse is not None else decode(kind, data, max_bytes)
        if self.verifier is not None:
            try:
                self.verifier.verify(kind, obj, data if isinstance(data, str) else None, self._memo)
            except AuthError as exc:
                if exc.reason == "duplicate":
                    self.duplicates += 1
                raise
        return obj
