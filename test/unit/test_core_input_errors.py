"""Input mistakes in the core are the package's own errors (InputError / InputTypeError, both TaskUpdateError,
and still ValueError / TypeError), found before any work starts: compute_tables checks its method, suffix weight
and state budget before the first search; translate checks its backend and argument type before parsing."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from taskupdate_ros.allocation.optimal import MAX_M, optimal_masks
from taskupdate_ros.errors import InputError, InputTypeError, LTLSyntaxError, TaskUpdateError
from taskupdate_ros.ltl import parse, translate
from taskupdate_ros.model import WTS, load_scenario
from taskupdate_ros.synthesis import tables as synth_tables
from taskupdate_ros.synthesis.api import initial_execution
from taskupdate_ros.tables import RobotTables

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"


@pytest.fixture(scope="module")
def robot1():
    sc = load_scenario(str(PAPER))
    model, _, _, state = initial_execution(sc, "robot1")
    return model, state, [translate(f) for f in sc.new_task.subtasks]


@pytest.fixture
def searches(monkeypatch):
    """The number of single-subset searches compute_tables started."""
    count = [0]
    real = synth_tables.solve_subset

    def counted(*args, **kw):
        count[0] += 1
        return real(*args, **kw)

    monkeypatch.setattr(synth_tables, "solve_subset", counted)
    return count


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("kw, problem", [
    ({"method": "bogus"}, "unknown method 'bogus' \\(shared, levelwise, reference\\)"),
    ({"suffix_weight": -1.0}, "suffix_weight must be a finite number >= 0, got -1.0"),
    ({"suffix_weight": math.nan}, "suffix_weight must be a finite number >= 0"),
    ({"state_budget": 0}, "state_budget must be a positive integer, got 0"),
    ({"state_budget": 2.5}, "state_budget must be a positive integer, got 2.5"),
])
def test_compute_tables_refuses_bad_arguments_before_any_search(robot1, searches, k, kw, problem):
    """One sub-task used to be accepted silently with method="bogus" (no joint search to reach the check);
    three were refused only after every singleton had been searched."""
    model, state, subs = robot1
    assert len(subs) >= 3
    args = {"suffix_weight": 0.0, **kw}
    w = args.pop("suffix_weight")
    with pytest.raises(InputError, match=problem) as err:
        synth_tables.compute_tables(model, state, subs[:k], w, **args)
    assert isinstance(err.value, TaskUpdateError) and isinstance(err.value, ValueError)
    assert searches[0] == 0


def test_compute_tables_still_computes_with_each_method(robot1, searches):
    model, state, subs = robot1
    got = {m: synth_tables.compute_tables(model, state, subs, method=m).costs for m in synth_tables.METHODS}
    assert searches[0] > 0
    assert got["shared"] == got["reference"]


def test_translate_input_mistakes_are_the_packages_errors():
    with pytest.raises(InputTypeError, match="expected a Formula or a string, got int") as err:
        translate(3)  # type: ignore[arg-type]
    assert isinstance(err.value, TypeError) and isinstance(err.value, TaskUpdateError)
    with pytest.raises(InputError, match="unknown backend 'bogus' \\(auto, builtin, spot\\)") as err2:
        translate("F a", backend="bogus")
    assert isinstance(err2.value, ValueError)
    with pytest.raises(InputError, match="unknown backend"):  # checked before the formula is parsed
        translate("F (", backend="bogus")
    with pytest.raises(LTLSyntaxError):
        translate("F (")
    assert translate(parse("F a"), backend="builtin").num_states >= 1


def test_other_core_input_mistakes_are_input_errors():
    with pytest.raises(InputError, match="negative cost"):
        WTS.build("m", {"a": set(), "b": set()}, "a", [("a", "b", -1.0)])
    with pytest.raises(InputError, match="not a state"):
        WTS.build("m", {"a": set()}, "zz", [])
    with pytest.raises(InputError, match="beyond m=1"):
        RobotTables.from_json({"robot": "r", "m": 1, "zeta": [1], "costs": {"": 1, "3": 2}})
    with pytest.raises(InputError, match="zeta has 2 entries"):
        RobotTables.from_json({"robot": "r", "m": 1, "zeta": [1, 1], "costs": {"": 1}})
    with pytest.raises(InputError, match=f"m <= {MAX_M}"):
        optimal_masks([[0.0]], MAX_M + 1)
