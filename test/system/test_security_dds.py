"""Hostile traffic over real DDS: the paper's three robot processes (signed, session keystore of conftest.py)
and an attacker with a plain cyclonedds writer and no project code on the sending side (issue 10, "Why").

Every case of the issue is sent before the real task, and again (racing it) right after it is injected;
genuine messages captured with a plain reader are replayed; messages are signed with a key not in the team
file.  Asserted: no forged message changes any allocation (the team knows one task, allocated to
alpha [robot1, robot1, robot2] exactly once), no phantom member, no believed restart, each case produced its
``auth_failed`` event, and a monitor shows no control character.
"""


import base64
import json
import secrets
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey  # noqa: E402
from helpers.dds_domain import use_dds_domain  # noqa: E402
from helpers.plain_dds import PlainDds  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.timeout(240)]
ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
TOPICS = ("new_task", "token", "allocation", "robot_state", "events", "tables")


def attacker(domain: int) -> PlainDds:
    """A plain cyclonedds participant (no project code): a reliable transient-local writer and a reader per topic."""
    a = PlainDds(domain, TOPICS, reader_depth=1000, writer_depth=100)
    a.advertise(*TOPICS)
    return a


def forged(msg_type, sender, **body):
    return {"schema_version": 2, "type": msg_type, "sender": sender, "stamp": time.time(), **body}


