"""One robot's copy of the replicated log: the snapshot, the entries after it, the commit and applied indices
and the unstable tail (entries not yet on disk)."""

from __future__ import annotations

from collections.abc import Sequence

from taskupdate_ros.consensus.messages import Entry, Snapshot

EMPTY = Snapshot(0, 0, {})


class CommittedConflict(Exception):
    """An append would replace an entry at or below the commit index (a broken or hostile leader)."""


class RaftLog:
    def __init__(self, snapshot: Snapshot | None = None, entries: Sequence[Entry] = (), commit: int = 0,
                 applied: int = 0) -> None:
        self.snapshot = snapshot or EMPTY
        self.entries: list[Entry] = [e for e in entries if e.index > self.snapshot.index]
        for k, e in enumerate(self.entries):
            if e.index != self.offset + 1 + k:
                raise ValueError(f"log entries are not contiguous at index {e.index}")
        self.committed = min(max(commit, self.snapshot.index), self.last_index())
        self.applied = min(max(applied, self.snapshot.index), self.committed)
        self.unstable = self.last_index() + 1  # entries from here on are not on disk yet
        self.pending_snapshot: Snapshot | None = None  # received, not yet on disk nor in the ledger

    @property
    def offset(self) -> int:
        return self.snapshot.index

    def last_index(self) -> int:
        return self.offset + len(self.entries)

    def last_term(self) -> int:
        return self.entries[-1].term if self.entries else self.snapshot.term

    def term(self, i: int) -> int | None:
        """The term of entry ``i``; None: compacted away (below the snapshot) or beyond the log."""
        if i == self.offset:
            return self.snapshot.term
        if self.offset < i <= self.last_index():
            return self.entries[i - self.offset - 1].term
        return None

    def entry(self, i: int) -> Entry | None:
        return self.entries[i - self.offset - 1] if self.offset < i <= self.last_index() else None

    def slice(self, lo: int, hi: int) -> list[Entry]:
        """Entries ``lo..hi`` (inclusive) that the log holds (``lo`` above the snapshot)."""
        lo = max(lo, self.offset + 1)
        return self.entries[lo - self.offset - 1:max(0, hi - self.offset)]

    def up_to_date(self, last_index: int, last_term: int) -> bool:
        """A log ending at (last_index, last_term) is at least as up to date as this one (Raft section 5.4.1)."""
        return last_term > self.last_term() or (last_term == self.last_term() and last_index >= self.last_index())

    def append(self, entries: Sequence[Entry]) -> None:
        if not entries:
            return
        start = entries[0].index
        if not self.offset < start <= self.last_index() + 1:
            raise ValueError(f"append at index {start} outside ({self.offset}, {self.last_index() + 1}]")
        if start <= self.committed:
            raise CommittedConflict(f"entry {start} is committed")
        del self.entries[start - self.offset - 1:]
        self.entries.extend(entries)
        self.unstable = min(self.unstable, start)

    def maybe_append(self, prev_index: int, prev_term: int, entries: Sequence[Entry], commit: int) -> int | None:
        """A follower's append: the index up to which the log now matches the leader's, or None if it lacks
        (prev_index, prev_term).  Raises CommittedConflict rather than change a committed entry."""
        if self.term(prev_index) != prev_term:
            return None
        new = [e for e in entries if self.term(e.index) != e.term]
        if new:
            self.append(entries[entries.index(new[0]):])
        last_new = prev_index + len(entries)
        self.commit_to(min(commit, last_new))
        return last_new

    def commit_to(self, i: int) -> None:
        if i > self.committed:
            self.committed = min(i, self.last_index())

    def to_apply(self, max_entries: int) -> list[Entry]:
        return self.slice(self.applied + 1, min(self.committed, self.applied + max_entries))

    def unstable_entries(self) -> list[Entry]:
        return self.slice(self.unstable, self.last_index())

    def restore(self, snapshot: Snapshot) -> None:
        """Replace the log by a snapshot received from the leader (everything up to it is committed)."""
        self.snapshot, self.entries = snapshot, []
        self.committed = self.applied = snapshot.index
        self.unstable = snapshot.index + 1
        self.pending_snapshot = snapshot

    def compact(self, snapshot: Snapshot) -> None:
        """Drop the entries up to ``snapshot.index`` (applied), which ``snapshot`` now stands for."""
        if not self.offset < snapshot.index <= self.applied:
            raise ValueError(f"compaction at {snapshot.index} outside ({self.offset}, applied {self.applied}]")
        if self.term(snapshot.index) != snapshot.term:
            raise ValueError(f"snapshot term {snapshot.term} is not the term of entry {snapshot.index}")
        del self.entries[:snapshot.index - self.offset]
        self.snapshot = snapshot
