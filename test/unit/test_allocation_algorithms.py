"""Token (Alg. 3), exact optimum and exhaustive baseline over cost tables."""

from __future__ import annotations

import json
import math
import random
import time

import pytest

from taskupdate_ros.allocation import (
    Allocation,
    AllocationError,
    allocate,
    exhaustive_allocate,
    optimal_allocate,
    token_allocate,
)
from taskupdate_ros.allocation.random_tables import random_team
from taskupdate_ros.tables import INF, RobotTables


def tables(robot: str, m: int, costs: dict[str, float]) -> RobotTables:
    """Tables from {"": c, "0": c, "0,1": c}; ζ_j = 1 iff {j} is feasible."""
    parsed = {frozenset(int(x) for x in k.split(",") if x): float(c) for k, c in costs.items()}
    zeta = [1 if math.isfinite(parsed.get(frozenset({j}), INF)) else 0 for j in range(m)]
    return RobotTables(robot, m, zeta, parsed)


def feasible(alloc: Allocation, team: list[RobotTables]) -> bool:
    return all(t.feasible(alloc.assignments[t.robot]) for t in team)


def instances(count: int, seed: int):
    rng = random.Random(seed)
    for _ in range(count):
        n, m = rng.randint(1, 4), rng.randint(0, 6)
        yield random_team(rng, n, m, p_able=rng.choice([0.3, 0.6, 0.9]), p_conflict=rng.choice([0.0, 0.2, 0.5]),
                          integer=rng.random() < 0.3)


def test_random_instances_token_vs_optimal_vs_exhaustive():
    incomplete = 0
    for team in instances(600, seed=7):
        opt, tok, exh = optimal_allocate(team), token_allocate(team), exhaustive_allocate(team, time_limit=None)
        for alloc in (opt, tok, exh):
            assert feasible(alloc, team)
            held = [j for p in alloc.assignments.values() for j in p]
            assert sorted(alloc.unassigned + held) == list(range(team[0].m))
            assert alloc.total_cost == pytest.approx(sum(t.cost(alloc.assignments[t.robot]) for t in team))
        # exhaustive is exact: same number of assigned sub-tasks, same cost
        assert len(exh.unassigned) == len(opt.unassigned)
        assert exh.total_cost == pytest.approx(opt.total_cost)
        assert not exh.timed_out
        # sub-tasks nobody can do are unassigned by every algorithm, never dropped
        nobody = [j for j in range(team[0].m) if not any(t.zeta[j] for t in team)]
        for alloc in (opt, tok, exh):
            assert set(nobody) <= set(alloc.unassigned)
        if len(tok.unassigned) > len(opt.unassigned):
            incomplete += 1  # the documented gap (see test_token_completeness_gap)
        else:
            assert len(tok.unassigned) == len(opt.unassigned)
            assert tok.total_cost >= opt.total_cost - 1e-9
    assert incomplete < 60  # rare on these instances (about 4 %), and recorded below


def test_complete_whenever_possible_without_conflicting_pairs():
    """Where every set of feasible sub-tasks is feasible together, the token always assigns everything."""
    rng = random.Random(11)
    for _ in range(300):
        team = random_team(rng, rng.randint(1, 4), rng.randint(0, 6), p_able=rng.choice([0.3, 0.6]), p_conflict=0.0)
        tok, opt = token_allocate(team), optimal_allocate(team)
        assert tok.unassigned == opt.unassigned
        assert tok.total_cost >= opt.total_cost - 1e-9


def test_token_completeness_gap():
    """Counterexample to the paper's completeness claim once feasibility is enforced (docs: decision 6).

    r1 can do sub-task 0 or 1 but not both; r2 only 0.  r1 takes the cheaper 0 and leaves 1; r2
    would have to take 0 *and* r1 switch to 1, but r1 has had its turn and r2 can only take sub-tasks
    from r1, never give r1 new ones.  The optimum (r1: {1}, r2: {0}) is complete.
    """
    team = [tables("r1", 2, {"": 0, "0": 1, "1": 2}), tables("r2", 2, {"": 0, "0": 5})]
    tok, opt = token_allocate(team), optimal_allocate(team)
    assert tok.alpha == ["r1", None] and tok.unassigned == [1]
    assert opt.alpha == ["r2", "r1"] and opt.unassigned == [] and opt.total_cost == 7


