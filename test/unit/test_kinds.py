"""taskupdate_ros.kinds: the message kinds declared once, and everything built from the registry.

Every kind has a schema, a QoS, a signing role and a handler; no other module of the package lists the kinds by
hand; the docs' topic table is the registry's; and a kind added to the registry alone (a scratch entry, removed
after the test) is encoded and decoded with its schema and size bound, signed and verified with its roles, and
given its QoS.  (That each node subscribes to exactly its kinds: test/protocol/test_kinds_nodes.py.)
"""

import ast
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from taskupdate_ros import resources
from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.kinds import HANDLERS, KINDS, MAX_MESSAGE_BYTES, ROLES, KindRegistry, MessageKind, QosProfile
from taskupdate_ros.nodes import messages
from taskupdate_ros.security import AuthError, Security, Signer, Verifier
from taskupdate_ros.security.keys import generate_team
from taskupdate_ros.transport.base import qos_for

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "taskupdate_ros"
# Literals in the package that name three or more kinds' topics and are not a copy of the registry: the simulator's
# fault model picks its targets among these (deliberate subsets: a drop hits volatile topics only; their order fixes
# the faults every seed draws, docs/results/sim.md).  Each string must still be a kind's topic (checked below).
NOT_A_COPY = {"taskupdate_ros/sim/faults.py": "the fault model's targets"}


def test_every_kind_has_a_schema_a_qos_a_sender_and_a_handler():
    files = {e.name for e in resources.schema_dir().iterdir()}
    for kind in KINDS.values():
        assert kind.schema in files, kind.name
        schema = resources.load_schema(kind.schema)
        assert schema["properties"]["type"] == {"const": kind.name}, kind.name  # the schema is this kind's
        for key in ("schema_version", "type", "sender", "stamp"):
            assert key in schema["required"], (kind.name, key)
        resources.validator(kind.schema)  # valid against its dialect, its $refs resolve
        assert isinstance(kind.qos, QosProfile) and qos_for(kind.topic_in("/ns", "r1" if kind.per_robot else None)) \
            == kind.qos
        assert kind.senders and kind.senders <= set(ROLES), kind.name
        assert kind.handlers and set(kind.handlers) <= set(HANDLERS), kind.name
        assert 0 < kind.max_bytes <= MAX_MESSAGE_BYTES and kind.content
    assert {h for k in KINDS.values() for h in k.handlers} == set(HANDLERS)  # every handler node receives a kind
    assert {r for k in KINDS.values() for r in k.senders} == set(ROLES)  # every role sends one


def test_registry_facts_the_rest_of_the_package_relied_on():
    # the durable kinds (replayed to late joiners; the envelope keeps older boots' copies valid history)
    assert {k.name for k in KINDS.values() if k.durable} == {"new_task", "allocation", "tables", "cancel"}
    assert [k.name for k in KINDS.values() if not KINDS.may_send("robot", k.name)] == ["step_feedback", "cancel"]
    assert [k.name for k in KINDS.values() if KINDS.may_send("operator", k.name)] == ["new_task", "cancel"]
    assert [k.name for k in KINDS.values() if KINDS.may_send("supervisor", k.name)] == ["new_task", "cancel"]
    assert [k.name for k in KINDS.values() if KINDS.may_send("body", k.name)] == ["step_feedback"]
    assert not KINDS.may_send("robot", "nonsense")
    assert KINDS["event"].topic_in("/taskupdate") == "/taskupdate/events"  # the kind "event" is on "events"
    assert KINDS.by_topic("/t/events") is KINDS["event"] and KINDS.by_topic("/t/nothing") is None
    assert KINDS["step_command"].topic_in("team2/", "robot1") == "/team2/robot1/step_command"
    assert list(KINDS)[0] == "allocation"  # a robot subscribes to allocations first (KindRegistry)
    with pytest.raises(ValueError, match="needs the robot"):
        KINDS["step_command"].topic_in("/t")
    with pytest.raises(ValueError, match="has no robot"):
        KINDS["token"].topic_in("/t", "robot1")


def test_a_registry_refuses_a_malformed_entry():
    q = QosProfile()
    with pytest.raises(ValueError, match="declared twice"):
        KindRegistry([MessageKind("a", "a", q, frozenset({"robot"}), ("robot",), "x"),
                      MessageKind("b", "a", q, frozenset({"robot"}), ("robot",), "x")])
    with pytest.raises(ValueError, match="senders must be roles"):
        MessageKind("a", "a", q, frozenset({"admin"}), ("robot",), "x")
    with pytest.raises(ValueError, match="handlers must be nodes"):
        MessageKind("a", "a", q, frozenset({"robot"}), (), "x")
    with pytest.raises(ValueError, match="max_bytes"):
        MessageKind("a", "a", q, frozenset({"robot"}), ("robot",), "x", max_bytes=MAX_MESSAGE_BYTES + 1)
    with pytest.raises(ValueError, match="unknown handler"):
        KINDS.handled_by("dashboard")


def _kind_literals(path: Path) -> list[tuple[int, set[str]]]:
    """Tuple, list and set literals and dict keys naming three or more kinds or topics; the callbacks a node
    gives ``messages.bind`` (kind -> its code) are not a list of kinds but the node's half of the binding."""
    names = set(KINDS) | {k.topic for k in KINDS.values()}
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bound = {id(a) for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "attr", getattr(n.func, "id", None)) == "bind" for a in n.args}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            elts = node.elts
        elif isinstance(node, ast.Dict) and id(node) not in bound:
            elts = [k for k in node.keys if k is not None]
        else:
            continue
        strings = {e.value for e in elts if isinstance(e, ast.Constant) and isinstance(e.value, str)}
        if len(strings & names) >= 3:
            out.append((node.lineno, strings))
    return out


