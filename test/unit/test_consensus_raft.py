"""RaftNode and Replica on a small perfect network the test controls: elections, commits, the minority side,
pre-vote, fencing, learners, hostile appends, compaction and snapshot catch-up."""

from __future__ import annotations

import random

import pytest

from taskupdate_ros.consensus import AdmitTask, DeclareLost, Entry, MemoryStorage, RaftConfig, Replica
from taskupdate_ros.consensus.config import team_spread
from taskupdate_ros.consensus.messages import Append, AppendResponse, InstallSnapshot, VoteRequest, VoteResponse
from taskupdate_ros.consensus.raft import LEADER

TEAM = ("r1", "r2", "r3")
CFG = RaftConfig(election_ticks=10)


class Cluster:
    def __init__(self, team=TEAM, learners=(), compact_after=256, seed=0, cfg=CFG):
        self.team, self.compact_after, self.seed, self.cfg = team, compact_after, seed, cfg
        self.disk = {r: MemoryStorage() for r in team}
        for r in learners:
            self.disk[r].set_voter(False)
        self.reps = {r: self._start(r) for r in team}
        self.net = []
        self.cut = set()  # robots cut off from everyone
        self.down = set()
        self.outcomes = {r: [] for r in team}

    def _start(self, r):
        self.lives = getattr(self, "lives", {})
        self.lives[r] = self.lives.get(r, 0) + 1
        return Replica(r, self.team, self.disk[r], random.Random(f"{self.seed}{r}{self.lives[r]}"), self.cfg,
                       compact_after=self.compact_after, boot=self.lives[r])

    def restart(self, r, disk=True):
        """``r`` killed and started again as a new process (a greater boot), with its disk or an empty one."""
        if not disk:
            self.disk[r] = MemoryStorage()
        self.net = [m for m in self.net if m.dst != r]
        self.outcomes[r] = []
        self.reps[r] = self._start(r)

    def process(self, r):
        msgs, outs = self.reps[r].process()
        self.outcomes[r] += outs
        self.net += msgs

    def step(self, ticks=1):
        for _ in range(ticks):
            for r in self.team:
                if r not in self.down:
                    self.reps[r].tick()
                    self.process(r)
            for _ in range(20):
                batch, self.net = self.net, []
                for m in batch:
                    if m.dst in self.down or ({m.src, m.dst} & self.cut):
                        continue
                    self.reps[m.dst].step(m)
                    self.process(m.dst)
                if not self.net:
                    break

    def leaders(self):
        return [r for r, rep in self.reps.items() if r not in self.down and rep.node.role == LEADER]

    def leader(self):
        for _ in range(100):
            ls = self.leaders()
            if len(ls) == 1:
                return ls[0]
            self.step()
        raise AssertionError(f"no single leader: {self.leaders()}")

    def propose(self, r, cmd):
        res = self.reps[r].propose(cmd)
        self.process(r)
        return res

    def applied(self, r):
        return [o.task_id for o in self.outcomes[r] if o.status == "admitted"]


def task(i):
    return AdmitTask.of(f"t{i}", "op", (f"F(a{i})",))


def committed(*ids):
    """A team whose leader proposed tasks ``ids`` (each accepted) and committed them: (cluster, leader, a
    follower)."""
    c = Cluster()
    lead = c.leader()
    for i in ids:
        assert c.propose(lead, task(i)).accepted
    c.step(3)
    return c, lead, next(x for x in TEAM if x != lead)


def test_one_leader_commits_on_every_robot():
    c, lead, follower = committed(1)
    assert all(c.applied(r) == ["t1"] for r in TEAM)
    res = c.propose(follower, task(2))
    assert not res.accepted and res.reason == f"not leader, leader is {lead}"


def test_minority_side_decides_nothing_and_says_so_then_catches_up():
    c = Cluster()
    old = c.leader()
    c.cut = {old}
    lost = c.propose(old, task(1))  # accepted by the cut-off leader before it knows: never committed
    assert lost.accepted
    c.step(2 * CFG.election_ticks)
    assert c.reps[old].node.role != LEADER  # check-quorum: it stepped down
    res = c.propose(old, task(2))
    assert not res.accepted and res.reason == "no quorum: 1 of 3 robots reachable"
    new = c.leader()
    assert new != old
    assert c.propose(new, task(3)).accepted
    c.step(3)
    c.cut = set()
    c.step(3 * CFG.election_ticks)
    assert c.leader() == new  # the one that rejoined did not take over
    for r in TEAM:
        assert c.applied(r) == ["t3"], r  # t1 (proposed in the minority) was replaced, never applied
    assert len({rep.ledger.fingerprint() for rep in c.reps.values()}) == 1


