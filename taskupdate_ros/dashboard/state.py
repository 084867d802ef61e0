"""The dashboard's view model: what the page shows, as JSON-ready dicts, and the checks of an inject request.

No web library here: the pump thread (``pump.py``) builds snapshots with :class:`DashboardState` from a
:class:`DashboardMonitor`, and the server only forwards the JSON, so all of this is tested without aiohttp
or a browser.  Every string from the wire has had its control characters removed by the Monitor; the page
puts them into the DOM as text only (``static/app.js``), never as markup.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros import validation
from taskupdate_ros.errors import LTLSyntaxError, TaskUpdateError
from taskupdate_ros.modes import MODES
from taskupdate_ros.nodes.markers import PALETTE, layout
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.security import Security
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, Transport

EVENT_HISTORY = 500  # events kept for new clients and the page's list (memory bound)
ALLOCATION_HISTORY = 20  # latest allocations shown
KEEP_TASKS = 200  # allocations / tasks kept in the monitor before the oldest are forgotten
INJECTION_HISTORY = 20
TASK_LIST = 100  # rows of the task list sent to the page
MAX_INJECT_BODY = 64 * 1024  # bytes of an inject POST
REJOINED_SHOWN = 10.0  # seconds a robot that came back is marked "rejoined"


class InjectError(TaskUpdateError):
    """A bad inject request: one line, sent back to the page as ``{"error": ...}``."""


# --------------------------------------------------------------------------- the map


@dataclass(frozen=True)
class MapModel:
    """The workspace as the page draws it: region positions (``markers.layout``), moves with their costs."""

    name: str
    regions: tuple[str, ...]
    positions: dict[str, tuple[float, float]]
    moves: tuple[tuple[str, str, float], ...]
    robots: dict[str, str]  # robot id -> start region (scenario order: the colours)
    atoms: frozenset[str] | None  # propositions a formula may use; None: no scenario, not checked

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "regions": list(self.regions),
                "positions": {r: list(p) for r, p in self.positions.items()},
                "moves": [[a, b, c] for a, b, c in self.moves], "robots": dict(self.robots),
                "atoms": sorted(self.atoms) if self.atoms is not None else None,
                "palette": [_hex(c) for c in PALETTE]}


def _hex(rgb: tuple[float, float, float]) -> str:
    return "#" + "".join(f"{round(255 * v):02x}" for v in rgb)


def map_model(scenario: Any | None) -> MapModel:
    """The map of a scenario (``model.Scenario``), or an empty one: regions then appear as robots report them."""
    if scenario is None:
        return MapModel("", (), {}, (), {}, None)
    ws = scenario.workspace
    regions = tuple(ws.regions)
    return MapModel(scenario.name, regions, layout(regions, ws.positions),
                    tuple((m.a, m.b, float(m.cost)) for m in ws.moves),
                    {rid: spec.start_region for rid, spec in scenario.robots.items()}, scenario.all_atoms())


# --------------------------------------------------------------------------- the monitor


class DashboardMonitor(Monitor):
    """A Monitor that numbers events (clients are sent the ones they have not seen), keeps a bounded history,
    and says when something changed (``dirty``), so the pump sends a frame only then."""

    def __init__(self, transport: Transport, namespace: str = DEFAULT_NAMESPACE, security: Security | None = None,
                 history: int = EVENT_HISTORY) -> None:
        super().__init__(transport, namespace, max_events=1, security=security, history=0)
        self.history: deque[tuple[int, dict[str, Any]]] = deque(maxlen=history)
        self.event_seq = 0
        self.dirty = True
        self.messages = 0

    def _on(self, kind: str, data: str) -> None:
        last = self.events[-1] if self.events else None
        super()._on(kind, data)
        self.messages += 1
        self.dirty = True
        if kind == "event" and self.events and self.events[-1] is not last:
            self.event_seq += 1
            self.history.append((self.event_seq, self.events[-1]))
        for book in (self.allocations, self.tasks):  # a dashboard runs for days: forget the oldest tasks
            while len(book) > KEEP_TASKS:
                del book[next(iter(book))]

    def events_after(self, seq: int) -> tuple[list[dict[str, Any]], bool]:
        """Events numbered above ``seq`` (as page dicts) and whether some were already forgotten (a gap)."""
        out = [event_json(s, e) for s, e in self.history if s > seq]
        oldest = self.history[0][0] if self.history else self.event_seq + 1
        return out, seq + 1 < oldest and seq < self.event_seq


def event_json(seq: int, e: Mapping[str, Any]) -> dict[str, Any]:
    return {"seq": seq, "level": e.get("level"), "kind": e.get("kind"), "sender": e.get("sender"),
            "message": e.get("message"), "task_id": e.get("task_id"), "stamp": e.get("stamp")}


# --------------------------------------------------------------------------- snapshots


@dataclass
class Injection:
    task_id: str
    subtasks: list[str]
    at: float
    status: str = "published"  # published, allocated, rejected
    reason: str | None = None


@dataclass
class DashboardState:
    """Builds the page's state from a monitor: robots (lost from our own clock), token, allocations,
    injections.  ``lost_after``: seconds of silence before a robot is shown lost (the robots' default
    liveness timeout is max(3 s, 10 steps))."""

    map: MapModel
    lost_after: float = 3.0
    colours: dict[str, int] = field(default_factory=dict)
    lost: set[str] = field(default_factory=set)
    rejoined_at: dict[str, float] = field(default_factory=dict)
    injections: deque[Injection] = field(default_factory=lambda: deque(maxlen=INJECTION_HISTORY))
    version: int = 0

    def __post_init__(self) -> None:
        for rid in self.map.robots:
            self.colour(rid)

    def colour(self, rid: str) -> int:
        """A stable palette index per robot: scenario order, then in the order robots are first heard."""
        return self.colours.setdefault(rid, len(self.colours))

    def snapshot(self, mon: Monitor, now: float, rejection: Any = None) -> dict[str, Any]:
        """The page's state (JSON-ready).  ``now`` on the monitor's clock; ``rejection(task_id)`` -> the team's
        reason for rejecting an injected task, or None."""
        self.version += 1
        robots = []
        for rid in sorted(set(mon.robots) | set(self.map.robots), key=lambda r: (self.colour(r), r)):
            st = mon.robots.get(rid)
            robots.append(self._robot(rid, st, now - mon.seen_at.get(rid, now) if st else None, now, mon))
        for inj in self.injections:
            if inj.status == "published":
                if inj.task_id in mon.allocations:
                    inj.status = "allocated"
                elif rejection is not None and (why := rejection(inj.task_id)):
                    inj.status, inj.reason = "rejected", str(why)
        allocs = [allocation_json(a) for a in list(mon.allocations.values())[-ALLOCATION_HISTORY:]][::-1]
        return {"version": self.version, "now": now, "namespace": mon.ns, "robots": robots,
                "tasks": task_list(mon),
                "token": dict(mon.token) if mon.token else None, "allocations": allocs,
                "injections": [{"task_id": i.task_id, "subtasks": i.subtasks, "at": i.at, "status": i.status,
                                "reason": i.reason,
                                "allocation": allocation_json(mon.allocations[i.task_id])
                                if i.task_id in mon.allocations else None} for i in reversed(self.injections)],
                "counters": {"rejected": mon.rejected, "invalid": mon.invalid, "robots": len(mon.robots)},
                "warnings": mon.warnings()}

    def _robot(self, rid: str, st: Mapping[str, Any] | None, age: float | None, now: float,
               mon: Monitor) -> dict[str, Any]:
        colour = self.colour(rid)
        if st is None:  # in the scenario, not heard from yet: drawn at its start region
            return {"id": rid, "colour": colour, "status": "unknown", "heard": False,
                    "region": self.map.robots.get(rid), "plan": {"prefix": [], "cycle": []}, "assigned": [],
                    "satisfied": [], "subtasks": [], "age": None}
        lost = age is not None and age > self.lost_after
        if lost:
            self.lost.add(rid)
        elif rid in self.lost:
            self.lost.discard(rid)
            self.rejoined_at[rid] = now
        rejoined = now - self.rejoined_at.get(rid, -math.inf) < REJOINED_SHOWN
        plan = st.get("plan") or {}
        task = mon.tasks.get(st.get("task_id") or "") or mon.allocations.get(st.get("task_id") or "") or {}
        subs = task.get("subtasks") or []
        assigned = [j for j in st.get("assigned") or [] if isinstance(j, int)]
        return {"id": rid, "colour": colour, "heard": True, "status": "lost" if lost else st.get("status"),
                "wire_status": st.get("status"), "lost": lost, "rejoined": rejoined and not lost,
                "region": st.get("region"), "step": st.get("step"), "task_id": st.get("task_id"),
                "actions": list(st.get("actions") or []), "phase": st.get("phase"),
                "progress": st.get("progress") or {}, "prefix_complete": bool(st.get("prefix_complete")),
                "plan": {"prefix": [str(r) for r in plan.get("prefix") or []],
                         "cycle": [str(r) for r in plan.get("cycle") or []]},
                "assigned": assigned, "satisfied": list(st.get("satisfied") or []),
                "subtasks": [subs[j] if 0 <= j < len(subs) else None for j in assigned],
                "token": st.get("token"), "insecure": bool(st.get("insecure")), "stamp": st.get("stamp"),
                "sequencer": (isinstance(st.get("consensus"), dict) and st["consensus"].get("role") == "leader"
                              and bool(st["consensus"].get("quorum")) and not lost),
                **_moving(st.get("body")), "age": age}

    def injected(self, task_id: str, subtasks: Sequence[str], at: float) -> None:
        self.injections.append(Injection(task_id, list(subtasks), at))


def task_list(mon: Monitor) -> list[dict[str, Any]]:
    """The task list (`taskupdate status`'s rows, nodes/task_status.py), newest first, at most TASK_LIST rows."""
    from taskupdate_ros.nodes import task_status

    rows = task_status.status(mon.robots, mon.allocations, mon.tasks)["tasks"]
    return rows[::-1][:TASK_LIST]


def allocation_json(a: Mapping[str, Any]) -> dict[str, Any]:
    """The fields of an allocation message the page shows (token vs optimal totals where published)."""
    out = {k: a.get(k) for k in ("task_id", "mode", "algorithm", "alpha", "assignments", "costs", "total_cost",
                                 "unassigned", "time_from_injection", "subtasks", "sender", "origin")}
    for key in ("token_result", "optimal_result"):
        r = a.get(key)
        out[key.split("_")[0] + "_total"] = r.get("total_cost") if isinstance(r, Mapping) else None
    return out


def dumps(obj: Any) -> str:
    """Compact JSON for the page; a non-finite number (never on the wire, but computed ones) becomes null."""
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False)
    except ValueError:
        return json.dumps(_finite(obj), separators=(",", ":"), allow_nan=False)


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


