"""Hypothesis fuzz: at least 10,000 random and hostile messages per run into a robot node's message handlers.

The node runs on the local bus with the paper example's robot model (the real LTL parser and proposition
check on every new task; the tables come from fixed costs so that no hostile task can start a long
synthesis).  Every message goes through the very callbacks the node subscribed, one topic each.
Asserted: no exception escapes a handler, no handler reports an internal error, no message takes more than
a second (0 crashes, 0 hangs), at least 10,000 messages were fed, and afterwards the team still allocates a
valid task correctly.  The team signs (issue 10): a share of the messages is re-signed with a team member's
real key (robot2, the absent robot3, the operator) around hostile contents, so they pass authentication and
reach the content checks; no allocation the node adopts from them is inconsistent.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskupdate_ros.allocation import Allocation
from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.planner import TablePlanner
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
from taskupdate_ros.security import Security, Signer, generate_team
from taskupdate_ros.transport.local import LocalBus, LocalTransport

NS = "/taskupdate"
ROOT = Path(__file__).resolve().parents[2]
TOPICS = ("new_task", "token", "allocation", "robot_state", "tables")
SIGNERS = ("robot2", "robot3", "injector")
SIGNED_SHARE = 0.3  # of the messages that parse as JSON objects
TARGET = 10_000
DRAWN = 20  # messages hypothesis draws per example; each is fed as is and as MUTANTS cheap variants of it
MUTANTS = 4
EXAMPLES = TARGET // (DRAWN * (1 + MUTANTS)) + 5  # every example feeds exactly DRAWN * (1 + MUTANTS) messages


class FuzzPlanner(ScenarioPlanner):
    """The paper example's robot (real check_task: parser + known propositions), fixed-cost tables."""

    def compute_tables(self, snapshot, subtasks):
        costs = {"": 1.0, "0": 2.0, "1": 2.5, "0,1": 4.0}
        return TablePlanner(self.robot_id, costs).compute_tables(snapshot, subtasks)

    def switch_to(self, tables, subset, subtasks):
        self.assigned = sorted(subset)

    def can_execute(self, tables, subset):  # (fixed-cost tables: every finite cost has a behaviour, as TablePlanner)
        return tables.feasible(list(subset))


ids = st.sampled_from(["robot1", "robot2", "robot3", "robot9", "", "x" * 81, "../etc", "robot1\x00", "ünï"])
task_ids = st.sampled_from(["t1", "t2", "fz", "", "a b", "t" * 100, "t1/re-robot2", "-bad"])
numbers = st.one_of(st.integers(-(2**70), 2**70), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, -1, 1e308, 10**30]))
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=30))
json_values = st.recursive(scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                         st.dictionaries(st.text(max_size=8), c, max_size=4)),
                           max_leaves=12)
ltl = st.one_of(st.sampled_from(["F room1", "G F (room2 & scan)", "F (room1 &", "F unicorn", "F room1 & G !room1",
                                 "((((((((((((((((((((room1))))))))))))))))))))", "X" * 50 + " room1", "U U U",
                                 "F(room1 & scan) -> G !pick_up", "!", "true", "false", "F " * 300 + "room1"]),
                st.text(max_size=60), st.just("(" * 5000 + "room1" + ")" * 5000))


def token_obj(tid, order, m):
    return {"version": 2, "task_id": tid, "m": m, "order": order, "alpha": [None] * m, "visited": [], "digests": {}}


