"""taskupdate_ros.resources: the fast validator (jsonschema-rs) against jsonschema on thousands of hostile
messages (moved from test/unit/test_resources.py: it takes 10-20 s)."""

import json
import random

import pytest

from taskupdate_ros import resources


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
