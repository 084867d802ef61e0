"""Keys, team file, signed envelopes, content checks, control characters, and the compact wire (issues 10, 11.2)."""

from __future__ import annotations

import functools
import json
import math
import os
import random
import stat

import pytest

from taskupdate_ros.allocation import Token, new_token, token_turn
from taskupdate_ros.allocation.random_tables import random_tables
from taskupdate_ros.allocation.wire import TablesWireError, decode_tables, digest_of, encode_tables
from taskupdate_ros.cli.main import main as cli_main
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.messages import Codec
from taskupdate_ros.security import AuthError, Security, Signer, Team, Verifier, clean, generate_team, load_security
from taskupdate_ros.security import envelope as envelope_mod
from taskupdate_ros.security.content import ContentError, ContentPending, check_allocation, check_token
from taskupdate_ros.security.keys import KeyError_, write_keystore
from taskupdate_ros.tables import RobotTables

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PAPER = os.path.join(ROOT, "config", "paper_example.yaml")


class Clock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def team():
    return generate_team(["robot1", "robot2"], ["operator"])


def event(sender, stamp, **kw):
    return messages.make("event", sender, stamp, level="info", kind="x", message="hi", **kw)


# ------------------------------------------------------------------------------------------ keys, team file
def test_keys_init_writes_0600_keys_and_a_team_file_that_loads(tmp_path, capsys):
    out = tmp_path / "ks"
    assert cli_main(["keys", "init", PAPER, "--out", str(out), "--operator", "alice", "--operator", "bob"]) == 0
    team = Team.load(out / "team.yaml")
    assert team.robots() == ["robot1", "robot2", "robot3"] and team.role("alice") == team.role("bob") == "operator"
    for mid in ["robot1", "robot2", "robot3", "alice", "bob"]:
        assert stat.S_IMODE((out / f"{mid}.key").stat().st_mode) == 0o600
    sec = load_security(member="robot2", keys_dir=str(out))
    assert sec.member == "robot2" and sec.role == "robot" and not sec.insecure
    # --key + --team: the member is found by its public key
    assert load_security(key_file=str(out / "bob.key"), team_file=str(out / "team.yaml")).member == "bob"
    # the environment variable
    assert load_security(member="alice", env={"TASKUPDATE_KEYS": str(out)}).member == "alice"
    assert cli_main(["keys", "init", PAPER, "--out", str(out)]) == 2  # never overwrites
    assert "already holds" in capsys.readouterr().err
    assert cli_main(["keys", "show", str(out / "team.yaml")]) == 0


def test_key_problems_are_one_clear_line(tmp_path, team):
    out = tmp_path / "ks"
    write_keystore(out, ["robot1"], ["operator"])
    with pytest.raises(KeyError_, match="no keys: pass --keys"):
        load_security(member="robot1", env={})
    os.chmod(out / "robot1.key", 0o644)
    with pytest.raises(KeyError_, match=r"mode 0644 lets others read it"):
        load_security(member="robot1", keys_dir=str(out))
    os.chmod(out / "robot1.key", 0o600)
    with pytest.raises(KeyError_, match="belongs to 'robot1'"):
        load_security(member="operator", key_file=str(out / "robot1.key"), team_file=str(out / "team.yaml"))
    other = tmp_path / "other"
    write_keystore(other, ["robot1"], [])
    with pytest.raises(KeyError_, match="not in team file"):
        load_security(key_file=str(other / "robot1.key"), team_file=str(out / "team.yaml"))
    with pytest.raises(KeyError_, match=r"robot9.key: cannot be read"):
        load_security(member="robot9", keys_dir=str(out))
    bad = tmp_path / "bad.yaml"
    for text, needle in [("members: 3", "a 'members' list"), ("members: [{id: a, role: boss, public_key: x}]",
                                                                "role must be one of"),
                         ("members: [{id: a, role: robot, public_key: abc}]", "32-byte Ed25519"),
                         ("[: x", "not valid YAML")]:
        bad.write_text(text)
        with pytest.raises(KeyError_, match=needle) as err:
            Team.load(bad)
        assert "\n" not in str(err.value) and str(bad) in str(err.value)
    assert load_security(insecure=True, env={}).insecure


