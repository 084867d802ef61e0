"""The quorum-committed log on the wire (docs/PROTOCOL.md): one robot's consensus Replica, driven by the
transport's monotonic timer, its messages on the signed ``raft`` topic through the node's codec.

:class:`~taskupdate_ros.nodes.team_log.TeamLog` drives one inside every robot node of a team with a team file
(PROTOCOL.md, "How the node uses it").  Each Ready of the replica is one ``raft`` message (its raft messages,
at most 64 a publication): signed once, heard by every robot, each robot taking those addressed to it.  A raft message
whose ``src`` is not the signed sender, or that fails its checks, is dropped and counted; nothing a peer sends
raises out of the handler.
"""

from __future__ import annotations

import json
import logging
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from taskupdate_ros.consensus import (
    Command,
    ConsensusError,
    Entry,
    LedgerLimits,
    Outcome,
    Proposal,
    RaftConfig,
    Replica,
    Storage,
    message_from_dict,
)
from taskupdate_ros.consensus.config import team_spread
from taskupdate_ros.consensus.messages import Append, InstallSnapshot
from taskupdate_ros.consensus.replica import DEFAULT_COMPACT_AFTER
from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.reliability import HEARD_PER_SECOND
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, Transport

KIND = "raft"
PER_PUBLICATION = 64  # raft messages in one wire message (msg_schemas/raft.schema.json)
# The leader's heartbeat every 3 ticks (0.3 s at a robot's 0.1 s tick), not every tick: an idle team's raft
# traffic is these beats and their n - 1 answers, heard by every robot (issue 23, item 3).  Elections are as
# before (a timeout of 10-19 ticks still sees 3 beats or more; the leader's check-quorum window of 10 ticks
# sees 3 rounds of answers).  A proposal and a commit are still sent at once; only a lost append waits up to
# 3 ticks to be sent again.  The consensus simulator draws heartbeat_ticks from 1-3 with election_ticks 8-16.
# A robot node's election range widens with the team (consensus/config.team_spread: 3 ticks per voter, so at
# n = 100 a range of 300 ticks whose earliest timeout still comes about 0.3 s after the 1 s minimum): with the
# fixed 10 ticks, 100 robots timed out within 0.1 s of each other, dozens campaigned at once on a loaded
# machine, split the votes and did it again (no leader in 120 s at n = 100 in 4 team processes, 2026-12-20).
NODE_RAFT = RaftConfig(heartbeat_ticks=3)


