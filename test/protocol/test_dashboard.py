"""The dashboard's server pieces without a browser: the state JSON, lost / rejoined robots, event numbering,
the inject checks and validation, the coalescing hub and its bounds, the HTTP guard and endpoints, and the
pump with a local team (allocation result on the page's state)."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.dashboard_util import FakePump, run_client

from taskupdate_ros.dashboard.hub import Hub, TooManyClients
from taskupdate_ros.dashboard.state import (
    MAX_INJECT_BODY,
    DashboardMonitor,
    DashboardState,
    InjectError,
    InjectRequest,
    check_formula,
    dumps,
    map_model,
    parse_check_request,
    parse_inject_request,
)
from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes import messages
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
NS = "/taskupdate"


@pytest.fixture(scope="module")
def paper():
    return load_scenario(PAPER)


class Wire:
    """An insecure publisher on a local bus, for robot_state and event messages."""

    def __init__(self, bus: LocalBus) -> None:
        self.t = LocalTransport("pub", bus)
        self.codec = messages.Codec(None, self.t.now)
        self.bus = bus

    def state(self, robot: str, **fields) -> None:
        fields = {"status": "executing", "step": 1, **fields}
        msg = messages.make("robot_state", robot, self.t.now(), robot=robot, **fields)
        self.t.publish(f"{NS}/robot_state", self.codec.encode("robot_state", msg))
        self.bus.run(duration=0.05)

    def event(self, message: str, level: str = "info", kind: str = "note") -> None:
        msg = messages.make("event", "robot1", self.t.now(), level=level, kind=kind, message=message)
        self.t.publish(f"{NS}/events", self.codec.encode("event", msg))
        self.bus.run(duration=0.05)


def test_map_model_of_the_paper(paper):
    m = map_model(paper)
    j = m.to_json()
    assert j["regions"] == ["room1", "room2", "room3", "room4", "room5"]
    assert j["positions"]["room3"] == [1.0, 2.0]
    assert ["room2", "room4", 1.5] in j["moves"]
    assert list(j["robots"]) == ["robot1", "robot2", "robot3"]
    assert "pull_lever" in j["atoms"] and "room5" in j["atoms"]
    assert all(c.startswith("#") and len(c) == 7 for c in j["palette"])
    empty = map_model(None)
    assert empty.atoms is None and empty.to_json()["regions"] == []


def test_snapshot_robots_plans_lost_and_rejoined(paper):
    bus = LocalBus()
    mon = DashboardMonitor(LocalTransport("dash", bus), NS)
    wire = Wire(bus)
    state = DashboardState(map_model(paper), lost_after=3.0)
    wire.state("robot1", region="room2", plan={"prefix": ["room2", "room3"], "cycle": ["room1", "room2"]},
               assigned=[0], satisfied=[], task_id="t1",
               consensus={"role": "leader", "term": 1, "leader": "robot1", "commit": 0, "reachable": 3, "team": 3,
                          "quorum": True})
    snap = state.snapshot(mon, mon.t.now())
    r = {x["id"]: x for x in snap["robots"]}
    assert r["robot1"]["sequencer"] and not r["robot2"].get("sequencer")  # its heartbeat says it leads the log
    assert [x["id"] for x in snap["robots"]] == ["robot1", "robot2", "robot3"]  # scenario order: the colours
    assert r["robot1"]["plan"] == {"prefix": ["room2", "room3"], "cycle": ["room1", "room2"]}
    assert r["robot1"]["status"] == "executing" and not r["robot1"]["lost"]
    assert r["robot2"]["status"] == "unknown" and r["robot2"]["region"] == "room1"  # its start region
    assert [x["colour"] for x in snap["robots"]] == [0, 1, 2]
    bus.schedule(5.0, lambda: None)  # the simulated clock moves only with events
    bus.run(duration=5.0)  # silent for longer than lost_after
    r = {x["id"]: x for x in state.snapshot(mon, mon.t.now())["robots"]}
    assert r["robot1"]["status"] == "lost" and r["robot1"]["wire_status"] == "executing"
    assert not r["robot1"]["sequencer"]  # a lost robot is not shown sequencing
    wire.state("robot1", region="room3")
    r = {x["id"]: x for x in state.snapshot(mon, mon.t.now())["robots"]}
    assert r["robot1"]["status"] == "executing" and r["robot1"]["rejoined"]
    wire.state("newbot", region="hall")  # not in the scenario: shown, next colour
    snap = state.snapshot(mon, mon.t.now())
    assert snap["robots"][-1]["id"] == "newbot" and snap["robots"][-1]["colour"] == 3
    assert snap["token"] is None
    mon.token = {"task_id": "t1", "to": "robot2", "alpha": [None], "hop": 1}  # a hand-over seen on the wire
    assert state.snapshot(mon, mon.t.now())["token"] == {"task_id": "t1", "to": "robot2", "alpha": [None], "hop": 1}
    assert json.loads(dumps(snap))["version"] == snap["version"]


def test_events_are_numbered_and_bounded():
    bus = LocalBus()
    mon = DashboardMonitor(LocalTransport("dash", bus), NS, history=3)
    wire = Wire(bus)
    for i in range(5):
        wire.event(f"e{i}")
    assert len(mon.history) == 3 and len(mon.all_events) == 0  # bounded; the Monitor keeps no list
    evs, gap = mon.events_after(0)
    assert [e["seq"] for e in evs] == [3, 4, 5] and gap
    evs, gap = mon.events_after(4)
    assert [e["message"] for e in evs] == ["e4"] and not gap
    assert mon.events_after(5) == ([], False)


def test_dumps_never_writes_nan():
    assert dumps({"a": float("inf"), "b": [float("nan"), 1.0]}) == '{"a":null,"b":[null,1.0]}'


def test_check_formula_column_and_propositions(paper):
    atoms = paper.all_atoms()
    bad = check_formula("F(room1 & )", atoms)
    assert not bad["ok"] and bad["column"] == 11 and "expected a formula" in bad["error"]
    unknown = check_formula("F(kitchen) & G !room2", atoms)
    assert not unknown["ok"] and unknown["unknown"] == ["kitchen"] and "'kitchen'" in unknown["error"]
    ok = check_formula("F(room3 & pull_lever)", atoms)
    assert ok["ok"] and ok["atoms"] == ["pull_lever", "room3"]
    assert check_formula("F(kitchen)", None)["ok"]  # no scenario: propositions are not checked
    assert not check_formula("   ", atoms)["ok"]
    assert "at most" in check_formula("F a" + " & F a" * 2000, None)["error"]


@pytest.mark.parametrize(("body", "expected"), [
    (b"\xff\xfe", "not UTF-8"),
    (b"{", "not JSON"),
    (b"[1, 2]", "expected a JSON object, got list"),
    (b'{"subtasks": "F a"}', "subtasks must be a list"),
    (b'{"subtasks": [1]}', "subtasks must be a list"),
    (b'{"subtasks": ["  "]}', "at least one sub-task"),
    (b'{"subtasks": ["F room1"], "extra": 1}', "unknown field 'extra'"),
    (b'{"subtasks": ["F room1"], "mode": "fast"}', "mode must be one of token, token+optimal"),
    (b'{"subtasks": ["F room1"], "task_id": "/bad"}', "task_id"),
    (b'{"subtasks": ["F room1"], "task_id": 5}', "task_id: expected a string"),
    (b'{"subtasks": ["F(room1 & )"]}', "sub-task 0: LTL syntax error at column 11"),
    (b'{"subtasks": ["F room1", "F kitchen"]}', "sub-task 1: proposition 'kitchen'"),
    (json.dumps({"subtasks": ["F room1"] * 17}).encode(), "at most 16"),
    (b" " * (MAX_INJECT_BODY + 1), "at most 65536"),
])
def test_inject_request_errors_are_one_line(paper, body, expected):
    with pytest.raises(InjectError) as info:
        parse_inject_request(body, paper.all_atoms())
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_inject_request_accepted(paper):
    req = parse_inject_request(json.dumps({"subtasks": [" F(room3 & pull_lever) ", ""], "mode": "token",
                                           "task_id": "op-1"}).encode(), paper.all_atoms())
    assert req == InjectRequest(["F(room3 & pull_lever)"], "token", "op-1")
    assert parse_inject_request(b'{"subtasks": ["F room1"], "mode": null}', None).mode is None
    assert parse_check_request(b'{"subtasks": ["F(", ""]}') == ["F(", ""]


# --------------------------------------------------------------------------- hub


def test_hub_coalesces_for_a_slow_client():
    async def main():
        hub = Hub({"map": {}}, send_timeout=5.0)
        sent: list[str] = []
        gate = asyncio.Event()

        async def slow_send(text: str) -> None:
            sent.append(text)
            if len(sent) == 2:  # the first update blocks until the gate opens
                await gate.wait()

        task = asyncio.ensure_future(hub.serve(slow_send))
        await asyncio.sleep(0)
        hub.post(1, '{"version":1}', [{"seq": 1}])
        await asyncio.sleep(0.01)
        for v in range(2, 50):  # the client is stuck: nothing queues up per update
            hub.post(v, json.dumps({"version": v}), [{"seq": v}])
        await asyncio.sleep(0.01)
        assert len(sent) == 2
        gate.set()
        await asyncio.sleep(0.05)
        task.cancel()
        return hub, sent

    hub, sent = asyncio.run(main())
    assert json.loads(sent[0])["type"] == "hello"
    assert len(sent) == 3  # hello, version 1, then straight to the latest
    last = json.loads(sent[2])
    assert last["state"] == {"version": 49} and [e["seq"] for e in last["events"]] == list(range(2, 50))
    assert not hub.clients


def test_hub_drops_a_client_that_does_not_read_and_bounds_history():
    async def main():
        hub = Hub({}, send_timeout=0.05, history=10, max_clients=1)

        async def stuck(text: str) -> None:
            if text.startswith('{"type":"update"'):
                await asyncio.sleep(3600)

        task = asyncio.ensure_future(hub.serve(stuck))
        await asyncio.sleep(0)
        with pytest.raises(TooManyClients):
            await hub.serve(stuck)
        for v in range(1, 100):
            hub.post(v, "{}", [{"seq": v}])
        with pytest.raises(asyncio.TimeoutError):
            await task
        return hub

    hub = asyncio.run(main())
    assert hub.dropped == 1 and not hub.clients and len(hub.events) == 10


def test_hub_gap_for_a_client_that_fell_behind_the_history():
    hub = Hub({}, history=3)
    from taskupdate_ros.dashboard.hub import Client

    async def main():
        c = Client(seq=1, version=1)
        hub.post(6, "{}", [{"seq": s} for s in range(2, 7)])
        frame = json.loads(hub.frame_for(c) or "null")
        assert frame["gap"] and [e["seq"] for e in frame["events"]] == [4, 5, 6]
        assert hub.frame_for(c) is None  # up to date
        fresh = Client()
        assert not json.loads(hub.frame_for(fresh) or "null")["gap"]  # a new page simply starts here

    asyncio.run(main())


# --------------------------------------------------------------------------- pump and server


def make_team_pump(local_team):
    from taskupdate_ros.dashboard.pump import Pump

    team = local_team({"robot1": {"": 1, "0": 2}, "robot2": {"": 1, "0": 3}})
    frames: list[tuple[int, str, list]] = []
    pump = Pump(LocalTransport("dash", team.bus), NS, map_model(None), team.security(None),
                team.security("injector"), lambda v, text, ev: frames.append((v, text, ev)))
    return team, pump, frames


def test_pump_injects_and_shows_the_allocation(local_team):
    team, pump, frames = make_team_pump(local_team)
    results = []
    pump.submit(InjectRequest(["F a"], None, "dash-1"), lambda tid, err: results.append((tid, err)))
    pump._handle_requests()
    assert results == [("dash-1", None)]
    assert team.run(lambda: "dash-1" in pump.mon.allocations and any(
        e["kind"] == "allocation_published" for _, e in pump.mon.history), duration=30)
    pump.frame()
    state = json.loads(frames[-1][1])
    inj = state["injections"][0]
    assert inj["task_id"] == "dash-1" and inj["status"] == "allocated"
    assert inj["allocation"]["alpha"] == team.mon.allocations["dash-1"]["alpha"]
    assert state["allocations"][0]["task_id"] == "dash-1"
    assert {r["id"] for r in state["robots"]} == {"robot1", "robot2"}
    assert any(e["kind"] == "allocation_published" for e in frames[-1][2])


def test_pump_queue_is_bounded_and_read_only_refuses(local_team):
    from taskupdate_ros.dashboard.pump import Pump

    team, pump, _ = make_team_pump(local_team)
    for _ in range(pump.requests.maxsize):
        pump.submit(InjectRequest(["F a"]), lambda *a: None)
    with pytest.raises(InjectError, match="too many injections in flight"):
        pump.submit(InjectRequest(["F a"]), lambda *a: None)
    ro = Pump(LocalTransport("ro", team.bus), NS, map_model(None), None, None, lambda *a: None)
    with pytest.raises(InjectError, match="read-only"):
        ro.submit(InjectRequest(["F a"]), lambda *a: None)


def test_pump_thread_paces_a_local_transport():
    from taskupdate_ros.dashboard.pump import Pump

    frames = []
    pump = Pump(LocalTransport("dash", LocalBus()), NS, map_model(None), None, None,
                lambda v, text, ev: frames.append(v), batch=0.05, keepalive=0.2)
    pump.start()
    import time

    time.sleep(0.7)
    pump.stop()
    assert not pump.alive and pump.error is None
    assert 2 <= len(frames) <= 10  # a first frame, then keep-alives: not a busy loop


aiohttp = pytest.importorskip("aiohttp")


def test_server_guard_and_endpoints():
    async def fn(client, hub, pump):
        out = {}
        r = await client.get("/")
        page = await r.text()
        out["csp"] = r.headers["Content-Security-Policy"]
        out["token_in_page"] = 'content="tok"' in page
        out["no_token"] = (await client.post("/api/check", json={"subtasks": ["F a"]})).status
        out["cross_origin"] = (await client.post("/api/check", json={"subtasks": ["F a"]},
                                                 headers={"X-Taskupdate-Token": "tok",
                                                          "Origin": "http://evil.example"})).status
        hdr = {"X-Taskupdate-Token": "tok"}
        r = await client.post("/api/check", json={"subtasks": ["F(room1 & )", "F room1"]}, headers=hdr)
        out["check"] = await r.json()
        r = await client.post("/api/inject", data="F room1", headers={**hdr, "Content-Type": "text/plain"})
        out["wrong_type"] = (r.status, await r.json())
        r = await client.post("/api/inject", data=b"x" * (MAX_INJECT_BODY + 10),
                              headers={**hdr, "Content-Type": "application/json"})
        out["too_big"] = r.status
        r = await client.post("/api/inject", json={"subtasks": ["F kitchen"]}, headers=hdr)
        out["bad_atom"] = (r.status, await r.json())
        r = await client.post("/api/inject", json={"subtasks": ["F room1"], "mode": "token"}, headers=hdr)
        out["ok"] = (r.status, await r.json(), pump.got)
        out["static"] = (await client.get("/static/app.js")).status, (await client.get("/static/../setup.py")).status
        ws = await client.ws_connect("/ws?token=tok")
        hello = json.loads((await ws.receive()).data)
        hub.post(1, '{"version":1}', [{"seq": 1, "message": "<b>x</b>"}])
        update = json.loads((await ws.receive()).data)
        await ws.close()
        out["ws"] = (hello["type"], update["state"], update["events"][0]["message"])
        out["ws_no_token"] = (await client.get("/ws")).status
        return out

    out = run_client(fn, "operator", load_scenario(PAPER))
    assert "script-src 'self'" in out["csp"] and "unsafe-inline" not in out["csp"]
    assert out["token_in_page"]
    assert out["no_token"] == 403 and out["cross_origin"] == 403
    res = out["check"]["results"]
    assert res[0]["column"] == 11 and res[1]["ok"]
    assert out["wrong_type"][0] == 400 and "application/json" in out["wrong_type"][1]["error"]
    assert out["too_big"] in (400, 413)
    assert out["bad_atom"][0] == 400 and "'kitchen'" in out["bad_atom"][1]["error"]
    status, body, got = out["ok"]
    assert status == 200 and body["task_id"] == "task-x" and got == [InjectRequest(["F room1"], "token", None)]
    assert out["static"] == (200, 404)
    assert out["ws"] == ("hello", {"version": 1}, "<b>x</b>")  # sent as data; the page renders it as text
    assert out["ws_no_token"] == 403


def test_server_read_only_and_host_check():
    async def fn(client, hub, pump):
        r = await client.post("/api/inject", json={"subtasks": ["F room1"]}, headers={"X-Taskupdate-Token": "tok"})
        return r.status, await r.json(), pump.got

    status, body, got = run_client(fn, None, load_scenario(PAPER))
    assert status == 403 and "read-only" in body["error"] and got == []

    async def host(client, hub, pump):
        r = await client.get("/")
        return r.status, await r.json()

    status, body = run_client(host, None, load_scenario(PAPER), ["127.0.0.1:1"])  # a rebinding page's Host
    assert status == 421 and "unexpected Host" in body["error"]


def test_loopback_detection():
    from taskupdate_ros.dashboard.server import allowed_hosts, is_loopback

    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost") and is_loopback("127.0.0.2")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("example.org")
    assert allowed_hosts("127.0.0.1", 8080)[0] == "127.0.0.1:8080" and allowed_hosts("0.0.0.0", 1) is None


def cli(*args):
    return subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "dashboard", *args],
                          capture_output=True, text=True, timeout=60)


def test_cli_bad_input_is_one_line(tmp_path):
    out = cli("--port", "70000")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "--port" in out.stderr
    out = cli(str(tmp_path / "missing.yaml"), "--insecure", "--transport", "local")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "missing.yaml" in out.stderr
    assert "dashboard" in subprocess.run([sys.executable, "-m", "taskupdate_ros.cli.main", "--help"],
                                         capture_output=True, text=True).stdout


def test_a_durable_duplicate_is_not_counted_as_rejected():
    """The transient-local new_task reaches the monitor twice (its writer and a late reader's replay): shown once,
    not counted as a message that failed authentication."""
    from taskupdate_ros.security import Security, generate_team

    team, keys = generate_team(["robot1"], ["operator"])
    bus = LocalBus()
    mon = DashboardMonitor(LocalTransport("dash", bus), NS, security=Security.in_memory(team, keys, None))
    pub = LocalTransport("op", bus)
    codec = messages.Codec(Security.in_memory(team, keys, "operator"), pub.now)
    text = codec.encode("new_task", messages.make("new_task", "operator", pub.now(), task_id="t1",
                                                   subtasks=["F room1"]))
    for _ in range(2):
        pub.publish(f"{NS}/new_task", text)
        bus.run(duration=0.1)
    assert list(mon.tasks) == ["t1"] and mon.rejected == 0
    forged = json.loads(codec.encode("new_task", messages.make("new_task", "operator", pub.now(), task_id="t2",
                                                               subtasks=["F room2"])))
    forged["subtasks"] = ["F room3"]  # changed after signing
    pub.publish(f"{NS}/new_task", json.dumps(forged))
    bus.run(duration=0.1)
    assert mon.rejected == 1 and list(mon.tasks) == ["t1"]


def test_a_stuck_page_is_dropped_and_disconnected():
    """A websocket client that never reads (a raw socket, small receive buffer): once the server's sends back up
    it is dropped within the send timeout and its connection closed; a second page still gets updates."""
    import base64
    import socket

    from aiohttp.test_utils import TestClient, TestServer

    from taskupdate_ros.dashboard.server import make_app

    async def main():
        hub = Hub({"map": {}}, send_timeout=0.3)
        app = make_app(hub, FakePump("task-x"), "tok", None, map_model(None), None)
        server = TestServer(app)
        async with TestClient(server) as client:
            loop = asyncio.get_running_loop()
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.setblocking(False)
            await loop.sock_connect(sock, (server.host, server.port))
            key = base64.b64encode(b"0123456789abcdef").decode()
            await loop.sock_sendall(sock, (f"GET /ws?token=tok HTTP/1.1\r\nHost: {server.host}:{server.port}\r\n"
                                           "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
            head = b""
            while b"\r\n\r\n" not in head:
                head += await loop.sock_recv(sock, 1)
            assert b" 101 " in head
            good = await client.ws_connect("/ws?token=tok")
            await good.receive()  # hello
            big = json.dumps({"version": 0, "pad": "x" * 1_000_000})
            for v in range(1, 40):  # 1 MB states: the stuck socket's buffers fill at once
                hub.post(v, big.replace('"version": 0', f'"version": {v}'), [])
                await asyncio.sleep(0.05)
                if hub.dropped:
                    break
            dropped = hub.dropped
            got = json.loads((await asyncio.wait_for(good.receive(), 10)).data)
            await good.close()
            closed = False  # the server closes the stuck connection: reading now ends in EOF
            for _ in range(4000):
                data = await asyncio.wait_for(loop.sock_recv(sock, 1 << 20), 15)
                if not data:
                    closed = True
                    break
            sock.close()
            return dropped, got, closed

    dropped, got, closed = asyncio.run(main())
    assert dropped == 1 and got["type"] == "update" and closed


def test_snapshot_warns_of_a_skewed_clock_and_a_key_compromise(paper):
    """The page's header keeps what must stay in view: a robot whose clock is off the dashboard host's (its
    own estimate from the heartbeats' stamps) and a key_compromise event, after the event list scrolled on."""
    bus = LocalBus()
    mon = DashboardMonitor(LocalTransport("dash", bus), NS)
    wire = Wire(bus)
    skewed = Wire(bus)
    skewed.t.wall_offset = 120.0
    state = DashboardState(map_model(paper), lost_after=3.0)
    for _ in range(4):
        wire.state("robot1")
        skewed.state("robot2")
    wire.event("robot3's key is used by two live processes at once", "error", kind="key_compromise")
    for k in range(30):
        wire.event(f"noise {k}")
    warnings = state.snapshot(mon, mon.t.now())["warnings"]
    assert any(w.startswith("robot2's clock is 120.0 s ahead of this host's") for w in warnings), warnings
    assert any(w.startswith("key_compromise: robot1: robot3's key") for w in warnings), warnings
    assert not any("robot1's clock" in w for w in warnings)
