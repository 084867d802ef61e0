"""taskupdate_ros.resources: the schemas as package data, $ref between them, config/ lookup."""

import json
import random
import shutil

import pytest

from taskupdate_ros import resources
from taskupdate_ros.allocation import new_token, token_turn
from taskupdate_ros.allocation.random_tables import random_team
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.kinds import KINDS

ID_PATTERN = "^[A-Za-z0-9_][A-Za-z0-9_.:/-]{0,79}$"


def _schema_files():
    return sorted(e.name for e in resources.schema_dir().iterdir() if e.name.endswith(".schema.json"))


def test_schemas_are_package_data_and_valid():
    names = _schema_files()
    # the message kinds' (the registry's), the definitions they share and the scenario file's: no other
    assert {k.schema for k in KINDS.values()} | {"common.schema.json", "scenario.schema.json",
                                                   "status.schema.json"} == set(names)  # (status: `status --json`)
    for name in names:
        schema = resources.load_schema(name)
        assert schema["$id"].endswith("/msg_schemas/" + name)
        resources.validator(name)  # checks the schema against its dialect and resolves its $refs


def test_id_pattern_and_envelope_are_written_once():
    texts = {n: (resources.schema_dir() / n).read_text(encoding="utf-8") for n in _schema_files()}
    assert sum(t.count(json.dumps(ID_PATTERN)[1:-1]) for t in texts.values()) == 1
    assert sum(t.count("publication time, seconds") for t in texts.values()) == 1
    for kind in KINDS.values():
        props = resources.load_schema(kind.schema)["properties"]
        for key in ("schema_version", "sender", "stamp", "auth"):
            assert props[key] == {"$ref": f"common.schema.json#/$defs/{key}"}, (kind, key)


def test_validator_of_a_definition_inside_a_file():
    team = random_team(random.Random(0), 2, 3)
    tok = token_turn(new_token("t1", 3, ["r0", "r1"]), team[0]).to_json()
    ref = "token.schema.json#/$defs/token"
    assert resources.first_violation(ref, tok) is None
    assert resources.first_violation(ref, {**tok, "order": ["r0", "r0"]}).startswith("at order: ")
    bad = resources.first_violation(ref, {**tok, "m": -1, "alpha": 3})
    assert bad.startswith("at alpha: ") and bad.endswith("(+1 more)")
    assert resources.first_violation(ref, []) == "at (top level): [] is not of type 'object'"


def test_schema_dir_override(tmp_path, monkeypatch):
    for name in _schema_files():
        shutil.copy(resources.schema_dir() / name, tmp_path / name)
    monkeypatch.setenv("TASKUPDATE_SCHEMA_DIR", str(tmp_path))
    assert resources.schema_dir() == tmp_path
    monkeypatch.setenv("TASKUPDATE_SCHEMA_DIR", str(tmp_path / "missing"))  # ignored unless it holds the schemas
    assert resources.schema_dir() != tmp_path / "missing"


def test_config_path_in_the_source_checkout():
    p = resources.config_path("cyclonedds_localhost.xml")
    assert p is not None and p.is_file() and p.parent.name == "config"
    assert resources.config_path("paper_example.yaml") is not None
    assert resources.config_path("no_such_file.xml") is None


def test_missing_schema_is_one_clear_error():
    with pytest.raises(TaskUpdateError, match="no_such.schema.json"):
        resources.load_schema("no_such.schema.json")


def test_fast_validator_is_stricter_on_a_trailing_newline_and_optional(monkeypatch):
    pytest.importorskip("jsonschema_rs")
    msg = {"schema_version": 2, "type": "cancel", "sender": "robot1\n", "stamp": 1.0, "task_id": "t1",
           "cancel_id": "c1"}
    ref = "cancel.schema.json"
    assert next(iter(resources.validator(ref).iter_errors(msg)), None) is None  # Python's re: $ before "\n"
    problem = resources.first_violation(ref, msg)
    assert problem is not None and problem.startswith("at sender: "), problem
    ok = {**msg, "sender": "robot1"}
    assert resources.first_violation(ref, ok) is None
    # without jsonschema-rs (a ROS install from rosdep) jsonschema alone decides, with the same words
    monkeypatch.setattr(resources, "fast_validator", lambda ref: None)
    assert resources.first_violation(ref, ok) is None
    assert resources.first_violation(ref, {**ok, "subtasks": ["1"]}) == "at subtasks/0: '1' is not of type 'integer'"
