"""The values of the Raft node's interface: its configuration, a proposal's answer and a Ready."""

from __future__ import annotations

from dataclasses import dataclass

from taskupdate_ros.consensus.messages import (
    MAX_CHUNK_CHARS,
    MAX_ENTRIES_PER_MESSAGE,
    Entry,
    HardState,
    Message,
    Snapshot,
)


@dataclass(frozen=True)
class RaftConfig:
    election_ticks: int = 10  # an election timeout is drawn from [election_ticks, 2 election_ticks)
    heartbeat_ticks: int = 1
    max_entries_per_message: int = MAX_ENTRIES_PER_MESSAGE
    max_append_chars: int = 200_000  # an append carries entries up to about this much text (one at least), so
    # that its wire form stays under the transport's 1 MB (an entry is at most 64 x 2,000 characters)
    snapshot_chunk: int = MAX_CHUNK_CHARS  # characters of snapshot text per message
    max_uncommitted: int = 1024  # a leader refuses proposals beyond this many entries not yet committed
    max_apply: int = 256  # committed entries per Ready
    pre_vote: bool = True
    check_quorum: bool = True


@dataclass(frozen=True)
class Proposal:
    accepted: bool
    index: int = 0
    term: int = 0
    reason: str = ""


@dataclass(frozen=True)
class Ready:
    hard_state: HardState | None  # to persist (None: unchanged)
    entries: tuple[Entry, ...]  # to persist: replace the stored log from entries[0].index on
    snapshot: Snapshot | None  # received from the leader: persist it and restore the state machine from it
    committed: tuple[Entry, ...]  # to apply, in order, once the above is on disk
    messages: tuple[Message, ...]  # to send, once the above is on disk

    def empty(self) -> bool:
        return not (self.hard_state or self.entries or self.snapshot or self.committed or self.messages)
