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

RobotNode is a shell: it builds the robot's rooms and wires them, runs the step timer and the watchdog, and
answers the small query API (task_state, allocation_of, ...).  The rooms (docs/ARCHITECTURE.md, "Protocol"):
the way in (:mod:`~taskupdate_ros.nodes.inbox`: decode and verify every sample in one place, the
:class:`~taskupdate_ros.nodes.messages.Codec` also used by ``_publish``; ``auth_failed`` reports, rate-limited;
a handler's failure becomes ``message_rejected``, ``invalid_message`` or an ``error`` event (``internal_errors``
counts them): no handler raises), the held messages (:mod:`~taskupdate_ros.nodes.held`: what relies on a task or
tables not received yet, within ``forget_after``), the heartbeats (:mod:`~taskupdate_ros.nodes.heartbeat`),
task ids bound to their content (:mod:`~taskupdate_ros.nodes.task_ids`), the token protocol's messages
(:mod:`~taskupdate_ros.nodes.token_inbox`, over :mod:`~taskupdate_ros.nodes.token_protocol`), cancels
(:mod:`~taskupdate_ros.nodes.cancel_inbox`), the committed log (:mod:`~taskupdate_ros.nodes.team_log`) and the
task runner (:mod:`~taskupdate_ros.nodes.task_runner`).  Failures (docs/RELIABILITY.md): the watchdog runs once per
step; recovery decisions are in :mod:`~taskupdate_ros.nodes.recovery`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from taskupdate_ros.consensus import ConsensusError, MemoryStorage, SQLiteStorage, Storage
from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.modes import DEFAULT_MODE, MODES  # the allocation modes (one definition)
from taskupdate_ros.nodes import body, cancellation, consensus_node, decode_cache, handback, messages, recovery, state
from taskupdate_ros.nodes.admission import AdmissionLimits
from taskupdate_ros.nodes.behaviour_store import BehaviourStore, open_store
from taskupdate_ros.nodes.cancel_inbox import CancelInbox
from taskupdate_ros.nodes.clocks import DEFAULT_BOUND
from taskupdate_ros.nodes.context import NodeContext
from taskupdate_ros.nodes.events import EventPublisher
from taskupdate_ros.nodes.executor import DEFAULT_STEP_TIMEOUT_FACTOR
from taskupdate_ros.nodes.heartbeat import Heartbeats
from taskupdate_ros.nodes.held import HeldMessages
from taskupdate_ros.nodes.inbox import Inbox
from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.planner import Planner
from taskupdate_ros.nodes.recovery import reallocation_id
from taskupdate_ros.nodes.reliability import ReliabilityConfig
from taskupdate_ros.nodes.resume import Resumption
from taskupdate_ros.nodes.task_ids import TaskIds
from taskupdate_ros.nodes.task_runner import TaskRunner
from taskupdate_ros.nodes.task_state import RobotStatus
from taskupdate_ros.nodes.tasks import TaskBook, TaskState
from taskupdate_ros.nodes.team_log import STORE_NAME, TeamLog
from taskupdate_ros.nodes.token_inbox import TokenInbox
from taskupdate_ros.nodes.token_protocol import TokenProtocol
from taskupdate_ros.security import Security
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, Transport

