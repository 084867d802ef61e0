"""A task id stands for one task for the life of the team (issue 21 item 3; moved out of nodes/robot.py, item 9).

:meth:`TaskIds.on_new_task` is the robot's ``new_task`` handler: a message that claims to re-allocate a robot's
sub-tasks (``origin``) is refused (re-allocations are decisions of the committed log); an id the log knows with
other content is refused once per (id, content) with ``task_rejected`` (``admission``, ``conflict``: ``inject``
prints it and exits 2); the same content again gets the committed allocation resent by the log's leader (at most
once per ``token_retry``); then the message goes to the log (``TeamLog.on_new_task``).  :meth:`TaskIds.remember`
keeps the digest of each task the log delivered here (:meth:`TaskIds.content_of`: the cancellation's "do I know
this task").
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from taskupdate_ros.nodes.context import Duty, NodeContext
from taskupdate_ros.nodes.team_log import TeamLog, content_digest
from taskupdate_ros.security import clean
from taskupdate_ros.security.content import ContentError, task_digest
from taskupdate_ros.transport.base import Transport

MAX_TASK_DIGESTS = 20_000  # task ids whose content this robot remembers (a reused id with other content)
MAX_ANSWERED = 64  # task ids whose same-content new_task was answered lately


class TaskIds(Duty):
    """The content each task id stands for, as one robot knows it."""

    def __init__(self, ctx: NodeContext, transport: Transport, order: TeamLog, allocation_topic: str) -> None:
        super().__init__(ctx)
        self.t = transport
        self.order = order
        self.allocation_topic = allocation_topic
        self.task_digests: OrderedDict[str, str] = OrderedDict()  # task id -> task_digest of its content
        self.conflicts_reported: OrderedDict[tuple[str, str], None] = OrderedDict()
        self.dup_answered: dict[str, float] = {}  # task id -> when a same-content new_task may be answered again

    def remember(self, tid: str, msg: dict[str, Any]) -> None:
        """``msg`` (a new_task) was delivered here by the log."""
        self.task_digests[tid] = task_digest(msg["subtasks"], msg.get("mode"))
        self.task_digests.move_to_end(tid)
        while len(self.task_digests) > MAX_TASK_DIGESTS:
            self.task_digests.popitem(last=False)

    def content_of(self, tid: str) -> str | None:
        """The digest of what ``tid`` stands for here: a task delivered to this robot by the log (None: none)."""
        return self.task_digests.get(tid)

    def on_new_task(self, msg: dict[str, Any], text: str | None) -> None:
        """A new_task: a task id is bound to its content for the life of the team.  The same id with other
        sub-tasks or mode is refused (``task_rejected`` with ``admission``, which ``inject`` prints and exits 2
        with); the same content again gets the existing allocation resent (by the coordinator)."""
        tid = msg["task_id"]
        if msg.get("origin") is not None:
            raise ContentError(f"task {tid} from {clean(msg['sender'], 80)} claims to re-allocate "
                               f"{clean(msg['origin'].get('robot'), 80)}'s sub-tasks: re-allocations are decisions "
                               "of the team's committed log, never a message's claim")
        digest, known = content_digest(msg["subtasks"], msg.get("mode")), self.order.content_digest(tid)
        if known is not None and known != digest:
            self._conflict(tid, digest, msg)
            return
        if known is not None:
            now = self.clock()
            if now >= self.dup_answered.get(tid, -1e18):
                again = self.order.announce(tid)  # the leader: the committed allocation again, and its event
                if again is not None:
                    self.dup_answered[tid] = now + self.config.token_retry
                    while len(self.dup_answered) > MAX_ANSWERED:
                        self.dup_answered.pop(next(iter(self.dup_answered)))
                    self.t.publish(self.allocation_topic, again)
        self.order.on_new_task(msg, text)

    def _conflict(self, tid: str, digest: str, msg: dict[str, Any]) -> None:
        key = (tid, digest)
        if key in self.conflicts_reported:
            return
        self.conflicts_reported[key] = None
        while len(self.conflicts_reported) > MAX_TASK_DIGESTS:
            self.conflicts_reported.popitem(last=False)
        reason = (f"task id {tid} was used before for other sub-tasks or another mode; a task id stands "
                  "for one task for the life of the team: choose a new id")
        self.event("task_rejected", f"{self.robot_id} refused {clean(msg['sender'], 80)}'s task {tid}: "
                   f"{reason}", "warning", task_id=tid, task_ids=[tid], operator=msg["sender"],
                   reason=reason, admission=True, conflict=True,
                   digest=task_digest(msg["subtasks"], msg.get("mode")))  # (the injector's digest)
