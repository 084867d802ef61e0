"""Cyclone DDS transport: ROS 2 wire conventions, QoS per topic, late joiners, interop with plain cyclonedds."""

import os
import time
from pathlib import Path

import pytest
from helpers.dds_domain import other_domain, pick_domain

pytest.importorskip("cyclonedds")

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant, BuiltinTopicDcpsPublication  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from helpers.plain_dds import Str as PlainString  # noqa: E402 (std_msgs/String written out once)

from taskupdate_ros.transport.dds import USER_DATA, DdsTransport, dds_topic_name, domain_id_from_env  # noqa: E402

pytestmark = pytest.mark.dds
CONFIG = Path(__file__).resolve().parents[2] / "config" / "cyclonedds_localhost.xml"




@pytest.fixture
def domain(monkeypatch):
    monkeypatch.setenv("CYCLONEDDS_URI", CONFIG.as_uri())
    d = pick_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    return d


def spin_until(t, pred, timeout=5.0):
    t.spin(until=pred, timeout=timeout)
    return pred()


def test_names_and_domain(monkeypatch):
    assert dds_topic_name("/taskupdate/token") == "rt/taskupdate/token"
    assert dds_topic_name("taskupdate/token") == "rt/taskupdate/token"
    monkeypatch.setenv("ROS_DOMAIN_ID", "17")
    assert domain_id_from_env() == 17
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert domain_id_from_env() == 0


def test_pubsub_late_joiner_gets_transient_local_history(domain):
    a, b = DdsTransport("a"), DdsTransport("b")
    assert a.domain_id == domain
    try:
        for i in range(25):  # (allocation: transient-local, depth 20; new_task is 4096 deep, for floods)
            a.publish("/tu/allocation", f"task{i}")
        a.publish("/tu/token", "not replayed")
        time.sleep(0.2)
        got, tokens = [], []
        b.subscribe("/tu/allocation", got.append)
        b.subscribe("/tu/token", tokens.append)
        assert spin_until(b, lambda: len(got) >= 20)
        b.spin(timeout=0.3)
        assert got == [f"task{i}" for i in range(5, 25)]  # depth 20, DurabilityService history = depth
        assert tokens == []
        a.publish("/tu/token", "live")
        assert spin_until(b, lambda: tokens == ["live"])
    finally:
        a.shutdown()
        b.shutdown()


def test_plain_cyclonedds_interop_and_user_data(domain):
    """A reader/writer that knows nothing of the project (as ROS 2 would be) talks to the transport."""
    t = DdsTransport("proj")
    dp = DomainParticipant(domain)
    try:
        t.advertise("/taskupdate/allocation")
        got = []
        t.subscribe("/taskupdate/new_task", got.append)
        # new_task readers request TRANSIENT_LOCAL, so a writer must offer it (ros2 topic pub --qos-durability)
        w = DataWriter(dp, Topic(dp, "rt/taskupdate/new_task", PlainString),
                       qos=Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.TransientLocal))
        r = DataReader(dp, Topic(dp, "rt/taskupdate/allocation", PlainString),
                       qos=Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.TransientLocal,
                               Policy.History.KeepLast(10)))
        t.publish("/taskupdate/allocation", '{"a": 1}')
        deadline = time.time() + 5
        plain = []
        while time.time() < deadline and not plain:
            plain = [s.data for s in r.take(N=10)]
            time.sleep(0.05)
        assert plain == ['{"a": 1}']
        deadline = time.time() + 5
        while time.time() < deadline and not got:
            w.write(PlainString(data="hello"))
            t.spin(timeout=0.1)
        assert got and got[0] == "hello"
        # endpoint and participant USER_DATA carry the ROS 2 type hash; the type name is ROS's
        pubs = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
        parts = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
        deadline = time.time() + 5
        mine, pud = None, []
        while time.time() < deadline and (mine is None or not pud):
            for s in pubs.take(N=50):
                if s.topic_name == "rt/taskupdate/allocation" and s.participant_key != dp.guid:
                    mine = s
            pud += [p.qos[Policy.Userdata] for p in parts.take(N=50) if p.key != dp.guid]
            time.sleep(0.05)
        assert mine is not None and mine.type_name == "std_msgs::msg::dds_::String_"
        assert mine.qos[Policy.Userdata].data == USER_DATA
        assert mine.qos[Policy.Durability] == Policy.Durability.TransientLocal
        assert any(u is not None and u.data == USER_DATA for u in pud)
    finally:
        t.shutdown()


