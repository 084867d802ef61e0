"""Per-task state with one owner (issue 22, item 3): nodes/tasks.py's TaskRecord states and their transitions
(every change not listed refused, with nothing changed), its TokenTrack's methods, hand-overs as values
(nodes/task_state.py), the heartbeat status; a random walk over the record's methods."""

import itertools
import json
import random

import pytest

from taskupdate_ros import resources
from taskupdate_ros.allocation.token import new_token
from taskupdate_ros.nodes.task_state import Handover, RobotStatus, TaskStateError
from taskupdate_ros.nodes.tasks import TRANSITIONS, TaskBook, TaskRecord, TaskState, TokenTrack

S = TaskState


def rec(tid="t1", m=3, state=S.QUEUED):
    return TaskRecord(tid, [f"F a{j}" for j in range(m)], 1.0, "operator", "token", state, seq=0, received_at=0.0)


# each state change of the record, by the method that makes it (the target state) and the states it may leave
MOVES = {
    "reject": (lambda r: r.reject(), S.REJECTED),
    "start_computing": (lambda r: r.start_computing(), S.COMPUTING),
    "priced": (lambda r: r.priced(None), S.READY),
    "decline": (lambda r: r.decline("handed back"), S.READY),
    "set_aside": (lambda r: r.set_aside(), S.QUEUED),
    "finish": (lambda r: r.finish(), S.DONE),
    "withdraw": (lambda r: r.withdraw(priced_now=True), S.DONE),
}
def test_the_life_of_a_task():
    r = rec()
    assert r.state is S.QUEUED
    gen = r.start_computing()
    assert r.state is S.COMPUTING and gen == r.gen == 1
    r.priced(None)
    assert r.state is S.READY and r.failed and r.tables is None
    r.set_aside()  # another task's token travels: priced again later
    assert r.state is S.QUEUED and not r.failed and r.gen == 2
    r.start_computing()
    assert r.adopt_allocation({"task_id": "t1", "stamp": 3.0}, None, 4.0)
    assert not r.adopt_allocation({"task_id": "t1", "stamp": 3.0}, "text", 5.0)  # a later copy: its text only
    assert r.allocation_text == "text" and r.token.progress_at == 4.0
    assert not r.adopt_allocation({"task_id": "t1", "stamp": 9.0}, "other", 6.0) and r.allocation_text == "text"
    r.priced(None)
    r.finish()
    assert r.state is S.DONE


@pytest.mark.parametrize("start,name", list(itertools.product(list(S), MOVES)))
def test_every_change_is_the_transition_table_and_nothing_else(start, name):
    """Each method moves exactly as TRANSITIONS (and its own rule) allow; a refused one raises TaskStateError and
    changes nothing."""
    move, target = MOVES[name]
    r = rec(state=start)
    before = (r.state, r.gen, r.failed, r.new_task_text, dict(r.reasons))
    allowed = target in TRANSITIONS[start]
    if allowed:
        move(r)
        assert r.state is target
    else:
        with pytest.raises(TaskStateError, match=f"{start} -> {target} is not a transition"):
            move(r)
        assert (r.state, r.gen, r.failed, r.new_task_text, dict(r.reasons)) == before


def test_the_transition_table():
    """Final states are left by nothing (an UNKNOWN record is replaced by its task's, never changed); every
    listed transition is made by some method."""
    assert TRANSITIONS[S.DONE] == TRANSITIONS[S.REJECTED] == TRANSITIONS[S.UNKNOWN] == frozenset()
    targets = {target for _move, target in MOVES.values()}
    assert {b for nxt in TRANSITIONS.values() for b in nxt} <= targets


def test_only_a_resumed_share_leaves_done():
    """A task done here whose share an earlier life held is queued again to be re-planned (nodes/resume.py);
    without a resumed share, or from another state, it is refused."""
    r = rec(state=S.DONE)
    with pytest.raises(TaskStateError, match="requeued without a resumed share"):
        r.requeue_resumed()
    r.resume_share([0, 2])
    assert r.resumed == [0, 2] and r.inherited is False
    r.requeue_resumed()
    assert r.state is S.QUEUED and r.tables is None
    with pytest.raises(TaskStateError):
        r.requeue_resumed()  # (queued now)
    r.give_back_share()
    assert r.resumed == []


def test_state_is_read_only():
    r = rec()
    with pytest.raises(AttributeError):
        r.state = S.DONE  # type: ignore[misc]
    assert r.state is S.QUEUED


def test_withdraw_drops_what_pricing_held():
    r = rec()
    r.start_computing()
    r.token.hold("tok", 2)  # type: ignore[arg-type]
    r.withdraw(priced_now=True)
    assert r.state is S.DONE and r.gen == 2 and r.token.held is None and r.new_task_text == ""
    q = rec(state=S.QUEUED)
    q.token.hold("tok", 1)  # type: ignore[arg-type]
    q.withdraw(priced_now=False)  # (a queued task: no worker, its held copy inert)
    assert q.gen == 0 and q.token.held == "tok"


def test_decline_and_reasons():
    r = rec(m=2)
    r.decline("handed back by robot1")
    assert r.state is S.READY and r.reasons == {0: "handed back by robot1", 1: "handed back by robot1"}
    r.infeasible(0, "over budget")
    assert r.reasons[0] == "over budget"


