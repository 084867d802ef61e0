"""Execution against what a robot really did: a step that ended in another state, and re-planning from there.

A robot that executes its plan on a real (or simulated) body may end a step somewhere the plan did not say
(the move failed half-way, the robot was pushed, Nav2 reached another room).  :func:`relocate` records that
step as it happened: the label of the state the robot really reached is read by every automaton of the
current task from its history-consistent states (the same rule the tables use, issue 13), so the executed
word - and everything later checked on it (``ltl.holds``) - is the true one.  :func:`replan` then computes the
minimum-cost behaviour for the same task from there, as for a new task with no new sub-tasks
(the search :func:`~taskupdate_ros.synthesis.tables.compute_tables` makes for Γ(∅) from a snapshot).

Pure: no transport, no node; the node's body driver (nodes/body.py) calls these.
"""

from __future__ import annotations

from dataclasses import replace

from taskupdate_ros.model.robot import RobotModel
from taskupdate_ros.synthesis.execution import ExecutionState, _read
from taskupdate_ros.synthesis.lasso import min_lasso
from taskupdate_ros.synthesis.plan import Plan


class Infeasible(Exception):
    """The executed word already violates a component of the task: no behaviour from here satisfies it."""


def state_in(model: RobotModel, region: str, actions: tuple[str, ...] | list[str] = ()) -> int:
    """The model state in ``region`` whose capability propositions are exactly ``actions`` (else the state in
    ``region`` with every capability at its initial state).  KeyError for an unknown region."""
    want = frozenset(actions)
    first = None
    for i, r in enumerate(model.regions_of):
        if r != region:
            continue
        if first is None:
            first = i
        if frozenset(model.actions(i)) == want:
            return i
    if first is None:
        raise KeyError(region)
    return model.state_of(region)


def relocate(state: ExecutionState, model: RobotModel, robot_state: int) -> ExecutionState:
    """``state`` after one step that ended in ``robot_state`` (not the plan's next step).

    The history gains the label of the step left, every component reads ``L(robot_state)`` from its
    consistent states; its plan run no longer applies (``buchi_states`` become the least consistent state of
    each component; the plan is kept until :func:`replan`'s is adopted).  Raises :class:`Infeasible` if some
    component has no consistent state left (the word the robot really executed already violates it)."""
    label = model.labels[robot_state]
    reach = _read(state.automata, state.consistent(), label)
    dead = [i for i, zs in enumerate(reach) if not zs]
    if dead:
        names = ", ".join(state.automata[i].formula or f"<automaton {i}>" for i in dead)
        raise Infeasible(f"in {model.regions_of[robot_state]} the executed word violates {names}")
    buchi = [zs[0] for zs in reach]
    accepted = [a or b.is_accepting(z) for a, b, z in zip(state.accepted, state.automata, buchi, strict=False)]
    step_cost = next((c for j, c in model.succ[state.robot_state] if j == robot_state), 0.0)
    return replace(state, robot_state=robot_state, buchi_states=buchi, step=state.step + 1,
                   history=[*state.history, model.labels[state.robot_state]],
                   trajectory=[*state.trajectory, robot_state], accepted=accepted, cost=state.cost + step_cost,
                   reachable=reach)


def replan(state: ExecutionState, model: RobotModel, suffix_weight: float = 0.0) -> Plan:
    """The minimum-cost behaviour for ``state``'s task from where it stands (history-consistent), each
    component keeping its role.  Raises :class:`Infeasible` when there is none.  (The node computes the same
    through its planner's ``compute_tables(snapshot, [])``, under the synthesis budget, in its worker.)"""
    roles = state.roles if len(state.roles) == len(state.automata) else ["current"] * len(state.automata)
    plan = min_lasso(model, state.robot_state, state.automata, state.consistent(), suffix_weight, roles)
    if plan is None:
        raise Infeasible(f"no behaviour satisfies the task from {model.regions_of[state.robot_state]}")
    return plan
