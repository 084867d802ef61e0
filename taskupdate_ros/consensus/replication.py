"""The leader's side of log replication: what each follower holds (``next``, ``match``), sending it what it
lacks (entries, or the snapshot once they are compacted away), and the commit rule."""

from __future__ import annotations

from taskupdate_ros.consensus.commands import size_hint
from taskupdate_ros.consensus.config import RaftConfig
from taskupdate_ros.consensus.log import RaftLog
from taskupdate_ros.consensus.messages import Append, AppendResponse, Entry, InstallSnapshot, Message, SnapshotResponse
from taskupdate_ros.consensus.snapshots import Outgoing

LEADER = "leader"


class Replication:
    """Mixed into :class:`~taskupdate_ros.consensus.raft.RaftNode` (which sets these attributes)."""

    id: str
    peers: tuple[str, ...]
    majority: int
    term: int
    role: str
    cfg: RaftConfig
    log: RaftLog
    next: dict[str, int]
    match: dict[str, int]
    peer_voter: dict[str, bool]
    peer_boot: dict[str, int]
    active: set[str]
    outgoing: Outgoing
    snap_sent: dict[str, tuple[int, int]]

    def _send(self, m: Message) -> None:
        raise NotImplementedError

    def _on_append_response(self, m: AppendResponse) -> None:
        if self.role != LEADER:
            return
        p = m.src
        boot = self.peer_boot.get(p, 0)
        if m.boot < boot:
            return  # an answer of an earlier boot of p, delayed: what that process held says nothing now
        if m.boot > boot:  # p started again (maybe without its disk): forget what its earlier boot held
            self.peer_boot[p] = m.boot
            self.match[p] = 0
            self.snap_sent.pop(p, None)
        self.peer_voter[p] = m.voter
        if m.voter:
            self.active.add(p)
        match = min(m.match, self.log.last_index())
        if m.success:
            self.match[p] = max(self.match[p], match)
            self.next[p] = max(self.next[p], match + 1)
            self._maybe_commit()
            if self.next[p] <= self.log.last_index():
                self._send_append(p)
        else:
            if not m.voter:  # a learner may have lost its disk since it last matched: believe its hint
                self.match[p] = min(self.match[p], match)
            self.next[p] = max(self.match[p] + 1, min(self.next[p] - 1, match + 1))
            self._send_append(p)

    def _maybe_commit(self) -> None:
        acks = sorted([self.log.last_index()] + [self.match[p] for p in self.peers if self.peer_voter[p]],
                      reverse=True)
        if len(acks) < self.majority:
            return
        n = acks[self.majority - 1]
        if n > self.log.committed and self.log.term(n) == self.term:  # only entries of the current term count
            self.log.commit_to(n)
            self._broadcast()

    def _broadcast(self) -> None:
        for p in self.peers:
            self._send_append(p)

    def _send_append(self, p: str) -> None:
        prev = self.next[p] - 1
        prev_term = self.log.term(prev)
        if prev_term is None:  # compacted away: catch the follower up from the snapshot
            self._send_snapshot(p)
            return
        entries: list[Entry] = []
        size = 0
        for e in self.log.slice(prev + 1, prev + self.cfg.max_entries_per_message):
            size += size_hint(e.command)
            if entries and size > self.cfg.max_append_chars:
                break
            entries.append(e)
        self._send(Append(self.term, self.id, p, prev, prev_term, tuple(entries), self.log.committed))

    def _send_snapshot(self, p: str) -> None:
        s = self.log.snapshot
        text = self.outgoing.text(s)
        index, held = self.snap_sent.get(p, (0, 0))
        off = held if index == s.index and held < len(text) else 0
        chunk = text[off:off + self.cfg.snapshot_chunk]
        self._send(InstallSnapshot(self.term, self.id, p, s.index, s.term, off, len(text), chunk))

    def _on_snapshot_response(self, m: SnapshotResponse) -> None:
        if self.role != LEADER or m.index != self.log.snapshot.index:
            return
        if self.peer_voter[m.src]:
            self.active.add(m.src)
        self.snap_sent[m.src] = (m.index, m.offset)
        self._send_snapshot(m.src)
