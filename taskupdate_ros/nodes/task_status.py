"""Where every task the team knows stands, from the robots' signed state (issue 25): `taskupdate status` and the
dashboard's task list.

Inputs are what a :class:`~taskupdate_ros.nodes.monitor.Monitor` keeps: each robot's latest heartbeat (its
``queued`` list, its current ``task_id`` and status, and its ``tasks`` report: nodes/cancellation.py
``task_report``), the allocations and the new_task messages heard.  Nothing is assumed: a sub-task is ``done``
only when its holder reports it complete (its formula progressed to true on the word it executed) and
``cycling`` only when its holder reports it satisfied on the executed word followed by the cycle it repeats
(``ltl.holds``, nodes/scenario_planner.py).

Task states: ``queued`` (at ``position`` k, 1 = next, in the robots' queues), ``pricing`` (the robots compute
their tables, the token travels), ``allocated`` (allocation published, no holder executes it yet),
``executing``, ``cycling`` (every live sub-task satisfied, at least one recurrent), ``done`` (every live
sub-task complete), ``cancelled`` (by an operator: the whole task, or every sub-task), ``unassignable`` (a
live sub-task no robot could take: ``reason``), ``rejected`` (every robot refused it).  The output is checked
against msg_schemas/status.schema.json.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from taskupdate_ros import resources

STATUS_SCHEMA = "status.schema.json"
SCHEMA_VERSION = 1
TASK_STATES = ("queued", "pricing", "allocated", "executing", "cycling", "done", "cancelled", "unassignable",
               "rejected")
FINISHED = ("done", "cancelled", "rejected")  # nothing left to cancel


class _Index:
    """The heartbeats read once: per task, each robot's report, its best queue position, whether it is priced."""

    def __init__(self, robots: Mapping[str, Mapping[str, Any]]) -> None:
        self.reports: dict[str, dict[str, dict[str, Any]]] = {}
        self.position: dict[str, int] = {}
        self.replanning: set[str] = set()
        for rid, hb in robots.items():
            for e in hb.get("tasks") or []:
                if isinstance(e, dict) and isinstance(e.get("task_id"), str):
                    self.reports.setdefault(e["task_id"], {})[rid] = e
            for k, tid in enumerate(hb.get("queued") or []):
                if isinstance(tid, str):
                    self.position[tid] = min(self.position.get(tid, k + 1), k + 1)
            if isinstance(hb.get("task_id"), str) and hb.get("status") == "replanning":
                self.replanning.add(hb["task_id"])


def task_ids(robots: Mapping[str, Mapping[str, Any]], allocations: Mapping[str, Any],
             new_tasks: Mapping[str, Any]) -> list[str]:
    """Every task id heard of, in a stable order (injection stamp where known, then id)."""
    ids: dict[str, float] = {}
    for tid, msg in new_tasks.items():
        ids[tid] = float(msg.get("stamp") or 0.0)
    for tid, msg in allocations.items():
        ids.setdefault(tid, float(msg.get("injected_at") or msg.get("stamp") or 0.0))
    for hb in robots.values():
        for e in hb.get("tasks") or []:
            if isinstance(e, dict) and isinstance(e.get("task_id"), str):
                ids.setdefault(e["task_id"], float(e.get("injected_at") or 0.0))
        for tid in hb.get("queued") or []:
            ids.setdefault(tid, float("inf"))
        if isinstance(hb.get("task_id"), str):
            ids.setdefault(hb["task_id"], float("inf"))
    return sorted(ids, key=lambda t: (ids[t], t))


def _subtask_rows(alloc: Mapping[str, Any], reports: Mapping[str, Mapping[str, Any]],
                  formulas: list[str] | None, cancelled: set[int]) -> list[dict[str, Any]]:
    rows = []
    alpha = list(alloc.get("alpha") or [])
    for j, robot in enumerate(alpha):
        rep = reports.get(robot) if robot is not None else None
        reason = None
        if j in cancelled:
            state = "cancelled"
        elif robot is None:
            state = "unassigned"
            why = [f"{r}: {e['reasons'][str(j)]}" for r, e in sorted(reports.items())
                   if isinstance(e.get("reasons"), dict) and str(j) in e["reasons"]]
            reason = "; ".join(why) if why else "no robot can add it to its task (ζ = 0 for every robot)"
        elif rep is None:
            state = "allocated"
        elif j in (rep.get("done") or []):
            state = "done"
        elif j in (rep.get("cycling") or []):
            state = "cycling"
        elif j not in (rep.get("mine") or []):
            state = "allocated"  # (re-allocated away, or the holder has not adopted it)
        else:
            state = "executing"
        rows.append({"index": j, "formula": formulas[j] if formulas and j < len(formulas) else None,
                     "robot": robot, "state": state, "reason": reason})
    return rows