@st.composite
def plausible(draw):
    """A message that is nearly right: a valid envelope with hostile or inconsistent content."""
    kind = draw(st.sampled_from(TOPICS))
    msg = {"schema_version": 2, "type": kind, "sender": draw(ids), "stamp": draw(st.floats(0, 2e6))}
    tid = draw(task_ids)
    if kind == "new_task":
        msg.update(task_id=tid, subtasks=draw(st.lists(ltl, min_size=0, max_size=17)))
        if draw(st.booleans()):
            msg["origin"] = {"task_id": draw(task_ids), "robot": draw(ids),
                             "subtasks": draw(st.lists(st.integers(-2, 20), max_size=4))}
    elif kind == "token":
        m = draw(st.integers(0, 4))
        order = draw(st.lists(ids, min_size=0, max_size=4))
        tok = token_obj(tid if draw(st.booleans()) else draw(task_ids), order, m)
        if draw(st.booleans()):
            tok["alpha"] = draw(st.lists(st.one_of(st.none(), ids), min_size=m, max_size=m))
        if draw(st.booleans()):
            tok["visited"] = draw(st.lists(ids, max_size=3))
        if draw(st.booleans()):
            tok["digests"] = {draw(ids): draw(st.sampled_from(["0" * 64, "f" * 64, "x", ""]))}
        msg.update(task_id=tid, to=draw(ids), hop=draw(st.integers(-3, 2**40)), token=tok)
    elif kind == "allocation":
        m = draw(st.integers(0, 3))
        robots = draw(st.lists(ids, min_size=1, max_size=3, unique=True))
        alpha = draw(st.lists(st.one_of(st.none(), st.sampled_from(robots)), min_size=m, max_size=m))
        assignments = {r: [j for j, a in enumerate(alpha) if a == r] for r in robots}
        if draw(st.booleans()):
            assignments[draw(ids)] = draw(st.lists(st.integers(-1, 5), max_size=3))
        msg.update(task_id=tid, algorithm=draw(st.sampled_from(["token", "optimal", "magic"])), alpha=alpha,
                   assignments=assignments, costs={r: draw(st.one_of(st.none(), numbers)) for r in robots},
                   total_cost=draw(st.one_of(st.none(), numbers)),
                   unassigned=[j for j, a in enumerate(alpha) if a is None], mode="token",
                   time_from_injection=draw(st.floats(0, 10)), subtasks=draw(st.lists(ltl, max_size=3)))
    elif kind == "tables":
        m = draw(st.integers(0, 3))
        msg.update(task_id=tid, tables=draw(st.sampled_from([
            wire_tables(draw(ids), m, draw(st.lists(numbers, min_size=1 << m, max_size=1 << m))),
            {"encoding": "bitmap-f64-zlib", "robot": draw(ids), "m": m, "zeta": [1] * m,
             "feasible": draw(st.sampled_from(["", "eJwDAAAAAAE=", "!!", "eJz7/w8AAwEB/w=="])),
             "costs": draw(st.sampled_from(["", "eJwDAAAAAAE=", "eJxjYAAAAAEAAQ=="]))}])))
    else:
        rid = draw(ids)
        msg.update(robot=rid, status=draw(st.sampled_from(["executing", "cycling", "replanning", "zombie"])),
                   step=draw(st.integers(-1, 10**6)), task_id=draw(st.one_of(st.none(), task_ids)),
                   prefix_complete=draw(st.booleans()), satisfied=draw(st.lists(st.integers(-1, 5), max_size=3)),
                   boot=draw(st.floats(0, 2e6)))
        if draw(st.booleans()):
            msg["sender"] = rid
    # and one random corruption of a field
    if draw(st.integers(0, 3)) == 0:
        key = draw(st.sampled_from(sorted(msg)))
        msg[key] = draw(json_values)
    try:
        text = json.dumps(msg, allow_nan=True)
    except (TypeError, ValueError, OverflowError):
        text = repr(msg)
    return kind, text


def wire_tables(robot, m, costs):
    """Tables in the wire encoding, any costs (negative, NaN, huge...) where the encoder would refuse them."""
    import base64
    import struct
    import zlib
    finite = [c if isinstance(c, float) else float(min(max(c, -1e300), 1e300)) for c in costs]
    return {"encoding": "bitmap-f64-zlib", "robot": robot, "m": m, "zeta": [1] * m,
            "feasible": base64.b64encode(zlib.compress(bytes([(1 << (1 << m)) - 1 & 0xFF]))).decode(),
            "costs": base64.b64encode(zlib.compress(struct.pack(f"<{len(finite)}d", *finite))).decode()}


