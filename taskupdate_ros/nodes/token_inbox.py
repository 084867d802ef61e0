"""The token protocol's messages as they arrive: tables, token hand-overs, allocations (moved out of
nodes/robot.py, issue 21 item 9).

Signed contents are checked against what this robot knows (:mod:`taskupdate_ros.security.content`): a message
that contradicts it is rejected (a :class:`ContentError`, which the inbox turns into ``message_rejected``); one
that relies on what has not arrived yet (its task, a robot's tables) is held (nodes/held.py).  Entitlement comes
from what this robot itself saw, never from the message's own fields (:meth:`TokenInbox.entitled`); a hand-over
that skips a robot heard live is refused (:meth:`TokenInbox.check_no_skip`); an allocation that gives this robot
a set its own tables have no behaviour for is refused before adoption.  An allocation is only a proposal: the
committed log decides (``TeamLog.offer_allocation``) and :meth:`TokenInbox.adopt_committed` adopts what it
committed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from taskupdate_ros.allocation import TablesMissing, Token, TokenError
from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import cancellation, decode_cache, messages
from taskupdate_ros.nodes.tasks import TaskRecord, TaskState
from taskupdate_ros.security.content import ContentError, ContentPending, check_allocation, check_token

if TYPE_CHECKING:
    from taskupdate_ros.nodes.robot import RobotNode


class TokenInbox:
    """Handlers of ``tables``, ``token`` and ``allocation`` for one robot node."""

    def __init__(self, node: RobotNode) -> None:
        self.node = node

    # ------------------------------------------------------------------------------------------ tables
    def on_tables(self, msg: dict[str, Any], text: str | None) -> None:
        """A robot's tables for a task (once per robot per task): kept, digest computed, held messages retried."""
        node = self.node
        tid, raw = msg["task_id"], msg["tables"]
        if raw["robot"] != msg["sender"]:
            raise ContentError(f"tables of {raw['robot']} for {tid} published by {msg['sender']}: a robot signs only "
                               "its own tables")
        digest, tables = decode_cache.tables(text, raw)
        rec = node.book.get(tid)
        if rec is not None and rec.state != TaskState.UNKNOWN and tables.m != len(rec.subtasks):
            raise ContentError(f"tables of {raw['robot']} for {tid} have m={tables.m}, the task has "
                               f"{len(rec.subtasks)} sub-tasks")
        old = node.tokens.store.get(tid, raw["robot"])
        if old is not None:
            if old[0] != digest:
                raise ContentError(f"{raw['robot']} published a second, different table for {tid}: the first is kept")
            return
        node.tokens.store.put(tid, raw["robot"], digest, tables)
        if text is not None:
            node.tokens.keep_text(tid, raw["robot"], text)
        node.held.release(tid)

    # ------------------------------------------------------------------------------------------ token
    def on_token(self, msg: dict[str, Any], text: str | None) -> None:
        node = self.node
        tid = msg["task_id"]
        try:
            check_token(msg, node.team_robots())
            Token.id_check(msg["token"])
        except TokenError as exc:
            raise ContentError(f"bad token: {exc}") from None
        self.check_no_skip(msg)  # (before it is observed: a skipping hand-over entitles nobody)
        rec = node.book.get(tid)
        if msg["to"] != node.robot_id:
            if rec is not None:
                node.tokens.observe(rec, msg)
            if not node.members.knows(msg["to"]) and node.members.is_coordinator():  # one report, not one per robot
                raise MessageError(f"token for {tid} addressed to {msg['to']!r}, a robot nobody has heard from")
            return
        try:  # the tables it names, each checked against the digest its robot signed
            tok = Token.from_wire(msg["token"], node.tokens.store.lookup(tid), schema_checked=True)
        except TablesMissing as exc:
            if rec is not None:
                node.tokens.observe(rec, msg)
            node.held.hold("token", msg, text, str(exc), tuple(exc.missing))
            return
        except TokenError as exc:  # never observed: a token proven inconsistent is not "a token on its way"
            raise ContentError(f"bad token: {exc}") from None  # (the fuzz test: a coordinator that saw one
            # addressed to itself started no token of its own, and the task stalled)
        if rec is not None:
            node.tokens.observe(rec, msg)
        if rec is None:  # the token overtook the new_task message: remember it until the task arrives
            rec = TaskRecord(tid, [], float(msg.get("injected_at", msg["stamp"])), "?", node.mode,
                             TaskState.UNKNOWN)
            node.book.add(rec)
            node.tokens.observe(rec, msg)
        if rec.allocation is not None and rec.allocation_text and msg["sender"] not in rec.answered:
            # a token for an allocated task: if its sender still does not list the task as allocated after
            # token_retry (it joined late, or was cut off), the watchdog sends it the allocation
            rec.answer_later(msg["sender"], node.t.monotonic() + node.config.token_retry)
        if not node.tokens.accept(rec, tok, msg):
            return
        if text is not None:
            rec.token.quote(text)  # (my allocation, if I am the last holder, quotes it)
        if rec.state == TaskState.QUEUED and node.book.current not in (None, tid):
            node.runner.maybe_preempt(rec)
        if rec.state != TaskState.UNKNOWN:
            node.tokens.take_turn(rec)

    def entitled(self, tid: str, msg: dict[str, Any]) -> Callable[[str], bool]:
        """Who may propose ``tid``'s allocation, from what this robot itself saw, never from the message's own
        fields (``turns``, ``order``): the holder of the last hand-over it saw (or that hand-over's sender), a
        robot that quotes the signed hand-over that gave it its turn (``handover``), or the coordinator
        (recovery)."""
        node = self.node
        rec = node.book.get(tid)
        seen = rec.token.seen if rec is not None else None

        def ok(sender: str) -> bool:
            if seen is not None and sender in (seen.sender, seen.to):
                return True
            if self.handed_to(tid, sender, msg.get("handover")):
                return True
            return node.members.coordinator(excluding=node.robot_id) == sender
        return ok

    def handed_to(self, tid: str, publisher: str, handover: Any) -> bool:
        """``handover`` is a token message for ``tid``, signed by a robot of the team, that gave ``publisher`` its
        turn and skips no robot I hear live: proof that it held the token (a hand-over I missed myself)."""
        codec = self.node.codec
        if not isinstance(handover, str) or codec.verifier is None and not self.node.insecure:
            return False
        try:
            inner = messages.decode("token", handover)
            if codec.verifier is not None and not codec.verifier.signed_by("token", inner):
                return False
            if inner["task_id"] != tid or inner["to"] != publisher or inner["sender"] == publisher:
                return False
            check_token(inner, self.node.team_robots())
            self.check_no_skip(inner)
        except (MessageError, KeyError, TypeError):
            return False
        return True

    def check_no_skip(self, msg: dict[str, Any]) -> None:
        """A token hand-over must not skip a robot I hear live (its heartbeat fresher than half the liveness
        timeout, so a robot the sender has just counted as lost is not held against it), nor me unless my own
        loop stalled lately (then the others may rightly have counted me lost)."""
        node = self.node
        tok = msg["token"]
        order, visited, to = tok["order"], set(tok["visited"]), msg["to"]
        fresh = node.config.liveness_timeout / 2
        now = node.t.monotonic()
        for r in order[:order.index(to)] if to in order else []:
            if r in visited or r == msg["sender"]:
                continue
            if r == node.robot_id:
                live = not node.members.stalled_lately()
            else:
                peer = node.members.peers.get(r)
                live = peer is not None and now - peer.last_seen <= fresh
            if live and r not in node.members.lost:
                raise ContentError(f"token of {msg['task_id']} from {msg['sender']} to {to} skips {r}, which "
                                   f"{node.robot_id} hears live and which had no turn")

    # ------------------------------------------------------------------------------------------ allocation
    def on_allocation(self, msg: dict[str, Any], text: str | None) -> None:
        node = self.node
        tid = msg["task_id"]
        rec = node.book.get(tid)
        if rec is None or rec.state == TaskState.UNKNOWN:
            node.held.hold("allocation", msg, text, "its task has not arrived")
            return
        if rec.allocation is not None:
            return  # the committed allocation is adopted; any other message for it is not a decision
        try:
            check_allocation(msg, rec.subtasks, node.tokens.store.lookup(tid), node.team_robots(),
                             self.entitled(tid, msg))
            self.check_executable(rec, msg)
        except ContentPending as exc:
            node.held.hold("allocation", msg, text, str(exc), exc.missing)
            return
        if text is not None:  # a proposal: adopted once (and as) the log commits it
            node.order.offer_allocation(msg, text)

    def adopt_allocation(self, msg: dict[str, Any], text: str | None) -> None:
        """Adopt an allocation (the task runner), then withdraw the sub-tasks cancelled while the task was queued
        that it still assigns (priced before the cancel: nodes/cancellation.py ``withdraw_cancelled``)."""
        node = self.node
        node.runner.on_allocation(msg, text)
        out = cancellation.withdraw_cancelled(node, msg["task_id"])
        if out is not None and out.dropped:
            node.event("cancel_applied", f"{node.robot_id} dropped the sub-tasks {out.dropped} of {out.task_id}, "
                       f"cancelled while it was queued, from its allocation: cost {out.cost_before} -> "
                       f"{out.cost_after}", task_id=out.task_id, subtasks=out.dropped, cost_before=out.cost_before,
                       cost_after=out.cost_after)

    def check_executable(self, rec: TaskRecord, msg: dict[str, Any]) -> None:
        """An allocation that gives me a set my own tables have no behaviour for is rejected before adoption."""
        node = self.node
        mine = sorted(j for j, r in enumerate(msg["alpha"]) if r == node.robot_id)
        can = getattr(node.planner, "can_execute", None)
        if mine and rec.tables is not None and can is not None and not can(rec.tables, mine):
            raise ContentError(f"allocation of {rec.task_id} gives {node.robot_id} sub-tasks {mine}, for which its "
                               "own tables have no behaviour")

    def adopt_own(self, msg: dict[str, Any], text: str) -> None:
        self.node.order.offer_allocation(msg, text)  # my allocation as the last holder: a proposal like anyone's

    def adopt_committed(self, msg: dict[str, Any], text: str, inherited: bool | None) -> None:
        """The allocation the team's log committed for a task: every robot adopts this one.  ``inherited``: it
        was committed before this process started (True), during its life (False), or not known (None: a
        snapshot; judged by its stamp)."""
        node = self.node
        rec = node.book.get(msg["task_id"])
        if rec is not None:
            rec.note_inherited(inherited)
        node.inbox.handle("allocation", self.adopt_allocation, msg, text)
        rec = node.book.get(msg["task_id"])
        if rec is not None and rec.inherited is None:
            rec.note_inherited(inherited)
