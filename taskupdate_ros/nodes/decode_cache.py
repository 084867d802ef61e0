"""One decode per sample for the robot nodes of one process (``taskupdate team``).

Nodes that share a transport receive the same sample text once each; validating it against its schema is the
expensive part (a 35 KB token: about a second on a loaded 2-core machine), so 25 nodes would validate it 25
times on the one callback thread and stall their heartbeats; the same goes for the Ed25519 check of each
sample (:func:`signatures`: one check per text and public key).  :func:`decode` keeps the last decoded
samples by (kind, text) and gives every caller its own copy (handlers may keep or change what they get); a sample
that failed its checks fails again with the same message.  Off by default (one node per process decodes each
sample once anyway): :func:`enable` turns it on.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from typing import Any

from taskupdate_ros.allocation.wire import TablesWireError, decode_tables, tables_digest
from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages
from taskupdate_ros.security import SignatureMemo
from taskupdate_ros.tables import RobotTables

_SIZE = 512
_cache: OrderedDict[tuple[str, str], str] | None = None  # "": passed, else why not
_signatures: SignatureMemo | None = None
_tables: OrderedDict[str, tuple[str, RobotTables] | str] | None = None  # tables text -> (digest, tables) or why not
_TABLES_SIZE = 1024  # more than the tables of one task at n = 100 robots
hits = 0


def enable(size: int = _SIZE) -> None:
    global _cache, _SIZE, _signatures, _tables
    _SIZE = size
    _cache = OrderedDict()
    _signatures = SignatureMemo(8 * size)
    _tables = OrderedDict()


def disable() -> None:
    global _cache, _signatures, _tables
    _cache = _signatures = _tables = None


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