hostile_text = st.one_of(
    st.text(max_size=200),
    json_values.map(lambda v: json.dumps(v, allow_nan=True)),
    st.sampled_from(["", "{", "}", "null", "[]", "NaN", "Infinity", '{"type":"token"}', "\ud800", "\x00" * 10,
                     '{"a":' * 2000 + "1" + "}" * 2000, "[" * 100_000, '{"schema_version":1,"type":"new_task"}',
                     "x" * 1_100_000, '{"schema_version":1,"type":"token","type":"token"}']),
)
messages_st = st.one_of(plausible(), st.tuples(st.sampled_from(TOPICS), hostile_text))


def mutants(text: str, rng) -> list[str]:
    """Cheap hostile variants of one message: truncated, one character changed, a value's type swapped,
    wrapped, or padded past the size limit."""
    out = []
    for _ in range(MUTANTS):
        op = rng.randrange(6)
        if op == 0 and text:
            out.append(text[: rng.randrange(len(text))])
        elif op == 1 and text:
            i = rng.randrange(len(text))
            out.append(text[:i] + rng.choice('"{}[],:0\\x\u00e9\ud800') + text[i + 1:])
        elif op == 2:
            out.append(text.replace('"', "'", 1).replace("null", '"null"').replace("1", "-1e999", 1))
        elif op == 3:
            out.append(f"[{text}]")
        elif op == 4:
            out.append(text.replace('"stamp": ', '"stamp": "').replace(", \"task_id\"", '", "task_id"', 1))
        else:
            out.append(text[:-1] + ', "pad": "' + "p" * rng.choice([10, 1_000_001]) + '"}')
    return out


class Harness:
    def __init__(self) -> None:
        self.bus = LocalBus()
        scenario = load_scenario(ROOT / "config" / "paper_example.yaml")
        kw = {"liveness_timeout": 2.0, "token_retry": 0.5, "startup_grace": 0.0}
        self.team, self.keys = generate_team(["robot1", "robot2", "robot3"], ["injector"])
        sec = lambda member: Security.in_memory(self.team, self.keys, member)  # noqa: E731
        self.make = lambda r, name=None: RobotNode(LocalTransport(name or r, self.bus), FuzzPlanner(scenario, r),  # noqa: E731
                                                   NS, 0.2, security=sec(r), **kw)
        self.nodes = [self.make(r) for r in ("robot1", "robot2")]
        self.mon = Monitor(LocalTransport("watch", self.bus), NS, security=sec(None))
        self.inj = Injector(LocalTransport("inject", self.bus), NS, security=sec("injector"))
        # robot2's hostile messages are signed by robot2's own process (its boot and seq: a member gone bad, not
        # a copied key, which fences the real robot2 and leaves robot1 1 of 3, deciding nothing); robot3 has no
        # process, its key signs alone
        self.signers = {m: Signer(m, self.keys[m]) for m in SIGNERS}
        self.signers["robot2"] = self.nodes[1].codec.signer
        self.signed = 0
        self.bus.run(duration=1.0)
        self.target = self.nodes[0]
        # the very callbacks robot1 subscribed, one per topic
        self.callbacks = {k: next(cb for tr, cb, _ in self.bus._subs[f"{NS}/{k}"] if tr is self.target.t)
                          for k in TOPICS}
        self.fed = 0
        self.slowest = 0.0

    def signed_variant(self, text: str, rng) -> str | None:
        """``text`` as a message of a team member, correctly signed and fresh: only its contents are hostile."""
        try:
            msg = json.loads(text)
        except (ValueError, RecursionError):
            return None
        if not isinstance(msg, dict):
            return None
        member = rng.choice(SIGNERS)
        msg.update(sender=member, stamp=self.target.t.now())
        msg.pop("auth", None)
        if msg.get("type") == "robot_state" and rng.random() < 0.8:
            msg["robot"] = member
        try:
            return json.dumps(self.signers[member].sign(msg), allow_nan=False)
        except (TypeError, ValueError, RecursionError):
            return None

    def feed(self, kind: str, text: str) -> None:
        t0 = time.perf_counter()
        self.callbacks[kind](text)  # an exception here fails the test: a crash
        self.slowest = max(self.slowest, time.perf_counter() - t0)
        self.fed += 1


