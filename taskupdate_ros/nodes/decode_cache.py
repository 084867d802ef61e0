"""One decode per sample for the robot nodes of one process (``taskupdate team``).

Nodes that share a transport receive the same sample text once each; validating it against its schema is the
expensive part (a 35 KB token: about a second on a loaded 2-core machine), so 25 nodes would validate it 25
times on the one callback thread and stall their heartbeats; the same goes for the Ed25519 check of each
sample (:func:`signatures`: one check per text and public key).  :func:`decode` keeps the last decoded
samples by (kind, text) and gives every caller its own copy (handlers may keep or change what they get); a sample
that failed its checks fails again with the same message.  Off by default (one node per process decodes each
sample once anyway): :func:`enable` turns it on (``taskupdate team`` of two robots or more, the simulator).  In a
process of one node the short path below does not pay: the content key (a sorted ``json.dumps`` of the heartbeat)
and the caches' bookkeeping cost it 20-35 us a heartbeat more than the short path saved (3-4 us; issue 23 item 3,
docs/results/team_idle.md, eighth round).

Heartbeats (``robot_state``: 100 robots' heartbeats handed to each of a process's 25 nodes, 82 % of such a
process's idle CPU; issue 23) go further: :func:`shared` gives every node the process's one parsed object
(read-only: no handler changes a heartbeat, and the membership keeps it as the peer's latest), and
:func:`beat_key` the heartbeat's *content key*: the message less what changes at every beat of an unchanged
robot (``stamp``, the ``auth`` seq and signature, the execution progress of nodes/beat_pacer.py), the same
``str`` object for every heartbeat of a sender whose content did not change.  A node that fully handled a
heartbeat of that key from that sender takes the next one with the same key on a short path
(nodes/heartbeat.py); the signature and the (sender, boot, seq) replay check stay every node's own
(security/envelope.py ``Verifier``, per node).
"""

from __future__ import annotations

import json
from collections import OrderedDict
from typing import Any

from taskupdate_ros.allocation.wire import TablesWireError, decode_tables, tables_digest
from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.beat_pacer import PROGRESS
from taskupdate_ros.security import SignatureMemo
from taskupdate_ros.tables import RobotTables

_SIZE = 512
_cache: OrderedDict[tuple[str, str], str] | None = None  # "": passed, else why not
_signatures: SignatureMemo | None = None
_tables: OrderedDict[str, tuple[str, RobotTables] | str] | None = None  # tables text -> (digest, tables) or why not
_TABLES_SIZE = 1024  # more than the tables of one task at n = 100 robots
_beats: OrderedDict[str, tuple[dict[str, Any], str]] | None = None  # heartbeat text -> (its one parse, content key)
_keys: OrderedDict[str, str] = OrderedDict()  # sender -> the content key of its latest heartbeat
_SENDERS = 4096
# what changes at every heartbeat of a robot whose heartbeat the team acts on did not change (``auth``: its seq and
# signature; its boot is kept in the key)
VOLATILE = frozenset({"stamp", "auth"}) | PROGRESS
hits = 0
beats_parsed = 0  # heartbeat texts parsed (once per process while enabled; tests and benchmarks count them)


def enable(size: int = _SIZE) -> None:
    global _cache, _SIZE, _signatures, _tables, _beats
    _SIZE = size
    _cache = OrderedDict()
    _signatures = SignatureMemo(8 * size)
    _tables = OrderedDict()
    _beats = OrderedDict()
    _keys.clear()


def disable() -> None:
    global _cache, _signatures, _tables, _beats
    _cache = _signatures = _tables = _beats = None
    _keys.clear()


def enabled() -> bool:
    return _cache is not None


def signatures() -> SignatureMemo | None:
    """The process's shared signature checks while enabled (for :class:`~taskupdate_ros.nodes.messages.Codec`)."""
    return _signatures


def decode(kind: str, data: Any) -> dict[str, Any]:
    """``messages.decode(kind, data)``, once per distinct text while enabled (a fresh copy for every caller)."""
    global hits
    if _cache is None or not isinstance(data, str):
        return messages.decode(kind, data)
    key = (kind, data)
    hit = _cache.get(key)
    if hit is None:
        try:
            msg = messages.decode(kind, data)
        except MessageError as exc:
            _store(key, str(exc))
            raise
        _store(key, "")
        return msg
    hits += 1
    _cache.move_to_end(key)
    if hit:
        raise MessageError(hit)
    return json.loads(data)  # the caller's own copy: the text passed every check (json.loads: C, a deep
    # copy of the first parse costs five times as much)


def shared(kind: str, data: Any) -> dict[str, Any]:
    """:func:`decode` of a heartbeat, but the process's one parsed object for all its nodes (read-only) while
    enabled; any other kind, or disabled: :func:`decode`."""
    global beats_parsed
    if _beats is None or kind != "robot_state" or not isinstance(data, str):
        return decode(kind, data)
    hit = _beats.get(data)
    if hit is not None:
        _beats.move_to_end(data)
        return hit[0]
    msg = decode(kind, data)  # (the checks once per text; a failure is remembered there)
    beats_parsed += 1
    _beats[data] = (msg, _content_key(msg))
    while len(_beats) > _SIZE:
        _beats.popitem(last=False)
    return msg


def beat_key(text: str | None) -> str | None:
    """The content key of a heartbeat text :func:`shared` gave out (None: disabled, or not one of those)."""
    if _beats is None or text is None:
        return None
    hit = _beats.get(text)
    return hit[1] if hit is not None else None


def _content_key(msg: dict[str, Any]) -> str:
    """The heartbeat less :data:`VOLATILE` (its boot kept), as canonical JSON; the same object as the sender's last
    key when it equals it (a node's test of "unchanged" is then one comparison of two identical objects)."""
    auth = msg.get("auth")
    body = {k: v for k, v in msg.items() if k not in VOLATILE}
    body["auth"] = auth.get("boot") if isinstance(auth, dict) else None
    key = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    sender = str(msg.get("sender"))
    last = _keys.get(sender)
    if last == key:
        _keys.move_to_end(sender)
        return last
    _keys[sender] = key
    _keys.move_to_end(sender)
    while len(_keys) > _SENDERS:
        _keys.popitem(last=False)
    return key


def _store(key: tuple[str, str], value: str) -> None:
    assert _cache is not None
    _cache[key] = value
    while len(_cache) > _SIZE:
        _cache.popitem(last=False)



def tables(text: str | None, raw: Any) -> tuple[str, RobotTables]:
    """(digest, decoded tables) of a tables message's ``tables`` field, once per distinct sample text while
    enabled: every node of the process then holds the same (read-only) tables object, not a copy each
    (n = 100, m = 10: 25 copies of 100 robots' tables were most of a team process's 600 MB)."""
    if _tables is None or text is None:
        return tables_digest(raw), decode_tables(raw)
    hit = _tables.get(text)
    if hit is None:
        try:
            hit = (tables_digest(raw), decode_tables(raw))
        except TablesWireError as exc:
            hit = str(exc)
        _tables[text] = hit
        while len(_tables) > _TABLES_SIZE:
            _tables.popitem(last=False)
    else:
        _tables.move_to_end(text)
    if isinstance(hit, str):
        raise TablesWireError(hit)
    return hit
