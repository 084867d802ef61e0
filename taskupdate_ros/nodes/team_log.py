"""The team's decisions as one robot takes part in them: the quorum-committed log (docs/PROTOCOL.md, "How the
node uses it").

A robot of a team with a team file decides nothing alone.  Every decision is an entry of the replicated log
(:mod:`taskupdate_ros.consensus`), and takes effect on every robot when a majority of the team file's robots
has stored it, in the log's order:

* **Intake.**  Every robot hears the operator's signed ``new_task`` and keeps it in ``pending`` (bounded per
  signer and in all).  The **leader** proposes ``AdmitTask`` for what it holds; the ledger admits it (its
  place in the log is the task's place in the team's order) or refuses it (a task id used before with other
  content, a full queue); the leader reports a refusal (``task_rejected``, which ``inject`` prints).
* **Order.**  Admitted tasks reach the task runner in log order, on every robot.
* **Allocation.**  The token protocol runs as before; its last holder's allocation message is a
  *proposal*: each robot checks it as before, the leader proposes ``Allocate`` carrying the signed message,
  and every robot adopts the allocation the log committed, and only that one (at most one per task id).
* **Losses.**  The leader proposes ``DeclareLost`` for a robot (that boot of it) silent for the liveness
  timeout or restarted, then ``Reallocate`` for its unfinished sub-tasks; nobody else re-allocates.
* **No quorum.**  A robot that cannot reach a majority has no leader: it decides nothing and says so once
  (``no_quorum``: "no quorum: 1 of 3 robots reachable"); it catches up from the log when it rejoins.  With a
  majority live by heartbeats but no leader heard, it is an election: "no leader", after twice the liveness
  timeout only.

The log is kept in ``state_dir/consensus.sqlite`` when the robot has a state directory (a power cut of the
whole team loses no committed decision and re-runs none), in memory otherwise.
"""

from __future__ import annotations

import json
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from taskupdate_ros.consensus import (
    AdmitTask,
    Allocate,
    Cancel,
    DeclareLost,
    Entry,
    LedgerLimits,
    Outcome,
    Reallocate,
    ReturnSubtasks,
    Storage,
    task_digest,
)
from taskupdate_ros.consensus.commands import MAX_ALLOCATION_TEXT
from taskupdate_ros.consensus.ledger import ALLOCATED, CANCELLED
from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.admission import AdmissionLimits
from taskupdate_ros.nodes.consensus_node import ConsensusNode, node_raft
from taskupdate_ros.nodes.context import Duty, NodeContext
from taskupdate_ros.nodes.recovery import Reallocation
from taskupdate_ros.transport.base import Transport

Deliver = Callable[[dict[str, Any], "str | None", int, bool], None]  # (new_task-like message, text, index, inherited)
Adopt = Callable[[dict[str, Any], str, "bool | None"], None]  # (committed allocation message, text, inherited)

RETRY_FACTOR = 2.0  # a proposal not committed after this many token_retry periods is made again
MAX_REFUSED = 20_000  # task ids refused by admission, remembered (a duplicate is not proposed again)
STORE_NAME = "consensus.sqlite"
MAX_CANCELS = 256  # operators' cancels held until the log decides them (one more: refused, reported)
MAX_REMEMBERED = 20_000  # task ids delivered to the runner / allocations adopted, remembered (twice the ledger's
# retention of 10,000 tasks: with its default limits the oldest is dropped only after the ledger stopped admitting)
MAX_PROPOSALS = 4_096  # losses and re-allocations this leader remembers proposing (each a retry timer)
REFUSALS_PER_EVENT = 256  # task ids in one task_rejected event (a flood's refusals, one event per step)
OnCancel = Callable[[Cancel, Outcome, bool], None]  # (the committed cancel, its outcome, inherited)
OnReturn = Callable[[ReturnSubtasks, Outcome, bool], None]  # (a committed hand-back, its outcome, inherited)
MAX_RETURNS = 256  # robots' hand-back requests held until the log decides them


@dataclass
class Pending:
    msg: dict[str, Any]
    text: str | None
    proposed_at: float | None = None
    entry: tuple[int, int] | None = None  # (index, term) of its AdmitTask in this leader's log, once proposed


