"""RViz markers of a team, as plain dicts (no ROS import): the viz node (``cli/viz_node.py``) converts them to
``visualization_msgs/MarkerArray``.

:func:`team_markers` draws, in the ``map`` frame:

* ``regions``: a sphere at each region's scenario ``positions`` entry (regions without one on a circle),
  ``labels``: its name as text above it;
* ``moves``: one line list with every move of the workspace;
* ``robots``: each robot as a cylinder at its region (from its last ``robot_state``, else its start
  region), offset a little per robot so that robots in one region stay apart, in the robot's colour,
  ``robot_labels``: its id;
* ``prefix`` / ``cycle``: the planned prefix and cycle of its behaviour as line strips in its colour
  (the cycle closed, fainter);
* ``assigned``: the sub-tasks it was assigned (index and formula) as text above it.

The first marker is a DELETEALL, so markers of a robot or a plan that went away disappear.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

FRAME = "map"
PALETTE = ((0.90, 0.30, 0.25), (0.20, 0.60, 0.90), (0.30, 0.75, 0.35), (0.95, 0.65, 0.15), (0.60, 0.40, 0.85),
           (0.10, 0.75, 0.75), (0.85, 0.40, 0.65), (0.55, 0.55, 0.20), (0.45, 0.30, 0.20), (0.35, 0.35, 0.60))
Marker = dict[str, Any]


def colour(index: int, alpha: float = 1.0) -> dict[str, float]:
    r, g, b = PALETTE[index % len(PALETTE)]
    return {"r": r, "g": g, "b": b, "a": alpha}


def layout(regions: Sequence[str], positions: Mapping[str, Sequence[float]]) -> dict[str, tuple[float, float]]:
    """Region -> (x, y): the scenario's positions; the others evenly on a circle around them."""
    out = {r: (float(positions[r][0]), float(positions[r][1])) for r in regions if r in positions}
    rest = [r for r in regions if r not in out]
    if rest:
        cx = sum(x for x, _ in out.values()) / len(out) if out else 0.0
        cy = sum(y for _, y in out.values()) / len(out) if out else 0.0
        radius = max(2.0, len(rest) / 2.0) + max((math.dist((cx, cy), p) for p in out.values()), default=0.0)
        for i, r in enumerate(rest):
            a = 2 * math.pi * i / len(rest)
            out[r] = (cx + radius * math.cos(a), cy + radius * math.sin(a))
    return out


def _marker(ns: str, mid: int, kind: str, **fields: Any) -> Marker:
    m: Marker = {"frame_id": FRAME, "ns": ns, "id": mid, "type": kind, "action": "ADD",
                 "position": (0.0, 0.0, 0.0), "scale": (1.0, 1.0, 1.0), "color": colour(0), "points": [], "text": ""}
    m.update(fields)
    return m


def _offset(index: int, count: int, radius: float = 0.3) -> tuple[float, float]:
    if count <= 1:
        return 0.0, 0.0
    a = 2 * math.pi * index / count
    return radius * math.cos(a), radius * math.sin(a)


def team_markers(regions: Sequence[str], positions: Mapping[str, Sequence[float]],
                 moves: Sequence[tuple[str, str]], robots: Mapping[str, str],
                 states: Mapping[str, Mapping[str, Any]], subtasks: Mapping[str, Sequence[str]]) -> list[Marker]:
    """Markers for a team: ``robots`` robot id -> start region (scenario order fixes each robot's colour),
    ``states`` robot id -> its last ``robot_state`` message, ``subtasks`` task_id -> the task's sub-tasks."""
    where = layout(regions, positions)
    out: list[Marker] = [_marker("", 0, "SPHERE", action="DELETEALL")]
    for i, r in enumerate(regions):
        x, y = where[r]
        out.append(_marker("regions", i, "SPHERE", position=(x, y, 0.0), scale=(0.5, 0.5, 0.1),
                           color={"r": 0.7, "g": 0.7, "b": 0.7, "a": 0.6}))
        out.append(_marker("labels", i, "TEXT_VIEW_FACING", position=(x, y - 0.45, 0.1), scale=(0.0, 0.0, 0.25),
                           color={"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}, text=r))
    points = [(*where[p], 0.0) for a, b in moves if a in where and b in where for p in (a, b)]
    if points:
        out.append(_marker("moves", 0, "LINE_LIST", scale=(0.04, 0.0, 0.0), points=points,
                           color={"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.8}))
    n = len(robots)
    for i, (rid, start) in enumerate(robots.items()):
        st = states.get(rid) or {}
        dx, dy = _offset(i, n)

        def at(region: str, z: float, dx: float = dx, dy: float = dy) -> tuple[float, float, float]:
            x, y = where[region]
            return (x + dx, y + dy, z)

        region = st.get("region") if st.get("region") in where else start
        if region not in where:
            continue
        out.append(_marker("robots", i, "CYLINDER", position=at(region, 0.15), scale=(0.25, 0.25, 0.3),
                           color=colour(i)))
        out.append(_marker("robot_labels", i, "TEXT_VIEW_FACING", position=at(region, 0.45),
                           scale=(0.0, 0.0, 0.2), color=colour(i), text=rid))
        plan = st.get("plan") or {}
        prefix = [at(r, 0.05) for r in plan.get("prefix", []) if r in where]
        cycle = [at(r, 0.08) for r in plan.get("cycle", []) if r in where]
        if len(prefix) >= 2:
            out.append(_marker("prefix", i, "LINE_STRIP", scale=(0.06, 0.0, 0.0), points=prefix, color=colour(i)))
        if cycle:
            cycle = cycle + [cycle[0]]  # closed: the robot repeats it
            if len(set(cycle)) >= 2:
                out.append(_marker("cycle", i, "LINE_STRIP", scale=(0.04, 0.0, 0.0), points=cycle,
                                   color=colour(i, 0.5)))
        assigned = st.get("assigned") or []
        subs = subtasks.get(st.get("task_id") or "", [])
        if assigned:
            text = "\n".join(f"[{j}] {subs[j]}" if 0 <= j < len(subs) else f"[{j}]" for j in assigned)
            out.append(_marker("assigned", i, "TEXT_VIEW_FACING", position=at(region, 0.8), scale=(0.0, 0.0, 0.18),
                               color=colour(i), text=text))
    return out