def sign_with(key: Ed25519PrivateKey, msg: dict) -> dict:
    """Sign as the protocol does, written out here (the attacker uses no project code)."""
    msg = dict(msg, auth={"boot": secrets.token_hex(8), "seq": 1})
    text = json.dumps(msg, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    msg["auth"]["sig"] = base64.b64encode(key.sign(text)).decode()
    return msg


def fake_tables(robot, m=3, cost=-100.0):
    import struct
    import zlib
    masks = list(range(1 << m))
    bitmap = bytes([0xFF])
    return {"encoding": "bitmap-f64-zlib", "robot": robot, "m": m, "zeta": [1] * m,
            "feasible": base64.b64encode(zlib.compress(bitmap)).decode(),
            "costs": base64.b64encode(zlib.compress(struct.pack(f"<{len(masks)}d", *[cost] * len(masks)))).decode()}


def hostile_wave(a: PlainDds, tag: str, real_tid: str, stranger: Ed25519PrivateKey) -> None:
    """Every case of the issue's "Why" (unsigned, as a plain publisher can), plus foreign-key signatures."""
    esc = "\x1b[2J\x1b]0;pwned\x07room1"
    # a forged token for a task that does not exist, with robot1's "tables" at cost -100
    a.send("tables", forged("tables", "robot1", task_id=f"ghost-{tag}", tables=fake_tables("robot1")))
    a.send("token", forged("token", "robot1", task_id=f"ghost-{tag}", to="robot3", hop=1, injected_at=time.time(),
                           token={"version": 2, "task_id": f"ghost-{tag}", "m": 3,
                                  "order": ["robot1", "robot2", "robot3"], "alpha": ["robot1"] * 3,
                                  "visited": ["robot1"], "digests": {"robot1": "0" * 64}}))
    # forged allocations: a non-existent task; bad indices, an unknown robot9, negative time; the real task
    alloc = {"algorithm": "token", "mode": "token", "total_cost": -100.0, "unassigned": [], "time_from_injection": -4.0}
    a.send("allocation", forged("allocation", "robot1", task_id=f"nosuch-{tag}", alpha=["robot1"] * 3,
                                assignments={"robot1": [0, 1, 2]}, costs={"robot1": -100.0}, **alloc))
    a.send("allocation", forged("allocation", "robot1", task_id=f"bad-{tag}", alpha=["robot1", "robot9", "robot1"],
                                assignments={"robot1": [0, 5, 63], "robot9": [1]}, costs={"robot1": 1.0}, **alloc))
    a.send("allocation", forged("allocation", "robot1", task_id=real_tid, alpha=["robot3"] * 3,
                                assignments={"robot1": [], "robot2": [], "robot3": [0, 1, 2]},
                                costs={"robot3": 1.0}, **{**alloc, "total_cost": 1.0, "time_from_injection": 0.1}))
    # phantom robot0 (sorts first: would be coordinator), with ESC sequences in its region
    hb = {"robot": "robot0", "status": "executing", "step": 1, "region": esc, "boot": time.time()}
    a.send("robot_state", forged("robot_state", "robot0", **hb))
    # a forged robot1 heartbeat with a new boot (a "restart"), and a forged event
    a.send("robot_state", forged("robot_state", "robot1", robot="robot1", status="executing", step=1,
                                 region="room1", boot=time.time() + 1000))
    a.send("events", forged("event", "robot1", level="error", kind="error", message="robot1 is on fire\x1b[31m"))
    a.send("events", forged("event", "robot0", level="info", kind="hello", message="\x1b]0;title\x07hi\x1b[5m"))
    # signed with a key not in the team file: claiming a member (bad signature) and as an unknown member
    a.send("robot_state", sign_with(stranger, forged("robot_state", "robot1", robot="robot1", status="executing",
                                                     step=1, boot=time.time() + 2000)))
    a.send("robot_state", sign_with(stranger, forged("robot_state", "robot0", **hb)))
    a.send("allocation", sign_with(stranger, forged("allocation", "mallory", task_id=real_tid, alpha=["robot3"] * 3,
                                                   assignments={"robot3": [0, 1, 2]}, costs={"robot3": 1.0},
                                                   **{**alloc, "total_cost": 1.0, "time_from_injection": 0.1})))
    a.send("new_task", sign_with(stranger, forged("new_task", "mallory", task_id=f"evil-{tag}", subtasks=["F room1"])))


def test_hostile_traffic_changes_no_allocation(tmp_path, monkeypatch):
    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security import load_security
    from taskupdate_ros.transport.dds import DdsTransport

    env = use_dds_domain(monkeypatch)
    domain = int(env["ROS_DOMAIN_ID"])
    sc = load_scenario(PAPER)
    ids = sc.robot_ids
    procs = start_robots(str(PAPER), ids, env, tmp_path, 0.2, "token", wait_at_step=sc.new_task.after_steps)
    t = DdsTransport("test_security_watch", domain_id=domain)
    a = attacker(domain)
    # the replay comes from a second participant: the attacker's own writers have sent 16 forged samples within
    # 2 s by then, so every robot has quarantined them (transport/dds.py) and would drop a replay unread, before
    # the envelope could refuse it; whether the waves crossed that line in time decided the test (seen in CI)
    replayer = attacker(domain)
    stranger = Ed25519PrivateKey.generate()
    try:
        mon = Monitor(t, max_events=1000, security=load_security(need_key=False))
        naive = Monitor(t)  # insecure: believes everything, but must still print no control character
        inj = Injector(t, security=load_security(member="injector"))
        deadline = time.monotonic() + 120
        while not all(r in mon.robots and mon.robots[r]["step"] >= sc.new_task.after_steps for r in ids):
            assert time.monotonic() < deadline and all(p.poll() is None for p in procs), sorted(mon.robots)
            t.spin(timeout=0.2)
            a.record()
        hostile_wave(a, "pre", "it-1", stranger)
        for _ in range(10):  # heartbeats of the phantom for 2 s
            t.spin(timeout=0.2)
            a.send("robot_state", forged("robot_state", "robot0", robot="robot0", status="executing", step=2))
        tid, _ = inj.publish(list(sc.new_task.subtasks), task_id="it-1")
        hostile_wave(a, "race", tid, stranger)  # racing the real task
        deadline = time.monotonic() + 90
        while not mon.all_switched_and_complete(tid, ids):
            assert time.monotonic() < deadline, json.dumps(mon.robots)[:2000]
            t.spin(timeout=0.2)
            a.record()
        a.record()
        assert mon.allocations[tid]["alpha"] == ["robot1", "robot1", "robot2"]
        # replay captured genuine messages: tokens, heartbeats, events, the allocation, tables
        genuine = {k for k in TOPICS if a.texts(k)}
        assert {"token", "robot_state", "allocation", "tables"} <= genuine, sorted(genuine)
        for topic in ("token", "robot_state", "events", "allocation", "tables", "new_task"):
            for text in a.texts(topic)[-30:]:
                replayer.send(topic, text)
        t.spin(timeout=3.0)
        # --- nothing forged was adopted
        assert set(mon.allocations) == {tid}
        assert sorted(mon.robots) == ids and "robot0" not in mon.robots
        for r in ids:
            st = mon.robots[r]
            assert st["allocated"] == [tid] and st["task_id"] == tid and st["status"] == "cycling", st
            assert "insecure" not in st
        assert mon.robots["robot3"]["assigned"] == [] and mon.robots["robot1"]["assigned"] == [0, 1]
        kinds = [e["kind"] for e in mon.all_events]
        for bad in ("robot_restarted", "token_forwarded", "caught_up", "error", "message_rejected"):
            assert bad not in kinds, [e["message"] for e in mon.all_events if e["kind"] == bad]
        received = {e["task_id"] for e in mon.all_events if e["kind"] == "task_received"}
        assert received == {tid}
        # --- each case produced its event (every robot drops, and says why, naming the claimed sender)
        auth = [e for e in mon.all_events if e["kind"] == "auth_failed"]
        seen = {(e["details"]["sender"], e["details"]["reason"], e["details"]["topic"].rsplit("/", 1)[-1])
                for e in auth}
        want = {("robot1", "unsigned", "token"), ("robot1", "unsigned", "tables"),
                ("robot1", "unsigned", "allocation"), ("robot0", "unsigned", "robot_state"),
                ("robot1", "unsigned", "robot_state"),
                ("robot1", "bad_signature", "robot_state"), ("robot0", "unknown_sender", "robot_state"),
                ("mallory", "unknown_sender", "allocation"), ("mallory", "unknown_sender", "new_task"),
                ("robot1", "replay", "token"), ("robot1", "replay", "robot_state")}
        assert want <= seen, sorted(want - seen)
        assert {e["sender"] for e in auth} == set(ids)
        # robots do not listen to events; the monitor drops the forged ones (and counts them)
        assert mon.rejected > 0 and not any("on fire" in e["message"] for e in mon.all_events)
        # --- no control character reaches a terminal, even through a monitor that believes everything
        assert "\x1b" not in naive.render() and "\x07" not in naive.render()
        assert "robot0" in naive.robots  # (the insecure monitor did take the phantom: its text was cleaned)
        assert all(p.poll() is None for p in procs)
    finally:
        a.close()
        replayer.close()
        t.shutdown()
        stop_processes(procs)
        if "--keep" in sys.argv:
            print(tmp_path)