def test_token_track_methods():
    t = TokenTrack()
    with pytest.raises(TaskStateError):
        t.take_turn(1.0)
    with pytest.raises(TaskStateError):
        t.pass_turn()
    tok = new_token("t1", 2, ["robot1", "robot2", "robot3"])
    tok.visited += ["robot1", "robot2"]
    t.hold(tok, 2)
    assert t.take_turn(5.0) is tok and t.held is None and t.turn_taken and t.progress_at == 5.0
    assert t.turn_visited == {"robot1", "robot2"}  # the turns before mine on that chain (a longer one supersedes)
    t.turn_superseded()
    assert not t.turn_taken
    h = Handover("t1", "robot2", 3, 1.0, {"alpha": []})
    assert t.observe(h, 6.0) and t.seen is h and t.progress_at == 6.0
    assert not t.observe(Handover("t1", "robot3", 3, 1.0, {}), 7.0) and t.seen is h  # not newer: ignored
    t.handed_over(h, 8.0)
    t.resent(9.0)
    assert t.sent is h and t.sent_at == 9.0
    t.defer_final("fin")  # type: ignore[arg-type]
    assert t.take_final() == "fin" and t.take_final() is None
    t.hold("tok2", 4)  # type: ignore[arg-type]
    assert t.pass_turn() == "tok2" and t.turn_taken and t.held is None
    early = TokenTrack()
    early.hold("e", 1)  # type: ignore[arg-type]
    early.quote("signed")
    early.observe(h, 1.0)
    a, b = TokenTrack(), TokenTrack()
    a.inherit(early)
    b.inherit(early, held=False)
    assert (a.held, a.hop, a.handover_text, a.seen) == ("e", 1, "signed", h)
    assert (b.held, b.hop, b.handover_text, b.seen) == (None, -1, None, h)
    t.forget_seen()
    t.dropped(10.0)
    assert t.seen is None and t.held is None and t.progress_at == 10.0


def test_the_book_prices_one_task_at_a_time():
    book = TaskBook()
    for tid, seq in (("b", 1), ("a", 0)):
        book.add(TaskRecord(tid, ["F x"], 1.0, "operator", "token", seq=seq))
        book.enqueue(tid)
    head = book.pop_head()
    assert head.task_id == "a" and book.queue == ["b"]
    book.price("a")
    book.price("a")  # (again: the same task)
    with pytest.raises(TaskStateError, match="task b priced while a is"):
        book.price("b")
    assert book.current == "a"
    book.release("b")  # not the one priced: nothing changes
    assert book.current == "a" and book.current_record() is head
    book.release("a")
    assert book.current is None


def test_random_walks_stay_on_the_table():
    """Random calls of every method: each either makes a listed transition or is refused with nothing changed."""
    rng = random.Random(22)
    for _ in range(200):
        r = rec()
        path = [r.state]
        for _ in range(8):
            name = rng.choice(sorted(MOVES))
            try:
                MOVES[name][0](r)
            except TaskStateError:
                assert r.state is path[-1]
                continue
            path.append(r.state)
        assert all(b in TRANSITIONS[a] for a, b in zip(path, path[1:], strict=False)), path


def test_handover_is_a_value():
    msg = {"task_id": "t1", "to": "robot2", "hop": 3, "injected_at": 1.5, "token": {"alpha": [None]},
           "sender": "robot1", "stamp": 9.0}
    h = Handover.from_message(msg)
    msg["token"]["alpha"][0] = "robot9"  # the message the value came from changes: the value does not
    assert h.token["alpha"] == [None]
    assert h.fields() == {"to": "robot2", "hop": 3, "injected_at": 1.5, "token": dict(h.token)}
    with pytest.raises(AttributeError):
        h.hop = 4  # type: ignore[misc]
    with pytest.raises(TypeError):
        h.token["alpha"] = []  # type: ignore[index]
    assert h == Handover("t1", "robot2", 3, 1.5, dict(h.token), "robot1", 9.0) and hash(h.task_id)
    with pytest.raises(TaskStateError, match="hop -1"):
        Handover("t1", "robot2", -1, 0.0, {})
    # injected_at is optional in token.schema.json: a hand-over without it is republished without it
    bare = Handover.from_message({k: v for k, v in msg.items() if k != "injected_at"})
    assert bare.injected_at is None and "injected_at" not in bare.fields() and bare.fields()["hop"] == 3
    out = h.fields()
    out["token"]["alpha"].append("robot7")  # what is published is a copy: the value stays as it was
    assert h.token["alpha"] == [None]
    # the copy is deep, and keeps every type (a tuple, a subclass of dict, ...)
    from collections import OrderedDict

    inner = OrderedDict(a=[1, {"b": (2, [3])}])
    t = Handover("t1", "robot2", 1, None, {"x": inner, "y": [[1.5, None, True]]})
    assert t.token == {"x": inner, "y": [[1.5, None, True]]} and type(t.token["x"]) is OrderedDict
    assert t.token["x"] is not inner and t.token["x"]["a"][1]["b"][1] is not inner["a"][1]["b"][1]
    inner["a"][1]["b"][1].append(4)
    assert t.token["x"]["a"][1]["b"] == (2, [3])


def test_robot_status_is_the_schemas():
    schema = resources.load_schema("robot_state.schema.json")
    assert [s.value for s in RobotStatus] == schema["properties"]["status"]["enum"]
    assert json.dumps({"status": RobotStatus.CYCLING}) == '{"status": "cycling"}' and str(RobotStatus.ERROR) == "error"