def _task_state(subs: list[dict[str, Any]]) -> str:
    live = [s["state"] for s in subs if s["state"] != "cancelled"]
    if not live:
        return "cancelled"
    if "unassigned" in live:
        return "unassignable"
    if all(s == "done" for s in live):
        return "done"
    if all(s in ("done", "cycling") for s in live):
        return "cycling"
    if any(s in ("executing", "done", "cycling") for s in live):
        return "executing"
    return "allocated"


def task_row(tid: str, robots: Mapping[str, Mapping[str, Any]], allocations: Mapping[str, Any],
             new_tasks: Mapping[str, Any], index: _Index | None = None) -> dict[str, Any]:
    """The status of one task (see the module docstring)."""
    idx = index if index is not None else _Index(robots)
    reports = idx.reports.get(tid, {})
    alloc = allocations.get(tid)
    nt = new_tasks.get(tid)
    formulas = (list(alloc["subtasks"]) if alloc is not None and isinstance(alloc.get("subtasks"), list)
                else list(nt["subtasks"]) if nt is not None else None)
    injected = (nt.get("stamp") if nt is not None else None) or (alloc.get("injected_at") if alloc else None) or next(
        (e["injected_at"] for e in reports.values() if e.get("injected_at")), None)
    row: dict[str, Any] = {"task_id": tid, "state": "queued", "position": None,
                           "operator": nt.get("sender") if nt is not None else None,
                           "injected_at": injected, "allocated_at": alloc.get("stamp") if alloc else None,
                           "subtasks": [], "holders": {}, "costs": {}, "total_cost": None}
    cancelled: set[int] = set()
    for e in reports.values():
        cancelled.update(j for j in e.get("cancelled") or [] if isinstance(j, int))
    whole = any(e.get("state") == "cancelled" for e in reports.values())
    if alloc is None:
        if formulas:
            row["subtasks"] = [{"index": j, "formula": f, "robot": None,
                                "state": "cancelled" if whole or j in cancelled else "pending",
                                "reason": None} for j, f in enumerate(formulas)]
        if whole:
            row["state"] = "cancelled"
        elif any(e.get("state") == "pricing" for e in reports.values()) or tid in idx.replanning:
            row["state"] = "pricing"
        elif tid in idx.position:
            row["state"], row["position"] = "queued", idx.position[tid]
        elif reports and all(e.get("state") == "rejected" for e in reports.values()):
            row["state"] = "rejected"
        elif any(e.get("state") == "allocated" for e in reports.values()):
            row["state"] = "allocated"  # (its allocation message has not reached this monitor yet)
        return row
    subs = _subtask_rows(alloc, reports, formulas, cancelled)
    row["subtasks"] = subs
    row["state"] = "cancelled" if whole else _task_state(subs)
    for s in subs:
        if s["robot"] is not None and s["state"] != "cancelled":
            row["holders"].setdefault(s["robot"], []).append(s["index"])
    costs = alloc.get("costs") or {}
    for r in row["holders"]:
        rep = reports.get(r) or {}
        row["costs"][r] = rep["cost"] if rep.get("executing") and "cost" in rep else costs.get(r)
    row["total_cost"] = alloc.get("total_cost")
    return row


def status(robots: Mapping[str, Mapping[str, Any]], allocations: Mapping[str, Any],
           new_tasks: Mapping[str, Any], task_id: str | None = None) -> dict[str, Any]:
    """The whole status document (msg_schemas/status.schema.json); ``task_id``: that task only."""
    ids = task_ids(robots, allocations, new_tasks)
    if task_id is not None:
        ids = [t for t in ids if t == task_id]
    idx = _Index(robots)
    return {"schema_version": SCHEMA_VERSION, "robots": sorted(robots),
            "tasks": [task_row(t, robots, allocations, new_tasks, idx) for t in ids]}


def check(doc: Any) -> None:
    """Raise ValueError (one line) if ``doc`` violates msg_schemas/status.schema.json."""
    v = resources.first_violation(STATUS_SCHEMA, doc)
    if v is not None:
        raise ValueError(f"status document violates {STATUS_SCHEMA} {v}"[:500])


def _cost(c: Any) -> str:
    return "inf" if c is None else f"{float(c):g}"


def render(doc: Mapping[str, Any]) -> str:
    """The status as text: one line per task, one indented line per sub-task."""
    if not doc["tasks"]:
        return f"no tasks known to the {len(doc['robots'])} robot(s) heard from"
    lines = []
    for t in doc["tasks"]:
        state = t["state"] + (f" at position {t['position']}" if t["state"] == "queued" and t["position"] else "")
        holders = ", ".join(f"{r} {sorted(js)} cost {_cost(t['costs'].get(r))}"
                            for r, js in sorted(t["holders"].items()))
        lines.append(f"{t['task_id']}: {state}" + (f"; {holders}" if holders else ""))
        for s in t["subtasks"]:
            who = f" {s['robot']}" if s["robot"] else ""
            why = f" ({s['reason']})" if s.get("reason") else ""
            lines.append(f"  [{s['index']}] {s['state']}{who}: {s['formula'] or '?'}{why}")
    return "\n".join(lines)
