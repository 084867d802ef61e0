"""The values of the Raft node's interface: its configuration, a proposal's answer and a Ready."""

from __future__ import annotations

from dataclasses import dataclass, replace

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
    election_ticks: int = 10  # an election timeout is drawn from [election_ticks, election_ticks + spread)
    election_spread: int | None = None  # the width of that range in ticks (None: election_ticks).  With n voters
    # the first timeout comes about spread / n ticks before the second: a large team needs a wider range, or
    # several candidates split the votes whenever a message takes longer than that (team_spread below)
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


def team_spread(cfg: RaftConfig, voters: int, ticks_per_voter: int = 3) -> RaftConfig:
    """``cfg`` with an election range wide enough for ``voters``: ``max(election_ticks, ticks_per_voter x
    voters)`` ticks.  The earliest of n timeouts drawn uniformly from a range of width S comes S / (n + 1) after
    its start, the next one about S / n later; so the time to the first candidate stays about
    ``ticks_per_voter`` ticks past ``election_ticks`` whatever n (2 x that with only a majority alive), and the
    gap to the second candidate stays ``ticks_per_voter`` ticks instead of shrinking as 1 / n (at n = 100 and a
    range of 10 ticks: 0.1 tick, so every election of a loaded team split its votes; issue 23).  Timeouts decide
    liveness only, never safety."""
    spread = max(cfg.election_ticks, ticks_per_voter * voters)
    return cfg if spread == (cfg.election_spread or cfg.election_ticks) else replace(cfg, election_spread=spread)
