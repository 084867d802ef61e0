"""Executing a plan: where a robot is after k steps, and which Büchi states its run may be in.

Büchi automata are nondeterministic; the robot's own plan fixes one run (PAPER_NOTES 3),
whose states are read off the plan's steps (``buchi_states``).  The executed word does not fix the
run, though: every state reachable from the start by the labels read so far (``reachable``, the
history-consistent states) continues the same word, and the tables are computed from all of them
(issue 13), so a plan never depends on the choices the original plan's run made.  An
:class:`ExecutionState` is a snapshot a robot node can take at any step; its current task
is a list of components ``(Büchi automaton, state)`` (several after the robot absorbed
new sub-tasks), each of which has already read the label of the current robot state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from taskupdate_ros.ltl.buchi import Buchi
from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.lasso import min_lasso
from taskupdate_ros.synthesis.plan import Plan


@dataclass
class ExecutionState:
    """Snapshot of a robot executing ``plan``.

    ``robot_state`` is the robot-model state at global step ``step`` (0 = the start);
    ``automata[i]`` is in state ``buchi_states[i]`` after reading ``L(robot_state)``;
    ``history`` holds the labels of the steps strictly before the current one and
    ``trajectory`` the robot states of steps ``0..step``; ``accepted[i]`` says whether the
    run of ``automata[i]`` has visited an accepting state so far.  ``position`` is the
    current position on ``plan`` (``plan.step_at(position)`` is the current step) and
    ``cost`` the cost spent so far.  ``reachable[i]`` is the sorted set of states of
    ``automata[i]`` reachable by the labels component ``i`` has read (from the step it started
    on, up to and including the current one); it always contains ``buchi_states[i]``.  Empty
    (a snapshot built by hand) means the plan's run states only, see :meth:`consistent`.
    """

    robot: str
    robot_state: int
    automata: list[Buchi]
    buchi_states: list[int]
    step: int = 0
    history: list[frozenset[str]] = field(default_factory=list)
    trajectory: list[int] = field(default_factory=list)
    accepted: list[bool] = field(default_factory=list)
    plan: Plan | None = None
    position: int = 0
    cost: float = 0.0
    roles: list[Any] = field(default_factory=list)
    reachable: list[tuple[int, ...]] = field(default_factory=list)

    def consistent(self) -> list[tuple[int, ...]]:
        """Per component, the history-consistent states the current task continues from."""
        if len(self.reachable) == len(self.automata):
            return list(self.reachable)
        return [(z,) for z in self.buchi_states]

    @property
    def components(self) -> list[tuple[Buchi, int]]:
        """The current task as ``[(automaton, state), ...]``."""
        return list(zip(self.automata, self.buchi_states, strict=False))

    def formulas(self) -> list[str]:
        return [b.formula or f"<automaton {i}>" for i, b in enumerate(self.automata)]

    def label(self, model: RobotModel) -> frozenset[str]:
        return model.labels[self.robot_state]

    def progress(self) -> list[dict[str, Any]]:
        """Per component: formula, Büchi state, accepting now, accepted at some point so far."""
        return [{"formula": b.formula, "state": z, "accepting": b.is_accepting(z), "accepted": acc}
                for b, z, acc in zip(self.automata, self.buchi_states, self.accepted, strict=False)]


def start_execution(model: RobotModel, plan: Plan) -> ExecutionState:
    """The robot at step 0 of ``plan`` (which must start at the robot's initial state)."""
    first = plan.step_at(0)
    label = model.labels[first.state]
    return ExecutionState(model.name, first.state, list(plan.automata), list(first.buchi), 0, [], [first.state],
                          [b.is_accepting(z) for b, z in zip(plan.automata, first.buchi, strict=False)], plan, 0, 0.0,
                          list(plan.roles), [b.successors(b.initial, label) for b in plan.automata])


def _read(automata: Sequence[Buchi], sets: Sequence[tuple[int, ...]], label: frozenset[str]
          ) -> list[tuple[int, ...]]:
    """Every automaton's set of states after reading one more label."""
    return [tuple(sorted({z2 for z in zs for z2 in b.successors(z, label)})) for b, zs in zip(automata, sets,
                                                                                                strict=True)]


def advance(state: ExecutionState, model: RobotModel, n: int = 1) -> ExecutionState:
    """Follow the plan ``n`` more steps (a new snapshot; ``state`` is not modified)."""
    if state.plan is None:
        raise ValueError("no plan to follow")
    plan = state.plan
    history = list(state.history)
    traj = list(state.trajectory)
    accepted = list(state.accepted)
    pos = state.position
    cur = plan.step_at(pos)
    cost = state.cost
    reach = state.consistent()
    for _ in range(n):
        history.append(model.labels[cur.state])
        nxt = plan.step_at(pos + 1)
        cost += plan.cost_until(pos + 1) - plan.cost_until(pos)
        pos += 1
        cur = nxt
        reach = _read(plan.automata, reach, model.labels[cur.state])
        traj.append(cur.state)
        accepted = [a or b.is_accepting(z) for a, b, z in zip(accepted, plan.automata, cur.buchi, strict=False)]
    return replace(state, robot_state=cur.state, buchi_states=list(cur.buchi), step=state.step + n,
                   history=history, trajectory=traj, accepted=accepted, position=pos, cost=cost, reachable=reach)


def execute(model: RobotModel, plan: Plan, steps: int) -> ExecutionState:
    """``steps`` steps of ``plan`` from its start."""
    return advance(start_execution(model, plan), model, steps) if steps else start_execution(model, plan)


def adopt(state: ExecutionState, plan: Plan) -> ExecutionState:
    """Switch to a new plan that starts at the current robot state (e.g. after an allocation).

    The plan's automata become the current task (the old components continue their runs
    inside it; the new sub-tasks' automata start here).
    """
    first = plan.step_at(0)
    if first.state != state.robot_state:
        raise ValueError(f"plan starts in state {first.state}, robot is in {state.robot_state}")
    n_old = len(state.automata)
    label = frozenset(first.label)
    reach = state.consistent() + [b.successors(b.initial, label) for b in plan.automata[n_old:]]
    new = zip(plan.automata[n_old:], first.buchi[n_old:], strict=False)
    accepted = list(state.accepted) + [b.is_accepting(z) for b, z in new]
    accepted = [a or b.is_accepting(z) for a, b, z in zip(accepted, plan.automata, first.buchi, strict=False)]
    return replace(state, automata=list(plan.automata), buchi_states=list(first.buchi), plan=plan, position=0,
                   accepted=accepted, roles=list(plan.roles), reachable=reach)


def current_plan(model: RobotModel, automata: Sequence[Buchi], suffix_weight: float = 0.0) -> Plan | None:
    """The robot's current behaviour: minimum-cost lasso of ``A_i x B_curr`` from its start."""
    return min_lasso(model, model.initial, automata, [None] * len(automata), suffix_weight,
                     ["current"] * len(automata))
