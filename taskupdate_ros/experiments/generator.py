"""Seeded random scenarios for the allocation experiments (the paper's Sec. VI-B simulations).

:func:`generate_scenario` returns a scenario *dict* in the YAML scenario format (docs/SCENARIOS.md),
ready for ``scenario_from_dict``.  What it draws, all from ``seed``:

- **Workspace** (``seed:world``): ``regions`` rooms ``room1..roomR`` (default 5, the paper's scale),
  a random spanning tree plus ``extra_moves`` random extra doors, move costs uniform in [0.5, 3.0]
  (one decimal), staying free.
- **Capabilities**: the paper's three, as small weighted transition systems that return to ``idle``
  for free:  ``arm`` (pick_up 1.0, drop_off 1.0, pull_lever 0.8), ``scan`` (scan 0.3),
  ``camera`` (use_camera 0.5).  Motion is the workspace, shared by all robots.
- **Robots** (``seed:robot:j`` for robot ``robotj``): a random non-empty subset of the capabilities
  (each kept with probability 1/2, redrawn if empty), a random start room, and a random current task
  of one or two sub-formulas over *its own* actions, drawn from: reach with an action
  ``F(room & a)``, visit in order ``F(room & a & F(room' & b))``, both in any order
  ``F(room & a) & F(room' & b)``, first-here-then-there ``(!(room' & a) U (room & a)) & F(room' & a)``
  (the paper's robot 1), and patrol ``GF(room & a) & GF(room' & b)`` (the paper's robot 2).
- **New sub-tasks** (``seed:subtask:k`` for sub-task k, redrawn if it repeats an earlier one, so the
  first m sub-tasks are the same for every m): templates over all actions: reach with an action
  ``F(room & a)``, sequence ``F(room & a & F(room' & b))``, avoid-until ``!b U (room & a)`` and
  recurrence ``GF(room & a)``.
  Avoid-until sub-tasks respect a random order of the actions drawn once per scenario (``a`` before
  ``b``), so no two sub-tasks demand opposite orders: the new task is non-conflicting in the
  paper's sense (Sec. III-A) and infeasibility comes from capabilities, from the robots' current
  tasks and states, and from combining sub-tasks on one robot.
- ``new_task.after_steps`` uniform in 0..3 (``seed:world``).

Robot ``robotj`` of a seed is the same whatever ``n_robots`` is, and sub-task k the same whatever
``n_subtasks`` is: the experiment synthesizes each robot once and reuses it at every team size.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

CAPABILITIES: dict[str, dict[str, Any]] = {
    "arm": {
        "initial": "idle",
        "states": {"idle": [], "pick": ["pick_up"], "drop": ["drop_off"], "lever": ["pull_lever"]},
        "transitions": [["idle", "pick", 1.0], ["pick", "idle", 0.0], ["idle", "drop", 1.0], ["drop", "idle", 0.0],
                        ["idle", "lever", 0.8], ["lever", "idle", 0.0]],
    },
    "scan": {
        "initial": "idle",
        "states": {"idle": [], "scanning": ["scan"]},
        "transitions": [["idle", "scanning", 0.3], ["scanning", "idle", 0.0]],
    },
    "camera": {
        "initial": "idle",
        "states": {"idle": [], "picture": ["use_camera"]},
        "transitions": [["idle", "picture", 0.5], ["picture", "idle", 0.0]],
    },
}
ACTIONS: dict[str, list[str]] = {"arm": ["pick_up", "drop_off", "pull_lever"], "scan": ["scan"],
                                 "camera": ["use_camera"]}
ALL_ACTIONS = [a for acts in ACTIONS.values() for a in acts]
SUBTASK_TEMPLATES = ("reach", "sequence", "avoid_until", "recurrence")


def _rng(seed: int | str, *parts: object) -> random.Random:
    return random.Random(":".join(str(p) for p in (seed, *parts)))


def generate_workspace(seed: int | str, regions: int = 5, extra_moves: int = 2) -> dict[str, Any]:
    rng = _rng(seed, "world")
    names = [f"room{i}" for i in range(1, regions + 1)]
    order = names[:]
    rng.shuffle(order)
    edges: set[tuple[str, str]] = set()
    for i in range(1, len(order)):  # random spanning tree: connected
        a, b = order[i], rng.choice(order[:i])
        edges.add((min(a, b), max(a, b)))
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:] if (a, b) not in edges]
    rng.shuffle(pairs)
    edges.update(pairs[:extra_moves])
    moves = [[a, b, round(rng.uniform(0.5, 3.0), 1)] for a, b in sorted(edges, key=lambda e: (names.index(e[0]),
                                                                                               names.index(e[1])))]
    return {"regions": names, "moves": moves, "stay_cost": 0.0}


def _current_task(rng: random.Random, rooms: Sequence[str], actions: Sequence[str]) -> list[str]:
    out = []
    for _ in range(rng.randint(1, 2)):
        kind = rng.choice(["reach", "order", "both", "first", "patrol"])
        r1, r2 = rng.sample(list(rooms), 2)
        a, b = rng.choice(actions), rng.choice(actions)
        if kind == "reach":
            out.append(f"F({r1} & {a})")
        elif kind == "order":
            out.append(f"F({r1} & {a} & F({r2} & {b}))")
        elif kind == "both":
            out.append(f"F({r1} & {a}) & F({r2} & {b})")
        elif kind == "first":
            if f"(!({r1} & {a}) U ({r2} & {a})) & F({r1} & {a})" in out:  # its mirror: no run satisfies both (each
                out.append(f"F({r2} & {a})")  # wants its room first); the rest of the draw is kept as it was
            else:
                out.append(f"(!({r2} & {a}) U ({r1} & {a})) & F({r2} & {a})")
        else:
            out.append(f"GF({r1} & {a}) & GF({r2} & {b})")
    return out


def generate_robot(seed: int | str, j: int, rooms: Sequence[str]) -> dict[str, Any]:
    """Robot ``robot<j>`` of scenario ``seed``: capabilities, start room and current task."""
    rng = _rng(seed, "robot", j)
    caps: list[str] = []
    while not caps:
        caps = [c for c in CAPABILITIES if rng.random() < 0.5]
    actions = [a for c in caps for a in ACTIONS[c]]
    return {"capabilities": caps, "start": {"region": rng.choice(list(rooms))},
            "task": _current_task(rng, rooms, actions)}


def generate_subtasks(seed: int | str, count: int, rooms: Sequence[str], action_order: Sequence[str]) -> list[str]:
    """The first ``count`` new sub-tasks of scenario ``seed``, all distinct (redrawn on a repeat)."""
    out: list[str] = []
    for k in range(count):
        attempt = 0
        while True:
            f = generate_subtask(seed, k, rooms, action_order, attempt)
            if f not in out:
                break
            attempt += 1
        out.append(f)
    return out


def generate_subtask(seed: int | str, k: int, rooms: Sequence[str], action_order: Sequence[str],
                     attempt: int = 0) -> str:
    """New sub-task k of scenario ``seed`` (one of :data:`SUBTASK_TEMPLATES`)."""
    rng = _rng(seed, "subtask", k, attempt)
    kind = rng.choice(SUBTASK_TEMPLATES)
    r1, r2 = rng.sample(list(rooms), 2)
    a, b = rng.sample(ALL_ACTIONS, 2)
    if kind == "reach":
        return f"F({r1} & {a})"
    if kind == "sequence":
        return f"F({r1} & {a} & F({r2} & {b}))"
    if kind == "avoid_until":  # do a in r1 before ever doing b, with a before b in the scenario's order
        if action_order.index(a) > action_order.index(b):
            a, b = b, a
        return f"!{b} U ({r1} & {a})"
    return f"GF({r1} & {a})"


def generate_scenario(seed: int | str, n_robots: int, n_subtasks: int, regions: int = 5, extra_moves: int = 2,
                      name: str | None = None) -> dict[str, Any]:
    """A scenario dict (YAML scenario format) with robots ``robot1..robotN`` and ``n_subtasks`` new sub-tasks."""
    workspace = generate_workspace(seed, regions, extra_moves)
    rooms = workspace["regions"]
    world = _rng(seed, "world", "task")
    action_order = ALL_ACTIONS[:]
    world.shuffle(action_order)
    after_steps = world.randint(0, 3)
    return {
        "name": name or f"random_{seed}",
        "cost": {"suffix_weight": 0.0},
        "workspace": workspace,
        "capabilities": {c: _copy(d) for c, d in CAPABILITIES.items()},
        "robots": {f"robot{j}": generate_robot(seed, j, rooms) for j in range(1, n_robots + 1)},
        "new_task": {"after_steps": after_steps,
                     "subtasks": generate_subtasks(seed, n_subtasks, rooms, action_order)},
    }


def single_robot_scenario(scenario: dict[str, Any], robot: str) -> dict[str, Any]:
    """The part of a scenario dict one robot's synthesis depends on: everything but the other robots."""
    out = {k: v for k, v in scenario.items() if k not in ("robots", "name")}
    out["name"] = f"{scenario.get('name', 'scenario')}_{robot}"
    out["robots"] = {robot: scenario["robots"][robot]}
    return out


def _copy(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _copy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_copy(v) for v in d]
    return d