def seen_of(node) -> str:
    """The last hand-over a node saw for its current task (sender, to, hop, order, visited), for diagnostics."""
    rec = node.book.current_record()
    seen = rec.token.seen if rec is not None else None
    if seen is None:
        return "-"
    tok = seen.token
    return (f"{seen.sender}->{seen.to} hop {seen.hop} order {tok.get('order')} "
            f"visited {tok.get('visited')} digests {sorted(tok.get('digests') or {})}")


@pytest.mark.exclusive  # (each handler call under 1 s: alone under xdist; 1.84 s next to the other worker)
def test_fuzz_10000_hostile_messages_no_crash_no_hang():
    h = Harness()
    started = time.perf_counter()

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=False, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(messages_st, min_size=DRAWN, max_size=DRAWN), st.randoms(use_true_random=False))
    def run(batch, rng):
        for kind, text in batch:
            h.feed(kind, text)
            if rng.random() < SIGNED_SHARE:
                signed = h.signed_variant(text, rng)
                if signed is not None:
                    h.feed(kind, signed)
                    h.signed += 1
            for variant in mutants(text, rng):
                h.feed(rng.choice(TOPICS) if rng.random() < 0.2 else kind, variant)
        h.bus.run(duration=0.5)  # let timers, workers and the other robot react

    run()
    elapsed = time.perf_counter() - started
    print(f"fuzz: {h.fed} messages ({h.signed} signed by team members) in {elapsed:.1f} s, slowest handler "
          f"call {h.slowest * 1000:.1f} ms")
    assert h.fed >= TARGET and h.signed >= 500
    # signed-but-hostile contents got past authentication and were rejected on their contents
    assert any(e["kind"] == "message_rejected" for e in h.mon.all_events) or any(
        "violates its schema" in e["message"] for e in h.mon.all_events if e["kind"] == "invalid_message")
    # 0 adoptions of an inconsistent allocation: whatever robot1 adopted is consistent with the task it knows
    for rec in h.target.book.records.values():
        a = rec.allocation
        if a is None:
            continue
        Allocation.from_json(a)  # alpha / assignments / unassigned agree
        m = len(rec.subtasks)
        assert len(a["alpha"]) == m and all(0 <= j < m for subs in a["assignments"].values() for j in subs)
        assert all(c is None or (c == c and 0 <= c < float("inf")) for c in a["costs"].values())
        for r in {x for x in a["alpha"] if x is not None}:
            got = h.target.tokens.store.get(rec.task_id, r)
            assert got is not None and got[1].feasible([j for j, x in enumerate(a["alpha"]) if x == r]), (a, r)
    assert h.slowest < 1.0, f"a handler call took {h.slowest:.2f} s"
    internal = [e for e in h.mon.all_events if e["kind"] == "error"]
    assert not internal, internal[:3]
    assert h.mon.invalid == 0  # the nodes only ever published valid messages
    invalid = [e for e in h.mon.all_events if e["kind"] == "invalid_message"]
    assert invalid  # hostile input was reported (rate-limited)
    # the node kept running: a valid task is allocated by the team
    for n in h.nodes:  # forget the fuzz tasks' state: what counts is that the node still answers
        assert not n.t.is_shutdown
    h.bus.run(duration=5.0)
    tid, _ = h.inj.publish(["F(room1 & scan)", "F(room3 & use_camera)"], task_id="after-fuzz")
    ok = h.bus.run(until=lambda: tid in h.mon.allocations, duration=60)
    assert ok, ("after-fuzz task not allocated: " + "; ".join(
        f"{e['sender']} {e['kind']}: {e['message'][:160]}" for e in list(h.mon.all_events)[-400:]
        if e.get("task_id") == tid or e["kind"] in ("token_answered", "token_recovered"))[-3000:]
        + " | " + "; ".join(f"{n.robot_id} current {n.book.current} "
                            f"({(r := n.book.current_record()) and r.state}, token {r and r.token.held is not None}) "
                            f"queued {n.queued()[:5]} live {n.members.live()} team {n.members.team()} "
                            f"order {n.order.summary()} seen {seen_of(n)}" for n in h.nodes))
    a = h.mon.allocations[tid]
    assert sorted(j for subs in a["assignments"].values() for j in subs) == [0, 1]


