"""Message encode/decode against msg_schemas/, and hostile input to the node handlers (never a crash)."""

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskupdate_ros.errors import MessageError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.planner import TablePlanner
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.transport.local import LocalBus, LocalTransport


def test_every_schema_is_valid_and_has_the_envelope():
    import jsonschema

    for kind in KINDS:
        schema = json.loads((messages.schema_dir() / KINDS[kind].schema).read_text())
        jsonschema.validators.validator_for(schema).check_schema(schema)
        for key in ("schema_version", "type", "sender", "stamp"):
            assert key in schema["required"], (kind, key)
        if kind in ("new_task", "token", "allocation"):
            assert "task_id" in schema["required"]


def test_roundtrip_and_compact():
    msg = messages.make("new_task", "injector", 12.5, task_id="t-1", subtasks=["F a"])
    text = messages.encode("new_task", msg)
    assert "\n" not in text and " " not in text.replace("F a", "")
    assert messages.decode("new_task", text) == msg


@pytest.mark.parametrize("data, needle", [
    ("", "not valid JSON"),
    ("{", "not valid JSON"),
    ("[]", "not an object"),
    ('{"type": "token"}', "has type 'token'"),
    ('{"type": "new_task", "schema_version": 1}', "schema_version"),
    ('{"type":"new_task","schema_version":2,"sender":"x","stamp":1,"task_id":"t","subtasks":[]}', "subtasks"),
    ('{"type":"new_task","schema_version":2,"sender":"x","stamp":NaN,"task_id":"t","subtasks":["a"]}', "JSON"),
    ('{"type":"new_task","schema_version":2,"sender":"x y","stamp":1,"task_id":"t","subtasks":["a"]}', "sender"),
    ('{"type":"new_task","schema_version":2,"sender":"x","stamp":1,"task_id":"t","subtasks":["a"],"z":1}',
     "Additional properties"),
    ("x" * (messages.MAX_MESSAGE_BYTES + 1), "over the"),
    (b"\xff\xfe", "JSON"),
    (None, "not text"),
    ("[" * 100000 + "]" * 100000, "JSON"),
])
def test_decode_rejects_with_a_clear_reason(data, needle):
    with pytest.raises(MessageError) as err:
        messages.decode("new_task", data)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_encode_rejects_invalid_outgoing():
    with pytest.raises(MessageError, match="outgoing new_task"):
        messages.encode("new_task", messages.make("new_task", "i", 1.0, task_id="t", subtasks=[]))
    with pytest.raises(MessageError, match="unknown message type"):
        messages.encode("nope", {})


def _node():
    bus = LocalBus()
    node = RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1, "0": 2}, team=["robot1"]), "/tu",
                     0.2)
    return bus, node


def _envelopes():
    base = st.fixed_dictionaries({"schema_version": st.sampled_from([2, 2, 2, 1, "2", None]),
                                  "type": st.sampled_from([k.name for k in KINDS.team()] + ["x"]),
                                  "sender": st.sampled_from(["robot1", "robot2", "", "a b", 7]),
                                  "stamp": st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                                                     st.integers(), st.text(max_size=3)),
                                  "task_id": st.sampled_from(["t1", "", None, 3]),
                                  "to": st.sampled_from(["robot1", "robot2", None]),
                                  "hop": st.integers(-2, 5),
                                  "subtasks": st.lists(st.text(max_size=8), max_size=3),
                                  "robot": st.sampled_from(["robot1", "robot2"]),
                                  "status": st.sampled_from(["executing", "bogus"]),
                                  "step": st.integers(-1, 3)})
    json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.text(max_size=5),
                               lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c, max_size=3),
                               max_leaves=10)
    return st.one_of(base.map(json.dumps), json_values.map(json.dumps), st.text(max_size=40),
                     base.flatmap(lambda d: st.just(json.dumps({**d, "token": {"task_id": d.get("task_id"), "m": 1,
                                                                               "order": ["robot2", "robot1"],
                                                                               "alpha": [None], "visited": [],
                                                                               "digests": {}}}))))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(topic=st.sampled_from(["new_task", "token", "allocation", "robot_state"]), data=_envelopes())
def test_hostile_messages_never_crash_the_node(topic, data):
    bus, node = _node()
    t = LocalTransport("evil", bus)
    t.publish(f"/tu/{topic}", data)
    bus.run(duration=0.5)  # any exception in a handler would propagate out of the local bus
    assert node.status in ("executing", "cycling", "replanning")


def test_robot_status_has_one_owner_and_the_wire_keeps_its_strings():
    """The runner owns the status (RobotStatus, a str Enum): only set_status writes it, unknown values are refused,
    and the robot_state heartbeat still carries the schema's plain strings."""
    from taskupdate_ros.nodes.task_state import RobotStatus

    bus = LocalBus()
    node = RobotNode(LocalTransport("robot1", bus), TablePlanner("robot1", {"": 1, "0": 2}, team=["robot1"]), "/tu",
                     0.2, wait_at_step=2)
    seen: list[object] = []
    LocalTransport("watch", bus).subscribe("/tu/robot_state", lambda text: seen.append(json.loads(text)["status"]))
    with pytest.raises(AttributeError):
        node.runner.status = "idle"  # type: ignore[misc]  # no writer but set_status
    with pytest.raises(ValueError):
        node.runner.set_status("bogus")  # type: ignore[arg-type]
    bus.run(duration=2.0)
    assert node.status is RobotStatus.WAITING and node.status == "waiting" and not node.runner.is_running()
    assert seen and all(type(s) is str for s in seen) and seen[0] in ("executing", "cycling") and seen[-1] == "waiting"
    assert node.summary()["status"] == "waiting" and type(node.summary()["status"]) is str