# ------------------------------------------------------------------------------------------ envelope
def test_every_reason_to_drop(team):
    tm, keys = team
    clock = Clock()
    v = Verifier(tm, clock)
    s1 = Signer("robot1", keys["robot1"])
    ok = s1.sign(event("robot1", clock.t))
    v.verify("event", json.loads(json.dumps(ok)))  # through JSON and back: the canonical bytes still match

    def reason(kind, msg):
        with pytest.raises(AuthError) as err:
            v.verify(kind, msg)
        return err.value.reason

    assert reason("event", ok) == "replay"
    assert reason("event", event("robot1", clock.t)) == "unsigned"
    assert reason("event", {**s1.sign(event("robot1", clock.t)), "message": "changed"}) == "bad_signature"
    stranger = Signer("mallory", generate_team(["mallory"], [])[1]["mallory"])
    assert reason("event", stranger.sign(event("mallory", clock.t))) == "unknown_sender"
    forged = Signer("robot1", generate_team(["robot1"], [])[1]["robot1"])  # a key not in the team file
    assert reason("event", forged.sign(event("robot1", clock.t))) == "bad_signature"
    op = Signer("operator", keys["operator"])
    assert reason("event", op.sign(event("operator", clock.t))) == "role"  # operators only inject tasks
    v.verify("new_task", op.sign(messages.make("new_task", "operator", clock.t, task_id="t", subtasks=["F a"])))
    # no acceptance depends on a stamp: a day off either way is accepted (replay is by boot and seq)
    v.verify("event", s1.sign(event("robot1", clock.t - 86400)))
    v.verify("event", s1.sign(event("robot1", clock.t + 86400)))
    # durable types: a second copy is a silent duplicate
    old = s1.sign(messages.make("new_task", "robot1", clock.t - 600, task_id="t2", subtasks=["F a"]))
    v.verify("new_task", old)
    assert reason("new_task", old) == "duplicate"
    # a newer boot of robot1 fences the older one, on every type
    s1b = Signer("robot1", keys["robot1"])
    assert s1b.epoch > s1.epoch
    v.verify("event", s1b.sign(event("robot1", clock.t)))
    assert reason("event", s1.sign(event("robot1", clock.t))) == "old_boot"
    # (a durable message of the older boot of this run is still history: a table, an allocation resent)
    v.verify("new_task", s1.sign(messages.make("new_task", "robot1", clock.t, task_id="t4", subtasks=["F a"])))
    with pytest.raises(TaskUpdateError, match="refusing to sign"):
        s1.sign(event("robot2", clock.t))


def test_replay_window_accepts_reordering_across_topics(team):
    tm, keys = team
    clock = Clock()
    v = Verifier(tm, clock, replay_window=8)
    s = Signer("robot2", keys["robot2"])
    msgs = [s.sign(event("robot2", clock.t)) for _ in range(20)]
    for m in [msgs[3], msgs[0], msgs[2], msgs[1]]:  # out of order, inside the window
        v.verify("event", m)
    for m in msgs[4:]:
        v.verify("event", m)
    with pytest.raises(AuthError, match="replay"):
        v.verify("event", msgs[5])  # already seen
    # a new boot (restart) starts a new sequence
    v.verify("event", Signer("robot2", keys["robot2"]).sign(event("robot2", clock.t)))


def test_boot_epochs_increase_even_when_the_wall_clock_goes_back(tmp_path):
    from taskupdate_ros.nodes.state import next_boot

    first = next_boot(str(tmp_path), 5_000_000_000_000)
    assert first >= 5_000_000_000_000
    assert next_boot(str(tmp_path), 1_000) > first  # the clock went back: the persisted epoch + 1
    later = next_boot(str(tmp_path), 6_000_000_000_000)
    assert later >= 6_000_000_000_000


