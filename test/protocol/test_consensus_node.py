"""The consensus adapter on the local bus: three robots' replicas over the ``raft`` topic through the node's
codec elect a leader, commit on every robot, keep deciding with two, decide nothing alone (and say so), drop
raft messages whose src is not their sender, and restart from their SQLite store."""

from __future__ import annotations

import json

from taskupdate_ros.consensus import AdmitTask, MemoryStorage, RaftConfig, SQLiteStorage
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.consensus_node import ConsensusNode
from taskupdate_ros.transport.local import LocalBus, LocalTransport

TEAM = ("robot1", "robot2", "robot3")


class Team:
    def __init__(self, disks=None, compact_after=256, chunk=200_000):
        self.compact_after, self.chunk = compact_after, chunk
        self.bus = LocalBus()
        self.cut: set[str] = set()
        self.bus.fault = lambda topic, data, src, dst: [] if ({src, dst} & self.cut and src != dst) else None
        self.disks = disks or {r: MemoryStorage() for r in TEAM}
        self.committed: dict[str, list[str]] = {r: [] for r in TEAM}
        self.nodes = {r: self.start(r) for r in TEAM}

    def start(self, r):
        t = LocalTransport(r, self.bus)
        return ConsensusNode(t, messages.Codec(None, t.now), r, TEAM, self.disks[r], tick_period=0.1,
                             config=RaftConfig(election_ticks=10, snapshot_chunk=self.chunk),
                             compact_after=self.compact_after, seed=f"test/{r}",
                             on_commit=lambda o, e, r=r: self.committed[r].append(o.task_id or o.status))

    def leader(self, among=TEAM):
        found: list[str] = []

        def one():
            found[:] = [r for r in among if self.nodes[r].status()["role"] == "leader"]
            return len(found) == 1
        assert self.bus.run(until=one, duration=30.0), [self.nodes[r].status() for r in TEAM]
        return found[0]

    def admitted(self, r):
        return [x for x in self.committed[r] if x.startswith("t")]


def task(i):
    return AdmitTask.of(f"t{i}", "operator", (f"F(a{i})",))


def test_three_robots_commit_on_every_robot():
    team = Team()
    lead = team.leader()
    assert team.nodes[lead].propose(task(1)).accepted
    assert team.bus.run(until=lambda: all(team.admitted(r) == ["t1"] for r in TEAM), duration=5.0)
    other = next(r for r in TEAM if r != lead)
    res = team.nodes[other].propose(task(2))
    assert not res.accepted and res.reason == f"not leader, leader is {lead}"
    assert all(n.invalid == 0 for n in team.nodes.values())


def test_two_keep_deciding_one_alone_decides_nothing_and_says_so():
    team = Team()
    lead = team.leader()
    team.cut = {lead}
    rest = tuple(r for r in TEAM if r != lead)
    new = team.leader(among=rest)
    team.bus.run(duration=3.0)
    alone = team.nodes[lead]
    assert alone.status()["quorum"] is False and alone.status()["role"] != "leader"
    res = alone.propose(task(9))
    assert not res.accepted and res.reason == "no quorum: 1 of 3 robots reachable"
    assert team.nodes[new].propose(task(2)).accepted
    assert team.bus.run(until=lambda: all(team.admitted(r) == ["t2"] for r in rest), duration=5.0)
    assert team.admitted(lead) == []
    team.cut = set()
    assert team.bus.run(until=lambda: team.admitted(lead) == ["t2"], duration=10.0)  # caught up


def test_a_raft_message_not_from_its_sender_is_dropped():
    team = Team()
    lead = team.leader()
    victim = next(r for r in TEAM if r != lead)
    term = team.nodes[victim].status()["term"]
    forged = {"kind": "append", "term": term + 3, "src": lead, "dst": victim, "prev_index": 0, "prev_term": 0,
              "entries": [], "commit": 0}
    mallory = LocalTransport("mallory", team.bus)
    third = next(r for r in TEAM if r not in (lead, victim))
    codec = messages.Codec(None, mallory.now)
    mallory.publish(team.nodes[victim].topic, codec.encode("raft", messages.make("raft", third, mallory.now(),
                                                                                  msgs=[forged])))
    mallory.publish(team.nodes[victim].topic, json.dumps({"type": "raft"}))
    team.bus.run(duration=0.5)
    assert team.nodes[victim].invalid == 2 and team.nodes[victim].status()["term"] == term


