"""Per-task value types shared by the node's rooms (issue 22, item 3).

* :class:`TaskStateError`: a task asked to make a change its state does not allow (nodes/tasks.py's records
  refuse it: a bug, never a message's fault; the node reports it as an ``error`` event).
* :class:`Handover`: one token hand-over, a frozen value (to, hop, injected_at, the token's wire form, and who
  sent it when it was observed on the wire), instead of the dicts read by key (``TokenTrack.sent`` / ``seen``).
* :class:`RobotStatus`: the heartbeat's ``status``, an Enum (its values are robot_state.schema.json's enum), owned
  by the TaskRunner (written only through ``TaskRunner.set_status``).

The records themselves (TaskRecord, TokenTrack, their transitions) are nodes/tasks.py's.  Pure: no transport,
no clock.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType
from typing import Any

from taskupdate_ros.errors import TaskUpdateError


class TaskStateError(TaskUpdateError):
    """A task asked to make a change its state does not allow (a bug in the caller)."""


class RobotStatus(str, Enum):
    """The heartbeat's ``status`` (robot_state.schema.json); one owner: the task runner."""

    STARTING = "starting"
    EXECUTING = "executing"
    REPLANNING = "replanning"
    WAITING = "waiting"
    CYCLING = "cycling"
    IDLE = "idle"
    ERROR = "error"

    def __str__(self) -> str:
        return self.value


def tree_copy(x: Any) -> Any:
    """``copy.deepcopy`` of a decoded JSON tree (plain dicts and lists of scalars: three times as fast; anything
    else deep-copied as before).  Every node of a team process copies every token it observes: 100 hops x 25
    nodes at n = 100 (issue 23)."""
    t = type(x)
    if t is dict:
        return {k: tree_copy(v) for k, v in x.items()}
    if t is list:
        return [tree_copy(v) for v in x]
    if t is str or t is int or t is float or t is bool or x is None:
        return x
    return copy.deepcopy(x)


@dataclass(frozen=True)
class Handover:
    """One hand-over of a task's token: to ``to`` at ``hop``; ``token`` is its wire form (read-only).
    ``injected_at``: None when the message did not carry it (the schema makes it optional).
    ``sender`` and ``stamp``: of the message it was seen in (None for one this robot sends)."""

    task_id: str
    to: str
    hop: int
    injected_at: float | None
    token: Mapping[str, Any]
    sender: str | None = None
    stamp: float | None = None

    def __post_init__(self) -> None:
        if self.hop < 0:
            raise TaskStateError(f"hand-over of {self.task_id}: hop {self.hop} < 0")
        # its own deep copy, read-only at the top: the message it came from may be changed by its handler
        object.__setattr__(self, "token", MappingProxyType(tree_copy(dict(self.token))))

    @classmethod
    def from_message(cls, msg: Mapping[str, Any]) -> Handover:
        """From a decoded (schema-checked) token message."""
        at = msg.get("injected_at")
        return cls(str(msg["task_id"]), str(msg["to"]), int(msg["hop"]), None if at is None else float(at),
                   msg["token"], str(msg["sender"]), float(msg["stamp"]))

    def fields(self) -> dict[str, Any]:
        """The token message's own fields (what ``publish("token", task_id=..., **fields)`` sends)."""
        out: dict[str, Any] = {"to": self.to, "hop": self.hop, "injected_at": self.injected_at,
                               "token": tree_copy(dict(self.token))}
        if self.injected_at is None:
            del out["injected_at"]
        return out