@pytest.mark.parametrize("token_first", [True, False])
def test_signed_token_whose_sub_task_count_differs_from_the_task_is_rejected(token_first):
    """Found by the fuzz run: a team member's token for a task of one sub-task claiming m = 0 was accepted (it
    arrived before the task, or after it), and every step robot1 failed its turn with an internal error.  It is
    rejected on its contents (message_rejected) whichever arrives first; the node reports no error."""
    from taskupdate_ros.nodes.tasks import TaskState

    h = Harness()
    tid = "m-mismatch"

    def send() -> None:
        msg = {"schema_version": 2, "type": "token", "sender": "robot2", "stamp": h.target.t.now(), "task_id": tid,
               "to": "robot1", "hop": 5, "token": token_obj(tid, ["robot2", "robot1"], 0)}
        h.feed("token", json.dumps(h.signers["robot2"].sign(msg)))

    if token_first:
        send()
    h.inj.publish(["F(room1 & scan)"], task_id=tid)
    known = lambda: (rec := h.target.book.get(tid)) is not None and rec.state != TaskState.UNKNOWN  # noqa: E731
    assert h.bus.run(until=known, duration=10)
    if not token_first:
        send()
    h.bus.run(duration=3)
    assert not [e for e in h.mon.all_events if e["kind"] == "error"]
    rejected = [e for e in h.mon.all_events if e["kind"] == "message_rejected" and e.get("task_id") == tid]
    assert any("0 sub-task(s), the task has 1" in e["message"] for e in rejected), rejected


def test_token_for_a_task_nobody_received_ending_at_a_robot_is_dropped_not_an_internal_error():
    """Found by the fuzz run: a team member's token for a task robot1 never received, with robot1 the only
    robot of its order; after stall_timeout robot1 passes it on without a turn, finds itself last and
    finalized it over no tables (team_allocate raised, an internal error).  Nobody priced the task and robot1
    does not know it: the token is dropped with a token_dropped event, and no allocation is published."""
    h = Harness()
    tid = "never-received"
    msg = {"schema_version": 2, "type": "token", "sender": "robot2", "stamp": h.target.t.now(), "task_id": tid,
           "to": "robot1", "hop": 1, "token": token_obj(tid, ["robot1"], 2)}
    h.feed("token", json.dumps(h.signers["robot2"].sign(msg)))
    h.bus.run(duration=3 * h.target.config.stall_timeout)
    assert not [e for e in h.mon.all_events if e["kind"] == "error"]
    assert any(e["kind"] == "token_forwarded" and e.get("task_id") == tid for e in h.mon.all_events)
    assert any(e["kind"] == "token_dropped" and e.get("task_id") == tid for e in h.mon.all_events)
    assert tid not in h.mon.allocations


def test_all_syntheses_failed_in_token_optimal_mode_gives_an_all_unassigned_allocation():
    """Every robot of the token took its turn without tables (its synthesis failed: ζ = 0): in the default
    mode token+optimal the team allocation over no tables raised (an internal error); the allocation is the
    token's, every sub-task unassigned, and it is published once."""
    from taskupdate_ros.nodes.planner import TablePlanner

    class Failing(TablePlanner):
        def compute_tables(self, snapshot, subtasks):
            raise RuntimeError("synthesis failed on purpose")

    bus = LocalBus()
    kw = {"liveness_timeout": 2.0, "token_retry": 0.5, "startup_grace": 0.2}
    nodes = [RobotNode(LocalTransport(r, bus), Failing(r, {"": 1, "0": 2}, team=["robot1", "robot2"]), NS, 0.2, **kw)
             for r in ("robot1", "robot2")]
    mon = Monitor(LocalTransport("watch", bus), NS)
    inj = Injector(LocalTransport("inject", bus), NS)
    bus.run(duration=2.0)
    inj.publish(["F a"], task_id="t1")
    assert bus.run(until=lambda: "t1" in mon.allocations, duration=30), [
        (e["kind"], e["message"][:120]) for e in list(mon.all_events)[-20:]]
    assert not [e for e in mon.all_events if e["kind"] == "error"], [
        e["message"] for e in mon.all_events if e["kind"] == "error"]
    a = mon.allocations["t1"]
    assert a["alpha"] == [None] and a["unassigned"] == [0] and a["mode"] == "token+optimal"
    assert all(n.internal_errors == 0 for n in nodes)