def test_pre_vote_a_rejoining_robot_does_not_disrupt_the_leader():
    c = Cluster()
    lead = c.leader()
    term = c.reps[lead].node.term
    other = next(r for r in TEAM if r != lead)
    c.cut = {other}
    c.step(10 * CFG.election_ticks)  # many election timeouts alone
    assert c.reps[other].node.term == term  # pre-votes failed: its term did not move
    c.cut = set()
    c.step(3 * CFG.election_ticks)
    assert c.leaders() == [lead] and c.reps[lead].node.term == term


def test_fencing_an_older_terms_leader_steps_down_and_commits_nothing():
    c = Cluster()
    old = c.leader()
    old_term = c.reps[old].node.term
    c.cut = {old}
    c.step(2 * CFG.election_ticks)
    new = c.leader()
    assert c.reps[new].node.term > old_term
    # the old leader's append (its term) reaches the new majority: refused and answered with the newer term
    stale = Append(old_term, old, new, 0, 0, (Entry(1, old_term, task(9)),), 1)
    c.reps[new].step(stale)
    c.process(new)
    assert c.reps[new].node.role == LEADER and c.reps[new].ledger.task("t9") is None
    c.cut = set()
    c.step(2)
    assert c.reps[old].node.role != LEADER and c.reps[old].node.term == c.reps[new].node.term


def test_a_learner_neither_votes_nor_campaigns_and_its_acks_do_not_count():
    c = Cluster(learners=("r3",))
    c.down = {"r2"}
    c.step(60)
    assert c.leaders() == [] and c.reps["r3"].node.term == 0  # r1 and a learner are not a majority
    n = c.reps["r1"].node  # r1 made leader by r2's vote (by hand): r3's acks alone do not commit
    n._campaign(pre=False)
    n.step(VoteResponse(n.term, "r2", "r1", False, True))
    assert n.role == LEADER and n.log.committed == 0
    n.step(AppendResponse(n.term, "r3", "r1", True, n.log.last_index(), voter=False))
    assert n.log.committed == 0
    n.step(AppendResponse(n.term, "r3", "r1", True, n.log.last_index(), voter=True))
    assert n.log.committed == n.log.last_index() == 1


def test_a_learner_becomes_a_voter_once_it_holds_an_entry_of_the_leaders_term_committed():
    c = Cluster(learners=("r3",))
    lead = c.leader()
    assert lead != "r3"
    assert c.propose(lead, task(1)).accepted
    c.step(3)
    r3 = c.reps["r3"]
    assert c.applied("r3") == ["t1"] and r3.node.voter and c.disk["r3"].load().voter
    assert r3.node.vote == "r3"  # it abstains in the term it was promoted in (its earlier life may have voted)
    voter = next(r for r in ("r1", "r2") if r != lead)
    c.down = {voter}
    assert c.propose(lead, task(2)).accepted
    c.step(3)
    assert r3.ledger.task("t2") is not None  # now the leader and r3 are a majority


def test_a_robot_restarted_without_its_disk_is_a_learner_then_catches_up():
    c, lead, r = committed(*range(1, 6))
    c.down = {r}
    for i in range(6, 9):
        assert c.propose(lead, task(i)).accepted
    c.step(2)
    c.restart(r, disk=False)  # an empty store: it cannot tell a new team from a lost disk
    assert c.reps[r].node.fresh and c.reps[r].node.voter
    c.down = set()
    c.reps[r].step(Append(c.reps[lead].node.term, lead, r, 8, c.reps[lead].node.log.term(8), (), 8))
    assert not c.reps[r].node.voter  # a committed history it does not hold: a learner
    c.process(r)
    assert c.disk[r].load().voter is False  # on its disk before its first answer
    c.step(5)
    assert c.applied(r) == [f"t{i}" for i in range(1, 9)]  # caught up: the leader resent all
    assert c.reps[r].node.voter and c.reps[r].ledger.fingerprint() == c.reps[lead].ledger.fingerprint()
    other = next(x for x in TEAM if x not in (lead, r))
    c.down = {other}
    assert c.propose(lead, task(9)).accepted
    c.step(3)
    assert c.reps[r].ledger.task("t9") is not None  # a voter again: the leader and it commit


