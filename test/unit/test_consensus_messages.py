"""Wire form of the consensus messages: every kind round-trips, and hostile input is one ConsensusError line."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taskupdate_ros.consensus import (
    AdmitTask,
    Allocate,
    Cancel,
    ConsensusError,
    DeclareLost,
    Entry,
    Noop,
    Reallocate,
    message_from_dict,
)
from taskupdate_ros.consensus.messages import (
    MAX_ENTRIES_PER_MESSAGE,
    Append,
    AppendResponse,
    InstallSnapshot,
    SnapshotResponse,
    VoteRequest,
    VoteResponse,
)

TEAM = ("r1", "r2", "r3")
COMMANDS = [Noop(), AdmitTask.of("t1", "op", ("F(a)", "G(b)")), Allocate("t1", "0" * 64, ("r1", None), "r3", TEAM),
            DeclareLost("r2", "boot-7"), Reallocate("t1/re-r2", "t1", "r2", "boot-7", (1,)), Cancel("t1", "op")]
MESSAGES = [
    VoteRequest(3, "r1", "r2", True, 7, 2),
    VoteResponse(3, "r2", "r1", False, True),
    Append(4, "r1", "r3", 2, 1, tuple(Entry(3 + i, 4, c) for i, c in enumerate(COMMANDS)), 2),
    AppendResponse(4, "r3", "r1", True, 8, False),
    InstallSnapshot(5, "r1", "r2", 9, 4, 100, 250, "x" * 150),
    SnapshotResponse(5, "r2", "r1", 9, 250),
]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: m.kind)
def test_every_kind_round_trips_through_json(msg):
    wire = json.loads(json.dumps(msg.to_dict()))
    assert message_from_dict(wire, TEAM) == msg


def bad(d, *, members=TEAM):
    with pytest.raises(ConsensusError) as exc:
        message_from_dict(d, members)
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 400
    return str(exc.value)


def append_dict(**over):
    d = MESSAGES[2].to_dict()
    d.update(over)
    return d


def test_hostile_fields_are_named():
    assert "unknown kind" in bad({"kind": "elect-me"})
    assert "expected an object" in bad([1, 2])
    assert "term must be an integer" in bad(append_dict(term=-1))
    assert "term must be an integer" in bad(append_dict(term=2**70))
    assert "term must be an integer" in bad(append_dict(term=True))
    assert "not a robot of the team" in bad(append_dict(src="robot9"))
    assert "missing field 'commit'" in bad({k: v for k, v in append_dict().items() if k != "commit"})
    assert "has index" in bad(append_dict(prev_index=5))  # entries not contiguous after prev_index
    assert "outside" in bad(append_dict(term=3))  # an entry of a term above the message's
    assert "at most 64 items" in bad(append_dict(entries=[{}] * (MAX_ENTRIES_PER_MESSAGE + 1)))
    entry = Entry(3, 4, COMMANDS[1]).to_dict()
    entry["command"]["subtasks"] = ["x" * 2001]
    assert "at most 2000 characters" in bad(append_dict(entries=[entry]))
    entry["command"]["subtasks"] = ["F(a)"] * 65
    assert "at most 64 items" in bad(append_dict(entries=[entry]))
    entry["command"] = {"kind": "admit", "task_id": "t", "digest": "zz", "operator": "o", "subtasks": ["a"],
                        "mode": "token"}
    assert "digest must be 64" in bad(append_dict(entries=[entry]))
    entry["command"] = {"kind": "realloc", "task_id": "t", "origin": "o", "robot": "r1", "boot": "b",
                        "subtasks": [1, 1]}
    assert "distinct" in bad(append_dict(entries=[entry]))
    snap = MESSAGES[4].to_dict()
    assert "snap_term must be an integer in [1, 5]" in bad({**snap, "snap_term": 99})
    assert "chunk must be a non-empty string of at most 150" in bad({**snap, "chunk": "x" * 151})  # past total
    assert "total must be an integer" in bad({**snap, "total": 10**9})
    assert "offset must be an integer" in bad({**snap, "offset": 250})


def json_values():
    return st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=20),
                        lambda kids: st.lists(kids, max_size=5) | st.dictionaries(st.text(max_size=10), kids,
                                                                                 max_size=5), max_leaves=20)


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(MESSAGES), st.lists(st.tuples(st.integers(0, 9), json_values()), min_size=1, max_size=3))
def test_mangled_messages_raise_consensus_error_only(msg, changes):
    d = msg.to_dict()
    keys = sorted(d) + ["extra"]
    for k, value in changes:
        d[keys[k % len(keys)]] = value
    try:
        out = message_from_dict(d, TEAM)
    except ConsensusError:
        return
    assert out.kind == d["kind"]  # what passes is a well-formed message of its kind


@settings(max_examples=100, deadline=None)
@given(json_values())
def test_arbitrary_json_raises_consensus_error_only(value):
    try:
        message_from_dict(value, TEAM)
    except ConsensusError:
        pass