def test_worker_does_not_block_callbacks(domain):
    t = DdsTransport("w")
    try:
        ticks, done = [], []
        t.create_timer(0.05, lambda: ticks.append(time.monotonic()))
        t.run_in_worker(lambda: time.sleep(0.6) or "ok", lambda r, e: done.append(r))
        assert spin_until(t, lambda: bool(done), timeout=3)
        assert done == ["ok"] and len(ticks) >= 8
    finally:
        t.shutdown()


def test_domain_isolation(domain, monkeypatch):
    a = DdsTransport("a")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(other_domain(domain)))  # (no other xdist worker's: dds_domain.py)
    b = DdsTransport("b")
    try:
        got = []
        b.subscribe("/tu/allocation", got.append)
        a.publish("/tu/allocation", "x")
        b.spin(timeout=1.0)
        assert got == []
    finally:
        a.shutdown()
        b.shutdown()


def test_samples_are_xcdr1(domain):
    """ROS readers reject XCDR2: the writer's QoS says XCDR1 and the serialized header is CDR (0x0001 LE)."""
    from taskupdate_ros.transport.base import qos_for
    from taskupdate_ros.transport.dds import dds_qos
    from taskupdate_ros.transport.std_msgs_string import String_

    q = dds_qos(qos_for("/x/token"), writer=True)
    assert q[Policy.DataRepresentation] == Policy.DataRepresentation(use_cdrv0_representation=True)
    assert String_(data="x").serialize()[:2] in (b"\x00\x01", b"\x00\x00")  # CDR_LE / CDR_BE, not XCDR2 (0x0006+)


def test_cyclonedds_uri_is_honoured(tmp_path):
    """A broken CYCLONEDDS_URI stops the transport with a clear one-line error (so it is read), exit 2."""
    import subprocess
    import sys

    env = dict(os.environ, CYCLONEDDS_URI=(tmp_path / "missing.xml").as_uri(), ROS_DOMAIN_ID="7")
    out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "watch", "--once", "--duration", "1",
                          "--transport", "dds"], env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and "cannot start Cyclone DDS on domain 7" in out.stderr
    assert "missing.xml" in out.stderr


def test_a_writer_that_sends_forged_samples_is_quarantined_and_others_are_not(domain):
    """Samples whose callback calls reject_sample charge their DDS writer: after QUARANTINE_AFTER of them the
    writer's later samples reach no callback, while another writer on the same topic is heard as before."""
    from taskupdate_ros.transport import dds as dds_mod

    t = DdsTransport("victim")
    got: list[str] = []

    def on(data: str) -> None:
        got.append(data)
        if data.startswith("bad"):
            t.reject_sample("bad_signature")

    t.subscribe("/tu/robot_state", on)
    dp = DomainParticipant(domain)
    topic = Topic(dp, "rt/tu/robot_state", PlainString)
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(1000))
    bad, good = DataWriter(dp, topic, qos=qos), DataWriter(dp, topic, qos=qos)
    try:
        assert spin_until(t, lambda: len(bad.get_matched_subscriptions()) > 0 and
                          len(good.get_matched_subscriptions()) > 0)
        n = dds_mod.QUARANTINE_AFTER
        for i in range(n):
            bad.write(PlainString(data=f"bad{i}"))
        assert spin_until(t, lambda: sum(d.startswith("bad") for d in got) == n)
        for i in range(20):  # (robot_state readers keep the last 50)
            bad.write(PlainString(data=f"bad-late{i}"))
            good.write(PlainString(data=f"good{i}"))
        assert spin_until(t, lambda: sum(d.startswith("good") for d in got) == 20)
        t.spin(timeout=0.3)
        assert not [d for d in got if d.startswith("bad-late")]  # dropped unread
        assert t.quarantined_samples == 20
    finally:
        t.shutdown()