def test_a_recording_of_an_earlier_run_is_refused_by_the_next_run(team, tmp_path):
    """Receiver robot2 keeps the newest boot and seq of every sender in peers.db; its next process refuses
    the earlier run's messages (volatile: replay / old_boot; durable of the boot it knew: kept until that
    boot is heard live, which it never is), and takes robot1's new boot and robot1's live boot's history."""
    from taskupdate_ros.nodes.state import PeerBoots

    tm, keys = team
    clock = Clock()
    yesterday = Signer("robot1", keys["robot1"])
    op_yesterday = Signer("operator", keys["operator"])
    older = [yesterday.sign(event("robot1", clock.t)) for _ in range(3)]
    yesterday2 = Signer("robot1", keys["robot1"])  # robot1 restarted during that run
    recorded = [yesterday2.sign(messages.make("robot_state", "robot1", clock.t, robot="robot1", status="executing",
                                              step=i)) for i in range(3)]
    alloc = yesterday2.sign(messages.make("new_task", "robot1", clock.t, task_id="t", subtasks=["F a"]))
    task = op_yesterday.sign(messages.make("new_task", "operator", clock.t, task_id="old-1", subtasks=["F a"]))
    store = PeerBoots(str(tmp_path))
    run1 = Verifier(tm, clock)
    for m in older + recorded:
        run1.verify(m["type"], m)
    run1.verify("new_task", alloc)
    run1.verify("new_task", task)
    store.save(run1.progress())
    store.close()

    run2 = Verifier(tm, clock, known=PeerBoots(str(tmp_path)).load())

    def reason(msg):
        with pytest.raises(AuthError) as err:
            run2.verify(msg["type"], msg)
        return err.value.reason

    assert [reason(m) for m in older] == ["old_boot"] * 3
    assert [reason(m) for m in recorded] == ["replay"] * 3
    assert reason(alloc) == "unconfirmed"
    # an operator's durable message of its newest boot robot2 knew is taken again (it may be a live inject's task
    # whose admission died with robot2's previous process: a leader killed before it proposed it; the team's log
    # binds a task id to its content, so a decided task is answered, never run again), once per run
    run2.verify("new_task", task)
    assert reason(task) == "duplicate"
    # robot1's new process: accepted, and yesterday's boot is now fenced for good
    today = Signer("robot1", keys["robot1"])
    run2.verify("event", today.sign(event("robot1", clock.t)))
    assert run2.confirmed("robot1") and reason(alloc) == "old_boot"
    # but robot1's tables of that boot stay valid history (named by digest in a token, they decide nothing: a token
    # in flight when that boot died needs them)
    run2.verify("tables", yesterday2.sign(messages.make("tables", "robot1", clock.t, task_id="t", tables="x")))
    # the other case: robot1 did not restart, robot2 did.  robot1's heartbeats of its known boot are taken as
    # live only once one echoes robot2's new boot (``hello``, which robot2 asks for in its ``confirm``): the tail
    # of a recording (heartbeats robot1 sent after robot2 stopped, seqs robot2 never stored) never does, however
    # many and however paced
    me = Signer("robot2", keys["robot2"])
    run3 = Verifier(tm, clock, known=PeerBoots(str(tmp_path)).load(), me=me)
    with pytest.raises(AuthError, match="unconfirmed"):
        run3.verify("new_task", alloc)

    def beat(step, **extra):
        return yesterday2.sign(messages.make("robot_state", "robot1", clock.t, robot="robot1", status="executing",
                                             step=step, **extra))

    assert run3.awaiting() == []
    for i in range(6):
        clock.t += 1.0
        with pytest.raises(AuthError, match="not taken as live until one echoes robot2's boot"):
            run3.verify("robot_state", beat(10 + i))
        assert not run3.confirmed("robot1")
    assert run3.awaiting() == ["robot1"]  # robot2's heartbeats ask robot1 to echo it
    with pytest.raises(AuthError, match="unconfirmed"):  # the echo of robot2's earlier boot (a recording's)
        run3.verify("robot_state", beat(20, hello={"robot2": "0" * 16}))
    run3.verify("robot_state", beat(21, hello={"robot2": me.boot}))
    assert run3.confirmed("robot1") and run3.awaiting() == []
    run3.verify("new_task", alloc)  # the live boot's history: accepted now
    run3.verify("robot_state", beat(22))  # confirmed for good
    # robot1 heard, then silent: robot2 stops asking AWAIT_S later
    run4 = Verifier(tm, clock, known=PeerBoots(str(tmp_path)).load(), me=me)
    with pytest.raises(AuthError, match="unconfirmed"):
        run4.verify("robot_state", beat(30))
    clock.t += envelope_mod.AWAIT_S + 1
    assert run4.awaiting() == []
    # a receiver without a boot of its own (none is a robot) counts CONFIRM_BEATS heartbeats instead
    run5 = Verifier(tm, clock, known=PeerBoots(str(tmp_path)).load())
    for i in range(envelope_mod.CONFIRM_BEATS):
        assert not run5.confirmed("robot1")
        run5.verify("robot_state", beat(40 + i))
    assert run5.confirmed("robot1")


