"""taskupdate_ros.resources: the schemas as package data, $ref between them, config/ lookup."""

import json
import random
import shutil

import pytest

from taskupdate_ros import resources
from taskupdate_ros.allocation import new_token, token_turn
from taskupdate_ros.allocation.random_tables import random_team
from taskupdate_ros.errors import TaskUpdateError

ID_PATTERN = "^[A-Za-z0-9_][A-Za-z0-9_.:/-]{0,79}$"


def _schema_files():
    return sorted(e.name for e in resources.schema_dir().iterdir() if e.name.endswith(".schema.json"))


def test_schemas_are_package_data_and_valid():
    names = _schema_files()
    assert {"common", "new_task", "token", "allocation", "robot_state", "event", "tables", "scenario", "task_order",
            "order_request", "raft"} == {
        n.removesuffix(".schema.json") for n in names}
    for name in names:
        schema = resources.load_schema(name)
        assert schema["$id"].endswith("/msg_schemas/" + name)
        resources.validator(name)  # checks the schema against its dialect and resolves its $refs


def test_id_pattern_and_envelope_are_written_once():
    texts = {n: (resources.schema_dir() / n).read_text(encoding="utf-8") for n in _schema_files()}
    assert sum(t.count(json.dumps(ID_PATTERN)[1:-1]) for t in texts.values()) == 1
    assert sum(t.count("publication time, seconds") for t in texts.values()) == 1
    for kind in ("new_task", "token", "allocation", "robot_state", "event", "tables", "task_order", "order_request",
                 "raft"):
        props = resources.load_schema(f"{kind}.schema.json")["properties"]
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


def _json_objects(texts):
    for text in texts:
        try:
            obj = json.loads(text)
        except (ValueError, RecursionError):
            continue
        if isinstance(obj, dict):
            yield obj


def _has_newline_or_non_finite(x):
    if isinstance(x, float):
        return x != x or x in (float("inf"), float("-inf"))
    if isinstance(x, str):
        return "\n" in x
    if isinstance(x, dict):
        return any(_has_newline_or_non_finite(k) or _has_newline_or_non_finite(v) for k, v in x.items())
    if isinstance(x, list):
        return any(_has_newline_or_non_finite(v) for v in x)
    return False


def test_fast_validator_agrees_with_jsonschema_on_hostile_messages():
    """jsonschema-rs (the fast path of every message check) never accepts what jsonschema rejects, on
    thousands of nearly-right and mutated messages of every type; where it is stricter, it is only the
    trailing newline that Python's ``re`` lets a ``$`` match before, and NaN or infinity (not JSON; decode
    refuses them before the schema check anyway).  Errors are still jsonschema's words."""
    pytest.importorskip("jsonschema_rs")
    from hypothesis import HealthCheck, given, settings
    from test_reliability_fuzz import mutants, plausible

    seen = {"valid": 0, "invalid": 0, "stricter": 0}

    @settings(max_examples=1500, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(plausible())
    def check(kind_text):
        kind, text = kind_text
        rng = random.Random(text)
        for obj in _json_objects([text, *mutants(text, rng)]):
            ref = f"{kind}.schema.json"
            slow = next(iter(resources.validator(ref).iter_errors(obj)), None) is None
            fast = resources.fast_verdict(ref, obj)
            if fast is None:  # a string it cannot read (a lone surrogate): jsonschema decides
                seen["unreadable"] = seen.get("unreadable", 0) + 1
                fast = slow
            assert fast <= slow, (ref, obj)  # never more lenient
            if slow and not fast:  # stricter only on what no valid message of ours can carry
                assert _has_newline_or_non_finite(obj), (ref, obj)
                seen["stricter"] += 1
            seen["valid" if fast else "invalid"] += 1
            assert (resources.first_violation(ref, obj) is None) == fast

    check()
    assert seen["valid"] > 50 and seen["invalid"] > 500, seen


def test_fast_validator_is_stricter_on_a_trailing_newline_and_optional(monkeypatch):
    pytest.importorskip("jsonschema_rs")
    msg = {"schema_version": 2, "type": "order_request", "sender": "robot1\n", "stamp": 1.0, "from_seq": 1,
           "to_seq": 2}
    ref = "order_request.schema.json"
    assert next(iter(resources.validator(ref).iter_errors(msg)), None) is None  # Python's re: $ before "\n"
    problem = resources.first_violation(ref, msg)
    assert problem is not None and problem.startswith("at sender: "), problem
    ok = {**msg, "sender": "robot1"}
    assert resources.first_violation(ref, ok) is None
    # without jsonschema-rs (a ROS install from rosdep) jsonschema alone decides, with the same words
    monkeypatch.setattr(resources, "fast_validator", lambda ref: None)
    assert resources.first_violation(ref, ok) is None
    assert resources.first_violation(ref, {**ok, "from_seq": "1"}) == "at from_seq: '1' is not of type 'integer'"