def test_no_module_lists_the_kinds_by_hand():
    copies = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel == "taskupdate_ros/kinds.py":
            continue
        for line, strings in _kind_literals(path):
            if rel in NOT_A_COPY:
                assert strings <= {k.topic for k in KINDS.values()}, (rel, line, strings)  # still real topics
            else:
                copies.append(f"{rel}:{line} {sorted(strings)}")
    assert not copies, "kinds listed by hand (take them from taskupdate_ros.kinds.KINDS):\n" + "\n".join(copies)


def test_the_scan_finds_a_hand_written_list(tmp_path):
    src = tmp_path / "m.py"
    src.write_text('TOPICS = ("new_task", "token", "events")\nbind("robot", {"token": 1, "tables": 2, "raft": 3})\n'
                   'QOS = {"token": 1, "allocation": 2, "tables": 3}\nOK = ("token", "drop")\n')
    assert [line for line, _ in _kind_literals(src)] == [1, 3]


def test_the_docs_topic_table_is_the_registry():
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    table = KINDS.markdown()
    assert table in text, "docs/ARCHITECTURE.md's topic table differs: paste `python -m taskupdate_ros.kinds`"
    out = subprocess.run([sys.executable, "-m", "taskupdate_ros.kinds"], capture_output=True, text=True, check=True)
    assert out.stdout == table


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """A kind declared in the registry alone (and its schema file): ``probe`` on topic ``probes``, durable with
    depth 7, sent by operators, received by the monitor, at most 300 bytes.  Removed after the test."""
    for entry in resources.schema_dir().iterdir():
        if entry.name.endswith(".schema.json"):
            shutil.copy(entry, tmp_path / entry.name)
    schema = resources.load_schema("cancel.schema.json")
    schema["$id"] = schema["$id"].replace("cancel", "probe")
    schema["properties"] = {k: v for k, v in schema["properties"].items() if k in
                            ("schema_version", "sender", "stamp", "auth")}
    schema["properties"].update(type={"const": "probe"}, note={"type": "string", "maxLength": 200})
    schema["required"] = ["schema_version", "type", "sender", "stamp", "note"]
    (tmp_path / "probe.schema.json").write_text(json.dumps(schema))
    monkeypatch.setenv("TASKUPDATE_SCHEMA_DIR", str(tmp_path))
    kind = MessageKind("probe", "probes", QosProfile("reliable", "transient_local", 7), frozenset({"operator"}),
                       ("monitor",), "a scratch kind of test_kinds.py", max_bytes=300)
    with KINDS.scratch(kind):
        yield kind
    assert "probe" not in KINDS


def test_a_kind_declared_once_is_encoded_signed_verified_and_given_its_qos(scratch):
    team, keys = generate_team(["robot1"], operators=["op"])
    clock = iter(range(10**6)).__next__
    op = messages.Codec(Security.in_memory(team, keys, "op"), lambda: float(clock()))
    robot = messages.Codec(Security.in_memory(team, keys, "robot1"), lambda: float(clock()))
    # the codec: its schema file, its size bound
    text = op.encode("probe", messages.make("probe", "op", 1.0, note="hello"))
    assert robot.decode("probe", text)["note"] == "hello"
    with pytest.raises(MessageError, match="violates its schema"):
        op.encode("probe", messages.make("probe", "op", 1.0, note=7))
    with pytest.raises(MessageError, match="over the 300 limit"):
        op.encode("probe", messages.make("probe", "op", 1.0, note="x" * 199))  # (signed: over 300 bytes)
    # the envelope: operators may send it, robots may not
    forged = messages.make("probe", "robot1", 1.0, note="hi")
    Signer("robot1", keys["robot1"]).sign(forged)
    with pytest.raises(AuthError, match="robot and may not send probe"):
        Verifier(team, lambda: 0.0).verify("probe", forged)
    # durable: a copy of one already accepted is a duplicate (not a replay), as for every transient-local kind
    with pytest.raises(AuthError) as err:
        robot.decode("probe", text)
    assert err.value.reason == "duplicate"
    # its QoS, wherever a transport asks
    assert qos_for("/taskupdate/probes") == QosProfile("reliable", "transient_local", 7)
    assert scratch.topic_in("/taskupdate") == "/taskupdate/probes"
    assert [k.name for k in KINDS.handled_by("monitor")][-1] == "probe"
    assert "| `probes` | a scratch kind of test_kinds.py | operator | monitor | reliable | transient_local | keep " \
           "last 7 |" in KINDS.markdown()
    # a node that receives it must bind a callback to it: the monitor's code, without one, is refused
    with pytest.raises(TaskUpdateError, match=r"missing \['probe'\]"):
        messages.bind("monitor", {k: print for k in ("robot_state", "token", "allocation", "event", "new_task")})
    assert [k.name for k, _ in messages.bind("monitor", {k.name: print for k in KINDS.handled_by("monitor")})][-1] \
        == "probe"


def test_an_unknown_kind_is_refused_by_the_codec():
    with pytest.raises(MessageError, match="unknown message type 'probe'"):
        messages.encode("probe", messages.make("probe", "op", 1.0))
    with pytest.raises(TaskUpdateError, match="not its kinds \\['tables'\\]"):
        messages.bind("consensus", {"raft": print, "tables": print})