def test_conflict_resolution_repairs_greedy_pass():
    # r1 greedily takes both; r2 does both far cheaper and takes them over
    team = [tables("r1", 2, {"": 0, "0": 5, "1": 5, "0,1": 10}), tables("r2", 2, {"": 0, "0": 1, "1": 1, "0,1": 2})]
    assert token_allocate(team).alpha == ["r2", "r2"]
    assert token_allocate(team).total_cost == 2 == optimal_allocate(team).total_cost
    # non-additive: r2 is cheap for 0 only, so the best split moves just 0
    team = [tables("r1", 2, {"": 0, "0": 5, "1": 5, "0,1": 10}), tables("r2", 2, {"": 0, "0": 1, "1": 8, "0,1": 9})]
    tok = token_allocate(team)
    assert tok.alpha == ["r2", "r1"] and tok.total_cost == 6 == optimal_allocate(team).total_cost
    # repaired against two holders in turn
    team = [tables("r1", 3, {"": 0, "0": 4, "1": 4, "0,1": 8}), tables("r2", 3, {"": 1, "2": 3}),
            tables("r3", 3, {"": 0, "0": 1, "2": 1, "0,2": 1.5})]
    tok = token_allocate(team)
    assert tok.alpha == ["r3", "r1", "r3"]
    assert tok.total_cost == pytest.approx(optimal_allocate(team).total_cost)


def test_token_is_a_heuristic():
    """Pairwise resolution misses a gain that needs two holders at once: token 4, optimum 3."""
    team = [tables("r1", 2, {"": 0, "0": 2}), tables("r2", 2, {"": 0, "1": 2}),
            tables("r3", 2, {"": 0, "0": 3, "1": 3, "0,1": 3})]
    assert token_allocate(team).total_cost == 4
    assert optimal_allocate(team).alpha == ["r3", "r3"] and optimal_allocate(team).total_cost == 3


def test_self_assignment_keeps_sets_feasible():
    # {0,1} and {1,2} infeasible: r1 takes the largest feasible subset, cheapest among the largest
    team = [tables("r1", 3, {"": 0, "0": 1, "1": 1, "2": 1, "0,2": 3})]
    alloc = token_allocate(team)
    assert alloc.alpha == ["r1", None, "r1"] and alloc.unassigned == [1]
    assert optimal_allocate(team).total_cost == 3 and len(optimal_allocate(team).unassigned) == 1


def test_unassignable_subtasks_are_reported():
    team = [tables("r1", 3, {"": 1, "0": 2}), tables("r2", 3, {"": 1, "0": 3})]
    for algo in ("token", "optimal", "exhaustive"):
        alloc = allocate(team, algo)
        assert alloc.alpha == ["r1", None, None] and alloc.unassigned == [1, 2], algo
        assert alloc.assignments == {"r1": [0], "r2": []} and alloc.total_cost == 3
        assert alloc.costs == {"r1": 2, "r2": 1}


def test_empty_team_and_mismatched_tables_rejected():
    with pytest.raises(AllocationError):
        optimal_allocate([])
    with pytest.raises(AllocationError):
        token_allocate([tables("r1", 1, {"": 0}), tables("r2", 2, {"": 0})])
    with pytest.raises(AllocationError):
        exhaustive_allocate([tables("r1", 1, {"": 0}), tables("r1", 1, {"": 0})])
    with pytest.raises(AllocationError):
        allocate([tables("r1", 1, {"": 0})], "greedy")


def test_exhaustive_time_limit():
    rng = random.Random(3)
    team = random_team(rng, 12, 10, p_able=1.0, p_conflict=0.0)
    alloc = exhaustive_allocate(team, time_limit=0.2)
    assert alloc.timed_out and alloc.timings["allocation"] < 1.0
    assert feasible(alloc, team)


def test_optimal_n20_m10_under_a_second():
    rng = random.Random(5)
    team = random_team(rng, 20, 10, p_able=1.0, p_conflict=0.0)  # every one of 20 x 1024 sets feasible
    cpu = time.process_time()
    alloc = optimal_allocate(team)
    cpu = time.process_time() - cpu  # CPU seconds: the wall time grows with the machine's load (1.16 s at load 8)
    assert alloc.complete and cpu < 1.0, (cpu, alloc.timings)


def test_allocation_json_matches_the_plan_object():
    team = [tables("r1", 3, {"": 1, "0": 2, "1": 2, "0,1": 2.5}), tables("r2", 3, {"": 1, "2": 4})]
    alloc = optimal_allocate(team)
    data = json.loads(json.dumps(alloc.to_json(), allow_nan=False))
    assert list(data) == ["algorithm", "alpha", "assignments", "costs", "total_cost", "unassigned", "timings"]
    assert data["alpha"] == ["r1", "r1", "r2"] and data["assignments"] == {"r1": [0, 1], "r2": [2]}
    assert data["costs"] == {"r1": 2.5, "r2": 4.0} and data["total_cost"] == 6.5 and data["unassigned"] == []
    back = Allocation.from_json(data)
    assert back.alpha == alloc.alpha and back.total_cost == alloc.total_cost
    with pytest.raises(AllocationError):
        Allocation.from_json({**data, "unassigned": [1]})
    with pytest.raises(AllocationError):
        Allocation.from_json({"alpha": []})