def test_only_mentioning_skips_the_samples_that_do_not_name_the_callback(domain):
    """The raft topic's answers to the leader are not decoded by the other robots (issue 23, item 3): a callback
    given ``only_mentioning`` gets only the samples with its quoted name; one without gets all of them."""
    a, b = DdsTransport("a"), DdsTransport("b")
    try:
        r1, r10, everything = [], [], []
        b.subscribe("/tu/raft", r1.append)
        b.only_mentioning("/tu/raft", r1.append, "robot1")
        b.subscribe("/tu/raft", r10.append)
        b.only_mentioning("/tu/raft", r10.append, "robot10")
        a.advertise("/tu/raft")
        time.sleep(0.3)
        texts = ['{"msgs":[{"dst":"robot1"}]}', '{"msgs":[{"dst":"robot10"}]}', '{"msgs":[{"dst":"robot2"}]}',
                 'not json but "robot1"']
        for text in texts:
            a.publish("/tu/raft", text)
        assert spin_until(b, lambda: len(r1) >= 2 and len(r10) >= 1)
        b.spin(timeout=0.3)
        assert r1 == [texts[0], texts[3]] and r10 == [texts[1]]  # ("robot1" is not in "robot10")
        b.subscribe("/tu/raft", everything.append)  # a callback without a name: nothing is skipped
        for text in texts:
            a.publish("/tu/raft", text)
        assert spin_until(b, lambda: len(everything) >= 4)
        assert everything == texts and r1 == [texts[0], texts[3]] * 2 and r10 == [texts[1]] * 2
    finally:
        a.shutdown()
        b.shutdown()


def test_publish_to_reaches_only_the_inbox_reader_once_it_is_matched(domain):
    """A message for one robot (a follower's answer to the log's leader) goes to that robot's inbox topic, so DDS
    hands it to that robot's participant alone, not to every robot's (issue 23, item 3); while no reader is matched
    on the inbox (discovery, or a robot that has none), it goes on the team topic, which every robot reads."""
    leader, follower, other = DdsTransport("leader"), DdsTransport("follower"), DdsTransport("other")
    try:
        at_leader, at_other = [], []
        for cb, t in ((at_leader.append, leader), (at_other.append, other)):
            t.subscribe("/tu/raft", cb)
        leader.subscribe("/tu/leader/raft", at_leader.append)
        follower.advertise("/tu/raft")
        deadline = time.monotonic() + 5.0
        while follower.matched_subscriptions("/tu/raft") < 2 and time.monotonic() < deadline:
            follower.spin(timeout=0.05)
        follower.publish_to("/tu/raft", "/tu/nobody/raft", "unmatched")  # no reader there: the team topic
        assert spin_until(other, lambda: "unmatched" in at_other) and spin_until(leader, lambda: "unmatched" in
                                                                                  at_leader)
        while not follower.matched_subscriptions("/tu/leader/raft") and time.monotonic() < deadline:
            follower.spin(timeout=0.05)
        for i in range(5):
            follower.publish_to("/tu/raft", "/tu/leader/raft", f"answer{i}")
        assert spin_until(leader, lambda: sum(d.startswith("answer") for d in at_leader) == 5)
        other.spin(timeout=0.5)
        assert at_other == ["unmatched"]  # the answers never reached the other robot's participant
        assert at_leader == ["unmatched"] + [f"answer{i}" for i in range(5)]  # each once
    finally:
        for t in (leader, follower, other):
            t.shutdown()