def test_restart_from_the_sqlite_store(tmp_path):
    disks = {r: SQLiteStorage(tmp_path / f"{r}.db", TEAM) for r in TEAM}
    team = Team(disks)
    lead = team.leader()
    for i in range(3):
        assert team.nodes[lead].propose(task(i)).accepted
    assert team.bus.run(until=lambda: all(len(team.admitted(r)) == 3 for r in TEAM), duration=5.0)
    for r in TEAM:  # a whole-team power cut: every robot stops at once, then starts from its store
        team.nodes[r].t.shutdown()
        team.nodes[r].close()
        disks[r].close()
        team.disks[r] = SQLiteStorage(tmp_path / f"{r}.db", TEAM)
    team.committed = {r: [] for r in TEAM}
    team.nodes = {r: team.start(r) for r in TEAM}
    assert all(team.nodes[r].replica.ledger.task("t2") is not None for r in TEAM)
    lead = team.leader()
    assert team.nodes[lead].propose(task(3)).accepted
    assert team.bus.run(until=lambda: all(team.admitted(r) == ["t3"] for r in TEAM), duration=5.0)  # none re-run


def test_a_robot_behind_the_compaction_point_catches_up_from_the_snapshot_in_chunks():
    team = Team(compact_after=5, chunk=500)
    lead = team.leader()
    late = next(r for r in TEAM if r != lead)
    team.cut = {late}
    for i in range(20):
        assert team.nodes[lead].propose(task(i)).accepted
        team.bus.run(duration=0.05)
    others = [r for r in TEAM if r != late]
    assert team.bus.run(until=lambda: all(len(team.admitted(r)) == 20 for r in others), duration=10.0)
    assert team.nodes[lead].replica.node.log.offset > 0  # compacted: the late robot needs the snapshot
    team.cut = set()
    rep = team.nodes[late].replica
    assert team.bus.run(until=lambda: rep.ledger.task("t19") is not None, duration=20.0)
    assert rep.ledger.fingerprint() == team.nodes[lead].replica.ledger.fingerprint()
    tail = team.admitted(late)  # what the snapshot brought is state; only the entries after it are applied
    assert "t0" not in tail and tail == [f"t{i}" for i in range(20 - len(tail), 20)]
    assert all(n.invalid == 0 for n in team.nodes.values())


def test_signed_replicas_commit_and_a_forged_raft_message_changes_nothing(tmp_path):
    """The raft topic under the team's signatures (the envelope's robot role includes it): three signed
    replicas elect and commit; a vote request that claims robot2 but is signed with robot3's key is dropped as
    a bad signature and leaves every term as it was."""
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore

    write_keystore(str(tmp_path), list(TEAM), ["operator"])
    bus = LocalBus()
    committed: dict[str, list[str]] = {r: [] for r in TEAM}
    nodes = {}
    codecs = {}
    for r in TEAM:
        t = LocalTransport(r, bus)
        codecs[r] = messages.Codec(load_security(member=r, keys_dir=str(tmp_path), what=r), t.monotonic)
        nodes[r] = ConsensusNode(t, codecs[r], r, TEAM, MemoryStorage(), tick_period=0.1,
                                 config=RaftConfig(election_ticks=10), seed=f"signed/{r}",
                                 on_commit=lambda o, e, r=r: committed[r].append(o.task_id or o.status))

    def leader():
        found = [r for r in TEAM if nodes[r].status()["role"] == "leader"]
        return found[0] if len(found) == 1 else None

    assert bus.run(until=lambda: leader() is not None, duration=30.0)
    lead = leader()
    assert nodes[lead].propose(task(1)).accepted
    assert bus.run(until=lambda: all([x for x in committed[r] if x.startswith("t")] == ["t1"] for r in TEAM),
                   duration=5.0)
    terms = {r: nodes[r].status()["term"] for r in TEAM}
    grab = {"kind": "vote", "term": terms["robot2"] + 50, "src": "robot2", "dst": "robot1", "pre": False,
            "last_index": 99, "last_term": terms["robot2"] + 49}
    t3 = LocalTransport("thief", bus)  # holds robot3's key, claims robot2
    thief = messages.Codec(load_security(member="robot3", keys_dir=str(tmp_path), what="thief"), t3.monotonic)
    signed3 = json.loads(thief.encode("raft", messages.make("raft", "robot3", 0.0, msgs=[grab])))
    forged = {**signed3, "sender": "robot2"}  # robot3's signature over robot3's message, now claiming robot2
    t3.publish(nodes["robot1"].topic, json.dumps(forged))
    t3.publish(nodes["robot1"].topic, json.dumps(signed3))  # and the honest-looking one: src is not its sender
    bus.run(duration=1.0)
    assert nodes["robot1"].status()["term"] == terms["robot1"]
    assert nodes["robot1"].invalid >= 1  # the second: src robot2 from sender robot3


