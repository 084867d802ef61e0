"""Messages a robot keeps until what they rely on arrives (moved out of nodes/robot.py, issue 21 item 9).

An allocation or a token whose task has not arrived, or that names tables not received yet, is held
(:meth:`HeldMessages.hold`: one ``message_held`` event per message, at most ``MAX_HELD``, the oldest dropped with
``message_dropped``), handled again when its task or tables arrive (:meth:`HeldMessages.release`) and dropped after
``forget_after`` (:meth:`HeldMessages.expire`; the only proposal of a task still open in the log is kept).  The
tables they wait for are asked for in every heartbeat (:meth:`HeldMessages.wants_tables`).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, ItemsView, Mapping
from typing import Any, NamedTuple

from taskupdate_ros.nodes.context import Duty, NodeContext
from taskupdate_ros.nodes.inbox import Handler

MAX_HELD = 64  # allocations / tokens held for their task or tables, per node
MAX_WANTED = 8  # tasks whose missing tables one heartbeat asks for (robot_state.schema.json: wants_tables)


class Held(NamedTuple):
    """A message kept until what it relies on arrives."""

    deadline: float
    why: str
    msg: dict[str, Any]
    text: str | None
    missing_tables: tuple[str, ...]  # the robots whose tables it waits for: asked for in every heartbeat


class HeldMessages(Duty):
    """The held messages of one robot node, by (kind, task id), oldest first."""

    def __init__(self, ctx: NodeContext, handle: Callable[[str, Handler, dict[str, Any], str | None], None],
                 handlers: Mapping[str, Handler], is_open: Callable[[str], bool],
                 lacks_tables: Callable[[str, str], bool]) -> None:
        """``handle``: the inbox's (a handler's failure becomes an event); ``handlers``: of the kinds held
        (allocation, token), tried again in that order; ``is_open(task_id)``: the task is open in the log;
        ``lacks_tables(task_id, robot)``: this robot knows the task but not the tables of ``robot`` for it."""
        super().__init__(ctx)
        self.handle = handle
        self.handlers = handlers
        self.is_open = is_open
        self.lacks_tables = lacks_tables
        self._held: OrderedDict[tuple[str, str], Held] = OrderedDict()
        self.noted: OrderedDict[tuple[str, str], None] = OrderedDict()

    def __contains__(self, key: object) -> bool:
        return key in self._held

    def __len__(self) -> int:
        return len(self._held)

    def items(self) -> ItemsView[tuple[str, str], Held]:
        return self._held.items()

    def hold(self, what: str, msg: dict[str, Any], text: str | None, why: str,
             missing_tables: tuple[str, ...] = ()) -> None:
        """Keep a message that relies on something not received yet (re-handled when it arrives).
        ``missing_tables``: the robots whose tables it waits for, asked for in every heartbeat meanwhile."""
        key = (what, str(msg["task_id"]))
        if key not in self.noted:  # one event per held message, not one per retry
            self.noted[key] = None
            while len(self.noted) > 4 * MAX_HELD:
                self.noted.popitem(last=False)
            self.event("message_held", f"{self.robot_id} holds the {what} of {msg['task_id']}: {why}", "info",
                       task_id=msg["task_id"], sender=msg["sender"])
        self._held[key] = Held(self.clock() + self.config.forget_after, why, msg, text,
                               tuple(sorted(missing_tables)))
        while len(self._held) > MAX_HELD:
            (w, tid), old = self._held.popitem(last=False)
            self.event("message_dropped", f"{self.robot_id} drops the held {w} of {tid} (too many held): {old.why}",
                       "warning", task_id=tid)

    def release(self, task_id: str) -> None:
        """Something for ``task_id`` arrived: try its held messages again."""
        for what, handler in self.handlers.items():
            item = self._held.pop((what, task_id), None)
            if item is not None:
                self.handle(what, handler, item.msg, item.text)

    def expire(self) -> None:
        now = self.clock()
        for key, (deadline, why, _msg, _text, _missing) in list(self._held.items()):
            if now > deadline and key[0] == "allocation" and self.is_open(key[1]):
                continue  # the only proposal of a task still open in the log: kept (bounded by MAX_HELD)
            if now > deadline:
                del self._held[key]
                self.event("message_dropped", f"{self.robot_id} drops the {key[0]} of {key[1]} it held for "
                           f"{self.config.forget_after:g} s: {why}", "warning", task_id=key[1])

    def wants_tables(self) -> dict[str, Any]:
        """The heartbeat's ``wants_tables``: the tables my held tokens and allocations wait for (the oldest
        first, as many as the schema allows)."""
        wants: dict[str, set[str]] = {}
        for (_what, tid), item in self._held.items():
            if item.missing_tables and (tid in wants or len(wants) < MAX_WANTED):
                # (my own too, for a task I know: a restarted robot lacks the tables its earlier life published)
                wants.setdefault(tid, set()).update(r for r in item.missing_tables if r != self.robot_id
                                                    or self.lacks_tables(tid, r))
        out = [{"task_id": tid, "robots": sorted(rs)[:128]} for tid, rs in wants.items() if rs]
        return {"wants_tables": out} if out else {}