def content_digest(subtasks: Sequence[str], mode: str | None) -> str:
    """The digest the ledger binds a task id to (the consensus package's, with "" for "no mode given")."""
    return task_digest(tuple(subtasks), mode or "")


class TeamLog(Duty):
    """One robot's share in the team's committed log (the ``order`` of a robot node of a team with a team file)."""

    def __init__(self, ctx: NodeContext, transport: Transport, codec: messages.Codec, team: Sequence[str],
                 storage: Storage, *, namespace: str, deliver: Deliver, adopt: Adopt,
                 limits: AdmissionLimits | None = None, tick_period: float = 0.1,
                 on_cancel: OnCancel | None = None, on_return: OnReturn | None = None,
                 cancel_any: Sequence[str] = ()) -> None:
        super().__init__(ctx)
        self.codec = codec
        self.deliver = deliver
        self.adopt = adopt
        self.on_cancel = on_cancel
        self.on_return = on_return
        self.returns: OrderedDict[str, tuple[ReturnSubtasks, float | None]] = OrderedDict()  # id -> (cmd, proposed)
        self.limits = limits or AdmissionLimits()
        self.team = tuple(sorted(team))
        self.pending: OrderedDict[str, Pending] = OrderedDict()
        self.offers: OrderedDict[str, tuple[dict[str, Any], str, float | None]] = OrderedDict()
        self.refused: OrderedDict[str, str] = OrderedDict()  # task id -> reason (refused by the ledger or me)
        self.delivered: OrderedDict[str, None] = OrderedDict()  # (bounded: MAX_REMEMBERED, oldest dropped)
        self.adopted: OrderedDict[str, None] = OrderedDict()
        self.lost_proposed: OrderedDict[tuple[str, str], float] = OrderedDict()  # (bounded: MAX_PROPOSALS)
        # cancel id -> (cmd, when heard, when proposed)
        self.cancels: OrderedDict[str, tuple[Cancel, float, float | None]] = OrderedDict()
        self.cancels_decided: OrderedDict[str, None] = OrderedDict()
        self.refusals: dict[str, list[tuple[str, str]]] = {}  # operator -> (task id, reason) to report this step
        self.refusals_again: deque[tuple[float, str, list[tuple[str, str]]]] = deque(maxlen=MAX_CANCELS)
        self.proposed_realloc: OrderedDict[str, float] = OrderedDict()
        self.quorum_seen = False
        self.no_quorum_reported = False
        self.leaderless_since: float | None = None  # no quorum with a live majority: an election since
        self.started = self.clock()
        self.restored = False  # a snapshot replaced the ledger since the start (sync: allocations judged by stamp)
        self._settled = False
        self.node = ConsensusNode(transport, codec, self.robot_id, self.team, storage, namespace=namespace,
                                  tick_period=tick_period,
                                  config=node_raft(len(self.team), tick_period, self.config.liveness_timeout,
                                                   self.config.quiet_beat if self.config.large_team else None),
                                  limits=LedgerLimits(per_operator=self.limits.per_operator, total=self.limits.total,
                                                      cancel_any=frozenset(cancel_any)),
                                  on_commit=self._on_commit, on_restore=self._restore, subscribe=False,
                                  logger=transport.logger)

    # ------------------------------------------------------------------------------------------ views
    def settled(self) -> bool:
        """This robot's log has caught up with what it held on disk at start (every entry of its earlier life
        committed, or replaced by the current leader): until then it starts no task, since the allocation of
        one it knows may be among those entries."""
        if self._settled:
            return True
        n = self.node.replica.node
        tail = self.node.disk_tail
        if not tail or (n.leader is not None and (n.log.committed >= max(tail) or any(
                n.log.term(i) != t for i, t in tail.items() if i > n.log.offset))):
            self._settled = True
        return self._settled

    @property
    def ledger(self) -> Any:
        return self.node.replica.ledger

    @property
    def leader(self) -> bool:
        n = self.node.replica.node
        return n.role == "leader" and n.reachable() >= n.majority

    @property
    def leader_term(self) -> tuple[int, str] | None:
        """(term, my id) while I lead the team's log (None: I do not)."""
        return (self.node.replica.node.term, self.robot_id) if self.leader else None

    @property
    def cursor(self) -> int:
        return int(self.ledger.applied)

    def summary(self) -> dict[str, Any]:
        return {**self.node.status(), "pending": len(self.pending), "open": len(self.ledger.open_tasks())}

    def status(self) -> dict[str, Any]:
        """The heartbeat's ``consensus`` field."""
        s = self.node.status()
        return {"role": s["role"], "term": s["term"], "leader": s["leader"], "commit": s["commit"],
                "reachable": s["reachable"], "team": s["team"], "quorum": s["quorum"],
                **({"learner": True} if s.get("learner") else {})}

    @property
    def open(self) -> dict[str, str]:
        """Tasks admitted and not yet allocated: task id -> operator."""
        return {tid: self.ledger.tasks[tid].admit.operator for tid in self.ledger.open_tasks()}

    def announce(self, tid: str) -> str | None:
        """The leader, asked again for an allocated task (the same content injected again): the signed
        allocation text to publish again, with the event that tells watchers it is the committed one."""
        t = self.ledger.task(tid)
        if not self.leader or t is None or t.status != ALLOCATED or t.alloc is None or not t.alloc.text:
            return None
        self._committed_event(t.alloc, t.alloc_index)
        return str(t.alloc.text)

    def _committed_event(self, c: Allocate, index: int) -> None:
        stamp = _stamp_of(c.text)
        self.event("allocation_committed", f"the team's log committed the allocation of {c.task_id} by {c.holder} "
                   f"(entry {index}): alpha {list(c.alpha)}", task_id=c.task_id, holder=c.holder,
                   alpha=list(c.alpha), index=index, **({"stamp": stamp} if stamp is not None else {}))

    def content_digest(self, tid: str) -> str | None:
        """The digest ``tid`` is bound to in the committed log, or in what this robot holds pending."""
        t = self.ledger.task(tid)
        if t is not None:
            return str(t.admit.digest)
        p = self.pending.get(tid)
        return content_digest(p.msg["subtasks"], p.msg.get("mode")) if p is not None else None

    def committed_digest(self, tid: str) -> str | None:
        t = self.ledger.task(tid)
        return str(t.admit.digest) if t is not None else None

    def is_open(self, tid: str) -> bool:
        t = self.ledger.task(tid)
        return t is not None and t.status == "open"

    def allocated(self, tid: str) -> bool:
        t = self.ledger.task(tid)
        return t is not None and t.status == ALLOCATED

    # ------------------------------------------------------------------------------------------ intake
    def on_new_task(self, msg: dict[str, Any], text: str | None) -> None:
        tid = msg["task_id"]
        if self.ledger.task(tid) is not None or tid in self.refused or tid in self.pending:
            return  # decided, or already held
        sender = msg["sender"]
        # the leader bounds what it holds per operator (its refusals are the team's: reported); a follower keeps
        # more (4 total + per_operator, as a sequencer's follower did), so a new leader elected mid-flood still
        # holds the tasks to decide, and refuses only beyond that, reported too (nothing is dropped silently)
        mine = sum(1 for p in self.pending.values() if p.msg["sender"] == sender) if self.leader else 0
        full = 4 * self.limits.total + self.limits.per_operator
        if mine >= self.limits.per_operator or len(self.pending) >= full:
            reason = (f"operator {sender} has {mine} tasks waiting for the team's log (limit "
                      f"{self.limits.per_operator} per operator)" if mine >= self.limits.per_operator else
                      f"{len(self.pending)} tasks wait for the team's log (limit {full})")
            self._refuse(tid, sender, reason, report=True)
            return
        self.pending[tid] = Pending(msg, text)
        if self.leader:
            self._propose_pending()

    def _refuse(self, tid: str, operator: str, reason: str, report: bool, conflict: bool = False) -> None:
        self.refused[tid] = reason
        self.pending.pop(tid, None)
        while len(self.refused) > MAX_REFUSED:
            self.refused.popitem(last=False)
        if report and conflict:
            self.event("task_rejected", f"{self.robot_id} ({self._role()}) rejected task {tid} from "
                       f"{operator}: {reason}", "warning", task_id=tid, task_ids=[tid], operator=operator,
                       reason=reason, admission=True, conflict=True)
        elif report:  # one event per operator and step (a flood's refusals are not lost to the event rate limit)
            self.refusals.setdefault(operator, []).append((tid, reason))

    def _role(self) -> str:
        return "leader of the team's log" if self.leader else "holding tasks for the team's log"

    def _report_refusals(self) -> None:
        """One event per operator and step (REFUSALS_PER_EVENT ids each), sent again once a token_retry later:
        a volatile event a busy operator's reader missed (a flood) is not the only word on those tasks."""
        now = self.clock()
        for op, items in self.refusals.items():
            for k in range(0, len(items), REFUSALS_PER_EVENT):
                part = items[k:k + REFUSALS_PER_EVENT]
                self._refusal_event(op, part, again=False)
                self.refusals_again.append((now + self.config.token_retry, op, part))
        self.refusals.clear()
        while self.refusals_again and self.refusals_again[0][0] <= now:
            _, op, part = self.refusals_again.popleft()
            self._refusal_event(op, part, again=True)

    def _refusal_event(self, op: str, part: list[tuple[str, str]], again: bool) -> None:
        ids = [t for t, _ in part]
        said = "again: rejected" if again else "rejected"
        self.event("task_rejected", f"{self.robot_id} ({self._role()}) {said} {len(ids)} task(s) from {op}: "
                   f"{part[-1][1]}", "warning", task_id=ids[0] if len(ids) == 1 else None, task_ids=ids,
                   operator=op, reason=part[-1][1], admission=True, **({"repeat": True} if again else {}))

    def _propose_pending(self) -> None:
        now = self.clock()
        retry = RETRY_FACTOR * self.config.token_retry
        for tid, p in list(self.pending.items()):
            if self.ledger.task(tid) is not None:
                del self.pending[tid]
                continue
            if p.proposed_at is not None and now - p.proposed_at < retry:
                continue
            if p.entry is not None and self._in_log(p.entry):
                continue  # its entry waits for its commit: a second one could be decided otherwise (refused, then
                # admitted once the queue has room): proposed again only once the log lost it
            op = p.msg["sender"]  # (over the operator's bound, the ledger refuses it: reported, inject exits 2)
            cmd = AdmitTask.of(tid, op, tuple(p.msg["subtasks"]), p.msg.get("mode") or "",
                               float(p.msg.get("stamp", 0.0)))
            res = self.node.propose(cmd)
            if not res.accepted:
                return  # not leader any more, or busy: the next tick tries again
            p.proposed_at, p.entry = now, (res.index, res.term)

    def _in_log(self, entry: tuple[int, int]) -> bool:
        """The entry (index, term) is in this robot's log, not yet applied."""
        log = self.node.replica.node.log
        return entry[0] > log.applied and log.term(entry[0]) == entry[1]

    # ------------------------------------------------------------------------------------------ allocation
    def offer_allocation(self, msg: dict[str, Any], text: str) -> None:
        """An allocation message that passed this robot's checks: a proposal (adopted only once committed)."""
        tid = msg["task_id"]
        if tid in self.adopted or self.allocated(tid):
            return
        if len(text) > MAX_ALLOCATION_TEXT:  # no robot could decode the entry: it would block the log
            self.event("error", f"{self.robot_id}: the allocation of {tid} by {msg['sender']} is {len(text)} "
                       f"characters, over the log's {MAX_ALLOCATION_TEXT}: not proposed", "error", task_id=tid)
            return
        self.offers[tid] = (msg, text, None)
        while len(self.offers) > 256:
            self.offers.popitem(last=False)
        if self.leader:
            self._propose_offers()

    def _propose_offers(self) -> None:
        now = self.clock()
        retry = RETRY_FACTOR * self.config.token_retry
        for tid, (msg, text, at) in list(self.offers.items()):
            t = self.ledger.task(tid)
            if t is None:
                continue  # its task is not committed yet (here)
            if t.status != "open":
                del self.offers[tid]
                continue
            if at is not None and now - at < retry:
                continue
            cmd = Allocate(tid, t.admit.digest, tuple(msg["alpha"]), msg["sender"],
                           tuple(msg.get("turns") or ()), text)
            res = self.node.propose(cmd)
            if not res.accepted:
                return
            self.offers[tid] = (msg, text, now)

    # ------------------------------------------------------------------------------------------ losses
    def declare_lost(self, robot: str, boot: str, reallocations: list[Reallocation]) -> None:
        """The leader: ``robot`` (its boot ``boot``) is lost or restarted; its unfinished sub-tasks are
        re-allocated (``reallocations``, from :func:`~taskupdate_ros.nodes.recovery.orphans`).  Each entry is
        proposed again after a while if it did not commit (a new leader decides again from what it sees)."""
        if not self.leader:
            return
        now = self.clock()
        retry = RETRY_FACTOR * self.config.token_retry
        key = (robot, boot)
        if key not in self.ledger.lost and now - self.lost_proposed.get(key, -1e18) >= retry:
            if self.node.propose(DeclareLost(robot, boot)).accepted:
                _remember(self.lost_proposed, key, now, MAX_PROPOSALS)
                self.event("robot_declared_lost", f"{self.robot_id} proposes to the team's log that {robot} (boot "
                           f"{boot}) is lost", "warning", robot=robot, boot=boot)
        for re in reallocations:
            if self.ledger.task(re.task_id) is not None or now - self.proposed_realloc.get(re.task_id, -1e18) < retry:
                continue
            if self.node.propose(Reallocate(re.task_id, re.origin_task, robot, boot, tuple(re.indices))).accepted:
                _remember(self.proposed_realloc, re.task_id, now, MAX_PROPOSALS)

    # ------------------------------------------------------------------------------------------ cancellation
    def offer_cancel(self, cmd: Cancel) -> None:
        """An operator's signed cancel: the leader proposes it; every robot applies what the log commits."""
        if cmd.cancel_id in self.cancels_decided or cmd.cancel_id in self.cancels:
            return
        if len(self.cancels) >= MAX_CANCELS:  # refused and said so (never an older one dropped silently)
            why = f"{MAX_CANCELS} cancels wait for the team's log (limit {MAX_CANCELS}): try again"
            self.event("cancel_refused", f"{self.robot_id} refused to cancel {cmd.task_id}: {why}", "warning",
                       task_id=cmd.task_id, cancel_id=cmd.cancel_id, operator=cmd.operator, reason="busy",
                       detail=why)
            return
        self.cancels[cmd.cancel_id] = (cmd, self.clock(), None)
        if self.leader:
            self._propose_cancels()

    def _propose_cancels(self) -> None:
        """A cancel is proposed once its task is in the log, or, for a task the log does not hold, once it is not
        pending here and ``token_retry`` has passed since the cancel was heard (the new_task and the cancel travel on
        two topics: a cancel right after its task's injection may arrive first; proposed first, the ledger would
        refuse it as unknown and then admit the task)."""
        now = self.clock()
        for cid, (cmd, heard, at) in list(self.cancels.items()):
            if at is not None and now - at < RETRY_FACTOR * self.config.token_retry:
                continue
            if self.ledger.task(cmd.task_id) is None and (cmd.task_id in self.pending
                                                          or now - heard < self.config.token_retry):
                continue  # its task first
            if not self.node.propose(cmd).accepted:
                return
            self.cancels[cid] = (cmd, heard, now)

    # ------------------------------------------------------------------------------------------ hand-backs
    def offer_return(self, cmd: ReturnSubtasks) -> None:
        """A robot's signed hand-back request (nodes/handback.py): the leader proposes it; the ledger checks that
        the committed allocation gave the robot those sub-tasks; every robot applies what the log commits."""
        if self.ledger.task(cmd.task_id) is not None or cmd.task_id in self.returns:
            return
        self.returns[cmd.task_id] = (cmd, None)
        while len(self.returns) > MAX_RETURNS:
            self.returns.popitem(last=False)
        if self.leader:
            self._propose_returns()

    def _propose_returns(self) -> None:
        now = self.clock()
        for rid, (cmd, at) in list(self.returns.items()):
            if self.ledger.task(rid) is not None:
                del self.returns[rid]
                continue
            if at is not None and now - at < RETRY_FACTOR * self.config.token_retry:
                continue
            if not self.node.propose(cmd).accepted:
                return
            self.returns[rid] = (cmd, now)

    # ------------------------------------------------------------------------------------------ applying
    def _restore(self) -> None:
        self.restored = True
        self.sync()

    def sync(self) -> None:
        """Bring the robot up to the ledger as a whole (at start, after a restart with the log on disk, and
        after a snapshot replaced the ledger): every task it has not received yet, in the log's order, and the
        committed allocation of each allocated one."""
        for tid, t in list(self.ledger.tasks.items()):
            if t.status == CANCELLED:
                continue
            self._deliver_task(tid, t.admit, t.origin, t.index, t.index <= self.node.joined_at_commit)
            if t.cancelled and t.status != ALLOCATED and self.on_cancel is not None:  # (before its tables are here)
                self.on_cancel(Cancel(tid, t.admit.operator, tuple(sorted(t.cancelled))),
                               Outcome(t.index, "cancelled", tid, "queued:" + ",".join(map(str, sorted(t.cancelled)))),
                               True)
            if t.status == ALLOCATED and t.alloc is not None:
                self._adopt(t.alloc, t.alloc_index <= self.node.joined_at_commit)  # (a snapshot or the disk)
                if t.cancelled and self.on_cancel is not None:  # withdrawn since: still withdrawn here
                    self.on_cancel(Cancel(tid, t.admit.operator, tuple(sorted(t.cancelled))),
                                   Outcome(t.alloc_index, "cancelled", tid, ",".join(map(str, sorted(t.cancelled)))),
                                   True)

    def _on_commit(self, out: Outcome, entry: Entry) -> None:
        c = entry.command
        if isinstance(c, ReturnSubtasks):
            self.returns.pop(c.task_id, None)
            if self.on_return is not None:
                self.on_return(c, out, self.node.inherited(entry))
        if out.status == "admitted" and isinstance(c, (AdmitTask, Reallocate, ReturnSubtasks)):
            t = self.ledger.task(out.task_id)
            if t is not None:
                # (already allocated by a later entry of the same batch: a robot catching up; nothing to price)
                self._deliver_task(t.admit.task_id, t.admit, t.origin, entry.index,
                                   self.node.inherited(entry) or t.status != "open")
        elif out.status == "refused" and isinstance(c, (AdmitTask, Reallocate)) and out.task_id is not None:
            proposer = self.leader and (out.task_id in self.pending or out.task_id in self.proposed_realloc)
            operator = c.operator if isinstance(c, AdmitTask) else c.robot
            self._refuse(out.task_id, operator, out.reason, report=proposer, conflict="other content" in out.reason)
        elif out.status == "duplicate" and out.task_id is not None:
            self.pending.pop(out.task_id, None)
        elif out.status == "allocated" and isinstance(c, Allocate):
            self.offers.pop(c.task_id, None)
            if self.leader:  # (one event for the watchers: nodes/commits.py)
                self._committed_event(c, entry.index)
            self._adopt(c, self.node.inherited(entry))
        elif out.status == "lost" and isinstance(c, DeclareLost):
            self.event("robot_lost_committed", f"the team's log holds {c.robot} (boot {c.boot}) lost (entry "
                       f"{entry.index})", "warning", robot=c.robot, boot=c.boot, index=entry.index)
        if isinstance(c, Cancel):
            if out.status == "cancelled":
                self.pending.pop(c.task_id, None)
            if c.cancel_id:
                self.cancels.pop(c.cancel_id, None)
                self.cancels_decided[c.cancel_id] = None
                while len(self.cancels_decided) > MAX_REFUSED:
                    self.cancels_decided.popitem(last=False)
            if self.on_cancel is not None:
                self.on_cancel(c, out, self.node.inherited(entry))

    def _deliver_task(self, tid: str, admit: AdmitTask, origin: Reallocate | ReturnSubtasks | None, index: int,
                      inherited: bool) -> None:
        if tid in self.delivered:
            return
        _remember(self.delivered, tid, None, MAX_REMEMBERED)
        p = self.pending.pop(tid, None)
        msg: dict[str, Any] = {"type": "new_task", "task_id": tid, "sender": admit.operator,
                               "stamp": float(admit.injected_at), "subtasks": list(admit.subtasks)}
        if admit.mode:
            msg["mode"] = admit.mode
        if origin is not None:
            msg["origin"] = {"task_id": origin.origin, "robot": origin.robot, "subtasks": list(origin.subtasks)}
            if isinstance(origin, ReturnSubtasks):  # handed back: priced without that robot (nodes/task_runner.py)
                msg["origin"].update(returned=True, reason=origin.reason)
        if p is not None and p.msg.get("names") is not None:
            msg["names"] = p.msg["names"]
        self.deliver(msg, p.text if p is not None else None, index, inherited)

    def _adopt(self, c: Allocate, inherited: bool | None) -> None:
        if c.task_id in self.adopted:
            return
        _remember(self.adopted, c.task_id, None, MAX_REMEMBERED)
        try:
            msg = messages.decode("allocation", c.text)
            verifier = self.codec.verifier
            if verifier is not None and not verifier.signed_by("allocation", msg):
                raise MessageError("its signature does not verify")
            if msg["task_id"] != c.task_id or list(msg["alpha"]) != list(c.alpha) or msg["sender"] != c.holder:
                raise MessageError("the message is not the allocation the entry names")
        except (MessageError, KeyError, TypeError) as exc:
            self.event("error", f"{self.robot_id} cannot adopt the committed allocation of {c.task_id}: {exc} (a "
                       "leader proposed what it could not have verified)", "error", task_id=c.task_id)
            return
        self.adopt(msg, c.text, inherited)

    # ------------------------------------------------------------------------------------------ every step
    def _report_no_quorum(self, s: dict[str, Any]) -> None:
        """No quorum in the log's view: reported once (``no_quorum``).  A follower hears only its leader on the
        raft topic, so when the leader dies every follower's view is "1 of n reachable" until the next leader is
        heard, with the whole team live: each reported a quorum lost, falsely, at every change of leader (a soak,
        2026-12-21).  With a majority of the team live by its heartbeats, it is an election, reported only if
        no leader is heard within twice the liveness timeout; without one, at once, as before."""
        now = self.clock()
        team = set(self.team)
        live = sum(1 for r in self.members.live() if r in team)
        if live >= self.node.replica.node.majority:  # (the log's own majority of its voters)
            if self.leaderless_since is None:
                self.leaderless_since = now
            waited = now - self.leaderless_since
            if waited < 2 * self.config.liveness_timeout:
                return
            self.no_quorum_reported = True
            self.event("no_quorum", f"{self.robot_id}: no leader: {live} of {s['team']} robots live but no leader "
                       f"heard for {waited:.1f} s; it decides nothing (no task admitted, allocated or re-allocated) "
                       "until one is elected", "warning", reachable=int(s["reachable"]), live=live, team=s["team"])
            return
        self.no_quorum_reported = True
        reachable = int(s["reachable"])  # itself and the robots heard within an election timeout
        self.event("no_quorum", f"{self.robot_id}: no quorum: {reachable} of {s['team']} robots reachable; "
                   "it decides nothing (no task admitted, allocated or re-allocated) until it reaches a "
                   "majority again", "warning", reachable=reachable, live=live, team=s["team"])

    def receive(self, msg: dict[str, Any], text: str | None = None) -> None:
        self.node.receive(msg)

    def tick(self) -> None:
        s = self.node.status()
        if s["quorum"]:
            self.quorum_seen, self.no_quorum_reported = True, False
            self.leaderless_since = None
        elif not self.no_quorum_reported and (self.quorum_seen or
                                              self.clock() - self.started > 2 * self.config.liveness_timeout):
            self._report_no_quorum(s)
        if self.leader:
            self._propose_pending()
            self._propose_offers()
            self._propose_cancels()
            self._propose_returns()
        self._report_refusals()

    def close(self) -> None:
        self.node.close()


def _remember(d: OrderedDict[Any, Any], key: Any, value: Any, cap: int) -> None:
    """``d[key] = value``, the oldest keys dropped beyond ``cap`` (a bound of what a robot remembers)."""
    d[key] = value
    d.move_to_end(key)
    while len(d) > cap:
        d.popitem(last=False)


def _stamp_of(text: str) -> float | None:
    try:
        stamp = json.loads(text).get("stamp")
    except (ValueError, AttributeError):
        return None
    return float(stamp) if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) else None
