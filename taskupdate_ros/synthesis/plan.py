"""Behaviours: lasso plans through the product of a robot model and Büchi automata.

A :class:`Plan` is ``prefix · cycle^ω``: the robot visits ``prefix[0..]`` once, then
repeats ``cycle`` forever (``cycle[0]`` is the product state q* where the prefix ends and
the cycle starts and closes).  Each :class:`Step` carries the robot state, its region and
actions, the cumulative cost of reaching it, and the state of every automaton of the plan
after reading the step's label (``buchi``), so execution can continue the same run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from taskupdate_ros.ltl.buchi import Buchi

if TYPE_CHECKING:
    from taskupdate_ros.model.robot import RobotModel


@dataclass(frozen=True)
class Step:
    state: int                 # robot-model state index
    region: str
    actions: tuple[str, ...]   # capability propositions true in this state
    label: frozenset[str]      # full label L(s)
    cost: float                # cumulative cost of reaching this step from the plan's start
    buchi: tuple[int, ...]     # state of every automaton of the plan after reading ``label``

    def to_json(self) -> dict[str, Any]:
        return {"region": self.region, "actions": list(self.actions), "cost": _num(self.cost),
                "state": self.state, "buchi": list(self.buchi)}


@dataclass
class Plan:
    """A lasso behaviour of one robot for a set of automata.

    ``automata[i]`` is the Büchi automaton whose states are ``step.buchi[i]``;
    ``roles[i]`` is ``"current"`` or the 0-based index of the new sub-task it encodes.
    ``prefix_cost`` is the cost of reaching ``cycle[0]``; ``cycle_cost`` the cost of one
    turn of the cycle (including the closing move back to ``cycle[0]``); ``period_cost`` the cost
    of one period of the robot's motion along it when that is shorter than a turn (a cycle of k
    stays in one robot state through several automaton states: the robot's behaviour, the word
    ``prefix · L(s)^ω``, is one stay repeated, so it costs one stay), else None; ``cost`` is
    ``prefix_cost + suffix_weight * (period_cost or cycle_cost)``.
    """

    robot: str
    prefix: list[Step]
    cycle: list[Step]
    prefix_cost: float
    cycle_cost: float
    suffix_weight: float
    automata: list[Buchi] = field(repr=False)
    roles: list[Any] = field(default_factory=list)
    period_cost: float | None = None

    @property
    def cost(self) -> float:
        if not self.suffix_weight:
            return self.prefix_cost
        return self.prefix_cost + self.suffix_weight * (self.cycle_cost if self.period_cost is None
                                                        else self.period_cost)

    # -- positions on the infinite run --------------------------------------
    def step_at(self, t: int) -> Step:
        """The step at position ``t`` of ``prefix · cycle^ω``."""
        if t < len(self.prefix):
            return self.prefix[t]
        return self.cycle[(t - len(self.prefix)) % len(self.cycle)]

    def steps(self, n: int) -> list[Step]:
        return [self.step_at(t) for t in range(n)]

    def cost_until(self, t: int) -> float:
        """Cost of the moves from position 0 to position ``t``."""
        if t < len(self.prefix):
            return self.prefix[t].cost
        k, r = divmod(t - len(self.prefix), len(self.cycle))
        return self.prefix_cost + k * self.cycle_cost + (self.cycle[r].cost - self.prefix_cost)

    def word(self) -> tuple[list[frozenset[str]], list[frozenset[str]]]:
        """The behaviour as a lasso word ``(prefix labels, cycle labels)``."""
        return [s.label for s in self.prefix], [s.label for s in self.cycle]

    def formulas(self) -> list[str]:
        return [b.formula or f"<automaton {i}>" for i, b in enumerate(self.automata)]

    # -- printing / export ---------------------------------------------------
    def format(self, indent: str = "") -> str:
        period = "" if self.period_cost is None else f", period {_fmt(self.period_cost)}"
        lines = [f"{indent}cost {_fmt(self.cost)} (prefix {_fmt(self.prefix_cost)}, "
                 f"cycle {_fmt(self.cycle_cost)}{period}"
                 + (f", suffix weight {self.suffix_weight:g})" if self.suffix_weight else ")")]
        lines.append(f"{indent}prefix:" + ("" if self.prefix else " (empty)"))
        for i, s in enumerate(self.prefix):
            lines.append(f"{indent}  {i:3d}  {_step_text(s)}")
        lines.append(f"{indent}cycle (repeats):")
        for i, s in enumerate(self.cycle):
            lines.append(f"{indent}  {len(self.prefix) + i:3d}  {_step_text(s)}")
        lines.append(f"{indent}  ...  back to step {len(self.prefix)}")
        return "\n".join(lines)

    __str__ = format

    def to_json(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "cost": _num(self.cost),
            "prefix_cost": _num(self.prefix_cost),
            "cycle_cost": _num(self.cycle_cost),
            **({} if self.period_cost is None else {"period_cost": _num(self.period_cost)}),
            "suffix_weight": self.suffix_weight,
            "automata": [{"formula": f, "role": r} for f, r in zip(self.formulas(), self.roles, strict=False)],
            "prefix": [s.to_json() for s in self.prefix],
            "cycle": [s.to_json() for s in self.cycle],
        }


def _step_text(s: Step) -> str:
    acts = ", ".join(s.actions) if s.actions else "-"
    return f"{s.region:<10} {acts:<24} cost {_fmt(s.cost)}"


def _fmt(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{x:.4g}"


def _num(x: float) -> float | None:
    return round(x, 9) if math.isfinite(x) else None


def make_steps(model: RobotModel, states: Sequence[int], costs: Sequence[float],
               buchi: Sequence[tuple[int, ...]]) -> list[Step]:
    info = model._cache.get("step_info")  # (region, actions, label) per robot state, computed once per model
    if info is None:
        info = model._cache["step_info"] = [(model.region(s), model.actions(s), model.labels[s])
                                            for s in range(model.num_states)]
    out = []
    for s, c, z in zip(states, costs, buchi, strict=False):
        region, actions, label = info[s]
        out.append(Step(s, region, actions, label, c, tuple(z)))
    return out