def test_a_robot_back_without_its_disk_does_not_vote_twice_in_a_term():
    c, lead, _ = committed(1)
    term = c.reps[lead].node.term
    voter = next(x for x in TEAM if c.reps[x].node.vote == lead and x != lead)
    c.restart(voter, disk=False)
    cand = next(x for x in TEAM if x not in (lead, voter))
    n = c.reps[voter].node
    n.step(VoteRequest(term, cand, voter, False, 2, term))  # a second candidate of the term it voted in
    assert not n.voter and all(isinstance(m, VoteResponse) and not m.granted for m in n.msgs)
    n.step(VoteRequest(term + 1, cand, voter, True, 2, term))  # and no pre-vote either
    assert all(not m.granted for m in n.msgs if isinstance(m, VoteResponse))


def test_the_leader_forgets_what_a_follower_held_when_its_boot_grows_and_ignores_its_earlier_boot():
    c, lead, f = committed(1, 2, 3)
    n = c.reps[lead].node
    assert n.match[f] == 4 and n.peer_boot[f] == 1
    n.step(AppendResponse(n.term, f, lead, False, 0, True, boot=2))  # its new boot holds nothing
    assert n.match[f] == 0 and n.next[f] == 1
    n.step(AppendResponse(n.term, f, lead, True, 4, True, boot=1))  # a delayed answer of its earlier boot
    assert n.match[f] == 0 and n.peer_boot[f] == 2


def test_a_new_team_of_empty_stores_elects_and_a_late_robot_joins_as_a_learner():
    c = Cluster()
    c.down = {"r3"}
    lead = c.leader()
    assert c.propose(lead, task(1)).accepted
    c.step(3)
    assert all(c.reps[r].node.voter and not c.reps[r].node.fresh for r in ("r1", "r2"))
    c.down = set()
    c.step(1)
    c.step(3)
    assert c.applied("r3") == ["t1"] and c.reps["r3"].node.voter  # a learner while it caught up, then a voter


def test_a_hostile_append_cannot_rewrite_committed_entries():
    c = Cluster()
    lead = c.leader()
    c.propose(lead, task(1))
    c.step(3)
    victim = next(r for r in TEAM if r != lead)
    rep = c.reps[victim]
    committed = rep.node.log.committed
    before = (committed, rep.ledger.fingerprint(), rep.node.log.slice(1, committed))
    term = rep.node.term + 5
    for prev, prev_term in ((0, 0), (committed, 99)):  # below the commit index; a prev it does not hold
        forged = Append(term, lead, victim, prev, prev_term, (Entry(prev + 1, term, DeclareLost("r1", "b")),
                                                              Entry(prev + 2, term, task(66))), prev + 2)
        rep.step(forged)
        c.process(victim)
        assert (rep.node.log.committed, rep.ledger.fingerprint(), rep.node.log.slice(1, committed)) == before


@pytest.mark.parametrize("chunk", [200_000, 97])
def test_compaction_bounds_the_log_and_a_late_follower_gets_the_snapshot(chunk):
    c = Cluster(compact_after=5, cfg=RaftConfig(election_ticks=10, snapshot_chunk=chunk))
    lead = c.leader()
    late = next(r for r in TEAM if r != lead)
    c.down = {late}
    for i in range(30):
        assert c.propose(lead, task(i)).accepted
        c.step()
    c.step(3)
    assert len(c.reps[lead].node.log.entries) <= 6 and c.disk[lead].state.snapshot is not None
    assert len(c.disk[lead].state.entries) <= 6
    sent = []
    c.down = set()
    real = c.reps[late].step

    def spy(m):
        sent.append(m)
        real(m)

    c.reps[late].step = spy
    c.step(40)
    chunks = [m for m in sent if isinstance(m, InstallSnapshot)]
    assert chunks and max(len(m.chunk) for m in chunks) <= chunk
    assert (len({m.offset for m in chunks}) > 10) == (chunk < 1000)  # the small chunks: many pieces
    assert len({rep.ledger.fingerprint() for rep in c.reps.values()}) == 1
    assert c.reps[late].ledger.task("t29") is not None


