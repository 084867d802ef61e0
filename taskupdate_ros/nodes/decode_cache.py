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

from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages
from taskupdate_ros.security import SignatureMemo

_SIZE = 512
_cache: OrderedDict[tuple[str, str], str] | None = None  # "": passed, else why not
_signatures: SignatureMemo | None = None
hits = 0


def enable(size: int = _SIZE) -> None:
    global _cache, _SIZE, _signatures
    _SIZE = size
    _cache = OrderedDict()
    _signatures = SignatureMemo(8 * size)


def disable() -> None:
    global _cache, _signatures
    _cache = _signatures = None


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