# --------------------------------------------------------------------------- inject checks


def check_formula(text: str, atoms: Iterable[str] | None) -> dict[str, Any]:
    """The page's live check of one sub-task: the server's LTL parser (error with its 1-based column), then the
    propositions against the scenario's (None: not checked)."""
    from taskupdate_ros.ltl import parse

    if not isinstance(text, str) or not text.strip():
        return {"ok": False, "error": "empty formula", "column": None, "unknown": []}
    _, max_len = validation.wire_subtask_limits()
    if len(text) > max_len:
        return {"ok": False, "error": f"formula of {len(text)} characters; at most {max_len} fit in a new task",
                "column": None, "unknown": []}
    try:
        formula = parse(text)
    except LTLSyntaxError as exc:
        return {"ok": False, "error": str(exc), "column": exc.column or None, "unknown": []}
    except TaskUpdateError as exc:  # nesting limits and the like
        return {"ok": False, "error": str(exc), "column": None, "unknown": []}
    if atoms is None:
        return {"ok": True, "error": None, "column": None, "unknown": [], "atoms": sorted(formula.atoms())}
    unknown = sorted(set(formula.atoms()) - set(atoms))
    if unknown:
        return {"ok": False, "error": f"proposition {unknown[0]!r} is defined by no region or capability of the "
                                      "scenario", "column": None, "unknown": unknown}
    return {"ok": True, "error": None, "column": None, "unknown": [], "atoms": sorted(formula.atoms())}


