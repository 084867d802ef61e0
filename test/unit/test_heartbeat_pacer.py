"""The heartbeat's pace (nodes/heartbeat.py): at once when what the team acts on changed, else every quiet_beat."""

from __future__ import annotations

from taskupdate_ros.nodes.beat_pacer import BeatPacer
from taskupdate_ros.nodes.reliability import ReliabilityConfig


def _beat(step=3, region="r1", status="executing", **more):
    return {"robot": "robot1", "status": status, "step": step, "region": region, "progress": {"index": step},
            "assigned": [], "consensus": {"role": "follower", "leader": "robot2"}, **more}


def test_quiet_beat_is_a_quarter_of_the_liveness_timeout_within_a_step_and_two_seconds():
    assert ReliabilityConfig.from_options(0.2).quiet_beat == 0.75  # liveness 3 s
    assert ReliabilityConfig.from_options(1.0).quiet_beat == 2.0  # liveness 10 s: at most 2 s
    assert ReliabilityConfig.from_options(0.1, liveness_timeout=0.2).quiet_beat == 0.1  # at least a step


def test_progress_alone_waits_for_the_quiet_beat_and_a_change_goes_at_once():
    now = [0.0]
    pacer = BeatPacer(lambda: now[0])
    assert pacer.due(_beat(), 0.75)
    pacer.sent(_beat())
    for k in range(1, 4):  # moving on the plan (step, region, progress): not what the team acts on
        now[0] = 0.2 * k
        assert not pacer.due(_beat(step=3 + k, region=f"r{k}"), 0.75)
    now[0] = 0.8  # the quiet beat: sent whatever changed
    assert pacer.due(_beat(step=7), 0.75)
    pacer.sent(_beat(step=7))
    now[0] = 1.0
    assert pacer.due(_beat(step=8, status="waiting"), 0.75)  # a status change: at this step
    assert pacer.due(_beat(step=8, assigned=[1]), 0.75)
    assert pacer.due(_beat(step=8, consensus={"role": "candidate", "leader": None}), 0.75)
    assert pacer.due(_beat(step=8, wants_tables=[{"task_id": "t", "robots": ["robot3"]}]), 0.75)  # a retry
    assert not pacer.due(_beat(step=8), 0.75) and pacer.skipped == 4
