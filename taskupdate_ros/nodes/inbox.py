"""A robot's way in: every sample from the transport to its handler (moved out of nodes/robot.py, issue 21 item 9).

:meth:`Inbox.receiver` builds the transport callback of one message kind: raft traffic addressed to others is
skipped unverified (nodes/consensus_node.py); the rest is decoded by the node's
:class:`~taskupdate_ros.nodes.messages.Codec` (size, JSON, schema, signature, boot epoch); a message of a sender
whose boot is not confirmed yet is kept by the codec and released once it is; one that fails authentication is
dropped with a rate-limited ``auth_failed`` event (:meth:`Inbox.auth_failed`); a robot whose team file differs
(an *outsider*, told by its heartbeats: nodes/heartbeat.py) is heard only for its heartbeats.
:meth:`Inbox.handle` runs a handler: a :class:`ContentError` becomes ``message_rejected``, a
:class:`MessageError` ``invalid_message``, anything else an ``error`` event (the node's ``internal_error``): no
handler raises into the transport.  :meth:`Inbox.compromised` reports a key used by two live processes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import consensus_node
from taskupdate_ros.nodes.context import Duty, NodeContext
from taskupdate_ros.nodes.messages import Codec
from taskupdate_ros.security import FORGED, AuthError, clean
from taskupdate_ros.security.content import ContentError
from taskupdate_ros.transport.base import Transport

Handler = Callable[[dict[str, Any], "str | None"], None]
InternalError = Callable[[str, BaseException], None]

AUTH_REPORT_PERIOD = 5.0  # at most one auth_failed event per (claimed sender, reason) in this period
MAX_REPORTED_SENDERS = 1024


class Inbox(Duty):
    """Receiving, authentication reports and handler errors of one robot node."""

    def __init__(self, ctx: NodeContext, transport: Transport, codec: Codec, topics: Mapping[str, str],
                 internal_error: InternalError) -> None:
        super().__init__(ctx)
        self.t = transport
        self.codec = codec
        self.topics = topics
        self.internal_error = internal_error
        self.outsiders: set[str] = set()  # robots whose heartbeats carry another team file's digest
        self.auth_reported: dict[tuple[str, str, str], float] = {}
        self.compromise_reported: set[str] = set()
        self.auth_suppressed = 0
        self._receivers: dict[str, Callable[[Any], None]] = {}

    def shut_out(self, robot: str) -> None:
        """``robot``'s team file differs from mine: nothing but its heartbeats counts (unless it was a member)."""
        self.outsiders.add(robot)

    def let_in(self, robot: str) -> None:
        self.outsiders.discard(robot)

    def receiver(self, kind: str, handler: Handler,
                 unneeded: Callable[[Any], bool] | None = None) -> Callable[[Any], None]:
        """The transport callback of ``kind``'s topic; ``unneeded(data)`` true: the sample goes no further (it was
        put aside unchecked: a heartbeat that repeats one verified a moment ago, nodes/heartbeat.py)."""
        def receive(data: Any) -> None:
            if kind == consensus_node.KIND and not consensus_node.addressed_to(data, self.robot_id):
                return  # others' raft traffic: not verified (nodes/consensus_node.py)
            if unneeded is None or not unneeded(data):
                checked(data)

        def checked(data: Any) -> None:
            try:  # (a heartbeat: read only, so it may be the process's one parse for all its nodes)
                msg = self.codec.decode(kind, data, shared=kind == "robot_state")
            except AuthError as exc:
                if exc.reason == "unconfirmed":  # kept until its sender's boot is heard live (messages.Codec);
                    if kind != "robot_state":  # a heartbeat is not: the next ones say the same, newer
                        self.codec.keep(exc.sender, kind, data)
                    return
                if exc.reason in FORGED:
                    self.t.reject_sample(exc.reason)
                self.auth_failed(kind, exc)
                return
            except MessageError as exc:
                self.t.reject_sample("invalid")
                self.event("invalid_message", str(exc), "warning", topic=self.topics[kind],
                           sample=clean(data, 120))
                return
            if msg["sender"] in self.outsiders and kind != "robot_state" and not self.members.knows(msg["sender"]):
                return  # a robot with another team file, never a member: nothing it says counts
            self.handle(kind, handler, msg, data if isinstance(data, str) else None)
            for again, text in self.codec.released(msg["sender"]):
                self._receivers[again](text)
        self._receivers[kind] = checked
        return receive

    def checked(self, kind: str) -> Callable[[Any], None]:
        """``kind``'s receiver without its ``unneeded`` filter: every check, then the handler."""
        return self._receivers[kind]

    def compromised(self, robot: str, how: str) -> None:
        """Two live processes sign as ``robot``: its key was copied.  Reported once per robot (an error event,
        which watch and the dashboard keep in view)."""
        if robot in self.compromise_reported:
            return
        self.compromise_reported.add(robot)
        self.event("key_compromise", f"{robot}'s key is used by two live processes at once ({how}): the key "
                   f"was copied; replace it (a new team file without it) and find the second process", "error",
                   robot=robot)

    def auth_failed(self, kind: str, exc: AuthError) -> None:
        """At most one event per (claimed sender, reason, topic) every AUTH_REPORT_PERIOD; an unknown sender is
        reported once per topic, ever (bounded memory).  A robot's older boot still sending new heartbeats
        well after a newer one appeared (not a restart's last messages in flight) is a key compromise."""
        if exc.reason == "duplicate":  # a durable message accepted before (transient-local, catch-up)
            return
        if (exc.reason == "old_boot" and exc.fresh and kind == "robot_state" and exc.newest is not None
                and exc.fenced_for > 2 * self.config.liveness_timeout):
            self.compromised(exc.sender, f"boots {exc.boot:016x} and {exc.newest:016x} both send heartbeats")
        sender = clean(exc.sender, 80)
        key = (sender, exc.reason, kind)
        now = self.clock()
        last = self.auth_reported.get(key)
        if last is not None and (exc.reason == "unknown_sender" or now - last < AUTH_REPORT_PERIOD):
            self.auth_suppressed += 1
            return
        if len(self.auth_reported) >= MAX_REPORTED_SENDERS:
            self.auth_reported.pop(next(iter(self.auth_reported)))
        self.auth_reported[key] = now
        self.event("auth_failed", f"{self.robot_id} dropped a {kind} message: {clean(exc.detail, 300)}", "warning",
                   sender=sender, reason=exc.reason, topic=self.topics[kind], suppressed=self.auth_suppressed)

    def handle(self, kind: str, handler: Handler, msg: dict[str, Any], text: str | None) -> None:
        """Run a handler; what is wrong with the message becomes ``invalid_message``, a bug an ``error``."""
        try:
            handler(msg, text)
        except ContentError as exc:
            self.event("message_rejected", f"{self.robot_id} rejected a {kind} message from "
                       f"{clean(msg.get('sender'), 80)}: {clean(exc, 400)}", "warning",
                       task_id=msg.get("task_id") if isinstance(msg.get("task_id"), str) else None,
                       sender=clean(msg.get("sender"), 80), topic=self.topics[kind])
        except MessageError as exc:
            self.event("invalid_message", f"{kind} message rejected: {exc}", "warning",
                       task_id=msg.get("task_id") if isinstance(msg.get("task_id"), str) else None,
                       topic=self.topics[kind])
        except Exception as exc:
            self.internal_error(f"handling {kind}", exc)