@dataclass(frozen=True)
class InjectRequest:
    subtasks: list[str]
    mode: str | None = None
    task_id: str | None = None


def parse_json_body(body: bytes, what: str) -> dict[str, Any]:
    """A POST body: at most MAX_INJECT_BODY bytes of UTF-8 JSON, one object; else one-line InjectError."""
    if len(body) > MAX_INJECT_BODY:
        raise InjectError(f"{what}: request of {len(body)} bytes; at most {MAX_INJECT_BODY}")
    try:
        data = json.loads(body.decode("utf-8"))
    except UnicodeDecodeError:
        raise InjectError(f"{what}: the request is not UTF-8") from None
    except (ValueError, RecursionError) as exc:
        raise InjectError(f"{what}: the request is not JSON ({validation.shorten(str(exc), 80)})") from None
    if not isinstance(data, dict):
        raise InjectError(f"{what}: expected a JSON object, got {type(data).__name__}")
    return data


def parse_check_request(body: bytes) -> list[str]:
    """``{"subtasks": [...]}`` for the live check (strings, within the wire's count)."""
    data = parse_json_body(body, "check")
    return _subtasks(data, "check", allow_empty_text=True)


def parse_inject_request(body: bytes, atoms: Iterable[str] | None) -> InjectRequest:
    """``{"subtasks": [...], "mode"?: "token"|"token+optimal", "task_id"?: id}``, every formula checked as the
    page shows it (syntax, propositions): a task the robots would reject never goes on the wire."""
    data = parse_json_body(body, "inject")
    extra = sorted(set(data) - {"subtasks", "mode", "task_id"})
    if extra:
        raise InjectError(f"inject: unknown field {extra[0]!r} (expected subtasks, mode, task_id)")
    subtasks = _subtasks(data, "inject", allow_empty_text=False)
    mode = data.get("mode")
    if mode in ("", None):
        mode = None
    elif mode not in MODES:
        raise InjectError(f"inject: mode must be one of {', '.join(MODES)}, got {validation.shorten(repr(mode))}")
    task_id = data.get("task_id")
    if task_id in ("", None):
        task_id = None
    elif not isinstance(task_id, str):
        raise InjectError("inject: task_id: expected a string")
    elif problem := validation.id_problem(task_id):
        raise InjectError(f"inject: task_id: {problem}")
    for j, text in enumerate(subtasks):
        res = check_formula(text, atoms)
        if not res["ok"]:
            raise InjectError(f"inject: sub-task {j}: {res['error']}")
    return InjectRequest(subtasks, mode, task_id)