def test_a_known_boot_is_confirmed_by_its_echo_and_counted_only_without_a_boot_of_ones_own(team, tmp_path):
    """``Verifier._beats`` counts a known boot's heartbeats only for a receiver without a boot of its own (``me``
    None), and only until that boot is confirmed: a robot's receiver confirms on the echo (counting there decided
    nothing and went on for every heartbeat of the peer's life)."""
    from taskupdate_ros.nodes.state import PeerBoots

    tm, keys = team
    clock = Clock()
    robot1 = Signer("robot1", keys["robot1"])
    store = PeerBoots(str(tmp_path))
    run1 = Verifier(tm, clock)
    run1.verify("event", robot1.sign(event("robot1", clock.t)))
    store.save(run1.progress())
    store.close()

    def beat(**extra):
        return robot1.sign(messages.make("robot_state", "robot1", clock.t, robot="robot1", status="executing",
                                         step=1, **extra))

    me = Signer("robot2", keys["robot2"])
    mine = Verifier(tm, clock, known=PeerBoots(str(tmp_path)).load(), me=me)
    with pytest.raises(AuthError, match="unconfirmed"):
        mine.verify("robot_state", beat())
    mine.verify("robot_state", beat(hello={"robot2": me.boot}))
    assert mine.confirmed("robot1")
    for _ in range(5):
        mine.verify("robot_state", beat())
    assert mine._beats == {}
    bootless = Verifier(tm, clock, known=PeerBoots(str(tmp_path)).load())
    for i in range(envelope_mod.CONFIRM_BEATS):
        assert not bootless.confirmed("robot1") and bootless._beats.get("robot1", 0) == i
        bootless.verify("robot_state", beat())
    assert bootless.confirmed("robot1")
    for _ in range(5):
        bootless.verify("robot_state", beat())
    assert bootless._beats == {}  # (confirmed: nothing more to count)


def test_two_live_boots_of_one_robot_are_told_apart_from_a_restart(team):
    tm, keys = team
    clock = Clock()
    v = Verifier(tm, clock)
    a, b = Signer("robot1", keys["robot1"]), Signer("robot1", keys["robot1"])
    v.verify("event", a.sign(event("robot1", clock.t)))
    stale = a.sign(event("robot1", clock.t))  # in flight when b started
    v.verify("event", b.sign(event("robot1", clock.t)))
    clock.t += 5
    with pytest.raises(AuthError) as err:
        v.verify("event", stale)
    assert err.value.reason == "old_boot" and err.value.fresh and err.value.fenced_for == 5.0
    with pytest.raises(AuthError) as err:  # the same text again: not a new message of the old boot
        v.verify("event", stale)
    assert not err.value.fresh


def test_codec_signs_and_checks_and_insecure_passes_everything(team):
    tm, keys = team
    clock = Clock()
    a = Codec(Security.in_memory(tm, keys, "robot1"), clock)
    b = Codec(Security.in_memory(tm, keys, "robot2"), clock)
    text = a.encode("event", event("robot1", clock.t))
    assert json.loads(text)["auth"]["seq"] == 1 and b.decode("event", text)["message"] == "hi"
    insecure = Codec(None, clock)
    assert insecure.insecure and insecure.decode("event", text)["message"] == "hi"
    plain = insecure.encode("event", event("robot9", clock.t))
    with pytest.raises(AuthError, match="unsigned"):
        b.decode("event", plain)
    with pytest.raises(TaskUpdateError, match="not JSON-serializable"):
        a.encode("event", event("robot1", clock.t, details={"x": float("nan")}))


