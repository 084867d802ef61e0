"""A Raft node as a pure state machine (after etcd-raft's design): no I/O, no clock (docs/PROTOCOL.md).

The caller drives it: :meth:`RaftNode.tick` from its monotonic timer, :meth:`RaftNode.step` for each message
received, :meth:`RaftNode.propose` for a decision; then :meth:`RaftNode.ready` gives what to do (persist the
hard state and entries, then send the messages, then apply the committed entries) and
:meth:`RaftNode.advance` acknowledges it.  :class:`~taskupdate_ros.consensus.replica.Replica` is that loop.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

from taskupdate_ros.consensus.commands import Command, Noop
from taskupdate_ros.consensus.config import Proposal, RaftConfig, Ready
from taskupdate_ros.consensus.following import Following
from taskupdate_ros.consensus.log import RaftLog
from taskupdate_ros.consensus.messages import (
    Append,
    AppendResponse,
    Entry,
    HardState,
    InstallSnapshot,
    Message,
    Snapshot,
    SnapshotResponse,
    VoteRequest,
    VoteResponse,
)
from taskupdate_ros.consensus.replication import LEADER, Replication
from taskupdate_ros.consensus.snapshots import Assembly, Outgoing

__all__ = ["CANDIDATE", "FOLLOWER", "LEADER", "PRE_CANDIDATE", "Proposal", "RaftConfig", "RaftNode", "Ready"]

FOLLOWER, PRE_CANDIDATE, CANDIDATE = "follower", "pre-candidate", "candidate"


class RaftNode(Replication, Following):
    def __init__(self, node_id: str, team: Sequence[str], rng: random.Random, config: RaftConfig | None = None,
                 *, hard_state: HardState | None = None, snapshot: Snapshot | None = None,
                 entries: Sequence[Entry] = (), applied: int = 0, voter: bool = True,
                 accept_snapshot: Callable[[Snapshot], bool] | None = None, boot: int = 0) -> None:
        """``accept_snapshot``: checks a snapshot received whole before the log is restored from it (the
        replica: is it a ledger at its index).  ``boot``: this process's boot epoch (greater than any earlier
        boot of the robot's), carried in its answers to the leader.  A node started with no entry and no
        snapshot stored is *fresh*: it cannot tell a new team from a disk it lost, and becomes a
        learner as soon as it hears of a committed history it does not hold (docs/PROTOCOL.md, "Learners")."""
        if node_id not in team:
            raise ValueError(f"{node_id} is not in the team {list(team)}")
        self.id, self.team, self.voter, self.boot = node_id, tuple(team), voter, boot
        self.peers = tuple(p for p in self.team if p != node_id)
        self.majority = len(self.team) // 2 + 1
        self.rng, self.cfg = rng, config or RaftConfig()
        hs = hard_state or HardState()
        self.term, self.vote = hs.term, hs.vote
        self.log = RaftLog(snapshot, entries, hs.commit, applied)
        self.fresh = voter and snapshot is None and not entries  # (a term, a vote stored: kept, still fresh)
        self.persisted = HardState(self.term, self.vote, self.log.committed)
        self.role, self.leader = FOLLOWER, None  # type: str, str | None
        self.now = self.elapsed = self.hb_elapsed = 0
        self.timeout = 0
        self._reset_timer()
        self.votes: dict[str, bool] = {}
        self.next: dict[str, int] = {}
        self.match: dict[str, int] = {}
        self.peer_voter: dict[str, bool] = {p: True for p in self.peers}
        self.peer_boot: dict[str, int] = {}  # the newest boot each follower answered from (kept across terms)
        self.active: set[str] = set()
        self.heard: dict[str, int] = {}
        self.msgs: list[Message] = []
        self.refused = 0  # appends and snapshots refused (broken or hostile leaders)
        self.assembly = Assembly()
        self.outgoing = Outgoing()
        self.snap_sent: dict[str, tuple[int, int]] = {}  # leader: follower -> (snapshot index, chars it holds)
        self.accept_snapshot = accept_snapshot

    # ------------------------------------------------------------------------------------------ views
    def reachable(self) -> int:
        """This robot and those heard from within election_ticks."""
        return 1 + sum(1 for p in self.peers if self.now - self.heard.get(p, -10**9) < self.cfg.election_ticks)

    def no_quorum(self) -> str:
        k, n = self.reachable(), len(self.team)
        if k < self.majority:
            return f"no quorum: {k} of {n} robots reachable"
        return f"no leader yet (election in progress): {k} of {n} robots reachable"

    # ------------------------------------------------------------------------------------------ input
    def tick(self) -> None:
        self.now += 1
        self.elapsed += 1
        if self.role == LEADER:
            self.hb_elapsed += 1
            if self.elapsed >= self.cfg.election_ticks:
                self.elapsed = 0
                if self.cfg.check_quorum and 1 + len(self.active) < self.majority:
                    self._become_follower(self.term, None)  # lost touch with a majority: step down
                    return
                self.active = set()
            if self.hb_elapsed >= self.cfg.heartbeat_ticks:
                self.hb_elapsed = 0
                self._broadcast()
        elif self.voter and self.elapsed >= self.timeout:
            self._campaign(pre=self.cfg.pre_vote)

    def propose(self, command: Command) -> Proposal:
        if self.role != LEADER:
            if self.leader is not None and self.leader != self.id:
                return Proposal(False, reason=f"not leader, leader is {self.leader}")
            return Proposal(False, reason=self.no_quorum())
        if self.reachable() < self.majority:
            return Proposal(False, reason=self.no_quorum())
        if self.log.last_index() - self.log.committed >= self.cfg.max_uncommitted:
            return Proposal(False, reason=f"busy: {self.cfg.max_uncommitted} decisions not yet committed")
        e = Entry(self.log.last_index() + 1, self.term, command)
        self.log.append([e])
        self._broadcast()
        self._maybe_commit()
        return Proposal(True, e.index, e.term)

    def step(self, m: Message) -> None:
        if m.dst != self.id or m.src == self.id or m.src not in self.team:
            return
        self.heard[m.src] = self.now
        if self.fresh:
            self._check_fresh(m)
        if m.term > self.term:
            if isinstance(m, VoteRequest) and self.cfg.check_quorum and self.leader is not None \
                    and self.elapsed < self.cfg.election_ticks:
                return  # in the lease of a live leader: a vote request does not disrupt it
            if not ((isinstance(m, VoteRequest) and m.pre) or (isinstance(m, VoteResponse) and m.pre and m.granted)):
                self._become_follower(m.term, m.src if isinstance(m, (Append, InstallSnapshot)) else None)
        elif m.term < self.term:
            if isinstance(m, (Append, InstallSnapshot)):  # an old leader: tell it the term (it steps down)
                self._send(AppendResponse(self.term, self.id, m.src, False, 0, self.voter, self.boot))
            elif isinstance(m, VoteRequest) and m.pre:
                self._send(VoteResponse(self.term, self.id, m.src, True, False))
            return
        self._dispatch(m)
        if self.fresh and self.log.last_index() > 0:
            self.fresh = False  # it holds the team's history from its first entry on: a voter from the start
            if self.vote is None and self.leader is not None:
                self.vote = self.leader  # (the leader of this term: a vote that cannot make a second one)

    def _dispatch(self, m: Message) -> None:
        if isinstance(m, VoteRequest):
            self._on_vote(m)
        elif isinstance(m, VoteResponse):
            self._on_vote_response(m)
        elif isinstance(m, Append):
            self._on_append(m)
        elif isinstance(m, AppendResponse):
            self._on_append_response(m)
        elif isinstance(m, InstallSnapshot):
            self._on_snapshot(m)
        elif isinstance(m, SnapshotResponse):
            self._on_snapshot_response(m)

    def _check_fresh(self, m: Message) -> None:
        """A fresh node that hears of a committed history (an append with a commit index, a snapshot, a
        candidate that knows entries committed) may be a robot that lost its disk: it becomes a learner."""
        if (isinstance(m, Append) and m.commit > 0) or isinstance(m, InstallSnapshot) \
                or (isinstance(m, VoteRequest) and (m.commit > 0 or (m.commit < 0 and m.last_index > 0))):
            self.fresh, self.voter = False, False

    # ------------------------------------------------------------------------------------------ output
    def has_ready(self) -> bool:
        log = self.log
        return bool(self.msgs or log.unstable <= log.last_index() or log.pending_snapshot is not None
                    or log.applied < log.committed or self.term != self.persisted.term
                    or self.vote != self.persisted.vote or log.committed != self.persisted.commit)

    def ready(self) -> Ready:
        hs = HardState(self.term, self.vote, self.log.committed)
        return Ready(hs if hs != self.persisted else None, tuple(self.log.unstable_entries()),
                     self.log.pending_snapshot, tuple(self.log.to_apply(self.cfg.max_apply)), tuple(self.msgs))

    def advance(self, rd: Ready) -> None:
        if rd.hard_state is not None:
            self.persisted = rd.hard_state
        if rd.entries:
            self.log.unstable = max(self.log.unstable, rd.entries[-1].index + 1)
        if rd.snapshot is not None:
            self.log.pending_snapshot = None
        if rd.committed:
            self.log.applied = max(self.log.applied, rd.committed[-1].index)
        del self.msgs[:len(rd.messages)]

    def compact(self, snapshot: Snapshot) -> None:
        self.log.compact(snapshot)

    # ------------------------------------------------------------------------------------------ roles
    def _reset_timer(self) -> None:
        self.elapsed = 0
        e = self.cfg.election_ticks
        self.timeout = self.rng.randrange(e, e + (self.cfg.election_spread or e))

    def _become_follower(self, term: int, leader: str | None) -> None:
        if term > self.term:
            self.term, self.vote = term, None
        self.role, self.leader, self.votes = FOLLOWER, leader, {}
        self._reset_timer()

    def _campaign(self, pre: bool) -> None:
        if pre:
            self.role = PRE_CANDIDATE
        else:
            self.role, self.term, self.vote = CANDIDATE, self.term + 1, self.id
        self.leader, self.votes = None, {self.id: True}
        self._reset_timer()
        if not self._tally(pre):
            term = self.term + 1 if pre else self.term
            for p in self.peers:
                self._send(VoteRequest(term, self.id, p, pre, self.log.last_index(), self.log.last_term(),
                                       self.log.committed))

    def _tally(self, pre: bool) -> bool:
        granted = sum(1 for g in self.votes.values() if g)
        if granted >= self.majority:
            if pre:
                self._campaign(pre=False)
            else:
                self._become_leader()
            return True
        if len(self.votes) - granted > len(self.team) - self.majority:
            self._become_follower(self.term, None)
            return True
        return False

    def _become_leader(self) -> None:
        self.role, self.leader, self.votes = LEADER, self.id, {}
        self.next = {p: self.log.last_index() + 1 for p in self.peers}
        self.match = {p: 0 for p in self.peers}
        self.active, self.hb_elapsed, self.elapsed = set(), 0, 0
        self.log.append([Entry(self.log.last_index() + 1, self.term, Noop())])
        self.fresh = False
        self._broadcast()
        self._maybe_commit()

    # ------------------------------------------------------------------------------------------ handlers
    def _on_vote(self, m: VoteRequest) -> None:
        can = (self.vote == m.src or (self.vote is None and self.leader is None) or (m.pre and m.term > self.term))
        if self.voter and can and self.log.up_to_date(m.last_index, m.last_term):
            if not m.pre:
                self.vote = m.src
                self._reset_timer()
            self._send(VoteResponse(m.term, self.id, m.src, m.pre, True))
        else:
            self._send(VoteResponse(self.term, self.id, m.src, m.pre, False))

    def _on_vote_response(self, m: VoteResponse) -> None:
        if m.pre and self.role == PRE_CANDIDATE and (m.term == self.term + 1 if m.granted else m.term == self.term):
            self.votes[m.src] = m.granted
            self._tally(pre=True)
        elif not m.pre and self.role == CANDIDATE and m.term == self.term:
            self.votes[m.src] = m.granted
            self._tally(pre=False)

    def _follow(self, leader: str) -> bool:
        if self.role == LEADER:
            return False  # two leaders in one term: impossible among honest robots; ignore
        if self.role != FOLLOWER:
            self._become_follower(self.term, leader)
        self.leader, self.elapsed = leader, 0
        return True

    def _send(self, m: Message) -> None:
        self.msgs.append(m)
