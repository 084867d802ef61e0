"""The follower's side of log replication: taking an append (or refusing it, with a hint), and a snapshot
chunk by chunk."""

from __future__ import annotations

from collections.abc import Callable

from taskupdate_ros.consensus.config import RaftConfig
from taskupdate_ros.consensus.log import CommittedConflict, RaftLog
from taskupdate_ros.consensus.messages import (
    Append,
    AppendResponse,
    InstallSnapshot,
    Message,
    Snapshot,
    SnapshotResponse,
)
from taskupdate_ros.consensus.snapshots import Assembly
from taskupdate_ros.consensus.validate import ConsensusError


class Following:
    """Mixed into :class:`~taskupdate_ros.consensus.raft.RaftNode` (which sets these attributes)."""

    id: str
    term: int
    vote: str | None
    voter: bool
    boot: int
    cfg: RaftConfig
    log: RaftLog
    refused: int
    assembly: Assembly
    accept_snapshot: Callable[[Snapshot], bool] | None

    def _send(self, m: Message) -> None:
        raise NotImplementedError

    def _follow(self, leader: str) -> bool:
        raise NotImplementedError

    def _ack(self, leader: str, success: bool, match: int, leader_commit: int | None = None) -> None:
        """Answer the leader; a learner that now holds the log up to the leader's commit index, an entry of the
        leader's own term, becomes a voter first (docs/PROTOCOL.md, "Learners")."""
        if success and not self.voter and leader_commit is not None and self.log.committed >= leader_commit > 0 \
                and self.log.term(self.log.committed) == self.term:
            self.voter = True
            if self.vote is None:
                self.vote = self.id  # abstain in this term: its earlier life may have voted in it
        self._send(AppendResponse(self.term, self.id, leader, success, match, self.voter, self.boot))

    def _on_append(self, m: Append) -> None:
        if not self._follow(m.src):
            return
        if m.prev_index < self.log.committed:
            self._ack(m.src, True, self.log.committed, m.commit)
            return
        end = m.prev_index + len(m.entries)
        if end - max(self.log.committed, min(m.commit, end)) > self.cfg.max_uncommitted + len(m.entries):
            self.refused += 1  # an honest leader never has this many entries uncommitted: bound the log
            return
        try:
            last = self.log.maybe_append(m.prev_index, m.prev_term, m.entries, m.commit)
        except CommittedConflict:
            self.refused += 1
            return
        if last is None:
            hint = max(self.log.committed, min(m.prev_index - 1, self.log.last_index()))
            t = self.log.term(hint)
            while hint > self.log.committed and self.log.term(hint) == t:
                hint -= 1  # the whole term may differ: resend from its first entry (Raft section 5.3)
            self._ack(m.src, False, hint)
        else:
            self._ack(m.src, True, last, m.commit)

    def _on_snapshot(self, m: InstallSnapshot) -> None:
        if not self._follow(m.src):
            return
        if m.index > self.log.committed and self.log.term(m.index) == m.snap_term:
            self.log.commit_to(m.index)  # it holds the entry the snapshot ends at: nothing to restore
        if m.index <= self.log.committed:
            self._ack(m.src, True, self.log.committed)
            return
        try:
            held, snap = self.assembly.add(m)
        except ConsensusError:
            snap, held = None, 0
            self.refused += 1
        if snap is not None and self.accept_snapshot is not None and not self.accept_snapshot(snap):
            snap, held = None, 0
            self.refused += 1
        if snap is None:
            self._send(SnapshotResponse(self.term, self.id, m.src, m.index, held))
            return
        self.log.restore(snap)
        self._ack(m.src, True, self.log.committed)
