"""The dashboard's task list and cancel control (issue 25) without a browser: the cancel request's checks, the
pump publishing a signed cancel that the robots apply, the task list in the snapshot, and the /api/cancel
endpoint behind the same guard as /api/inject (test_dashboard_browser.py drives the page itself)."""

from __future__ import annotations

import json

import pytest
from helpers.dashboard_util import run_client

from taskupdate_ros.dashboard.state import CancelRequest, InjectError, InjectRequest, map_model, parse_cancel_request
from taskupdate_ros.transport.local import LocalTransport

NS = "/taskupdate"


@pytest.mark.parametrize("body, expected", [
    (b"[]", "expected a JSON object"),
    (b'{"task_id": 3}', "task_id: expected a task id"),
    (b'{"task_id": "/bad"}', "task_id"),
    (b'{"task_id": "t", "subtasks": [16]}', "sub-task indices 0..15"),
    (b'{"task_id": "t", "subtasks": [true]}', "sub-task indices 0..15"),
    (b'{"task_id": "t", "subtasks": "1"}', "sub-task indices 0..15"),
    (b'{"task_id": "t", "why": 1}', "unknown field 'why'"),
])
def test_cancel_request_errors_are_one_line(body, expected):
    with pytest.raises(InjectError) as info:
        parse_cancel_request(body)
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_cancel_request_accepted():
    assert parse_cancel_request(b'{"task_id": "t-1"}') == CancelRequest("t-1", None)
    assert parse_cancel_request(b'{"task_id": "t-1", "subtasks": [2, 0, 2]}') == CancelRequest("t-1", [0, 2])


def test_pump_cancels_and_the_task_list_shows_it(local_team):
    from taskupdate_ros.dashboard.pump import Pump

    team = local_team({"robot1": {"": 1, "0": 2, "1": 2, "0,1": 3}, "robot2": {"": 1, "0": 3, "1": 1, "0,1": 4}})
    frames: list[tuple[int, str, list]] = []
    pump = Pump(LocalTransport("dash", team.bus), NS, map_model(None), team.security(None),
                team.security("injector"), lambda v, text, ev: frames.append((v, text, ev)))
    got = []
    pump.submit(InjectRequest(["F a", "F b"], None, "dash-1"), lambda i, e: got.append((i, e)))
    pump._handle_requests()
    assert team.run(lambda: "dash-1" in pump.mon.allocations and all(
        "dash-1" in (st.get("allocated") or []) for st in pump.mon.robots.values()), duration=30)
    pump.frame()
    rows = {t["task_id"]: t for t in json.loads(frames[-1][1])["tasks"]}
    assert rows["dash-1"]["state"] in ("allocated", "executing", "done")
    alpha = pump.mon.allocations["dash-1"]["alpha"]
    pump.submit(CancelRequest("dash-1", [1]), lambda i, e: got.append((i, e)))
    pump._handle_requests()
    assert got[-1][1] is None and got[-1][0].startswith("cancel-")
    holder = alpha[1]
    assert team.run(lambda: 1 not in team.nodes[holder].assigned("dash-1") and any(
        t["task_id"] == "dash-1" and 1 in (t.get("cancelled") or []) for t in pump.mon.robots[holder]["tasks"]),
        duration=10)
    pump.frame()
    row = {t["task_id"]: t for t in json.loads(frames[-1][1])["tasks"]}["dash-1"]
    assert row["subtasks"][1]["state"] == "cancelled" and row["subtasks"][0]["state"] != "cancelled"
    assert any(e["kind"] == "task_cancelled" for _, e in pump.mon.history)


aiohttp = pytest.importorskip("aiohttp")


def test_cancel_endpoint_guard():
    async def fn(client, hub, pump):
        hdr = {"X-Taskupdate-Token": "tok"}
        out = {"no_token": (await client.post("/api/cancel", json={"task_id": "t"})).status,
               "cross_origin": (await client.post("/api/cancel", json={"task_id": "t"},
                                                  headers={**hdr, "Origin": "http://evil.example"})).status}
        r = await client.post("/api/cancel", json={"task_id": "t", "subtasks": [99]}, headers=hdr)
        out["bad"] = (r.status, await r.json())
        r = await client.post("/api/cancel", json={"task_id": "t", "subtasks": [1]}, headers=hdr)
        out["ok"] = (r.status, await r.json(), list(pump.got))
        return out

    out = run_client(fn, "operator", answer="cancel-x")
    assert out["no_token"] == 403 and out["cross_origin"] == 403
    assert out["bad"][0] == 400 and "0..15" in out["bad"][1]["error"]
    status, body, got = out["ok"]
    assert status == 200 and body == {"cancel_id": "cancel-x", "task_id": "t", "subtasks": [1]}
    assert got == [CancelRequest("t", [1])]

    async def ro(client, hub, pump):
        r = await client.post("/api/cancel", json={"task_id": "t"}, headers={"X-Taskupdate-Token": "tok"})
        return r.status, await r.json(), pump.got

    status, body, got = run_client(ro, None, answer="cancel-x")
    assert status == 403 and "read-only" in body["error"] and got == []