def test_restart_with_disk_reloads_term_vote_log_and_applied():
    c = Cluster()
    lead = c.leader()
    for i in range(3):
        c.propose(lead, task(i))
    c.step(3)
    r = next(x for x in TEAM if x != lead)
    before = c.reps[r]
    c.reps[r] = c._start(r)
    after = c.reps[r]
    assert (after.node.term, after.node.vote, after.node.log.last_index(), after.ledger.applied,
            after.ledger.fingerprint()) == (before.node.term, before.node.vote, before.node.log.last_index(),
                                            before.ledger.applied, before.ledger.fingerprint())
    msgs, outs = after.process()
    assert outs == []  # what it applied before is not applied (acted on) again


def test_a_team_of_one():
    c = Cluster(team=("solo",))
    assert c.leader() == "solo"
    assert c.propose("solo", task(1)).accepted
    c.step()
    assert c.applied("solo") == ["t1"]


def test_appends_are_bounded_by_their_text():
    c = Cluster()
    lead = c.leader()
    late = next(r for r in TEAM if r != lead)
    c.down = {late}
    big = [AdmitTask.of(f"big{i}", "op", tuple(f"F(a{i}_{k}{'x' * 1900})" for k in range(60))) for i in range(6)]
    for t in big:
        assert c.propose(lead, t).accepted
    c.step()
    c.down = set()
    seen = []
    real = c.reps[late].step

    def spy(m):
        if isinstance(m, Append):
            seen.append(len(m.entries))
        real(m)

    c.reps[late].step = spy
    c.step(8)
    assert c.reps[late].ledger.task("big5") is not None
    assert max(seen) == 1  # ~115,000 characters each: one entry per append (limit 200,000)


def test_a_flood_of_proposals_is_bounded():
    c = Cluster()
    lead = c.leader()
    c.reps[lead].node.cfg = RaftConfig(election_ticks=10, max_uncommitted=3)
    c.down = set(TEAM) - {lead}  # nothing commits now (the followers were heard from just now)
    results = [c.propose(lead, task(i)) for i in range(5)]
    assert [r.accepted for r in results] == [True, True, True, False, False]
    assert results[3].reason == "busy: 3 decisions not yet committed"
    assert c.reps[lead].node.log.last_index() - c.reps[lead].node.log.committed == 3


def _elect_with_jitter(n, cfg, seed, max_delay=3, ticks=400):
    """n replicas, every message delivered 1..max_delay ticks later (a loaded machine): (ticks to the first
    leader or None, candidacies before it)."""
    team = tuple(f"r{i}" for i in range(n))
    reps = {r: Replica(r, team, MemoryStorage(), random.Random(f"{seed}{r}"), cfg, boot=1) for r in team}
    jitter, queue, candidacies = random.Random(seed), {}, set()
    for tick in range(ticks):
        for m in queue.pop(tick, []):
            reps[m.dst].step(m)
        for rep in reps.values():
            rep.tick()
        for r, rep in reps.items():
            msgs, _ = rep.process()
            if rep.node.role == "candidate":
                candidacies.add((r, rep.node.term))
            for m in msgs:
                queue.setdefault(tick + jitter.randint(1, max_delay), []).append(m)
        if any(rep.node.role == LEADER for rep in reps.values()):
            return tick, len(candidacies)
    return None, len(candidacies)


def test_a_hundred_voters_elect_a_leader_with_the_team_wide_election_range():
    """Issue 23: with the election range of 10 ticks, 100 voters time out within a tenth of a tick of each other;
    with messages 1-3 ticks late, dozens campaign at once and split the votes round after round (here up to 1,600
    ticks and 1,800 candidacies).  team_spread widens the range to 3 ticks per voter: a leader within a few
    timeouts, from a handful of candidacies."""
    base = RaftConfig(election_ticks=10, heartbeat_ticks=3)
    cfg = team_spread(base, 100)
    assert cfg.election_spread == 300 and team_spread(base, 3) == base  # (small teams: as before)
    for seed in range(3):
        took, candidacies = _elect_with_jitter(100, cfg, seed)
        assert took is not None and took <= 60 and candidacies <= 6, (seed, took, candidacies)
