"""The bounds of a robot's share of the committed log (nodes/team_log.py), at the bound and one over: cancels
held until the log decides them (MAX_CANCELS), task ids per task_rejected event (REFUSALS_PER_EVENT, none
lost past it), the allocation text an Allocate entry carries (MAX_ALLOCATION_TEXT), and what the log
remembers delivering, adopting and proposing (MAX_REMEMBERED, MAX_PROPOSALS)."""

from __future__ import annotations

import pytest
from test_reliability_faults import EVERYONE, TASK, Team

from taskupdate_ros.consensus import Cancel
from taskupdate_ros.consensus.commands import MAX_ALLOCATION_TEXT, Allocate, command_from_dict
from taskupdate_ros.consensus.validate import ConsensusError
from taskupdate_ros.nodes import team_log
from taskupdate_ros.nodes.admission import AdmissionLimits

THREE = {r: EVERYONE[r] for r in ("robot1", "robot2", "robot3")}


def _alone(**kw):
    """robot1 of a team of three, the others never started: no quorum, the log decides nothing (what it holds
    stays held)."""
    return Team(THREE, started=("robot1",), **kw)


def test_cancels_held_up_to_the_bound_one_more_is_refused_with_one_line():
    team = _alone()
    log = team.nodes["robot1"].order
    for k in range(team_log.MAX_CANCELS):
        log.offer_cancel(Cancel(f"t{k}", "injector", (), f"c{k}"))
    team.bus.run(duration=0.5)
    assert len(log.cancels) == team_log.MAX_CANCELS and not team.events("cancel_refused")
    log.offer_cancel(Cancel("t-over", "injector", (), "c-over"))
    team.bus.run(duration=0.5)
    refused = team.events("cancel_refused")
    assert len(refused) == 1 and refused[0]["details"]["cancel_id"] == "c-over"
    assert "\n" not in refused[0]["message"] and "256 cancels wait for the team's log" in refused[0]["message"]
    assert "c0" in log.cancels and "c-over" not in log.cancels  # the held ones are kept, none dropped


@pytest.mark.parametrize("over", [0, 1])
def test_refusals_per_event_at_the_bound_and_one_over_none_lost(over):
    limits = AdmissionLimits(per_operator=1, total=1)
    team = _alone(admission=limits)
    log = team.nodes["robot1"].order
    held = 4 * limits.total + limits.per_operator  # what a robot holds for the log before it refuses
    n = team_log.REFUSALS_PER_EVENT + over
    ids = [f"f{k}" for k in range(held + n)]
    for tid in ids:
        team.inj.publish(TASK, task_id=tid)
    team.bus.run(duration=1.0)
    assert len(log.pending) == held
    everything = [e for e in team.events("task_rejected") if e["sender"] == "robot1"]
    events = [e for e in everything if not e["details"].get("repeat")]
    again = [e for e in everything if e["details"].get("repeat")]  # each said once more, a token_retry later
    assert [e["details"]["task_ids"] for e in again] == [e["details"]["task_ids"] for e in events]
    sizes = [len(e["details"]["task_ids"]) for e in events]
    assert sizes == ([team_log.REFUSALS_PER_EVENT] + ([1] if over else []))
    refused = [t for e in events for t in e["details"]["task_ids"]]
    assert sorted(refused) == sorted(ids[held:])  # every one beyond the bound refused and reported
    assert all("\n" not in e["message"] and "limit" in e["message"] for e in events)


def test_allocation_text_at_the_bound_is_accepted_one_over_is_refused_with_one_line():
    def entry(chars):
        return Allocate("t1", "0" * 64, ("robot1",), "robot1", ("robot1",), "x" * chars).to_dict()

    assert command_from_dict(entry(MAX_ALLOCATION_TEXT), "entry").text == "x" * MAX_ALLOCATION_TEXT
    with pytest.raises(ConsensusError) as exc:
        command_from_dict(entry(MAX_ALLOCATION_TEXT + 1), "entry")
    assert "text" in str(exc.value) and str(MAX_ALLOCATION_TEXT) in str(exc.value) and "\n" not in str(exc.value)


def test_an_allocation_over_the_text_bound_is_not_proposed_and_said_so():
    team = _alone()
    log = team.nodes["robot1"].order
    log.offer_allocation({"task_id": "big", "sender": "robot2", "alpha": ["robot2"]}, "x" * (MAX_ALLOCATION_TEXT + 1))
    team.bus.run(duration=0.3)
    assert "big" not in log.offers
    assert any("over the log's 400000" in e["message"] for e in team.events("error"))
    log.offer_allocation({"task_id": "ok", "sender": "robot2", "alpha": ["robot2"]}, "x" * MAX_ALLOCATION_TEXT)
    assert "ok" in log.offers


def test_what_the_log_remembers_is_bounded_and_the_team_still_allocates_each_task_once(monkeypatch):
    monkeypatch.setattr(team_log, "MAX_REMEMBERED", 3)
    team = Team(THREE)
    tids = [f"t{k}" for k in range(6)]
    for tid in tids:
        team.inj.publish(TASK, task_id=tid)
    assert team.run(lambda: all(t in team.mon.allocations for t in tids), duration=60)
    team.bus.run(duration=2.0)
    texts = team.allocation_texts()
    assert all(len(texts[t]) == 1 for t in tids)
    for n in team.nodes.values():
        assert len(n.order.delivered) <= 3 and len(n.order.adopted) <= 3
        assert all(n.allocation_of(t) == team.mon.allocations[t] for t in tids)


def test_remember_drops_the_oldest_beyond_its_cap():
    from collections import OrderedDict

    d: OrderedDict[int, None] = OrderedDict()
    for k in range(5):
        team_log._remember(d, k, None, 3)
    assert list(d) == [2, 3, 4]
    team_log._remember(d, 2, None, 3)  # seen again: now the newest
    team_log._remember(d, 5, None, 3)
    assert list(d) == [4, 2, 5]


def test_a_task_is_not_proposed_again_while_its_entry_waits_for_its_commit():
    """The followers' answers are lost for longer than the proposal retry (2 token_retry): the leader keeps its
    one AdmitTask entry (a second one of the same id could be decided otherwise), which commits once they heal."""
    team = Team(THREE, token_retry=0.2)  # a retry after 0.4 s, check-quorum's step-down after 1 s
    lead = next(r for r, n in team.nodes.items() if n.order.leader)
    cut = {"on": True}
    team.bus.fault = lambda topic, data, src, dst: [] if (cut["on"] and topic.endswith("/raft") and dst == lead
                                                          and src != lead) else None
    team.inj.publish(TASK, task_id="slow")
    team.bus.run(duration=0.9)
    assert team.nodes[lead].order.leader
    log = team.nodes[lead].order.node.replica.node.log
    admits = [e for e in log.entries if getattr(e.command, "task_id", None) == "slow" and e.command.kind == "admit"]
    assert len(admits) == 1, admits
    cut["on"] = False
    assert team.run(lambda: "slow" in team.mon.allocations, duration=30)