def test_a_follower_verifies_only_the_raft_messages_addressed_to_it(tmp_path):
    """Issue 23, item 3: the followers hear each other's replies to the leader on the one raft topic; a robot
    checks the signature only of the wire messages that hold a raft message for it (the others change nothing
    there), so a follower's checks do not grow with the other followers' replies.  Counted at the verifier
    of three signed replicas: a follower checks about as many as the leader sends it, the leader every reply."""
    from taskupdate_ros.nodes.consensus_node import addressed_to
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore

    assert addressed_to(json.dumps({"msgs": [{"dst": "robot1"}, {"dst": "robot2"}]}), "robot2")
    assert not addressed_to(json.dumps({"msgs": [{"dst": "robot1"}]}), "robot2")
    assert addressed_to("not json", "robot2") and addressed_to(json.dumps({"msgs": 3}), "robot2")  # the codec says
    write_keystore(str(tmp_path), list(TEAM), ["operator"])
    bus = LocalBus()
    nodes, checked, published = {}, dict.fromkeys(TEAM, 0), dict.fromkeys(TEAM, 0)
    for r in TEAM:
        t = LocalTransport(r, bus)
        codec = messages.Codec(load_security(member=r, keys_dir=str(tmp_path), what=r), t.monotonic)
        verify, encode = codec.verifier.verify, codec.encode

        def counted(*a, r=r, verify=verify, **kw):
            checked[r] += 1
            return verify(*a, **kw)

        def sent(*a, r=r, encode=encode, **kw):
            published[r] += 1
            return encode(*a, **kw)
        codec.verifier.verify, codec.encode = counted, sent
        nodes[r] = ConsensusNode(t, codec, r, TEAM, MemoryStorage(), tick_period=0.1,
                                 config=RaftConfig(election_ticks=10), seed=f"addressed/{r}")
    assert bus.run(until=lambda: any(n.status()["role"] == "leader" for n in nodes.values()), duration=30.0)
    lead = next(r for r in TEAM if nodes[r].status()["role"] == "leader")
    for r in TEAM:
        checked[r] = published[r] = 0
    bus.run(duration=5.0)  # 50 heartbeat rounds
    followers = [r for r in TEAM if r != lead]
    assert published[lead] >= 40 and all(published[f] >= 40 for f in followers)
    for f in followers:  # the leader's messages only, not the other follower's replies
        assert checked[f] <= published[lead] + 5, (checked, published)  # (+ those in flight at the reset)
    assert checked[lead] >= sum(published[f] for f in followers) - 2


def test_a_large_entry_to_many_followers_goes_out_in_publications_under_the_size_limit():
    """n = 100 (issue 23): a leader's appends of one 30 KB entry to 99 followers, 64 to a publication, made 2.2 MB
    publications that the 1 MB limit refused at every retry; now at most PUBLICATION_CHARS each."""
    from taskupdate_ros.nodes.consensus_node import PER_PUBLICATION, PUBLICATION_CHARS, publications

    big = [{"kind": "append", "src": "r0", "dst": f"r{k}", "entries": [{"cmd": "x" * 30_000}]} for k in range(99)]
    pubs = publications(big)
    assert [d for p in pubs for d in p] == big
    assert all(sum(len(json.dumps(d)) for d in p) <= PUBLICATION_CHARS + 100 for p in pubs) and len(pubs) >= 8
    small = [{"kind": "append", "src": "r0", "dst": f"r{k}"} for k in range(99)]
    assert [len(p) for p in publications(small)] == [PER_PUBLICATION, 99 - PER_PUBLICATION]
    huge = [{"kind": "snapshot", "dst": "r1", "data": "y" * 500_000}]
    assert publications(huge) == [huge]  # alone (Raft bounds a message to max_append_chars / snapshot_chunk)
