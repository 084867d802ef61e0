"""One robot's replica: its RaftNode, its storage and its ledger, and the one place of the Ready loop
(persist, then hand out the messages to send, apply the committed entries, compact)."""

from __future__ import annotations

import random
from collections.abc import Sequence

from taskupdate_ros.consensus.commands import Command
from taskupdate_ros.consensus.ledger import LedgerLimits, Outcome, TeamLedger
from taskupdate_ros.consensus.messages import Entry, Message, Snapshot
from taskupdate_ros.consensus.raft import Proposal, RaftConfig, RaftNode
from taskupdate_ros.consensus.storage import Storage
from taskupdate_ros.consensus.validate import ConsensusError

DEFAULT_COMPACT_AFTER = 256  # K: applied entries kept in the log before they are folded into a snapshot


class Replica:
    def __init__(self, node_id: str, team: Sequence[str], storage: Storage, rng: random.Random,
                 config: RaftConfig | None = None, limits: LedgerLimits | None = None,
                 compact_after: int = DEFAULT_COMPACT_AFTER, boot: int = 0) -> None:
        if compact_after < 1:
            raise ValueError("compact_after must be at least 1")
        self.team, self.storage, self.limits, self.compact_after = tuple(team), storage, limits, compact_after
        p = storage.load()
        self.ledger = (TeamLedger.from_snapshot(p.snapshot.data, team, limits) if p.snapshot is not None
                       else TeamLedger(team, limits))
        for e in p.entries:  # what this robot applied before it stopped: replayed without effects
            if self.ledger.applied < e.index <= min(p.applied, p.hard_state.commit):
                self.ledger.apply(e)
        self.node = RaftNode(node_id, team, rng, config, hard_state=p.hard_state, snapshot=p.snapshot,
                             entries=p.entries, applied=self.ledger.applied, voter=p.voter,
                             accept_snapshot=self._accept, boot=boot)
        self._voter_saved = p.voter
        self._restored: tuple[Snapshot, TeamLedger] | None = None
        self.bad_snapshots = 0
        self.last_applied: tuple[Entry, ...] = ()  # the entries the last process() applied

    @property
    def id(self) -> str:
        return self.node.id

    def tick(self) -> None:
        self.node.tick()

    def propose(self, command: Command) -> Proposal:
        return self.node.propose(command)

    def step(self, m: Message) -> None:
        self.node.step(m)

    def _accept(self, snap: Snapshot) -> bool:
        """A snapshot received whole is a ledger at its index (kept for process(), which restores it)."""
        try:
            led = TeamLedger.from_snapshot(snap.data, self.team, self.limits)
            if led.applied != snap.index:
                raise ConsensusError(f"snapshot at {snap.index} holds a ledger at {led.applied}")
        except ConsensusError:
            self.bad_snapshots += 1
            return False
        self._restored = (snap, led)
        return True

    def process(self) -> tuple[list[Message], list[Outcome]]:
        """Persist what the node decided, apply what is committed; the messages to send now (after the save)."""
        self.last_applied = ()
        if not self.node.has_ready():
            return [], []
        rd = self.node.ready()
        voter = self.node.voter
        if not voter and self._voter_saved:  # a learner: on disk before anything it stores or sends as one
            self.storage.set_voter(False)
            self._voter_saved = False
        self.storage.save(rd.hard_state, rd.entries, rd.snapshot)
        if voter and not self._voter_saved:  # promoted: after its abstention (its vote in this term) is saved
            self.storage.set_voter(True)
            self._voter_saved = True
        if rd.snapshot is not None:
            if self._restored is not None and self._restored[0] is rd.snapshot:
                self.ledger = self._restored[1]
            else:
                self.ledger = TeamLedger.from_snapshot(rd.snapshot.data, self.team, self.limits)
            self._restored = None
        outcomes = [self.ledger.apply(e) for e in rd.committed]
        self.last_applied = rd.committed
        if rd.committed or rd.snapshot is not None:
            self.storage.set_applied(self.ledger.applied)
        self.node.advance(rd)
        applied = self.ledger.applied
        if applied - self.node.log.offset > self.compact_after:
            term = self.node.log.term(applied)
            assert term is not None
            snap = Snapshot(applied, term, self.ledger.snapshot())
            self.storage.compact(snap)
            self.node.compact(snap)
        return list(rd.messages), outcomes