def test_a_full_participant_index_space_is_named_in_the_error(tmp_path):
    """Under ParticipantIndex auto, Cyclone refuses a participant past MaxAutoParticipantIndex with a non-specific
    error ("60 of 100 processes up" in bench/team_idle.py was that, not the load): the command's one line says what
    bounds it.  A raw cyclonedds participant (no project code) holds the one index of a configuration with
    MaxAutoParticipantIndex 1."""
    import subprocess
    import sys

    one = tmp_path / "one_index.xml"
    one.write_text(CONFIG.read_text().replace("<MaxAutoParticipantIndex>120<", "<MaxAutoParticipantIndex>1<"))
    assert "<MaxAutoParticipantIndex>1<" in one.read_text()  # (N admits N participants: indices 0 .. N-1)
    d = other_domain(pick_domain())  # (the worker's own domain may hold this process's participants: index 0)
    env = {**os.environ, "CYCLONEDDS_URI": one.as_uri(), "ROS_DOMAIN_ID": str(d)}
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom cyclonedds.domain import "
                               f"DomainParticipant\np = DomainParticipant({d})\nprint('up', flush=True)\n"
                               "time.sleep(60)"], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "up"
        out = subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "status", "--transport", "dds"],
                             env=env, capture_output=True, text=True, timeout=60, cwd=CONFIG.parents[1])
        lines = [x for x in out.stderr.splitlines() if x.startswith("taskupdate: error:")]
        assert out.returncode == 2 and len(lines) == 1, (out.returncode, out.stderr)
        assert f"at most 1 DDS processes can join domain {d} on this host" in lines[0], lines[0]
        assert "MaxAutoParticipantIndex" in lines[0] and "Traceback" not in out.stderr
    finally:
        holder.kill()
        holder.wait()


def _paced(t, topic, n, gap, log):
    """Publish ``n`` samples on ``topic`` from a thread of its own, ``gap`` s apart, each carrying its send time."""
    import threading

    def run():
        for i in range(n):
            t.publish(topic, f"{time.monotonic():.6f} {i}")
            log.append(i)
            time.sleep(gap)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def _batches(got, gap=0.003):
    """Sizes of the runs of callbacks less than ``gap`` s apart: the samples one round of the loop handed out."""
    sizes = []
    last = None
    for at, _sent in got:
        if last is not None and at - last < gap:
            sizes[-1] += 1
        else:
            sizes.append(1)
        last = at
    return sizes


