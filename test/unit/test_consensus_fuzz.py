"""Hostile but well-formed raft messages (from any member's id, with terms, indices, entries and commit
indices near what the replica holds, so that they are taken, and far from it) into a replica: it never
raises, its log stays bounded, and it never applies an index twice or differently."""

from __future__ import annotations

import json
import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskupdate_ros.consensus import AdmitTask, Entry, MemoryStorage, Noop, RaftConfig, Replica, TeamLedger
from taskupdate_ros.consensus.messages import Append, AppendResponse, InstallSnapshot, VoteRequest, VoteResponse

TEAM = ("r1", "r2", "r3")
CFG = RaftConfig(election_ticks=4, max_uncommitted=32)
KINDS = ("vote", "vote_resp", "vote_resp", "append", "append_resp", "snapshot", "tick", "tick", "tick", "propose")

# one event: (kind, term offset, src, a, b, c, flag, far): the message is built from it against the replica
event = st.tuples(st.integers(0, len(KINDS) - 1), st.integers(-1, 2), st.integers(0, 1), st.integers(-3, 3),
                  st.integers(0, 5), st.integers(-2, 6), st.booleans(), st.integers(0, 9))


def build(rep: Replica, ev: tuple[int, int, int, int, int, int, bool, int]):
    kind, dterm, s, a, b, c, flag, far = ev
    n, log = rep.node, rep.node.log
    term = max(0, n.term + dterm + (1 if KINDS[kind] == "vote_resp" and flag else 0)) + (1000 if far == 9 else 0)
    src = ("r2", "r3")[s]
    k = KINDS[kind]
    if k == "vote":
        return VoteRequest(term, src, "r1", flag, max(0, log.last_index() + a), max(0, log.last_term() + c // 3))
    if k == "vote_resp":
        return VoteResponse(term, src, "r1", flag, far < 7)
    if k == "append":
        prev = max(0, log.last_index() + a)
        prev_term = log.term(prev) if far < 8 and log.term(prev) is not None else b
        prev_term = min(prev_term or 0, term)
        entries = tuple(Entry(prev + 1 + i, max(1, min(term, prev_term + (i if flag else 0))),
                              AdmitTask.of(f"t{(prev + i + c) % 7}", "op", ("F(a)",)) if i % 2 else Noop())
                        for i in range(b))
        return Append(max(term, prev_term), src, "r1", prev, prev_term, entries, max(0, log.committed + c))
    if k == "append_resp":
        return AppendResponse(term, src, "r1", flag, max(0, log.last_index() + a) * (10**6 if far == 8 else 1),
                              far != 0)
    if k == "snapshot":
        index = max(1, log.committed + b)
        led = TeamLedger(TEAM)
        text = json.dumps(led.snapshot() if flag else {"version": 1, "applied": index, "fingerprint": "f" * 64,
                                                       "tasks": [], "lost": []})
        if far == 7:
            text = text[:-1]  # not JSON once whole
        cut = (len(text) * max(0, c)) // 6 if a > 0 else 0  # the whole text, or its tail from a cut
        return InstallSnapshot(max(term, 1), src, "r1", index, max(1, min(max(term, 1), n.term + a)), cut, len(text),
                               text[cut:] or "x")
    return k


def elect(rep: Replica) -> None:
    while rep.node.role != "pre-candidate":
        rep.tick()
        rep.process()
    rep.step(VoteResponse(rep.node.term + 1, "r2", "r1", True, True))
    rep.step(VoteResponse(rep.node.term, "r2", "r1", False, True))
    rep.process()
    assert rep.node.role == "leader"


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(event, max_size=80), st.integers(0, 3))
def test_hostile_well_formed_messages_never_break_a_replica(events, seed):
    rep = Replica("r1", TEAM, MemoryStorage(), random.Random(seed), CFG, compact_after=4)
    if seed % 2:  # start as the leader: the hostile input then meets the leader's side too
        elect(rep)
    applied: dict[int, Entry] = {}
    for ev in events:
        m = build(rep, ev)
        if m == "tick":
            rep.tick()
        elif m == "propose":
            rep.propose(AdmitTask.of("mine", "op", ("F(b)",)))
        else:
            rep.step(m)
        msgs, outcomes = rep.process()
        for e in rep.last_applied:
            assert e.index not in applied, f"index {e.index} applied twice"
            applied[e.index] = e
        assert len(rep.node.log.entries) <= CFG.max_uncommitted + 64 + 4 + 1
        assert len(msgs) <= 2 * len(TEAM)
        assert rep.ledger.applied == rep.node.log.applied >= max(applied, default=0)