def test_signature_memo_checks_each_text_once_but_never_a_changed_one(team, monkeypatch):
    """The nodes of one process share one Ed25519 check per received text (SignatureMemo): the second node
    skips the crypto; a text changed in one byte, or a team file with another key for the sender, is checked
    afresh and fails; boot and replay checks stay each node's own."""
    from taskupdate_ros.security import SignatureMemo, envelope

    tm, keys = team
    clock = Clock()
    crypto = []
    real_canonical = envelope.canonical
    monkeypatch.setattr(envelope, "canonical", lambda msg: crypto.append(1) or real_canonical(msg))
    memo = SignatureMemo(size=4)
    nodes = [Codec(Security.in_memory(tm, keys, r), clock, memo=memo) for r in ("robot1", "robot2")]
    sender = Codec(Security.in_memory(tm, keys, "robot1"), clock)
    text = sender.encode("event", event("robot1", clock.t))
    crypto.clear()  # (signing used it too)
    assert nodes[0].decode("event", text)["message"] == "hi"
    assert (len(crypto), memo.hits) == (1, 0)
    assert nodes[1].decode("event", text)["message"] == "hi"
    assert (len(crypto), memo.hits) == (1, 1)  # the second node took the first one's check
    with pytest.raises(AuthError, match="replay"):  # each node's replay window is its own
        nodes[1].decode("event", text)
    changed = text.replace('"hi"', '"ho"')
    with pytest.raises(AuthError) as err:
        nodes[0].decode("event", changed)
    assert err.value.reason == "bad_signature" and len(crypto) == 2
    # another team file, where robot1 has another key: the entry made under the real key does not apply
    other, other_keys = generate_team(["robot1", "robot2"], [])
    stranger = Codec(Security.in_memory(other, other_keys, "robot2"), clock, memo=memo)
    with pytest.raises(AuthError) as err:
        stranger.decode("event", text)
    assert err.value.reason == "bad_signature"
    for k in range(6):  # bounded: the oldest entries go
        nodes[0].decode("event", sender.encode("event", event("robot1", clock.t, details={"k": k})))
    assert len(memo._seen) == 4


def test_clean_strips_control_characters():
    s = "robot1\x1b[2J\x1b]0;pwned\x07 on\tfire\x9b31m\u202eevil\r\n\ud800"
    out = clean(s)
    assert all(c not in out for c in "\x1b\x07\x9b\u202e\r\n\ud800")
    assert out.startswith("robot1?[2J") and "\t" in out and clean("régión 3") == "régión 3"


# ------------------------------------------------------------------------------------------ content checks
def _tables(robot, costs, m=3):
    return RobotTables(robot, m, [int(frozenset((j,)) in costs) for j in range(m)], costs)


T1 = _tables("robot1", {frozenset(): 1.0, frozenset({0}): 2.0, frozenset({1}): 2.0, frozenset({0, 1}): 3.0})
T2 = _tables("robot2", {frozenset(): 1.0, frozenset({2}): 2.0})


def _alloc(**kw):
    base = {"task_id": "t", "sender": "robot2", "alpha": ["robot1", "robot1", "robot2"],
            "assignments": {"robot1": [0, 1], "robot2": [2]}, "costs": {"robot1": 3.0, "robot2": 2.0},
            "total_cost": 5.0, "unassigned": [], "time_from_injection": 1.0, "subtasks": ["a", "b", "c"],
            "turns": ["robot1", "robot2"]}
    return {**base, **kw}


def test_allocation_content_checks():
    store = {"robot1": (digest_of(T1), T1), "robot2": (digest_of(T2), T2)}
    look = store.get
    robots = ["robot1", "robot2", "robot3"]
    check_allocation(_alloc(), ["a", "b", "c"], look, robots, lambda s: s == "robot2")
    cases = [
        (_alloc(subtasks=["x", "b", "c"]), "other sub-tasks"),
        (_alloc(alpha=["robot1"] * 2), "2 alpha entries"),
        (_alloc(assignments={"robot1": [0, 5, 63]}), "out of range"),
        (_alloc(alpha=["robot9", "robot1", "robot2"]), "not robots of the team"),
        (_alloc(costs={"robot1": -100.0, "robot2": 2.0}), "finite and non-negative"),
        (_alloc(time_from_injection=-4), "negative time_from_injection"),
        (_alloc(alpha=["robot2", "robot2", "robot2"]), "infeasible by robot2's own tables"),
        (_alloc(costs={"robot1": 1.0, "robot2": 2.0}), "robot1's own tables say 3"),
        (_alloc(digests={"robot1": "0" * 64}), "other tables of robot1"),
    ]
    for msg, needle in cases:
        with pytest.raises(ContentError, match=needle):
            check_allocation(msg, ["a", "b", "c"], look, robots, lambda s: s == "robot2")
    with pytest.raises(ContentError, match="had no turn"):
        check_allocation(_alloc(sender="robot3"), ["a", "b", "c"], look, robots, lambda s: s == "robot2")
    with pytest.raises(ContentPending, match="robot2"):
        check_allocation(_alloc(), ["a", "b", "c"], {"robot1": store["robot1"]}.get, robots, lambda s: True)
    # a robot catching up (allocation older than its start) does not wait for a dead robot's tables
    check_allocation(_alloc(), ["a", "b", "c"], {"robot1": store["robot1"]}.get, robots, lambda s: True,
                     catching_up=True)