def test_heartbeats_are_taken_in_batches_within_their_delay_and_tokens_at_once(domain):
    """robot_state declares a receive_delay (kinds.py): its samples do not wake the loop, they are taken together,
    at most that late; events and token, which declare none, are taken as they arrive, also while heartbeats wait
    (issue 23 item 3).  Samples 20 ms apart from another process's writer: heartbeats come in runs of several per
    round of the loop, events one by one."""
    from taskupdate_ros.kinds import KINDS

    delay = KINDS["robot_state"].receive_delay
    assert delay > 0 and KINDS["token"].receive_delay == 0 == KINDS["raft"].receive_delay
    a, b = DdsTransport("a"), DdsTransport("b")
    beats, events, tokens = [], [], []

    def on(into):
        return lambda data: into.append((time.monotonic(), float(data.split()[0])))

    try:
        for topic, into in (("/tu/robot_state", beats), ("/tu/events", events), ("/tu/token", tokens)):
            b.subscribe(topic, on(into))
            a.advertise(topic)
        assert spin_until(b, lambda: all(a.matched_subscriptions(f"/tu/{k}") for k in ("robot_state", "events",
                                                                                           "token")))
        sent = []
        th = _paced(a, "/tu/robot_state", 60, 0.02, sent)  # 1.2 s of heartbeats alone
        assert spin_until(b, lambda: len(beats) >= 60, timeout=10)
        th.join()
        sizes = _batches(beats)
        late = max(at - t for at, t in beats)
        # several per round (at 20 ms apart, one round per ~delay: about 12), none later than the delay and a round
        # (0.15 s of slack on a shared machine)
        assert sum(sizes) / len(sizes) >= 4, sizes
        assert late <= delay + 0.15, late
        th = _paced(a, "/tu/events", 30, 0.02, sent)  # the same pace on a topic without a delay: one by one
        assert spin_until(b, lambda: len(events) >= 30, timeout=10)
        th.join()
        assert sum(_batches(events)) / len(_batches(events)) < 1.5, _batches(events)
        beats.clear()
        th = _paced(a, "/tu/robot_state", 100, 0.02, sent)  # heartbeats waiting, tokens now and then
        time.sleep(0.05)
        for k in range(8):
            a.publish("/tu/token", f"{time.monotonic():.6f} {k}")
            assert spin_until(b, lambda k=k: len(tokens) > k, timeout=5)
            b.spin(timeout=0.2)
        assert spin_until(b, lambda: not th.is_alive() and len(beats) >= 100, timeout=10)
        lag = sorted(at - t for at, t in tokens)
        assert lag[len(lag) // 2] < 0.05 and lag[-1] < delay, lag  # at once, not at the heartbeats' pace
        assert max(at - t for at, t in beats) <= delay + 0.15
    finally:
        a.shutdown()
        b.shutdown()


@pytest.mark.exclusive  # (timer gaps measured: alone under pytest-xdist)
def test_a_heartbeat_flood_neither_starves_the_other_topics_nor_delays_the_timers(domain):
    """The batched reader keeps the loop's fairness rules (ROUND_BUDGET_S, TAKE_BATCH): while a writer sends 4,000
    heartbeats a second to a callback that costs 0.5 ms each (twice what the loop can do), a 50 ms timer keeps its
    pace (late by at most the round's budget and one batch's callbacks) and another writer's tokens are delivered at
    once; the flood is taken meanwhile, not left for the end.
    (Paced: a flood as fast as the writer can send fills the middleware's receive path, and tokens then wait there,
    before any reader, with or without batching.)"""
    import threading

    from taskupdate_ros.transport import dds as dds_mod

    a, b, c = DdsTransport("a"), DdsTransport("b"), DdsTransport("c")
    beats, tokens, ticks = [], [], []

    def on_beat(data):
        end = time.perf_counter() + 0.0005
        while time.perf_counter() < end:
            pass
        beats.append(time.monotonic())

    stop = threading.Event()

    def flood():
        while not stop.is_set():
            for _ in range(40):
                a.publish("/tu/robot_state", "x" * 200)
            time.sleep(0.01)

    try:
        b.subscribe("/tu/robot_state", on_beat)
        b.subscribe("/tu/token", lambda data: tokens.append(time.monotonic() - float(data)))
        a.advertise("/tu/robot_state")
        c.advertise("/tu/token")
        assert spin_until(b, lambda: a.matched_subscriptions("/tu/robot_state") and
                          c.matched_subscriptions("/tu/token"))
        b.create_timer(0.05, lambda: ticks.append(time.monotonic()))
        th = threading.Thread(target=flood, daemon=True)
        th.start()
        b.spin(timeout=0.5)
        n0 = len(beats)
        for _ in range(8):
            c.publish("/tu/token", f"{time.monotonic():.6f}")
            b.spin(timeout=0.3)
        stop.set()
        th.join()
        during = [t for t in ticks if t > ticks[0] + 0.5]
        gaps = [y - x for x, y in zip(during, during[1:], strict=False)]
        assert len(beats) - n0 > 2000, len(beats) - n0  # the flood kept the loop busy meanwhile
        # the budget is checked after each batch: a timer waits at most a round's budget and one batch's callbacks
        # (TAKE_BATCH x 0.5 ms = 128 ms) past its period (0.1 s more: a shared machine); the flood's writer is a
        # thread of this process, which takes the GIL from the busy callbacks every switch interval, so one batch
        # may take up to about twice its callbacks' time (0.325 s seen in a fresh-clone CI run at -n 2, against
        # 0.303 for one batch); taking the flood whole (TAKE_MAX a round) would hold the timer for seconds
        one_batch = dds_mod.TAKE_BATCH * 0.0005
        assert max(gaps) < 0.05 + dds_mod.ROUND_BUDGET_S + 2 * one_batch + 0.1, max(gaps)
        assert len(tokens) == 8 and sorted(tokens)[4] < 0.1, tokens
    finally:
        a.shutdown()
        b.shutdown()
        c.shutdown()