@dataclass(frozen=True)
class CancelRequest:
    task_id: str
    subtasks: list[int] | None = None  # None: the whole task


def parse_cancel_request(body: bytes) -> CancelRequest:
    """``{"task_id": id, "subtasks"?: [indices]}`` (each index 0..15, at most 16 of them); else one-line InjectError."""
    data = parse_json_body(body, "cancel")
    extra = sorted(set(data) - {"task_id", "subtasks"})
    if extra:
        raise InjectError(f"cancel: unknown field {extra[0]!r} (expected task_id, subtasks)")
    task_id = data.get("task_id")
    if not isinstance(task_id, str) or not task_id:
        raise InjectError("cancel: task_id: expected a task id")
    if problem := validation.id_problem(task_id):
        raise InjectError(f"cancel: task_id: {problem}")
    subs = data.get("subtasks")
    if subs in (None, []):
        return CancelRequest(task_id)
    if (not isinstance(subs, list) or len(subs) > 16
            or not all(isinstance(j, int) and not isinstance(j, bool) and 0 <= j <= 15 for j in subs)):
        raise InjectError("cancel: subtasks: expected a list of at most 16 sub-task indices 0..15")
    return CancelRequest(task_id, sorted(set(subs)))


def _subtasks(data: Mapping[str, Any], what: str, allow_empty_text: bool) -> list[str]:
    subs = data.get("subtasks")
    if not isinstance(subs, list) or not all(isinstance(s, str) for s in subs):
        raise InjectError(f"{what}: subtasks must be a list of LTL formulas (strings)")
    if not allow_empty_text:
        subs = [s.strip() for s in subs if s.strip()]
        if not subs:
            raise InjectError(f"{what}: give at least one sub-task")
    max_items, _ = validation.wire_subtask_limits()
    if len(subs) > max_items:
        raise InjectError(f"{what}: {len(subs)} sub-tasks; a new task has at most {max_items}")
    if not allow_empty_text:
        validation.check_wire_subtasks(subs, f"{what}: subtasks", InjectError)
    return list(subs)


def _moving(body: Any) -> dict[str, Any]:
    """A robot's move under way from robot_state's ``body`` (docs/EXECUTION.md): the page draws it that far
    along the way to ``moving_to``; nothing for a robot without a body or standing still."""
    if not isinstance(body, Mapping) or not isinstance(body.get("to"), str):
        return {}
    p = body.get("progress")
    return {"moving_to": str(body["to"]),
            "move_progress": max(0.0, min(1.0, float(p))) if isinstance(p, (int, float)) else 0.0}

