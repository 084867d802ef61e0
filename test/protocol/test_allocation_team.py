"""The team's default allocation: exact optimum within its time budget, local search beyond, never worse
than the token; the robot nodes use it by default (mode token+optimal)."""

import inspect
import random

import pytest
from helpers.local_team import LocalTeam

from taskupdate_ros.allocation import allocate, optimal_allocate, team_allocate, token_allocate
from taskupdate_ros.allocation.random_tables import random_team
from taskupdate_ros.allocation.team import optimal_fits
from taskupdate_ros.nodes.robot import DEFAULT_MODE, MODES, RobotNode
from taskupdate_ros.tables import subset_key


def key(a):
    return len(a.unassigned), a.total_cost


@pytest.mark.parametrize("seed", range(20))
def test_team_allocation_is_the_optimum_within_budget(seed):
    rng = random.Random(seed)
    team = random_team(rng, rng.randint(1, 8), rng.randint(1, 7))
    got = team_allocate(team)
    opt = optimal_allocate(team)
    assert key(got) == pytest.approx(key(opt))
    assert key(got) <= key(token_allocate(team))
    assert allocate(team, "team").alpha == got.alpha


def test_budget_decides_between_optimum_and_local_search():
    assert optimal_fits(20, 10)  # every point of both experiment sweeps
    assert not optimal_fits(20, 16) and not optimal_fits(1, 17)
    assert not optimal_fits(20, 10, time_budget=0.0)


@pytest.mark.xdist_group("improved")  # (with the check below, on one pytest-xdist worker: it reads what this collects)
@pytest.mark.parametrize("seed", range(30))
def test_local_search_beyond_the_budget_never_loses_to_the_token(seed):
    rng = random.Random(100 + seed)
    team = random_team(rng, rng.randint(2, 8), rng.randint(2, 8))
    tok = token_allocate(team)
    got = team_allocate(team, tok, time_budget=0.0)  # no exact optimum: improvement pass only
    assert got.algorithm in ("token", "token+improved")
    assert key(got) <= key(tok)
    for r, subset in got.assignments.items():  # every robot's set is feasible and priced as its table says
        t = next(t for t in team if t.robot == r)
        assert t.cost(subset) == pytest.approx(got.costs[r])
    assert key(got) >= key(optimal_allocate(team))
    IMPROVED.append(got.algorithm == "token+improved")


IMPROVED: list = []


@pytest.mark.xdist_group("improved")  # (on the worker that ran the test above: it checks what that collected)
def test_local_search_improves_somewhere():
    if not IMPROVED:
        pytest.skip("run together with the test above")
    assert any(IMPROVED)


def test_default_mode_is_the_team_allocation():
    assert DEFAULT_MODE == "token+optimal" and DEFAULT_MODE in MODES
    assert inspect.signature(RobotNode).parameters["mode"].default == DEFAULT_MODE
    rng = random.Random(7)
    tabs = random_team(rng, 4, 4)
    costs = {t.robot: {subset_key(s): c for s, c in t.costs.items()} for t in tabs}
    team = LocalTeam(costs)  # no mode given: the nodes' default
    team.inj.publish(["F a", "F b", "F c", "F d"], task_id="t")
    assert team.run(until=lambda: "t" in team.mon.allocations, duration=20)
    a = team.mon.allocations["t"]
    ordered = sorted(tabs, key=lambda t: t.robot)
    assert a["mode"] == "token+optimal"
    assert a["total_cost"] == pytest.approx(optimal_allocate(ordered).total_cost)
    assert a["token_result"]["alpha"] == token_allocate(ordered).alpha  # Alg. 3 reported side by side