def test_a_hand_over_in_a_live_robots_name_that_it_never_made_stalls_the_task_only_until_forget_after():
    """Found by the fuzz run (about one run in 30): a token for the current task signed with robot2's key
    (another boot), addressed to robot3, which nobody hears, reached robot1 alone.  robot1, the coordinator, saw a
    token on its way, so it started none, and waited for robot2 to answer for its hand-over, which robot2 never
    made: the task stalled for good.  The coordinator now waits for a live sender at most forget_after, then
    recovers the token itself, and the task is allocated once."""
    h = Harness()
    tid = "stalled"
    h.bus.worker_delay = 1.0  # tables take a simulated second: the forged hand-over arrives before any token
    h.inj.publish(["F(room1 & scan)"], task_id=tid)
    assert h.bus.run(until=lambda: h.target.book.get(tid) is not None, duration=10)
    msg = {"schema_version": 2, "type": "token", "sender": "robot2", "stamp": h.target.t.now(), "task_id": tid,
           "to": "robot3", "hop": 5, "token": token_obj(tid, ["robot3", "robot1", "robot2"], 1)}
    h.feed("token", json.dumps(h.signers["robot2"].sign(msg)))
    forget = h.target.config.forget_after
    # (robot2 never made that hand-over and says so by its own turn: the coordinator recovers the token within
    # forget_after; either way, once)
    assert h.bus.run(until=lambda: tid in h.mon.allocations, duration=forget + 10)
    assert any(e["kind"] == "token_recovered" and e.get("task_id") == tid for e in h.mon.all_events)
    h.bus.run(duration=3)
    assert len({json.dumps(json.loads(d)["alpha"]) for d in h.bus.messages("/allocation")
                if json.loads(d)["task_id"] == tid}) == 1
    assert not [e for e in h.mon.all_events if e["kind"] == "error"]


def test_a_token_its_tables_prove_inconsistent_is_rejected_and_never_taken_for_a_token_on_its_way():
    """Found by the fuzz run: a signed token addressed to robot1 naming a digest that does not match robot2's
    signed tables was rejected, but recorded first as the latest hand-over seen; as the coordinator robot1
    then started no token of its own (one seemed on its way) and the task stalled.  It is now rejected before
    it is recorded: the hand-over robot1 saw stays the real one."""
    h = Harness()
    tid = "real"
    h.inj.publish(["F(room1 & scan)"], task_id=tid)
    assert h.bus.run(until=lambda: tid in h.mon.allocations, duration=30)
    rec = h.target.book.get(tid)
    before = rec.token.seen  # (a frozen Handover: the node cannot change it in place)
    tok = token_obj(tid, ["robot2", "robot1"], 1)
    tok.update(visited=["robot2"], digests={"robot2": "f" * 64})
    msg = {"schema_version": 2, "type": "token", "sender": "robot2", "stamp": h.target.t.now(), "task_id": tid,
           "to": "robot1", "hop": 50, "token": tok}
    h.feed("token", json.dumps(h.signers["robot2"].sign(msg)))
    h.bus.run(duration=0.5)
    assert rec.token.seen == before
    assert any(e["kind"] == "message_rejected" and e.get("task_id") == tid for e in h.mon.all_events)