def test_token_content_checks():
    msg = {"task_id": "t", "to": "robot2", "hop": 1, "sender": "robot1",
           "token": {"task_id": "t", "order": ["robot1", "robot2"], "visited": ["robot1"]}}
    check_token(msg, ["robot1", "robot2"])
    for change, needle in [({"hop": 0}, "claims 1 turns"), ({"to": "robot7"}, "not in its order"),
                           ({"to": "robot1"}, "already had its turn")]:
        with pytest.raises(ContentError, match=needle):
            check_token({**msg, **change}, ["robot1", "robot2"])
    with pytest.raises(ContentError, match="not robots of the team"):
        check_token(msg, ["robot1"])


# ------------------------------------------------------------------------------------------ wire (issue 11.2)
def test_tables_round_trip_and_reject_hostile_encodings():
    rng = random.Random(3)
    for m in (0, 1, 3, 7):
        t = random_tables(rng, "r1", m)
        back = decode_tables(json.loads(json.dumps(encode_tables(t))))
        assert back.zeta == t.zeta and {s: c for s, c in t.costs.items() if math.isfinite(c)} == back.costs
        assert digest_of(back) == digest_of(t)
    good = encode_tables(T1)
    neg = encode_tables(_tables("robot1", {frozenset(): -1.0}))
    for bad, needle in [({**good, "m": 17}, "integer 0..16"), ({**good, "costs": "!!"}, "not base64"),
                        ({**good, "costs": neg["costs"]}, "costs for"), ({**good, "zeta": [1, 2, 0]}, "0 or 1"),
                        (neg, "finite, >= 0")]:
        with pytest.raises(TablesWireError, match=needle):
            decode_tables(bad)


def test_size_targets_n100_m16():
    """Issue 11.2: token < 16 KB at n = 100, m = 16; one robot's tables message < 1 MB at m = 16 (every subset
    feasible, random costs: the worst case for compression)."""
    rng = random.Random(0)
    m = 16
    full = RobotTables("robot1", m, [1] * m, {frozenset(j for j in range(m) if mask >> j & 1): rng.uniform(0, 1e3)
                                              for mask in range(1 << m)})
    team, keys = generate_team([f"robot{i:03d}" for i in range(100)], [])
    codec = Codec(Security.in_memory(team, keys, "robot000"), Clock())
    tables_text = codec.encode("tables", messages.make("tables", "robot000", 1000.0, task_id="task-20260101-abcdef",
                                                       tables=encode_tables(full)))
    assert len(tables_text.encode()) < 1_000_000
    order = [f"robot{i:03d}" for i in range(100)]
    tok = new_token("task-20260101-abcdef", m, order)
    for i, r in enumerate(order):  # every robot takes its turn (small random tables: the token is what counts)
        tok = token_turn(tok, random_tables(rng, r, m) if i < 3 else RobotTables(r, m, [0] * m, {frozenset(): 1.0}))
    token_text = codec.encode("token", messages.make("token", "robot000", 1000.0, task_id=tok.task_id, to=order[-1],
                                                     hop=100, injected_at=999.0, token=tok.to_wire()))
    print(f"tables message {len(tables_text) / 1e3:.0f} kB, token {len(token_text) / 1e3:.1f} kB")
    assert len(token_text.encode()) < 16_000
    # and the token resolves against the tables by digest
    store = {r: (tok.digest(r), tok.tables[r]) for r in tok.tables}
    assert Token.from_wire(tok.to_wire(), store.get).alpha == tok.alpha


def test_unsendable_token_is_an_error_and_a_lost_hand_over(local_team, monkeypatch):
    costs = {"robot1": {"": 1, "0": 2}, "robot2": {"": 1, "0": 3}}
    team = local_team(costs)
    real = messages.encode

    def tiny(kind, msg, max_bytes=messages.MAX_MESSAGE_BYTES):
        return real(kind, msg, 10 if kind == "token" else max_bytes)

    monkeypatch.setattr(messages, "encode", tiny)
    team.inj.publish(["F a"], task_id="u1")
    assert team.run(lambda: "u1" in team.mon.allocations, duration=20)
    kinds = [e["kind"] for e in team.mon.all_events]
    assert "token_unsendable" in kinds and "token_passed" not in kinds
    assert any(e["kind"] == "error" and "token message not sent" in e["message"] for e in team.mon.all_events)
    assert team.mon.allocations["u1"]["turns"] == ["robot1"]  # what robot1 could do alone


