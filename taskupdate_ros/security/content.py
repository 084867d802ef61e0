"""Content checks: is a (correctly signed) allocation or token consistent with what the receiver knows?

Pure functions over plain message dicts and :class:`~taskupdate_ros.tables.RobotTables`; they raise
:class:`ContentError` (a MessageError: the node reports it as an event with the reason and never adopts
the message) or :class:`ContentPending` (something it relies on has not arrived yet: the node holds it).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Collection, Sequence
from typing import Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.tables import RobotTables

TablesOf = Callable[[str], "tuple[str, RobotTables] | None"]  # robot -> (digest, tables) it signed, or None
COST_TOLERANCE = 1e-6


class ContentError(MessageError):
    """A message whose contents contradict what the receiver knows."""


class ContentPending(MessageError):
    """A message that relies on something not received yet (the task, a robot's tables: ``missing``)."""

    def __init__(self, message: str, missing: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.missing = missing


def task_digest(subtasks: Sequence[str], mode: str | None) -> str:
    """What a task id stands for: SHA-256 (hex) of its sub-tasks' text and its mode (None: not given).  A task
    id is bound to its content for the life of the team: the same id with another digest is refused."""
    body = json.dumps({"subtasks": list(subtasks), "mode": mode}, sort_keys=True, separators=(",", ":"),
                      ensure_ascii=False)
    return hashlib.sha256(body.encode("utf-8", "surrogatepass")).hexdigest()


def _finite_or_null(value: Any, where: str) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ContentError(f"{where} is {value!r}: a cost must be finite and non-negative, or null")


def check_allocation(msg: dict[str, Any], subtasks: Sequence[str], tables_of: TablesOf,
                     robots: Collection[str] | None, entitled: Callable[[str], bool],
                     catching_up: bool = False) -> None:
    """An allocation for a task with these ``subtasks``: publisher entitled, α / assignments consistent,
    indices in range, costs finite >= 0 or null, every holder's set feasible (and priced) by its own signed
    tables.  ``robots``: the team's robots (None: not checked).  ``catching_up``: an allocation published
    before this robot started (it gives it no sub-task; a dead robot's tables died with its writer): holders
    whose tables are not here are not waited for."""
    tid, sender = msg.get("task_id"), msg.get("sender")
    m = len(subtasks)
    if "subtasks" in msg and list(msg["subtasks"]) != list(subtasks):
        raise ContentError(f"allocation of {tid} lists other sub-tasks than the task this robot received")
    alpha = msg["alpha"]
    if len(alpha) != m:
        raise ContentError(f"allocation of {tid} has {len(alpha)} alpha entries for a task of {m} sub-tasks")
    for key in ("assignments",):
        for r, subs in msg[key].items():
            bad = [j for j in subs if not 0 <= j < m]
            if bad:
                raise ContentError(f"allocation of {tid} gives {r} sub-task indices {bad}, out of range 0..{m - 1}")
    bad_u = [j for j in msg["unassigned"] if not 0 <= j < m]
    if bad_u:
        raise ContentError(f"allocation of {tid} lists unassigned indices {bad_u}, out of range 0..{m - 1}")
    named = {r for r in alpha if r is not None} | set(msg["assignments"]) | set(msg["costs"])
    if robots is not None:
        strangers = sorted(named - set(robots))
        if strangers:
            raise ContentError(f"allocation of {tid} names {strangers}, not robots of the team")
    for r, c in msg["costs"].items():
        _finite_or_null(c, f"allocation of {tid}: cost of {r}")
    _finite_or_null(msg.get("total_cost"), f"allocation of {tid}: total_cost")
    if msg.get("time_from_injection", 0) < 0:
        raise ContentError(f"allocation of {tid} has a negative time_from_injection")
    if not isinstance(sender, str) or not entitled(sender):
        raise ContentError(f"allocation of {tid} published by {sender}, which had no turn on its token and is "
                           "not the robot the recovery rules name")
    digests = msg.get("digests") or {}
    missing = []
    for r in sorted({x for x in alpha if x is not None}):
        got = tables_of(r)
        if got is None:
            missing.append(r)
            continue
        digest, tables = got
        if r in digests and digests[r] != digest:
            raise ContentError(f"allocation of {tid} was priced with other tables of {r} than {r} signed")
        held = [j for j, x in enumerate(alpha) if x == r]
        cost = tables.cost(held)
        if not math.isfinite(cost):
            raise ContentError(f"allocation of {tid} gives {r} sub-tasks {held}, infeasible by {r}'s own tables")
        claimed = msg["costs"].get(r)
        if claimed is None or abs(claimed - cost) > COST_TOLERANCE * max(1.0, abs(cost)):
            raise ContentError(f"allocation of {tid} prices {r}'s sub-tasks {held} at {claimed}, "
                               f"{r}'s own tables say {cost:.6g}")
    if missing and not catching_up:
        raise ContentPending(f"allocation of {tid} relies on tables not received yet from {', '.join(missing)}",
                             tuple(missing))


def check_token(msg: dict[str, Any], robots: Collection[str] | None) -> None:
    """A token hand-over: hop and order consistent, addressee not visited yet, robots of the team."""
    tok, tid = msg["token"], msg.get("task_id")
    order, visited = tok["order"], tok["visited"]
    if tok["task_id"] != tid:
        raise ContentError(f"token for {tok['task_id']} in a message for {tid}")
    if msg["hop"] < len(visited):
        raise ContentError(f"token of {tid} at hop {msg['hop']} claims {len(visited)} turns taken")
    if msg["to"] not in order:
        raise ContentError(f"token of {tid} addressed to {msg['to']}, not in its order")
    if msg["to"] in visited:
        raise ContentError(f"token of {tid} addressed to {msg['to']}, which already had its turn")
    if not set(visited) <= set(order):
        raise ContentError(f"token of {tid} lists turns of robots outside its order")
    if robots is not None:
        strangers = sorted(set(order) - set(robots))
        if strangers:
            raise ContentError(f"token of {tid} has {strangers} in its order, not robots of the team")