__all__ = ["DEFAULT_MODE", "MODES", "RobotNode", "TaskState", "reallocation_id"]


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
                 return_factor: float = handback.DEFAULT_RETURN_FACTOR,
                 behaviour: BehaviourStore | None = None, peer_boots: state.PeerBootStore | None = None) -> None:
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
        announced with the team file's digest so robots that count different majorities never decide together.
        ``behaviour``: where it keeps its behaviour state (default: state_dir's behaviour.sqlite, none without;
        nodes/resume.py).  ``peer_boots``: where it keeps the senders' boots (default: state_dir's peers.db, none
        without; the simulator passes its simulated disks)."""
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
        if peer_boots is None and state_dir and secure:
            peer_boots = state.PeerBoots(state_dir)
        self.peer_boots = peer_boots if secure else None
        self.codec = messages.Codec(security, transport.monotonic, decode_cache.decode, decode_cache.signatures(),
                                    boot=state.next_boot(state_dir, int(transport.wall() * 1000)) if secure else None,
                                    known=self.peer_boots.load() if self.peer_boots is not None else None,
                                    shared=decode_cache.shared)
        if security is not None and not self.codec.insecure and security.member != self.robot_id:
            raise TaskUpdateError(f"robot {self.robot_id}: its key belongs to {security.member!r}")
        self.insecure = self.codec.insecure
        # the team's decisions: the quorum-committed log (nodes/team_log.py), a majority of the voters: the
        # team file's robots (or the scenario's among them: ``voters``); without a team file (insecure) the
        # scenario's robots, which the caller must name
        team = self.team_robots()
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
        # the periods for the team's size (above QUIET_TEAM robots the defaults grow with it: nodes/reliability.py),
        # before any part reads them (the log's Raft timing is fixed when it is built)
        self.config = self.config.for_team(len(team))
        self.members = Membership(self.robot_id, transport.monotonic, self.config, wall=transport.wall,
                                  max_clock_offset=max_clock_offset)
        self.boot = self.members.boot
        self.book = TaskBook()
        self.ledger = recovery.Ledger()
        self.cancels = cancellation.Cancellations()  # cancelled tasks, completed sub-tasks (nodes/cancel_inbox.py)
        self.events = EventPublisher(self._publish, transport.logger, transport.monotonic, self.config.event_rate)
        self.event = self.events.publish
        ctx = NodeContext(self.robot_id, self.config, transport.monotonic, self.members, self._publish, self.event,
                          wall=transport.wall)
        self.topics = {k.name: k.topic_in(namespace) for k in KINDS.team()}
        self.internal_errors = 0
        self.step = 0
        # the node's rooms (each reads the node's parts when a message comes, not before): the way in (inbox),
        # heartbeats, the token protocol's messages (turns), cancels, held messages
        self.inbox = Inbox(ctx, transport, self.codec, self.topics, self._internal_error)
        self.heartbeats = Heartbeats(self)
        self.turns = TokenInbox(self)
        self.cancel_inbox = CancelInbox(self)
        self.tokens = TokenProtocol(ctx, self.turns.adopt_own, cancelled=self.cancels.cancelled_subtasks)
        self.held = HeldMessages(ctx, self.inbox.handle, {"allocation": self.turns.on_allocation,
                                                          "token": self.turns.on_token},
                                 is_open=lambda tid: self.order.is_open(tid),
                                 lacks_tables=lambda tid, r: tid in self.book and self.tokens.store.get(tid, r) is None)
        self.runner = TaskRunner(planner, mode, self.book, self.ledger, self.members, self.tokens,
                                 clock=transport.monotonic, worker=transport.run_in_worker, event=self.event,
                                 on_error=self._internal_error, publish_state=self.heartbeats.publish,
                                 wait_at_step=wait_at_step)
        self.runner.adjust_tables = lambda rec, tables: cancellation.mask_tables(self, rec, tables)
        self.voters = team
        self.members.set_voters(team)
        store = consensus_storage if consensus_storage is not None else self._consensus_store(state_dir, team)
        self.order = TeamLog(ctx, transport, self.codec, team, store,
                             namespace=namespace, deliver=self._on_new_task, adopt=self.turns.adopt_committed,
                             limits=admission, tick_period=self.config.log_tick,
                             on_cancel=self.cancel_inbox.committed, on_return=lambda *a: self.handback.committed(*a),
                             cancel_any=self.codec.team.cancellers() if self.codec.team is not None else ())
        self.runner.may_start = self.order.settled
        self.task_ids = TaskIds(ctx, transport, self.order, self.topics["allocation"])
        self.handback = handback.HandBack(self, return_factor)  # sub-tasks handed back to the team (issue 24)
        self.resume = Resumption(self, behaviour if behaviour is not None  # (its share after a restart)
                                 else open_store(state_dir, self.robot_id))
        self.body = body.driver_for(self, executor, step_timeout_factor, nav2_action,  # None: executor sim
                                    self.handback)
        for topic in self.topics.values():
            self.t.advertise(topic)
        # in the registry's order (kinds.py): allocation first, so a (re)starting robot that gets both topics
        # replayed learns which tasks are done before it sees them as new (the dds loop takes readers in
        # subscription order)
        for kind, handler in messages.bind("robot", {
                "allocation": self.turns.on_allocation, "new_task": self.task_ids.on_new_task,
                "tables": self.turns.on_tables, "token": self.turns.on_token,
                "robot_state": self.heartbeats.on_robot_state, "raft": self.order.receive,
                "cancel": self.cancel_inbox.on_cancel, "subtask_return": self.handback.on_request}):
            receive = self.inbox.receiver(kind.name, handler,
                                          self.heartbeats.unneeded if kind.name == "robot_state" else None)
            if kind.name == "robot_state":
                self.heartbeats.check = self.inbox.checked(kind.name)
            self.t.subscribe(self.topics[kind.name], receive)
            if kind.name == consensus_node.KIND:  # the followers' answers to the leader: not decoded here
                self.t.only_mentioning(self.topics[kind.name], receive, self.robot_id)
            if kind.inbox:  # what one robot sends to me alone (kinds.MessageKind.inbox)
                self.t.subscribe(kind.inbox_in(namespace, self.robot_id), receive)
        self.t.on_invalid_sample(lambda topic, reason: self.event(
            "invalid_message", f"dropped a sample on {topic}: {reason}", "warning", topic=topic))
        self.timer = self.t.create_timer(self.config.step_period, self._tick)
        if self.insecure:
            transport.logger.warning("%s runs INSECURE: it signs nothing and believes every message", self.robot_id)
        self.t.call_soon(self.heartbeats.publish)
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
            config = config.for_team(len(self.voters))  # (the team's quiet beat whatever the periods)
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

    def _internal_error(self, where: str, exc: BaseException) -> None:
        self.internal_errors += 1
        self.t.logger.error("internal error %s", where, exc_info=exc)
        self.event("error", f"internal error {where}: {exc!r}", "error", count=self.internal_errors)

    def _republish(self, items: list[recovery.Republish]) -> None:
        for item in items:
            self.t.publish(self.topics[item.kind], item.text)

    def team_robots(self) -> list[str] | None:
        """The robots of the team file (None: insecure)."""
        team = self.codec.team
        return team.robots() if team is not None else None

    def _on_new_task(self, msg: dict[str, Any], text: str | None, seq: int | None = None,
                     inherited: bool = False) -> None:
        """A task the committed log delivered here (in log order)."""
        self.task_ids.remember(msg["task_id"], msg)
        self.runner.on_new_task(msg, text, seq, quiet=inherited)
        self.held.release(msg["task_id"])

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
        self.cancel_inbox.complete_finished()
        self.heartbeats.publish(paced=True)
        rec = self.book.current_record()
        if rec is not None and rec.token.held is not None:  # a turn deferred while I was silent
            try:
                self.tokens.take_turn(rec)
            except Exception as exc:
                self._internal_error("resuming a held token", exc)

    def _watchdog(self) -> None:
        """Declare silent robots lost, keep the token moving, re-allocate orphaned sub-tasks."""
        self.held.expire()
        self.heartbeats.check_late()  # (a heartbeat put aside unchecked: nodes/heartbeat.py)
        for rid, silent in self.members.detect_lost():
            self.event("robot_lost", f"{rid} silent for {silent:.1f} s: counted as lost", "warning", robot=rid)
        change = self.members.update_quorum()
        if change == "regained":
            self.event("quorum_regained", f"{self.robot_id} sees a quorum again ({self.members.live()})",
                       live=self.members.live())
        elif change == "lost":
            self.event("quorum_lost", f"{self.robot_id} sees only {self.members.live()} of the team "
                       f"{self.members.quorum_team()}: it starts no token and publishes no allocation until it sees "
                       "a quorum again", "warning", live=self.members.live(), team=self.members.quorum_team())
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
        self.resume.tick()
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
            if self.resume.spares(robot):
                continue  # it resumes (or claims) its earlier boot's share: the log decides (nodes/resume.py)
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