def test_late_allocation_held_until_its_task_then_dropped_after_forget_after(local_team):
    team = local_team({"robot1": {"": 1, "0": 2}, "robot2": {"": 1, "0": 3},
                       "robot3": {"": 1, "0": 4}})
    # robot2 never hears the task: neither its new_task nor the team's log (which brings missed tasks); the other
    # two are a majority of the team file and decide
    team.bus.fault = lambda topic, data, s, r: ([] if topic.endswith(("/new_task", "/raft")) and r == "robot2"
                                                else None)
    team.inj.publish(["F a"], task_id="h1")
    assert team.run(lambda: "h1" in team.mon.allocations, duration=60)
    team.run(duration=1)
    assert team.nodes["robot1"].allocation_of("h1") is not None  # (robot3 finished the token robot2 forwarded)
    node = team.nodes["robot2"]
    assert ("allocation", "h1") in node.held and node.allocation_of("h1") is None
    assert len([e for e in team.events("message_held") if e["sender"] == "robot2"]) == 1
    team.run(duration=node.config.forget_after + 1)
    assert ("allocation", "h1") not in node.held and node.allocation_of("h1") is None
    assert any(e["kind"] == "message_dropped" and e["sender"] == "robot2" for e in team.mon.all_events)


def test_defaults_replay_window_and_boots(team):
    tm, keys = team
    clock = Clock()
    v = Verifier(tm, clock)  # default window of 4,096 sequence numbers
    s = Signer("robot1", keys["robot1"])
    first = s.sign(event("robot1", clock.t))
    s._seq = 4096  # the next message is seq 4097: the first one falls out of the window
    v.verify("event", s.sign(event("robot1", clock.t)))
    with pytest.raises(AuthError, match="replay"):
        v.verify("event", first)
    boots = [Signer("robot2", keys["robot2"]) for _ in range(9)]  # 9 restarts: a robot has one live boot
    for b in boots:
        v.verify("event", b.sign(event("robot2", clock.t)))
    assert len(v._seen["robot2"]) == 8  # (bounded)
    consoles = [Signer("operator", keys["operator"]) for _ in range(9)]  # an operator: up to 8 side by side
    task = functools.partial(messages.make, "new_task", "operator", clock.t, subtasks=["F a"])
    dashboard = consoles[0]
    for i, c in enumerate(consoles):
        clock.t += 1
        v.verify("new_task", c.sign(task(task_id=f"c{i}")))
        v.verify("new_task", dashboard.sign(task(task_id=f"dash{i}")))  # a long-lived console keeps sending
    assert len(v._seen["operator"]) == 8 and dashboard.epoch in v._seen["operator"]  # least recently used out
    old = consoles[1].sign(task(task_id="late"))
    v.verify("new_task", old)  # a forgotten console's new message is taken again (its task id is bound)
    with pytest.raises(AuthError, match="duplicate"):
        v.verify("new_task", old)


def test_auth_failed_is_rate_limited_and_insecure_says_so(local_team):
    from taskupdate_ros.nodes.inbox import AUTH_REPORT_PERIOD
    from taskupdate_ros.transport.local import LocalTransport

    team = local_team({"robot1": {"": 1, "0": 2}, "robot2": {"": 1, "0": 3}})
    evil = LocalTransport("evil", team.bus)
    for _ in range(50):
        evil.publish("/taskupdate/robot_state", json.dumps(messages.make(
            "robot_state", "robot0", team.nodes["robot1"].t.now(), robot="robot0", status="executing", step=1)))
    team.run(duration=0.5)
    per_robot = [e for e in team.events("auth_failed") if e["sender"] == "robot1"]
    assert len(per_robot) == 1 and per_robot[0]["details"]["reason"] == "unsigned"
    team.run(duration=AUTH_REPORT_PERIOD)
    evil.publish("/taskupdate/robot_state", json.dumps(messages.make(
        "robot_state", "robot0", team.nodes["robot1"].t.now(), robot="robot0", status="executing", step=1)))
    team.run(duration=0.5)
    per_robot = [e for e in team.events("auth_failed") if e["sender"] == "robot1"]
    assert len(per_robot) == 2 and per_robot[1]["details"]["suppressed"] == 49
    assert "robot0" not in team.nodes["robot1"].members.peers
    assert "insecure" not in team.mon.robots["robot1"]
    loose = local_team({"robot1": {"": 1, "0": 2}}, insecure=True)
    assert loose.mon.robots["robot1"]["insecure"] is True and loose.nodes["robot1"].insecure


