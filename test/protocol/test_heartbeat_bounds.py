"""The heartbeat's ``confirm`` and ``hello`` fields at their schema bound (1,024 entries,
msg_schemas/robot_state.schema.json): 1,024 taken, 1,025 refused with one line naming the field and the problem;
a robot and a watcher take the largest accepted heartbeat in bounded time."""

from __future__ import annotations

import json
import time

import pytest
from test_agree_local import THREE, Team

from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages

NS = "/taskupdate"
BOUND = 1024
# ids of the longest form the schema allows (80 characters), the receiver's own among them
IDS = ["robot1", *(f"r{i:079d}" for i in range(BOUND))]


def _beat(**fields):
    return messages.make("robot_state", "robot2", 1.0, robot="robot2", status="executing", step=1, **fields)


@pytest.mark.parametrize("field", ["confirm", "hello"])
def test_confirm_and_hello_take_1024_entries_and_refuse_1025_in_one_line(field):
    def value(n):
        return IDS[:n] if field == "confirm" else {r: "0123456789abcdef" for r in IDS[:n]}

    text = messages.encode("robot_state", _beat(**{field: value(BOUND)}))
    assert len(messages.decode("robot_state", text)[field]) == BOUND
    bad = text.replace('"robot1"', f'"robot1","{IDS[BOUND]}"' if field == "confirm"
                       else f'"robot1":"0123456789abcdef","{IDS[BOUND]}"', 1)
    with pytest.raises(MessageError) as err:
        messages.decode("robot_state", bad)
    line = str(err.value)
    kw, what = ("maxItems", "a list of 1025 items") if field == "confirm" else ("maxProperties",
                                                                               "an object of 1025 properties")
    assert "\n" not in line and f"at {field}: {what} fails {kw} {BOUND}" in line, line
    with pytest.raises(MessageError):  # and nobody sends one
        messages.encode("robot_state", _beat(**{field: value(BOUND + 1)}))


def test_a_robot_and_a_watcher_take_the_largest_accepted_heartbeat_in_bounded_time():
    """robot2's real key signs a heartbeat with 1,024 80-character ids in ``confirm`` (robot1 among them) and in
    ``hello`` (about 190 kB): robot1's and the monitor's own robot_state callbacks take it (robot1 answers the ask
    with one ``hello`` entry), each call well under the fuzz test's 1 s per handler call; the same with 1,025 is an
    ``invalid_message`` naming the field; no internal error."""
    team = Team(THREE)
    two, one = team.nodes["robot2"], team.nodes["robot1"]
    topic = f"{NS}/robot_state"

    def callback(transport):
        return next(cb for tr, cb, _ in team.bus._subs[topic] if tr is transport)

    on_robot1, on_watch = callback(one.t), callback(team.mon.t)
    last = {k: v for k, v in team.mon.robots["robot2"].items() if k not in ("auth", "stamp")}
    boot = "0123456789abcdef"
    big = {**last, "stamp": team.bus.time, "confirm": IDS[:BOUND], "hello": {r: boot for r in IDS[:BOUND]}}
    text = two.codec.encode("robot_state", big)
    assert 150_000 < len(text) < messages.kind_of("robot_state").max_bytes
    slowest = 0.0
    for cb in (on_robot1, on_watch):
        t0 = time.perf_counter()
        cb(text)
        slowest = max(slowest, time.perf_counter() - t0)
    print(f"largest accepted heartbeat ({len(text)} bytes): slowest callback {slowest * 1000:.1f} ms")
    assert slowest < 1.0  # (about 50 ms here at load 5; the bound is the fuzz test's, for a shared machine)
    assert len(team.mon.robots["robot2"]["confirm"]) == BOUND
    assert one.heartbeats.asked.get("robot2") == two.codec.signer.boot  # robot1 was asked: it will echo
    team.bus.run(duration=1.0)
    assert one.internal_errors == 0
    seen = len(team.events("invalid_message"))
    over = {**big, "stamp": team.bus.time, "confirm": IDS[:BOUND] + ["r" * 80]}
    bad = json.dumps(two.codec.signer.sign(over), separators=(",", ":"))  # (signed; the schema refuses it)
    on_robot1(bad)
    team.bus.run(duration=0.5)
    new = [e["message"] for e in team.events("invalid_message")[seen:] if e["sender"] == "robot1"]
    assert new and "at confirm: a list of 1025 items fails maxItems 1024" in new[0], new
    assert one.internal_errors == 0
