"""The robot node: execution in simulated time, table synthesis in a worker, the token protocol (Alg. 3).

Protocol (docs/ARCHITECTURE.md, "Protocol"):

1. Every robot publishes ``robot_state`` once per step period; these are the heartbeats liveness is
   derived from (:mod:`~taskupdate_ros.nodes.membership`).
2. ``new_task`` (task_id, LTL sub-tasks): the leader of the team's committed log admits it into the log or
   refuses it (:mod:`~taskupdate_ros.nodes.team_log`, topic ``raft``, docs/PROTOCOL.md); for each admitted
   entry, in log order, each robot acknowledges with a ``task_received`` event and queues the task
   (:mod:`~taskupdate_ros.nodes.tasks`).  Tasks run one at a time in that order.
3. Starting a task: snapshot the execution state, hold position (status ``replanning``) and compute
   ζ, Γ in a worker; heartbeats go on.
4. The token (:mod:`~taskupdate_ros.nodes.token_protocol`): the coordinator starts it, each robot takes
   its turn when its tables are ready, the last holder proposes the allocation to the log.
5. On the committed allocation (exactly once per task_id: the log commits one) every robot switches to the
   behaviour for its assigned subset and resumes; robot_state reports when that behaviour's prefix is
   complete (``prefix_complete``, status ``cycling``) and which assigned sub-tasks hold on the executed word.

Every message is signed and verified in one place (:class:`~taskupdate_ros.nodes.messages.Codec`, used by
``_publish`` and ``_receiver``); one that fails authentication is dropped with a rate-limited ``auth_failed``
event naming the claimed sender and the reason.  Signed contents are then checked against what this robot
knows (:mod:`taskupdate_ros.security.content`): an allocation or token that contradicts it is rejected with
an event; one that relies on what has not arrived yet (its task, a robot's tables) is held, within
``forget_after``.  A message that fails its checks is dropped with an ``invalid_message`` event; a bug
met while handling one
is an ``error`` event with the traceback in the log (``internal_errors`` counts them).  No handler raises.
Failures (docs/RELIABILITY.md): the watchdog runs once per step; recovery decisions are in
:mod:`~taskupdate_ros.nodes.recovery`.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from taskupdate_ros.allocation import TablesMissing, Token, TokenError
from taskupdate_ros.consensus import Cancel, ConsensusError, MemoryStorage, Outcome, SQLiteStorage, Storage
from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.modes import DEFAULT_MODE, MODES  # the allocation modes (one definition)
from taskupdate_ros.nodes import body, cancellation, consensus_node, decode_cache, handback, messages, recovery, state
from taskupdate_ros.nodes.admission import AdmissionLimits
from taskupdate_ros.nodes.clocks import DEFAULT_BOUND
from taskupdate_ros.nodes.clocks import describe as describe_skew
from taskupdate_ros.nodes.context import NodeContext
from taskupdate_ros.nodes.events import EventPublisher, jsonable
from taskupdate_ros.nodes.executor import DEFAULT_STEP_TIMEOUT_FACTOR
from taskupdate_ros.nodes.heartbeat import BeatPacer
from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.planner import Planner
from taskupdate_ros.nodes.recovery import reallocation_id
from taskupdate_ros.nodes.reliability import ReliabilityConfig
from taskupdate_ros.nodes.task_runner import TaskRunner
from taskupdate_ros.nodes.task_state import RobotStatus
from taskupdate_ros.nodes.tasks import TaskBook, TaskRecord, TaskState
from taskupdate_ros.nodes.team_log import STORE_NAME, TeamLog, content_digest
from taskupdate_ros.nodes.token_protocol import TokenProtocol
from taskupdate_ros.security import FORGED, AuthError, Security, clean
from taskupdate_ros.security.content import (
    ContentError,
    ContentPending,
    check_allocation,
    check_token,
    task_digest,
)
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, Transport

__all__ = ["DEFAULT_MODE", "MODES", "RobotNode", "TaskState", "reallocation_id"]
Handler = Callable[[dict[str, Any], "str | None"], None]

MAX_HELD = 64  # allocations / tokens held for their task or tables, per node
MAX_WANTED = 8  # tasks whose missing tables one heartbeat asks for (robot_state.schema.json: wants_tables)
AUTH_REPORT_PERIOD = 5.0  # at most one auth_failed event per (claimed sender, reason) in this period
MAX_REPORTED_SENDERS = 1024
MAX_TASK_DIGESTS = 20_000  # task ids whose content this robot remembers (a reused id with other content)



class Held(NamedTuple):
    """A message kept until what it relies on arrives (``_hold``)."""

    deadline: float
    why: str
    msg: dict[str, Any]
    text: str | None
    missing_tables: tuple[str, ...]  # the robots whose tables it waits for: asked for in every heartbeat


class RobotNode:
    """One robot; all methods run on the transport's callback thread (see transport.base)."""

    def __init__(self, transport: Transport, planner: Planner, namespace: str = DEFAULT_NAMESPACE,
                 step_period: float = 0.2, mode: str = DEFAULT_MODE, liveness_timeout: float | None = None,
                 event_rate: float = 20.0, wait_at_step: int | None = None, token_retry: float | None = None,
                 stall_timeout: float | None = None, startup_grace: float | None = None,
                 forget_after: float | None = None, security: Security | None = None,
                 admission: AdmissionLimits | None = None, state_dir: str | None = None,
                 max_clock_offset: float = DEFAULT_BOUND, executor: Any = "sim",
                 step_timeout_factor: float = DEFAULT_STEP_TIMEOUT_FACTOR, nav2_action: str = "",
                 consensus_storage: Storage | None = None, voters: Sequence[str] | None = None,
                 return_factor: float = handback.DEFAULT_RETURN_FACTOR) -> None:
        """``wait_at_step``: execute that many steps, then hold (status ``waiting``) until a task arrives, as in
        the paper's scenario where the new task arrives after ``new_task.after_steps`` steps.  The periods
        left ``None`` get the defaults of :meth:`ReliabilityConfig.from_options`.  ``security``: this robot's
        key and the team file (None: insecure, nothing signed or verified; the heartbeats say so);
        ``admission`` bounds the queue this robot admits while it leads the team's log (default
        :class:`AdmissionLimits`).  ``state_dir``: where this robot keeps its boot epoch and the newest boot
        of every sender between runs (:mod:`~taskupdate_ros.nodes.state`; None: nothing kept).
        ``max_clock_offset``: a peer whose wall clock is further than this from mine is reported
        (``clock_skew``, once).
        ``executor``: ``sim`` (advance one step per step period, as always), ``topic``,
        ``nav2`` or an Executor object (nodes/executor.py, nodes/body.py), ``step_timeout_factor`` its steps' time
        bound per unit of model cost, ``nav2_action`` the NavigateToPose action (default /<robot_id>/...).
        ``return_factor``: with a body, hand sub-tasks back when a re-plan costs more than this times the rest
        (nodes/handback.py).
        ``consensus_storage``: where this robot keeps its share of the team's log (default: state_dir's
        consensus.sqlite, or memory without a state_dir; the simulator passes its simulated disks).
        ``voters``: the robots whose majority decides (default: every robot of the team file; ``taskupdate
        robot`` and ``team`` pass the scenario's robots; without a team file, default the planner's ``team``),
        announced with the team file's digest so robots that count different majorities never decide together."""
        if mode not in MODES:
            raise TaskUpdateError(f"unknown allocation mode {mode!r} (choose from {', '.join(MODES)})")
        self.config = ReliabilityConfig.from_options(
            step_period, liveness_timeout=liveness_timeout, token_retry=token_retry, stall_timeout=stall_timeout,
            startup_grace=startup_grace, forget_after=forget_after, event_rate=event_rate)
        self.t = transport
        self.planner = planner
        self.robot_id = planner.robot_id
        self.ns = namespace
        self.step_period = self.config.step_period
        self.mode = mode
        secure = security is not None and not security.insecure
        self.peer_boots = state.PeerBoots(state_dir) if state_dir and secure else None
        self.codec = messages.Codec(security, transport.monotonic, decode_cache.decode, decode_cache.signatures(),
                                    boot=state.next_boot(state_dir, int(transport.wall() * 1000)) if secure else None,
                                    known=self.peer_boots.load() if self.peer_boots is not None else None)
        if security is not None and not self.codec.insecure and security.member != self.robot_id:
            raise TaskUpdateError(f"robot {self.robot_id}: its key belongs to {security.member!r}")
        self.insecure = self.codec.insecure
        self.members = Membership(self.robot_id, transport.monotonic, self.config, wall=transport.wall,
                                  max_clock_offset=max_clock_offset)
        self.boot = self.members.boot
        self.pacer = BeatPacer(transport.monotonic)  # an unchanged heartbeat every quiet_beat, not every step
        self.book = TaskBook()
        self.ledger = recovery.Ledger()
        self.cancels = cancellation.Cancellations()  # cancelled tasks, completed sub-tasks (_apply_cancel)
        self.events = EventPublisher(self._publish, transport.logger, transport.monotonic, self.config.event_rate)
        self.event = self.events.publish
        ctx = NodeContext(self.robot_id, self.config, transport.monotonic, self.members, self._publish, self.event,
                          wall=transport.wall)
        self.tokens = TokenProtocol(ctx, self._adopt_own_allocation)
        self.held: OrderedDict[tuple[str, str], Held] = OrderedDict()
        self.held_noted: OrderedDict[tuple[str, str], None] = OrderedDict()
        self.auth_reported: dict[tuple[str, str, str], float] = {}
        self.compromise_reported: set[str] = set()
        self.mismatch_reported: OrderedDict[tuple[str, str], None] = OrderedDict()
        self.outsiders: set[str] = set()  # robots whose heartbeats carry another team file's digest
        self.task_digests: OrderedDict[str, str] = OrderedDict()  # task id -> task_digest of its content
        self.conflicts_reported: OrderedDict[tuple[str, str], None] = OrderedDict()
        self.dup_answered: dict[str, float] = {}  # task id -> when a same-content new_task may be answered again
        self.auth_suppressed = 0
        self.runner = TaskRunner(planner, mode, self.book, self.ledger, self.members, self.tokens,
                                 clock=transport.monotonic, worker=transport.run_in_worker, event=self.event,
                                 on_error=self._internal_error, publish_state=self._publish_state,
                                 wait_at_step=wait_at_step)
        self.runner.adjust_tables = lambda rec, tables: cancellation.mask_tables(self, rec, tables)
        # the team's decisions: the quorum-committed log (nodes/team_log.py), a majority of the voters: the
        # team file's robots (or the scenario's among them: ``voters``); without a team file (insecure) the
        # scenario's robots, which the caller must name
        team = self._team_robots()
        if team is None:
            voters = voters if voters is not None else getattr(planner, "team", None)
            if not voters or self.robot_id not in voters:
                raise TaskUpdateError(f"robot {self.robot_id}: without a team file the robots that vote (its "
                                      f"scenario's, with it) must be known; got {voters!r}")
            team = sorted(set(voters))
        elif voters is not None:
            strangers = sorted(set(voters) - set(team))
            if strangers:
                raise TaskUpdateError(f"robot {self.robot_id}: voters {strangers[:3]} are not robots of the team file")
            team = sorted(set(voters))
        self.voters = team
        store = consensus_storage if consensus_storage is not None else self._consensus_store(state_dir, team)
        self.order = TeamLog(ctx, transport, self.codec, team, store,
                             namespace=namespace, deliver=self._on_new_task, adopt=self._adopt_committed,
                             limits=admission, tick_period=max(0.02, min(0.1, self.step_period / 2)),
                             on_cancel=self._committed_cancel, on_return=lambda *a: self.handback.committed(*a),
                             cancel_any=self.codec.team.cancellers() if self.codec.team is not None else ())
        self.runner.may_start = self.order.settled
        self.internal_errors = 0
        self.step = 0
        self._receivers: dict[str, Callable[[Any], None]] = {}
        self.handback = handback.HandBack(self, return_factor)  # sub-tasks handed back to the team (issue 24)
        self.body = body.driver_for(self, executor, step_timeout_factor, nav2_action,  # None: executor sim
                                    self.handback)
        self.topics = {k.name: k.topic_in(namespace) for k in KINDS.team()}
        for topic in self.topics.values():
            self.t.advertise(topic)
        # in the registry's order (kinds.py): allocation first, so a (re)starting robot that gets both topics
        # replayed learns which tasks are done before it sees them as new (the dds loop takes readers in
        # subscription order)
        for kind, handler in messages.bind("robot", {
                "allocation": self._on_allocation, "new_task": self._on_new_task_msg, "tables": self._on_tables,
                "token": self._on_token, "robot_state": self._on_robot_state, "raft": self.order.receive,
                "cancel": self._on_cancel, "subtask_return": self.handback.on_request}):
            self.t.subscribe(self.topics[kind.name], self._receiver(kind.name, handler))
        self.t.on_invalid_sample(lambda topic, reason: self.event(
            "invalid_message", f"dropped a sample on {topic}: {reason}", "warning", topic=topic))
        self.timer = self.t.create_timer(self.config.step_period, self._tick)
        if self.insecure:
            transport.logger.warning("%s runs INSECURE: it signs nothing and believes every message", self.robot_id)
        self.t.call_soon(self._publish_state)
        self.t.call_soon(self.order.sync)

    def _consensus_store(self, state_dir: str | None, team: list[str]) -> Storage:
        """The robot's share of the committed log: ``state_dir/consensus.sqlite`` (kept across restarts and power
        cuts), or memory when the robot has no state directory."""
        if not state_dir:
            return MemoryStorage()
        try:
            os.makedirs(state_dir, exist_ok=True)
            return SQLiteStorage(os.path.join(state_dir, STORE_NAME), team)
        except (OSError, ConsensusError) as exc:
            raise TaskUpdateError(f"robot {self.robot_id}: state_dir {state_dir}: {exc}") from None

    # ------------------------------------------------------------------------------------------ queries
    def task_state(self, task_id: str) -> TaskState | None:
        rec = self.book.get(task_id)
        return rec.state if rec is not None else None

    def allocation_of(self, task_id: str) -> dict[str, Any] | None:
        """The allocation message this robot adopted for ``task_id``."""
        rec = self.book.get(task_id)
        return rec.allocation if rec is not None else None

    def assigned(self, task_id: str) -> list[int]:
        """The sub-tasks of ``task_id`` this robot does (the allocation's, less what was re-allocated away)."""
        rec = self.book.get(task_id)
        return self.runner.mine(rec) if rec is not None else []

    def holds_token(self, task_id: str) -> bool:
        rec = self.book.get(task_id)
        return rec is not None and rec.token.held is not None

    @property
    def current_task(self) -> str | None:
        return self.book.current

    def queued(self) -> list[str]:
        return list(self.book.queue)

    @property
    def status(self) -> RobotStatus:
        return self.runner.status

    @property
    def current_task_of_behaviour(self) -> str | None:
        """The task whose allocation gave the behaviour the robot executes now."""
        return self.runner.current_task_of_behaviour

    def live_robots(self) -> list[str]:
        return self.members.live()

    def summary(self) -> dict[str, Any]:
        return {"robot": self.robot_id, "status": self.runner.status.value, "current": self.book.current,
                "queue": self.queued(), "tasks": {t: str(r.state) for t, r in self.book.records.items()},
                "internal_errors": self.internal_errors, "order": self.order.summary()}

    def retune(self, config: ReliabilityConfig | None = None, mode: str | None = None) -> None:
        """Apply new periods and/or allocation mode to the running node (a ROS parameter set): every part
        reads the new config from now on, and the heartbeat timer restarts at the new step period.  (The queue
        bounds are not live: the ledger every robot runs applies them.)"""
        if mode is not None:
            if mode not in MODES:
                raise TaskUpdateError(f"unknown allocation mode {mode!r} (choose from {', '.join(MODES)})")
            self.mode = self.runner.mode = mode
        if config is not None:
            old, self.config = self.config, config
            self.members.config = self.tokens.config = self.order.config = config
            self.events.rate = config.event_rate
            self.step_period = config.step_period
            if config.step_period != old.step_period:
                self.timer.cancel()
                self.timer = self.t.create_timer(config.step_period, self._tick)

    # ------------------------------------------------------------------------------------------ messaging
    def _publish(self, kind: str, /, **fields: Any) -> tuple[dict[str, Any], str] | None:
        if kind == "allocation":
            fields.setdefault("decided_by", "log")  # a proposal: the committed log decides (nodes/commits.py)
        msg = messages.make(kind, self.robot_id, self.t.wall(), **fields)
        try:
            text = self.codec.encode(kind, msg)
        except MessageError as exc:  # too big, or our own bug: an error event, never a crash
            self.t.logger.error("not sent: %s", exc)
            if kind != "event":  # (an event that cannot be sent must not produce another)
                self.event("error", f"{kind} message not sent: {exc}", "error", task_id=fields.get("task_id"))
            return None
        self.t.publish(self.topics[kind], text)
        return msg, text

    def _receiver(self, kind: str, handler: Handler) -> Callable[[Any], None]:
        def receive(data: Any) -> None:
            if kind == consensus_node.KIND and not consensus_node.addressed_to(data, self.robot_id):
                return  # others' raft traffic: not verified (nodes/consensus_node.py)
            try:
                msg = self.codec.decode(kind, data)
            except AuthError as exc:
                if exc.reason == "unconfirmed":  # kept until its sender's boot is heard live (messages.Codec)
                    self.codec.keep(exc.sender, kind, data)
                    return
                if exc.reason in FORGED:
                    self.t.reject_sample(exc.reason)
                self._auth_failed(kind, exc)
                return
            except MessageError as exc:
                self.t.reject_sample("invalid")
                self.event("invalid_message", str(exc), "warning", topic=self.topics[kind],
                           sample=clean(data, 120))
                return
            if msg["sender"] in self.outsiders and kind != "robot_state" and not self.members.knows(msg["sender"]):
                return  # a robot with another team file, never a member: nothing it says counts
            self._handle(kind, handler, msg, data if isinstance(data, str) else None)
            for again, text in self.codec.released(msg["sender"]):
                self._receivers[again](text)
        self._receivers[kind] = receive
        return receive

    @property
    def team_digest(self) -> str | None:
        """The digest of my team file (None: insecure), announced in every heartbeat: with the voters and the
        queue bounds when they are not the defaults, since the ledger applies both (robots that differ in them
        would decide differently on the same entries: they do not count each other)."""
        team = self.codec.team
        if team is None:
            return None
        # computed once: it hashed 100 voters per heartbeat, 12 % of a team process's time at n = 100 (issue 23)
        key = (id(team), tuple(self.voters or ()), self.order.limits)
        cached = getattr(self, "_team_digest", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        digest = self._compute_team_digest(team)
        self._team_digest = (key, digest)
        return digest

    def _compute_team_digest(self, team: Any) -> str:
        extra = []
        if self.voters is not None and sorted(self.voters) != sorted(team.robots()):
            extra.append(",".join(sorted(self.voters)))
        if self.order.limits != AdmissionLimits():
            extra.append(f"queue {self.order.limits.per_operator}/{self.order.limits.total}")
        if not extra:
            return team.digest()
        return hashlib.sha256("|".join([team.digest(), *extra]).encode()).hexdigest()

    def _compromised(self, robot: str, how: str) -> None:
        """Two live processes sign as ``robot``: its key was copied.  Reported once per robot (an error event,
        which watch and the dashboard keep in view)."""
        if robot in self.compromise_reported:
            return
        self.compromise_reported.add(robot)
        self.event("key_compromise", f"{robot}'s key is used by two live processes at once ({how}): the key "
                   f"was copied; replace it (a new team file without it) and find the second process", "error",
                   robot=robot)

    def _auth_failed(self, kind: str, exc: AuthError) -> None:
        """At most one event per (claimed sender, reason, topic) every AUTH_REPORT_PERIOD; an unknown sender is
        reported once per topic, ever (bounded memory).  A robot's older boot still sending new heartbeats
        well after a newer one appeared (not a restart's last messages in flight) is a key compromise."""
        if exc.reason == "duplicate":  # a durable message accepted before (transient-local, catch-up)
            return
        if (exc.reason == "old_boot" and exc.fresh and kind == "robot_state" and exc.newest is not None
                and exc.fenced_for > 2 * self.config.liveness_timeout):
            self._compromised(exc.sender, f"boots {exc.boot:016x} and {exc.newest:016x} both send heartbeats")
        sender = clean(exc.sender, 80)
        key = (sender, exc.reason, kind)
        now = self.t.monotonic()
        last = self.auth_reported.get(key)
        if last is not None and (exc.reason == "unknown_sender" or now - last < AUTH_REPORT_PERIOD):
            self.auth_suppressed += 1
            return
        if len(self.auth_reported) >= MAX_REPORTED_SENDERS:
            self.auth_reported.pop(next(iter(self.auth_reported)))
        self.auth_reported[key] = now
        self.event("auth_failed", f"{self.robot_id} dropped a {kind} message: {clean(exc.detail, 300)}", "warning",
                   sender=sender, reason=exc.reason, topic=self.topics[kind], suppressed=self.auth_suppressed)

    def _hold(self, what: str, msg: dict[str, Any], text: str | None, why: str,
              missing_tables: tuple[str, ...] = ()) -> None:
        """Keep a message that relies on something not received yet (re-handled when it arrives).
        ``missing_tables``: the robots whose tables it waits for, asked for in every heartbeat meanwhile."""
        key = (what, str(msg["task_id"]))
        if key not in self.held_noted:  # one event per held message, not one per retry
            self.held_noted[key] = None
            while len(self.held_noted) > 4 * MAX_HELD:
                self.held_noted.popitem(last=False)
            self.event("message_held", f"{self.robot_id} holds the {what} of {msg['task_id']}: {why}", "info",
                       task_id=msg["task_id"], sender=msg["sender"])
        self.held[key] = Held(self.t.monotonic() + self.config.forget_after, why, msg, text,
                              tuple(sorted(missing_tables)))
        while len(self.held) > MAX_HELD:
            (w, tid), old = self.held.popitem(last=False)
            self.event("message_dropped", f"{self.robot_id} drops the held {w} of {tid} (too many held): {old.why}",
                       "warning", task_id=tid)

    def _release(self, task_id: str) -> None:
        """Something for ``task_id`` arrived: try its held messages again."""
        for what, handler in (("allocation", self._on_allocation), ("token", self._on_token)):
            item = self.held.pop((what, task_id), None)
            if item is not None:
                self._handle(what, handler, item.msg, item.text)

    def _expire_held(self) -> None:
        now = self.t.monotonic()
        for key, (deadline, why, _msg, _text, _missing) in list(self.held.items()):
            if now > deadline and key[0] == "allocation" and self.order.is_open(key[1]):
                continue  # the only proposal of a task still open in the log: kept (bounded by MAX_HELD)
            if now > deadline:
                del self.held[key]
                self.event("message_dropped", f"{self.robot_id} drops the {key[0]} of {key[1]} it held for "
                           f"{self.config.forget_after:g} s: {why}", "warning", task_id=key[1])

    def _handle(self, kind: str, handler: Handler, msg: dict[str, Any], text: str | None) -> None:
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
            self._internal_error(f"handling {kind}", exc)

    def _internal_error(self, where: str, exc: BaseException) -> None:
        self.internal_errors += 1
        self.t.logger.error("internal error %s", where, exc_info=exc)
        self.event("error", f"internal error {where}: {exc!r}", "error", count=self.internal_errors)

    def _republish(self, items: list[recovery.Republish]) -> None:
        for item in items:
            self.t.publish(self.topics[item.kind], item.text)

    # ------------------------------------------------------------------------------------------ heartbeats
    def _on_robot_state(self, msg: dict[str, Any], text: str | None) -> None:
        rid = msg["robot"]
        if rid != msg["sender"]:
            raise MessageError(f"robot_state for {rid!r} sent by {msg['sender']!r}")
        team = self.codec.team
        if team is not None and team.role(rid) != "robot":  # (the codec lets only robots send robot_state)
            raise ContentError(f"robot_state of {rid!r}, not a robot of the team file")
        if rid == self.robot_id:
            if msg.get("boot") not in (None, self.boot):
                self._compromised(rid, "a heartbeat of its own id from another process, signed with its key")
            return
        mine = self.team_digest  # (once per heartbeat: it hashes the voters and the bounds)
        if mine is not None and msg.get("team_digest") != mine:
            key = (rid, str(msg.get("team_digest")))
            if key not in self.mismatch_reported:
                self.mismatch_reported[key] = None
                while len(self.mismatch_reported) > MAX_REPORTED_SENDERS:
                    self.mismatch_reported.popitem(last=False)
                theirs = str(msg.get("team_digest") or "none")[:12]
                self.event("team_mismatch", f"{rid}'s team file differs from {self.robot_id}'s (digest {theirs}, "
                           f"mine {mine[:12]}): it is not counted as a member until both use the "
                           "same team file", "error", robot=rid, theirs=msg.get("team_digest"), mine=mine)
            self.members.note_outsider(rid)
            self.outsiders.add(rid)
            return  # not a member for me: never live (but in the quorum's count: neither side decides alone)
        self.outsiders.discard(rid)
        heard = self.members.heard(msg)
        # tables it lacks, sent again byte for byte: my own, and any robot's whose signed message I kept, since
        # their owner may have restarted since and lost it (the robots that kept it answer in turn: below)
        for task_id, owner in self.tokens.wants_to_answer(rid, msg.get("wants_tables") or []):
            resend = self.tokens.tables_to_resend(task_id, owner)
            if resend is not None:
                self.t.publish(self.topics["tables"], resend)
        tid = msg.get("task_id")
        if tid and msg.get("prefix_complete") and msg["status"] in ("executing", "cycling"):
            known = self.book.get(tid)
            stamp = (self.members.local_stamp(known.allocation.get("sender"), known.allocation_stamp)
                     if known is not None and known.allocation is not None else None)  # (on my clock)
            self.ledger.completed(tid, rid, msg.get("satisfied", []), stamp)
        if heard.skew is not None:
            mine = f"{self.robot_id}'s"
            self.event("clock_skew", f"{describe_skew(rid, heard.skew, mine)}: nothing depends on "
                       "it (timeouts are monotonic, replay protection is by boot and seq), but check its time "
                       "service", "warning", robot=rid, offset_s=round(heard.skew, 3),
                       bound_s=self.members.clocks.bound)
        if heard.rejoined:
            self.event("robot_rejoined", f"{rid} is back after being lost", robot=rid)
        elif heard.restarted:
            self.event("robot_restarted", f"{rid} restarted: its unfinished sub-tasks are re-allocated", robot=rid)
        if heard.appeared:
            self._republish(recovery.catch_up(rid, self.book, self.members, self._allocation_depth()))
        if msg["status"] == "replanning" and isinstance(tid, str) and tid not in (msg.get("allocated") or []):
            # it is still working on a task I know as allocated (it missed the allocation: its publisher's
            # history moved on, or it was cut off): the coordinator for it sends the allocation again
            rec = self.book.get(tid)
            if (rec is not None and rec.allocation_text and rid not in rec.answered
                    and self.members.is_coordinator(excluding=rid)):
                rec.answered[rid] = self.t.monotonic() + self.config.token_retry
        self.runner.retry_pending()

    def _allocation_depth(self) -> int:
        return KINDS["allocation"].qos.depth

    # ------------------------------------------------------------------------------------------ token
    def _team_robots(self) -> list[str] | None:
        team = self.codec.team
        return team.robots() if team is not None else None

    def _on_new_task(self, msg: dict[str, Any], text: str | None, seq: int | None = None,
                     inherited: bool = False) -> None:
        self._remember_content(msg["task_id"], task_digest(msg["subtasks"], msg.get("mode")))
        self.runner.on_new_task(msg, text, seq, quiet=inherited)
        self._release(msg["task_id"])

    def _remember_content(self, tid: str, digest: str) -> None:
        self.task_digests[tid] = digest
        self.task_digests.move_to_end(tid)
        while len(self.task_digests) > MAX_TASK_DIGESTS:
            self.task_digests.popitem(last=False)

    def _content_of(self, tid: str) -> str | None:
        """The digest of what ``tid`` stands for here: a task delivered to this robot by the log (None: none)."""
        return self.task_digests.get(tid)

    def _on_new_task_msg(self, msg: dict[str, Any], text: str | None) -> None:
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
            key = (tid, digest)
            if key not in self.conflicts_reported:
                self.conflicts_reported[key] = None
                while len(self.conflicts_reported) > MAX_TASK_DIGESTS:
                    self.conflicts_reported.popitem(last=False)
                reason = (f"task id {tid} was used before for other sub-tasks or another mode; a task id stands "
                          "for one task for the life of the team: choose a new id")
                self.event("task_rejected", f"{self.robot_id} refused {clean(msg['sender'], 80)}'s task {tid}: "
                           f"{reason}", "warning", task_id=tid, task_ids=[tid], operator=msg["sender"],
                           reason=reason, admission=True, conflict=True,
                           digest=task_digest(msg["subtasks"], msg.get("mode")))  # (the injector's digest)
            return
        if known is not None:
            now = self.t.monotonic()
            if now >= self.dup_answered.get(tid, -1e18):
                text = self.order.announce(tid)  # the leader: the committed allocation again, and its event
                if text is not None:
                    self.dup_answered[tid] = now + self.config.token_retry
                    while len(self.dup_answered) > MAX_HELD:
                        self.dup_answered.pop(next(iter(self.dup_answered)))
                    self.t.publish(self.topics["allocation"], text)
        self.order.on_new_task(msg, text)

    def _on_tables(self, msg: dict[str, Any], text: str | None) -> None:
        """A robot's tables for a task (once per robot per task): kept, digest computed, held messages retried."""
        tid, raw = msg["task_id"], msg["tables"]
        if raw["robot"] != msg["sender"]:
            raise ContentError(f"tables of {raw['robot']} for {tid} published by {msg['sender']}: a robot signs only "
                               "its own tables")
        digest, tables = decode_cache.tables(text, raw)
        rec = self.book.get(tid)
        if rec is not None and rec.state != TaskState.UNKNOWN and tables.m != len(rec.subtasks):
            raise ContentError(f"tables of {raw['robot']} for {tid} have m={tables.m}, the task has "
                               f"{len(rec.subtasks)} sub-tasks")
        old = self.tokens.store.get(tid, raw["robot"])
        if old is not None:
            if old[0] != digest:
                raise ContentError(f"{raw['robot']} published a second, different table for {tid}: the first is kept")
            return
        self.tokens.store.put(tid, raw["robot"], digest, tables)
        if text is not None:
            self.tokens.keep_text(tid, raw["robot"], text)
        self._release(tid)

    def _on_token(self, msg: dict[str, Any], text: str | None) -> None:
        tid = msg["task_id"]
        try:
            check_token(msg, self._team_robots())
            Token.id_check(msg["token"])
        except TokenError as exc:
            raise ContentError(f"bad token: {exc}") from None
        self._check_no_skip(msg)  # (before it is observed: a skipping hand-over entitles nobody)
        rec = self.book.get(tid)
        if msg["to"] != self.robot_id:
            if rec is not None:
                self.tokens.observe(rec, msg)
            if not self.members.knows(msg["to"]) and self.members.is_coordinator():  # one report, not one per robot
                raise MessageError(f"token for {tid} addressed to {msg['to']!r}, a robot nobody has heard from")
            return
        try:  # the tables it names, each checked against the digest its robot signed
            tok = Token.from_wire(msg["token"], self.tokens.store.lookup(tid), schema_checked=True)
        except TablesMissing as exc:
            if rec is not None:
                self.tokens.observe(rec, msg)
            self._hold("token", msg, text, str(exc), tuple(exc.missing))
            return
        except TokenError as exc:  # never observed: a token proven inconsistent is not "a token on its way"
            raise ContentError(f"bad token: {exc}") from None  # (the fuzz test: a coordinator that saw one
            # addressed to itself started no token of its own, and the task stalled)
        if rec is not None:
            self.tokens.observe(rec, msg)
        if rec is None:  # the token overtook the new_task message: remember it until the task arrives
            rec = TaskRecord(tid, [], float(msg.get("injected_at", msg["stamp"])), "?", self.mode,
                             state=TaskState.UNKNOWN)
            self.book.add(rec)
            self.tokens.observe(rec, msg)
        if rec.allocation is not None and rec.allocation_text and msg["sender"] not in rec.answered:
            # a token for an allocated task: if its sender still does not list the task as allocated after
            # token_retry (it joined late, or was cut off), the watchdog sends it the allocation
            rec.answered[msg["sender"]] = self.t.monotonic() + self.config.token_retry
        if not self.tokens.accept(rec, tok, msg):
            return
        if text is not None:
            rec.token.handover_text = text  # (my allocation, if I am the last holder, quotes it)
        if rec.state == TaskState.QUEUED and self.book.current not in (None, tid):
            self.runner.maybe_preempt(rec)
        if rec.state != TaskState.UNKNOWN:
            self.tokens.take_turn(rec)

    # ------------------------------------------------------------------------------------------ allocation
    def _entitled(self, tid: str, msg: dict[str, Any]) -> Callable[[str], bool]:
        """Who may propose ``tid``'s allocation, from what this robot itself saw, never from the message's own
        fields (``turns``, ``order``): the holder of the last hand-over it saw (or that hand-over's sender), a
        robot that quotes the signed hand-over that gave it its turn (``handover``), or the coordinator
        (recovery)."""
        rec = self.book.get(tid)
        seen = rec.token.seen if rec is not None else None

        def ok(sender: str) -> bool:
            if seen is not None and sender in (seen.sender, seen.to):
                return True
            if self._handed_to(tid, sender, msg.get("handover")):
                return True
            return self.members.coordinator(excluding=self.robot_id) == sender
        return ok

    def _handed_to(self, tid: str, publisher: str, handover: Any) -> bool:
        """``handover`` is a token message for ``tid``, signed by a robot of the team, that gave ``publisher`` its
        turn and skips no robot I hear live: proof that it held the token (a hand-over I missed myself)."""
        if not isinstance(handover, str) or self.codec.verifier is None and not self.insecure:
            return False
        try:
            inner = messages.decode("token", handover)
            if self.codec.verifier is not None and not self.codec.verifier.signed_by("token", inner):
                return False
            if inner["task_id"] != tid or inner["to"] != publisher or inner["sender"] == publisher:
                return False
            check_token(inner, self._team_robots())
            self._check_no_skip(inner)
        except (MessageError, KeyError, TypeError):
            return False
        return True

    def _check_no_skip(self, msg: dict[str, Any]) -> None:
        """A token hand-over must not skip a robot I hear live (its heartbeat fresher than half the liveness
        timeout, so a robot the sender has just counted as lost is not held against it), nor me unless my own
        loop stalled lately (then the others may rightly have counted me lost)."""
        tok = msg["token"]
        order, visited, to = tok["order"], set(tok["visited"]), msg["to"]
        fresh = self.config.liveness_timeout / 2
        now = self.t.monotonic()
        for r in order[:order.index(to)] if to in order else []:
            if r in visited or r == msg["sender"]:
                continue
            if r == self.robot_id:
                live = not self.members.stalled_lately()
            else:
                peer = self.members.peers.get(r)
                live = peer is not None and now - peer.last_seen <= fresh
            if live and r not in self.members.lost:
                raise ContentError(f"token of {msg['task_id']} from {msg['sender']} to {to} skips {r}, which "
                                   f"{self.robot_id} hears live and which had no turn")

    def _on_allocation(self, msg: dict[str, Any], text: str | None) -> None:
        tid = msg["task_id"]
        rec = self.book.get(tid)
        if rec is None or rec.state == TaskState.UNKNOWN:
            self._hold("allocation", msg, text, "its task has not arrived")
            return
        if rec.allocation is not None:
            return  # the committed allocation is adopted; any other message for it is not a decision
        try:
            check_allocation(msg, rec.subtasks, self.tokens.store.lookup(tid), self._team_robots(),
                             self._entitled(tid, msg))
            self._check_executable(rec, msg)
        except ContentPending as exc:
            self._hold("allocation", msg, text, str(exc), exc.missing)
            return
        if text is not None:  # a proposal: adopted once (and as) the log commits it
            self.order.offer_allocation(msg, text)

    def _adopt_allocation(self, msg: dict[str, Any], text: str | None) -> None:
        """Adopt an allocation (the task runner), then withdraw the sub-tasks cancelled while the task was queued
        that it still assigns (priced before the cancel: nodes/cancellation.py ``withdraw_cancelled``)."""
        self.runner.on_allocation(msg, text)
        out = cancellation.withdraw_cancelled(self, msg["task_id"])
        if out is not None and out.dropped:
            self.event("cancel_applied", f"{self.robot_id} dropped the sub-tasks {out.dropped} of {out.task_id}, "
                       f"cancelled while it was queued, from its allocation: cost {out.cost_before} -> "
                       f"{out.cost_after}", task_id=out.task_id, subtasks=out.dropped, cost_before=out.cost_before,
                       cost_after=out.cost_after)

    def _check_executable(self, rec: TaskRecord, msg: dict[str, Any]) -> None:
        """An allocation that gives me a set my own tables have no behaviour for is rejected before adoption."""
        mine = sorted(j for j, r in enumerate(msg["alpha"]) if r == self.robot_id)
        can = getattr(self.planner, "can_execute", None)
        if mine and rec.tables is not None and can is not None and not can(rec.tables, mine):
            raise ContentError(f"allocation of {rec.task_id} gives {self.robot_id} sub-tasks {mine}, for which its "
                               "own tables have no behaviour")

    def _adopt_own_allocation(self, msg: dict[str, Any], text: str) -> None:
        self.order.offer_allocation(msg, text)  # my allocation as the last holder: a proposal like anyone's

    def _adopt_committed(self, msg: dict[str, Any], text: str, inherited: bool | None) -> None:
        """The allocation the team's log committed for a task: every robot adopts this one.  ``inherited``: it
        was committed before this process started (True), during its life (False), or not known (None: a
        snapshot; judged by its stamp)."""
        rec = self.book.get(msg["task_id"])
        if rec is not None:
            rec.inherited = inherited
        self._handle("allocation", self._adopt_allocation, msg, text)
        rec = self.book.get(msg["task_id"])
        if rec is not None and rec.inherited is None:
            rec.inherited = inherited

    # ------------------------------------------------------------------------------------------ every step
    def close(self) -> None:
        """Keep what this run learned of the senders' boots (``state_dir``); the node stays usable."""
        self._save_peer_boots()

    def _save_peer_boots(self) -> None:
        if self.peer_boots is None or self.codec.verifier is None:
            return
        try:
            self.peer_boots.save(self.codec.verifier.progress())
        except TaskUpdateError as exc:
            self.event("error", f"{self.robot_id} cannot keep the peers' boots: {exc}", "error")

    def _tick(self) -> None:
        self._save_peer_boots()
        stall = self.members.note_tick()
        if stall:
            self.t.logger.warning("own loop stalled for %.1f s: peers' silence during it is not held against them",
                                  stall)
        try:
            self._watchdog()
        except Exception as exc:  # never let recovery break the heartbeat
            self._internal_error("in the watchdog", exc)
        run = self.runner
        if run.wait_at_step is not None and self.step >= run.wait_at_step and run.is_running():
            run.set_status(RobotStatus.WAITING)
        if self.body is not None:  # a real body: its reports advance the plan (nodes/body.py)
            self.body.tick()
        elif run.is_running():
            try:
                self.planner.advance()
            except Exception as exc:
                self._internal_error("executing a step", exc)
                run.set_status(RobotStatus.ERROR)
            self.step += 1
        self._complete_finished()
        self._publish_state(paced=True)
        rec = self.book.current_record()
        if rec is not None and rec.token.held is not None:  # a turn deferred while I was silent
            try:
                self.tokens.take_turn(rec)
            except Exception as exc:
                self._internal_error("resuming a held token", exc)

    def _watchdog(self) -> None:
        """Declare silent robots lost, keep the token moving, re-allocate orphaned sub-tasks."""
        self._expire_held()
        for rid, silent in self.members.detect_lost():
            self.event("robot_lost", f"{rid} silent for {silent:.1f} s: counted as lost", "warning", robot=rid)
        change = self.members.update_quorum()
        if change == "regained":
            self.event("quorum_regained", f"{self.robot_id} sees a quorum again ({self.members.live()})",
                       live=self.members.live())
        elif change == "lost":
            self.event("quorum_lost", f"{self.robot_id} sees only {self.members.live()} of the team "
                       f"{self.members.team()}: it starts no token and publishes no allocation until it sees a "
                       "quorum again", "warning", live=self.members.live(), team=self.members.team())
        rec = self.book.current_record()
        if rec is not None:
            self.tokens.finish_pending(rec)
            self.tokens.keep_moving(rec)
        for r in list(self.book.records.values()):
            self.tokens.forward_unknown(r)
        if self.order.leader and self.members.settled():
            self._declare_lost()
        self._republish(recovery.due_answers(self.book, self.members, self.t.monotonic()))
        self.order.tick()
        self.handback.tick()
        self.runner.retry_pending()
        self.runner.start_next()

    def _declare_lost(self) -> None:
        """The log's leader: each lost or restarted robot with unfinished sub-tasks is declared lost (that boot
        of it) and its sub-tasks re-allocated, as entries of the log (nodes/team_log.py)."""
        by_robot: dict[str, list[recovery.Reallocation]] = {}
        for re in recovery.orphans(self.book, self.members, self.ledger):
            by_robot.setdefault(re.robot, []).append(re)
        for robot, res in by_robot.items():
            boot = self.members.previous_boot(robot) if robot not in self.members.lost else None
            if boot is None:
                boot = self.members.info(robot).get("boot")
            fresh = [re for re in res if re.task_id not in self.ledger.reallocated]
            for re in fresh:
                self.ledger.reallocated.add(re.task_id)
                self.event("subtasks_reallocated", f"{re.robot} was lost or restarted before finishing sub-tasks "
                           f"{re.indices} of {re.origin_task}: the log's leader {self.robot_id} re-allocates them "
                           f"among the survivors as {re.task_id}", "warning", task_id=re.task_id,
                           origin_task=re.origin_task, robot=re.robot, subtasks=re.indices)
            self.order.declare_lost(robot, str(boot), res)

    def _publish_state(self, paced: bool = False) -> None:
        """Publish my heartbeat; ``paced`` (the step's): only if it changed or ``quiet_beat`` has passed
        (nodes/heartbeat.py).  The other callers (a status change, the start) always send it."""
        v = self.planner.view()
        run = self.runner
        if run.is_running() or run.status is RobotStatus.WAITING:
            if run.status is not RobotStatus.WAITING:
                run.set_status(RobotStatus.CYCLING if v.prefix_complete and v.cycle else RobotStatus.EXECUTING)
            if v.prefix_complete and not run.last_prefix_complete and run.current_task_of_behaviour:
                self.event("prefix_complete", f"{self.robot_id} completed the prefix of its behaviour for task "
                           f"{run.current_task_of_behaviour}; cycling", task_id=run.current_task_of_behaviour,
                           assigned=v.assigned, satisfied=v.satisfied)
            run.last_prefix_complete = v.prefix_complete
        cur = self.book.current_record()
        fields = dict(robot=self.robot_id, status=run.status.value,
                      task_id=self.book.current or run.current_task_of_behaviour, step=self.step, region=v.region,
                      actions=list(v.actions), buchi_state=jsonable(v.buchi_state),
                      plan={"prefix": list(v.prefix), "cycle": list(v.cycle)}, phase=v.phase,
                      progress={"index": v.index, "prefix_len": len(v.prefix), "cycle_len": len(v.cycle)},
                      prefix_complete=v.prefix_complete, assigned=list(v.assigned), satisfied=list(v.satisfied),
                      tables_ready=bool(cur is not None and cur.tables is not None),
                      token=cur.task_id if cur is not None and cur.token.held is not None else None,
                      queued=self.queued(), boot=self.boot, allocated=self.book.allocated_ids(),
                      tasks=cancellation.task_report(self),
                      **({"insecure": True} if self.insecure else {}), **self._wants_tables(),
                      **({"team_digest": self.team_digest} if self.team_digest else {}),
                      **(self.body.heartbeat() if self.body is not None else {}),
                      consensus=self.order.status())
        if paced and not self.pacer.due(fields, self.config.quiet_beat):
            return
        self.pacer.sent(fields)
        self.members.note_beat()
        self._publish("robot_state", **fields)

    def _wants_tables(self) -> dict[str, Any]:
        """The heartbeat's ``wants_tables``: the tables my held tokens and allocations wait for (the oldest
        first, as many as the schema allows)."""
        wants: dict[str, set[str]] = {}
        for (_what, tid), item in self.held.items():
            if item.missing_tables and (tid in wants or len(wants) < MAX_WANTED):
                # (my own too, for a task I know: a restarted robot lacks the tables its earlier life published)
                wants.setdefault(tid, set()).update(r for r in item.missing_tables if r != self.robot_id or (
                    self.book.get(tid) is not None and self.tokens.store.get(tid, r) is None))
        out = [{"task_id": tid, "robots": sorted(rs)[:128]} for tid, rs in wants.items() if rs]
        return {"wants_tables": out} if out else {}

    # ------------------------------------------------------------------------------------------ cancellation
    # (issue 25: nodes/cancellation.py; with a team file the committed log decides: _committed_cancel)
    def _on_cancel(self, msg: dict[str, Any], text: str | None) -> None:
        """An operator's cancel (the codec admits only operators): a proposal to the committed log, applied by
        every robot once the log decides it (:meth:`_committed_cancel`) and acknowledged with task_cancelled or
        cancel_refused."""
        self.order.offer_cancel(Cancel(msg["task_id"], msg["sender"], tuple(sorted(msg.get("subtasks") or ())),
                                       msg["cancel_id"]))

    def _committed_cancel(self, c: Cancel, out: Outcome, inherited: bool) -> None:
        """The log decided an operator's cancel: applied here (quietly when it was decided before this process
        could take part), or refused with the log's reason (the task is not that operator's, finished...)."""
        if out.status != "cancelled":
            if not inherited:
                self.event("cancel_refused", f"{self.robot_id} refused to cancel {c.task_id}: {out.reason}", "warning",
                           task_id=c.task_id, cancel_id=c.cancel_id, operator=c.operator,
                           reason=cancellation.refusal_code(out.reason), detail=out.reason, decided_by="log")
            return
        subs = cancellation.committed_subtasks(out.reason)
        if inherited:
            try:
                self._apply_cancel(c.task_id, subs)
            except Exception as exc:
                self._internal_error(f"re-applying the cancel of {c.task_id}", exc)
            return
        self._acknowledge_cancel(c.task_id, subs, c.cancel_id, c.operator)

    def _acknowledge_cancel(self, task_id: str, subtasks: list[int] | None, cancel_id: str, operator: str) -> None:
        out = cancellation.apply_cancel(self, task_id, subtasks)
        msg = {"cancel_id": cancel_id, "sender": operator}
        if out.status == "cancelled":
            self.event("task_cancelled", f"{self.robot_id} cancelled {out.task_id} sub-tasks {out.subtasks} "
                       f"({out.state}): dropped {out.dropped}, cost {out.cost_before} -> {out.cost_after}",
                       task_id=out.task_id, cancel_id=msg["cancel_id"], operator=msg["sender"], **out.details())
        else:
            self.event("cancel_refused", f"{self.robot_id} refused to cancel {out.task_id}: {out.detail}", "warning",
                       task_id=out.task_id, cancel_id=msg["cancel_id"], operator=msg["sender"], **out.details())
        self._publish_state()  # (after the acknowledgement: a watcher sees the answer no later than the state)

    def _apply_cancel(self, task_id: str, subtasks: list[int] | None) -> cancellation.CancelOutcome:
        """Withdraw ``task_id`` (``subtasks``: only those; None: all) on this robot (nodes/cancellation.py)."""
        out = cancellation.apply_cancel(self, task_id, subtasks)
        self._publish_state()
        return out

    def _complete_finished(self) -> None:
        """Cancelled sub-tasks deferred while a task was priced are dropped; finite sub-tasks the executed word
        satisfies for good are complete: reported, no longer planned for."""
        try:
            for tid, subs, before, after in cancellation.apply_deferred(self):
                self.event("cancel_applied", f"{self.robot_id} dropped the cancelled sub-tasks {subs} of {tid} from "
                           f"its behaviour (deferred while a task was priced): cost {before} -> {after}", task_id=tid,
                           subtasks=subs, cost_before=before, cost_after=after)
            for tid, j, before, after in cancellation.complete_finished(self):
                self.event("subtask_complete", f"{self.robot_id} completed sub-task {j} of {tid}: satisfied by the "
                           f"executed word whatever follows; remaining cost {before} -> {after}", task_id=tid,
                           subtask=j, cost_before=before, cost_after=after)
        except Exception as exc:
            self._internal_error("checking completed sub-tasks", exc)