def test_robot_without_keys_refuses_to_start(monkeypatch, capsys):
    monkeypatch.delenv("TASKUPDATE_KEYS", raising=False)
    monkeypatch.delenv("TASKUPDATE_INSECURE", raising=False)
    assert cli_main(["robot", "--scenario", PAPER, "--robot-id", "robot1", "--transport", "local"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no keys: pass --keys DIR" in err[0]


def test_wire_token_ids_are_checked_by_hand():
    tok = new_token("t1", 1, ["robot1", "robot2"]).to_wire()
    Token.id_check(tok)
    for key, bad in (("order", ["robot1", "a b"]), ("visited", ["../x"]), ("digests", {"robot\x1b": "0" * 64})):
        with pytest.raises(TaskUpdateError, match=f"token {key} names"):
            Token.from_wire({**tok, key: bad}, lambda r: None)


def test_bounds_of_held_messages_and_stored_tables(local_team):
    from taskupdate_ros.nodes.held import MAX_HELD
    from taskupdate_ros.nodes.token_protocol import MAX_TASKS_STORED, TablesStore

    assert (MAX_HELD, MAX_TASKS_STORED) == (64, 64)
    store = TablesStore()
    for k in range(MAX_TASKS_STORED + 5):
        store.put(f"t{k}", "robot1", "d", T1)
    assert store.get("t4", "robot1") is None and store.get("t5", "robot1") is not None
    team = local_team({"robot1": {"": 1, "0": 2}})
    node = team.nodes["robot1"]
    for k in range(MAX_HELD + 3):
        node.held.hold("allocation", {"task_id": f"x{k}", "sender": "robot1"}, None, "its task has not arrived")
    assert len(node.held) == MAX_HELD and ("allocation", "x0") not in node.held
    team.run(duration=0.5)
    assert len([e for e in team.events("message_dropped") if "too many held" in e["message"]]) == 3


def test_reported_senders_are_bounded(local_team):
    from taskupdate_ros.nodes.inbox import MAX_REPORTED_SENDERS

    node = local_team({"robot1": {"": 1, "0": 2}}).nodes["robot1"]
    for k in range(MAX_REPORTED_SENDERS + 10):
        node.inbox.auth_failed("robot_state", AuthError("unknown_sender", f"ghost{k}", "not a member"))
    assert len(node.inbox.auth_reported) == MAX_REPORTED_SENDERS == 1024
    assert ("ghost0", "unknown_sender", "robot_state") not in node.inbox.auth_reported


def test_a_key_owned_by_another_user_or_a_keystore_others_can_write_is_refused(tmp_path, capsys):
    out = tmp_path / "ks"
    write_keystore(out, ["robot1"], ["operator"])
    os.chmod(out, 0o777)
    with pytest.raises(KeyError_, match=r"keystore .*ks: mode 0777 lets others write to it \(chmod 700 it\)") as err:
        load_security(member="robot1", keys_dir=str(out))
    assert "\n" not in str(err.value)
    with pytest.raises(KeyError_, match="its folder .*mode 0777"):  # --key FILE --team FILE: the same folder
        load_security(key_file=str(out / "robot1.key"), team_file=str(out / "team.yaml"))
    assert cli_main(["inject", "F a", "--keys", str(out), "--transport", "local"]) == 2
    assert "lets others write to it" in capsys.readouterr().err
    os.chmod(out, 0o700)
    assert load_security(member="robot1", keys_dir=str(out)).member == "robot1"
    if os.getuid() != 0:
        pytest.skip("chown to another user needs root")
    os.chown(out / "robot1.key", 12345, -1)
    with pytest.raises(KeyError_, match=r"robot1.key: owned by uid 12345, not by this user \(uid 0\)"):
        load_security(member="robot1", keys_dir=str(out))