def node_raft(voters: int, tick_period: float, liveness_timeout: float | None = None,
              quiet_beat: float | None = None) -> RaftConfig:
    """A robot node's Raft timing: NODE_RAFT, its election range widened for ``voters`` (team_spread), and an
    election timeout of at least a quarter of the robots' ``liveness_timeout``: a leader is not deposed much faster
    than a robot is counted lost (10 ticks, 1 s, at the default 0.2 s step: unchanged; 2.5 s at a 1 s step, where
    100 robots in 4 processes on a loaded machine lost their leader every few seconds to one-second lags, each
    time "no quorum" and an election while the token waited; issue 23).  The leader's heartbeat stays a third of
    the election timeout (3 ticks at 10; 8 at 25): its answers, n - 1 per round, are the leader's cost, so the
    beat is also at least (n - 1) / HEARD_PER_SECOND (25 answers a second at the leader whatever n), but for a
    quarter of ``liveness_timeout`` at most (as the quiet beat), and the election timeout is at least three beats
    (n = 30: at the default 0.2 s step a 0.8 s beat and an election after 2.4 s instead of 0.3 s and 1 s, where
    the leader heard 97 answers a second, 4.7 % of a core against its followers' 2.2 %, docs/results/team_idle.md,
    eleventh round; at a 1 s step 1.2 s and 3.6 s instead of 0.8 s and 2.5 s.  Teams of up to 8 robots at the
    0.2 s step and up to 21 at the 1 s step keep their timing).

    ``quiet_beat``: in a team of more than QUIET_TEAM robots (nodes/reliability.py), the robots' quiet beat: the
    leader's heartbeat is then no more frequent than it, and the election timeout at least three of them, so that
    the leader hears at most about 25 answers a second whatever n, as every robot hears at most 25 heartbeats
    (issue 23, item 3; at n = 100 with the default 16 s liveness timeout: a 4 s beat, an election after 12 s)."""
    cfg = NODE_RAFT
    if liveness_timeout is not None:
        ticks = max(cfg.election_ticks, math.ceil(liveness_timeout / 4 / tick_period - 1e-9))
        if ticks != cfg.election_ticks:
            cfg = replace(cfg, election_ticks=ticks, heartbeat_ticks=max(cfg.heartbeat_ticks, ticks // 3))
    answers = (voters - 1) / HEARD_PER_SECOND  # (seconds a beat)
    if liveness_timeout is not None:
        answers = min(answers, liveness_timeout / 4)
    answers = math.ceil(answers / tick_period - 1e-9)  # (ticks)
    if answers > cfg.heartbeat_ticks:
        cfg = replace(cfg, heartbeat_ticks=answers, election_ticks=max(cfg.election_ticks, 3 * answers))
    if quiet_beat is not None:
        beat = max(cfg.heartbeat_ticks, math.ceil(quiet_beat / tick_period - 1e-9))
        cfg = replace(cfg, heartbeat_ticks=beat, election_ticks=max(cfg.election_ticks, 3 * beat))
    return team_spread(cfg, voters)


OnCommit = Callable[[Outcome, Entry], None]
# characters of raft messages in one publication: a leader's appends of one large entry to 99 followers are 99
# copies of it (an allocation of 100 robots: 30 KB each); 64 of them made a 2.2 MB publication, over the 1 MB
# limit, refused at every retry, so the followers never got the entry (n = 100, issue 23)
PUBLICATION_CHARS = 400_000


def publications(msgs: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """``msgs`` in publications of at most PER_PUBLICATION messages and about PUBLICATION_CHARS characters (a
    message larger than that alone: Raft bounds one append to ``max_append_chars``)."""
    out: list[list[dict[str, Any]]] = []
    batch: list[dict[str, Any]] = []
    chars = 0
    for d in msgs:
        size = len(json.dumps(d, separators=(",", ":")))
        if batch and (len(batch) >= PER_PUBLICATION or chars + size > PUBLICATION_CHARS):
            out.append(batch)
            batch, chars = [], 0
        batch.append(d)
        chars += size
    if batch:
        out.append(batch)
    return out


def addressed_to(data: Any, robot_id: str) -> bool:
    """Does the ``raft`` wire message ``data`` hold a raft message for ``robot_id``?  A look at the JSON before
    the signature check: the followers hear each other's replies to the leader on the one topic, and checking
    those (n - 1 per heartbeat round) made every robot's idle cost grow with the team (issue 23, item 3).  A
    message for nobody here is dropped unverified, changing nothing (:meth:`ConsensusNode.receive` skips it
    anyway); anything that is not such a message (not JSON, no list of messages) goes on to the codec, which
    reports it.  The addressees of the last texts are kept: the 25 robots of a ``taskupdate team`` process are
    handed the same text, parsed once (issue 23, item 5)."""
    if not isinstance(data, str):
        return True
    if data in _DSTS:
        dsts = _DSTS[data]
    else:
        dsts = _addressees(data)
        _DSTS[data] = dsts
        if len(_DSTS) > _DSTS_SIZE:
            _DSTS.pop(next(iter(_DSTS)))
    return dsts is None or robot_id in dsts


_DSTS: dict[str, frozenset[Any] | None] = {}  # raft wire text -> its raft messages' dst (None: let the codec judge)
_DSTS_SIZE = 64


def _addressees(data: str) -> frozenset[Any] | None:
    try:
        obj = json.loads(data)
    except (ValueError, RecursionError):
        return None
    msgs = obj.get("msgs") if isinstance(obj, dict) else None
    if not isinstance(msgs, list) or not all(isinstance(d, dict) for d in msgs):
        return None
    try:
        return frozenset(d.get("dst") for d in msgs)
    except TypeError:  # an unhashable dst: not a robot id; the codec reports the message
        return None


class ConsensusNode:
    def __init__(self, transport: Transport, codec: messages.Codec, robot_id: str, team: Sequence[str],
                 storage: Storage, *, namespace: str = DEFAULT_NAMESPACE, tick_period: float = 0.1,
                 config: RaftConfig | None = None, limits: LedgerLimits | None = None,
                 compact_after: int = DEFAULT_COMPACT_AFTER, seed: str | None = None,
                 on_commit: OnCommit | None = None, logger: logging.Logger | None = None,
                 on_restore: Callable[[], None] | None = None, subscribe: bool = True) -> None:
        """``seed``: of the election timeouts (default: the robot id and this process's start, so two robots, or
        two boots of one, draw different timeouts).  ``on_restore``: called when a snapshot replaced the ledger
        (its entries are not applied one by one).  ``subscribe=False``: the owner decodes the ``raft`` topic
        itself (its receiver's quarantine and reports) and hands each message to :meth:`receive`."""
        self.t, self.codec, self.id = transport, codec, robot_id
        self.team = tuple(team)
        self.on_commit = on_commit
        self.on_restore = on_restore
        self.log = logger or logging.getLogger(__name__)
        rng = random.Random(seed if seed is not None else f"{robot_id}/{transport.now()!r}")
        self.replica = Replica(robot_id, self.team, storage, rng,
                               config or node_raft(len(self.team), tick_period), limits, compact_after,
                               self._boot())
        ((kind, receive),) = messages.bind("consensus", {KIND: self._receive})
        self.topic = kind.topic_in(namespace)
        self._kind, self._ns = kind, namespace
        self.inbox = kind.inbox_in(namespace, robot_id)  # (my inbox: what one robot sends to me alone)
        self.invalid = 0  # wire messages or raft messages dropped (bad form, signature, a src not the sender)
        self._ledger = self.replica.ledger
        # entries committed up to here were decided before this process could take part: on disk at start, or
        # the leader's commit index in the first append or snapshot heard (a late joiner, a disk-less restart)
        log = self.replica.node.log
        self.joined_at_commit = log.committed
        self._joined = self.joined_at_commit > 0
        # entries on disk at start beyond its commit index: appended in an earlier life, committed (if ever)
        # now; each is that life's decision if it commits unchanged (same index and term)
        self.disk_tail = {e.index: e.term for e in log.slice(log.committed + 1, log.last_index())}
        if subscribe:
            transport.advertise(self.topic)
            transport.subscribe(self.topic, receive)
            transport.only_mentioning(self.topic, receive, robot_id)  # (addressed_to: the others' answers)
            transport.subscribe(self.inbox, receive)
        self.timer = transport.create_timer(tick_period, self.tick)

    # ------------------------------------------------------------------------------------------ driving
    def inherited(self, entry: Entry) -> bool:
        """``entry`` was decided before this process could take part in deciding it."""
        return entry.index <= self.joined_at_commit or self.disk_tail.get(entry.index) == entry.term

    def _boot(self) -> int:
        """This process's boot epoch (the signer's; it grows with every start of the robot), which the robot's
        answers carry: the leader forgets what an earlier boot held (it may have lost its disk)."""
        signer = self.codec.signer
        return int(signer.epoch) if signer is not None else 0

    def tick(self) -> None:
        self.replica.node.boot = self._boot()  # (the simulator sets the signer's epoch after construction)
        self.replica.tick()
        self._flush()

    def propose(self, command: Command) -> Proposal:
        res = self.replica.propose(command)
        self._flush()
        return res

    def status(self) -> dict[str, Any]:
        """For the heartbeat, ``watch`` and the dashboard: role, term, leader, commit, and who is reachable."""
        n = self.replica.node
        reachable = n.reachable()
        if n.role == "leader":  # (check-quorum: it steps down when it stops hearing from a majority)
            quorum = reachable >= n.majority
        else:  # a follower hears only its leader: a leader heard within an election timeout has a majority
            quorum = n.leader is not None and n.now - n.heard.get(n.leader, -10**9) < n.cfg.election_ticks
        return {"role": n.role, "term": n.term, "leader": n.leader, "commit": n.log.committed,
                "applied": self.replica.ledger.applied, "reachable": reachable, "team": len(self.team),
                "quorum": quorum, **({} if n.voter else {"learner": True})}

    def close(self) -> None:
        self.timer.cancel()

    # ------------------------------------------------------------------------------------------ wire
    def _receive(self, data: Any) -> None:
        if not addressed_to(data, self.id):
            return
        try:
            msg = self.codec.decode(KIND, data)
        except MessageError as exc:  # (AuthError too) one line, counted; never raised
            self._drop(f"raft message dropped: {exc}")
            return
        self.receive(msg)

    def receive(self, msg: dict[str, Any]) -> None:
        """A decoded, verified ``raft`` wire message: the raft messages in it addressed to this robot."""
        self.replica.node.boot = self._boot()
        for d in msg["msgs"]:
            if d.get("dst") != self.id:
                continue  # addressed to another robot (cheap: before the full check)
            try:
                m = message_from_dict(d, self.team)
            except ConsensusError as exc:
                self._drop(f"raft message from {msg['sender']} dropped: {exc}")
                continue
            if m.src != msg["sender"]:
                self._drop(f"raft message claims src {m.src} but is signed by {msg['sender']}")
                continue
            if not self._joined and isinstance(m, (Append, InstallSnapshot)):
                self._joined = True
                self.joined_at_commit = max(self.joined_at_commit,
                                            m.commit if isinstance(m, Append) else m.index)
            self.replica.step(m)
        self._flush()

    def _drop(self, why: str) -> None:
        self.invalid += 1
        self.log.debug("%s: %s", self.id, why)

    def _flush(self) -> None:
        msgs, outcomes = self.replica.process()
        for batch in publications([m.to_dict() for m in msgs]):
            self._publish(batch)
        if self.replica.ledger is not self._ledger:  # a snapshot replaced it
            self._ledger = self.replica.ledger
            if self.on_restore is not None:
                self.on_restore()
        if self.on_commit is not None:
            for o, e in zip(outcomes, self.replica.last_applied, strict=True):
                self.on_commit(o, e)

    def _publish(self, msgs: list[dict[str, Any]]) -> None:
        wire = messages.make(KIND, self.id, self.t.now(), msgs=msgs)
        try:
            text = self.codec.encode(KIND, wire)
        except MessageError as exc:  # too big or a bug: Raft resends what matters (heartbeats, appends)
            self.log.error("%s: raft message not sent: %s", self.id, exc)
            return
        dst = {m.get("dst") for m in msgs}
        if len(dst) == 1 and isinstance(to := next(iter(dst)), str) and to in self.team:
            # for one robot (a follower's answer to its leader, a vote to a candidate): to its inbox, so the
            # middleware hands it to that robot only, not to all n (issue 23, item 3)
            self.t.publish_to(self.topic, self._kind.inbox_in(self._ns, to), text)
        else:
            self.t.publish(self.topic, text)
