"""Compact wire encoding of one robot's tables (ζ_i, Γ_i) and its digest.

The tables travel once per robot per task on their own topic; the token carries only their digests.
Encoding (``encode_tables``), for ``m`` sub-tasks:

* ``zeta``: the list of 0/1;
* ``feasible``: base64 of the zlib-compressed bitmap of the 2^m subsets, bit ``mask`` set iff the subset
  with that bit mask (bit j = sub-task j) has a finite cost;
* ``costs``: base64 of the zlib-compressed little-endian float64 costs of the feasible subsets, in
  increasing mask order.

Infeasible subsets are not sent (absent = infeasible, as in :class:`~taskupdate_ros.tables.RobotTables`).
At m = 16 with every subset feasible the costs are 512 KiB raw, at most ~700 KB in base64: one tables
message stays under 1 MB whatever the costs (``test_nodes_tables_wire.py`` asserts it).  The digest is the
SHA-256 of the canonical JSON of the encoded object.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import math
import struct
import zlib
from typing import Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.tables import RobotTables

ENCODING = "bitmap-f64-zlib"
MAX_M = 16


class TablesWireError(MessageError, ValueError):
    """Encoded tables that do not decode or break an invariant (a cost that is negative or not finite)."""


def _mask(subset: frozenset[int]) -> int:
    out = 0
    for j in subset:
        out |= 1 << j
    return out


def _pack(raw: bytes) -> str:
    return base64.b64encode(zlib.compress(raw, 6)).decode("ascii")


def _unpack(text: Any, limit: int, what: str) -> bytes:
    if not isinstance(text, str):
        raise TablesWireError(f"tables {what} is not a string")
    try:
        comp = base64.b64decode(text, validate=True)
        d = zlib.decompressobj()
        raw = d.decompress(comp, limit)
        if d.unconsumed_tail or not d.eof:
            raise TablesWireError(f"tables {what} is longer than {limit} bytes or truncated")
    except (binascii.Error, zlib.error, ValueError) as exc:
        if isinstance(exc, TablesWireError):
            raise
        raise TablesWireError(f"tables {what} is not base64 zlib data: {exc}") from None
    return raw


def encode_tables(t: RobotTables) -> dict[str, Any]:
    if not 0 <= t.m <= MAX_M:
        raise TablesWireError(f"tables of {t.robot} have m={t.m}, at most {MAX_M} travel")
    feasible = sorted((_mask(s), c) for s, c in t.costs.items() if math.isfinite(c))
    bitmap = bytearray(((1 << t.m) + 7) // 8)
    for mask, _ in feasible:
        bitmap[mask >> 3] |= 1 << (mask & 7)
    costs = struct.pack(f"<{len(feasible)}d", *(float(c) for _, c in feasible))
    return {"encoding": ENCODING, "robot": t.robot, "m": t.m, "zeta": [int(z) for z in t.zeta],
            "feasible": _pack(bytes(bitmap)), "costs": _pack(costs)}


def decode_tables(data: Any) -> RobotTables:
    """Inverse of :func:`encode_tables`, checking every invariant (raises :class:`TablesWireError`)."""
    if not isinstance(data, dict) or data.get("encoding") != ENCODING:
        raise TablesWireError(f"tables are not in the {ENCODING} encoding")
    m, robot, zeta = data.get("m"), data.get("robot"), data.get("zeta")
    if type(m) is not int or not 0 <= m <= MAX_M:
        raise TablesWireError(f"tables m must be an integer 0..{MAX_M}")
    if not isinstance(robot, str):
        raise TablesWireError("tables robot must be a string")
    if not isinstance(zeta, list) or len(zeta) != m or any(z not in (0, 1) or isinstance(z, bool) for z in zeta):
        raise TablesWireError(f"tables zeta must be {m} entries of 0 or 1")
    n_bytes = ((1 << m) + 7) // 8
    bitmap = _unpack(data.get("feasible"), n_bytes, "feasible bitmap")
    if len(bitmap) != n_bytes:
        raise TablesWireError(f"tables feasible bitmap has {len(bitmap)} bytes, {n_bytes} expected for m={m}")
    masks = [i for i in range(1 << m) if bitmap[i >> 3] >> (i & 7) & 1]
    if (1 << m) & 7 and bitmap[-1] >> ((1 << m) & 7):
        raise TablesWireError("tables feasible bitmap has bits beyond 2^m")
    raw = _unpack(data.get("costs"), 8 * len(masks), "costs")
    if len(raw) != 8 * len(masks):
        raise TablesWireError(f"tables carry {len(raw) // 8} costs for {len(masks)} feasible subsets")
    costs: dict[frozenset[int], float] = {}
    for mask, c in zip(masks, struct.unpack(f"<{len(masks)}d", raw), strict=True):
        if not math.isfinite(c) or c < 0:
            raise TablesWireError(f"tables of {robot} give subset {mask:#x} the cost {c!r} (finite, >= 0 required)")
        costs[frozenset(j for j in range(m) if mask >> j & 1)] = c
    return RobotTables(robot, m, [int(z) for z in zeta], costs)


def tables_digest(encoded: dict[str, Any]) -> str:
    """SHA-256 (hex) of the canonical JSON of encoded tables: what a token names them by."""
    text = json.dumps(encoded, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def digest_of(t: RobotTables) -> str:
    return tables_digest(encode_tables(t))
