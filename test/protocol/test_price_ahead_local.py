"""A backlog of tasks on the local bus (issue 23, item 2): with pricing ahead, each robot waits for synthesis
once (its first task); every later task's tables were computed while the task before was decided, whatever
the robot was given (asserted from the robots' tables_ready events).  Without it, every task is a wait."""

from __future__ import annotations

from collections import Counter

import pytest
from helpers.local_team import ROOT, LocalTeam

from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

TASKS = [["F(room4 & pick_up)", "F(room5 & drop_off)", "F(room3 & scan)"],
         ["F(room1 & pull_lever)", "F(room2 & pick_up)", "GF(room5 & scan)"],
         ["F(room2 & use_camera)", "F(room4 & scan)"],
         ["F(room3 & pick_up)", "F(room1 & use_camera)"],
         ["F(room5 & scan)", "F(room2 & drop_off)", "F(room4 & use_camera)"]]


def _drain(ahead: bool):
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    planners: list[ScenarioPlanner] = []

    def planner(rid: str) -> ScenarioPlanner:
        planners.append(ScenarioPlanner(sc, rid, price_ahead=ahead))
        return planners[-1]

    team = LocalTeam({r: {} for r in sc.robots}, planner=planner, wait_at_step=2)
    try:
        ids = [f"t{k}" for k in range(len(TASKS))]
        for tid, sub in zip(ids, TASKS, strict=True):
            team.inj.publish(sub, task_id=tid)
        assert team.run(until=lambda: all(t in team.mon.allocations for t in ids), duration=120)
        ready = [e for e in team.events("tables_ready") if e["task_id"] in ids]
        assert {(e["sender"], e["task_id"]) for e in ready} == {(r, t) for r in sc.robots for t in ids}
        taken = {r: sum(bool(team.mon.allocations[t]["assignments"].get(r)) for t in ids) for r in sc.robots}
        assignments = {t: team.mon.allocations[t]["assignments"] for t in ids}
        return ready, taken, assignments
    finally:
        for p in planners:
            p.close()


@pytest.mark.timeout(120)
def test_a_backlog_drains_with_one_synthesis_wait_per_robot():
    ready, taken, _ = _drain(True)
    waits = Counter(e["sender"] for e in ready if not e["details"]["priced_ahead"])
    assert all(n <= 1 for n in waits.values()), waits
    assert sum(taken.values()) >= 5  # robots took sub-tasks along the way: the union case was exercised


@pytest.mark.timeout(120)
def test_without_pricing_ahead_every_task_is_a_wait_and_the_allocations_are_the_same():
    ready, _, plain = _drain(False)
    assert not any(e["details"]["priced_ahead"] for e in ready)
    assert _drain(True)[2] == plain  # the served tables allocate exactly as the tables computed at each turn
