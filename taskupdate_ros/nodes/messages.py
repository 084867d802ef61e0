"""Encode and decode the JSON messages of every topic, checked against their schemas on send and on receive.

Every message is one compact JSON object (``ros2 topic echo`` shows it on one line) with
``schema_version``, ``type``, ``sender``, ``stamp`` and, where it applies, ``task_id``.  Decoding checks,
in order: size limit, UTF-8 JSON, an object, the right ``type``, the JSON Schema.  Any failure raises
:class:`~taskupdate_ros.errors.MessageError` with a one-line reason that names the message type and,
for schema violations, the path of the offending field.
"""

from __future__ import annotations

import json
import math
from typing import Any

from taskupdate_ros import resources
from taskupdate_ros.errors import MessageError

SCHEMA_VERSION = 1
MESSAGE_TYPES = ("new_task", "token", "allocation", "robot_state", "event",
                 "task_order", "order_request")  # the last two: nodes/task_order.py
MAX_MESSAGE_BYTES = 1_000_000  # a token with 10 robots x 2^10 subsets stays well below this


schema_dir = resources.schema_dir  # where the ``*.schema.json`` files are (see taskupdate_ros.resources)


def _check(kind: str, obj: Any, direction: str) -> None:
    if kind not in MESSAGE_TYPES:
        raise MessageError(f"unknown message type {kind!r}")
    violation = resources.first_violation(f"{kind}.schema.json", obj)
    if violation is not None:
        raise MessageError(f"{direction} {kind} message violates its schema {violation}"[:500])


def make(kind: str, sender: str, stamp: float, /, **fields: Any) -> dict[str, Any]:
    """The message object: the envelope (version, type, sender, stamp) plus ``fields``."""
    msg: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "type": kind, "sender": sender, "stamp": float(stamp)}
    msg.update(fields)
    return msg


def encode(kind: str, msg: dict[str, Any], max_bytes: int = MAX_MESSAGE_BYTES) -> str:
    """Validate ``msg`` against ``kind``'s schema and return its compact JSON text."""
    _check(kind, msg, "outgoing")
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


def decode(kind: str, data: str | bytes, max_bytes: int = MAX_MESSAGE_BYTES) -> dict[str, Any]:
    """Parse and validate one incoming message of type ``kind``; raises :class:`MessageError`."""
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
