"""Monitor: a view model of the team (robots, token holder, allocations, events) and its text rendering.

Messages are verified like a robot does (:class:`~taskupdate_ros.nodes.messages.Codec`, the team file;
``security=None``: insecure, everything schema-valid is shown), and every string of a message is cleaned
of control characters on the way in (:func:`taskupdate_ros.security.clean`): remote text can never
drive the terminal that shows it."""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Mapping
from typing import Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.clocks import ClockOffsets
from taskupdate_ros.nodes.clocks import describe as describe_skew
from taskupdate_ros.nodes.commits import Commits, voters
from taskupdate_ros.nodes.reliability import quiet_cap
from taskupdate_ros.security import FORGED, AuthError, Security, clean
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE, Transport

ALERTS = ("clock_skew", "key_compromise", "team_mismatch")  # events watch and the dashboard keep in view


def final_owners(allocations: Mapping[str, Mapping[str, Any]], task_id: str,
                 check: bool = False) -> dict[int, tuple[str | None, str, int]]:
    """Sub-task j of ``task_id`` -> (final owner, the task_id it is owned under, its index there).

    Follows re-allocations (allocations whose ``origin`` names ``task_id``) recursively, so a sub-task
    of a robot that was lost ends with the robot that took it over.  ``check``: raise ``ValueError`` if
    a re-allocation takes a sub-task from a robot that did not hold it.
    """
    out = {j: (r, task_id, j) for j, r in enumerate(allocations[task_id]["alpha"])}
    for rt, ra in allocations.items():
        o = ra.get("origin")
        if o and o["task_id"] == task_id:
            sub = final_owners(allocations, rt, check)
            for i, j in enumerate(o["subtasks"]):
                if check and out[j][0] != o["robot"]:
                    raise ValueError(f"{rt} re-allocates sub-task {j} of {task_id} from {o['robot']}, "
                                     f"but {out[j][0]} holds it")
                out[j] = sub[i]
    return out


class Monitor:
    def __init__(self, transport: Transport, namespace: str = DEFAULT_NAMESPACE, max_events: int = 12,
                 security: Security | None = None, history: int | None = None) -> None:
        """``history``: keep at most this many events in ``all_events`` (None: all of them, for the tests and
        the demo, which run for minutes; a long-running view such as the dashboard bounds it)."""
        self.t = transport
        self.codec = messages.Codec(security, transport.monotonic)
        self.rejected = 0  # messages that failed authentication
        self.ns = namespace
        self.robots: dict[str, dict[str, Any]] = {}
        self.seen_at: dict[str, float] = {}
        self.token: dict[str, Any] | None = None  # last token hand-over: task_id, to, alpha
        self.allocations: dict[str, dict[str, Any]] = {}  # task id -> the allocation the team decided
        self.commits = Commits(voters(security))
        self.last_allocation: dict[str, Any] | None = None
        self.tasks: dict[str, dict[str, Any]] = {}
        self.events: deque[dict[str, Any]] = deque(maxlen=max_events)
        self.all_events: deque[dict[str, Any]] = deque(maxlen=history)
        self.invalid = 0
        self.clocks = ClockOffsets(transport.wall)  # each robot's wall clock against this host's
        self.alerts: dict[str, dict[str, Any]] = {}  # (clock_skew, key_compromise, team_mismatch) key -> event
        on = functools.partial(functools.partial, self._on)  # on(kind)(data): self._on(kind, data)
        for kind, cb in messages.bind("monitor", {"robot_state": on("robot_state"), "token": on("token"),
                                                  "allocation": on("allocation"), "event": on("event"),
                                                  "new_task": on("new_task")}):
            self.t.subscribe(kind.topic_in(namespace), cb)
        self.t.on_invalid_sample(self._on_undecodable)

    def _decided(self, msg: dict[str, Any] | None) -> None:
        """The allocation the team decided for its task (nodes/commits.py): the first one is kept."""
        if msg is not None and msg["task_id"] not in self.allocations:
            self.allocations[msg["task_id"]] = msg
            self.last_allocation = msg

    def _on_undecodable(self, topic: str, reason: str) -> None:
        """A sample the transport could not decode (not UTF-8, ...): dropped and counted, like an invalid one."""
        self.invalid += 1

    def _on(self, kind: str, data: str) -> None:
        try:
            msg = _cleaned(self.codec.decode(kind, data))
        except AuthError as exc:
            if exc.reason != "duplicate":  # a transient-local copy of one already shown is not an attack
                self.rejected += 1
            if exc.reason in FORGED:
                self.t.reject_sample(exc.reason)
            return
        except MessageError:
            self.invalid += 1
            self.t.reject_sample("invalid")
            return
        if kind == "robot_state":
            for decided in self.commits.on_state(msg):
                self._decided(decided)
            self.robots[msg["robot"]] = msg
            self.seen_at[msg["robot"]] = self.t.monotonic()
            self.clocks.sample(msg["robot"], msg["stamp"])
        elif kind == "token":
            self.token = {"task_id": msg["task_id"], "to": msg["to"], "alpha": msg["token"]["alpha"],
                          "hop": msg["hop"]}
        elif kind == "allocation":
            self._decided(self.commits.on_allocation(msg))
            if self.token and self.token["task_id"] == msg["task_id"]:
                self.token = None
        elif kind == "event":
            self._decided(self.commits.on_event(msg))
            self.events.append(msg)
            self.all_events.append(msg)
            if msg["kind"] in ALERTS:  # kept apart: the event list scrolls, these must stay in view
                about = (msg.get("details") or {}).get("robot") or msg["sender"]
                self.alerts[f"{msg['kind']}:{about}"] = msg
                while len(self.alerts) > 64:
                    self.alerts.pop(next(iter(self.alerts)))
        elif kind == "new_task":
            self.tasks.setdefault(msg["task_id"], msg)

    # -- queries for the demo and the tests ---------------------------------------------------------------
    def final_owners(self, task_id: str, check: bool = False) -> dict[int, str | None]:
        """Final owner of each sub-task of ``task_id``, re-allocations followed (see :func:`final_owners`)."""
        return {j: owner for j, (owner, _, _) in final_owners(self.allocations, task_id, check).items()}

    def all_switched_and_complete(self, task_id: str, robots: list[str] | None = None) -> bool:
        """Every robot of the allocation (or ``robots``) runs its behaviour for ``task_id`` and its prefix is done:
        it satisfies what it holds of the allocation's share (which a hand-back or a cancel may have made smaller:
        the heartbeat's ``assigned``, never more than the allocation gave it)."""
        alloc = self.allocations.get(task_id)
        if alloc is None:
            return False
        ids = robots or list(alloc["assignments"])
        for r in ids:
            st = self.robots.get(r)
            if not st or st.get("task_id") != task_id or st.get("status") != "cycling":
                return False
            given = set(alloc["assignments"].get(r, []))
            held = set(st.get("assigned", given))
            if not held <= given or set(st.get("satisfied", [])) != held:
                return False
        return True

    # -- rendering ---------------------------------------------------------------------------------------
    def sequencer(self) -> tuple[int, str] | None:
        """(term, robot) of the newest term whose leader, live, says it leads the committed log with a quorum."""
        now = self.t.monotonic()
        claims = [(int(c["term"]), rid) for rid, st in self.robots.items()
                   if isinstance(c := st.get("consensus"), dict) and c.get("role") == "leader" and c.get("quorum")
                   and now - self.seen_at.get(rid, now) <= 3.0]  # the committed log's leader (nodes/team_log.py)
        return min(claims, key=lambda c: (-c[0], c[1]), default=None)  # a higher term; then the smaller id

    def _order_line(self) -> str:
        """Who decides: the committed log's leader and how far the log is, or that no robot reaches a quorum."""
        logs = {rid: st["consensus"] for rid, st in self.robots.items() if isinstance(st.get("consensus"), dict)}
        seq = self.sequencer()
        if not logs:
            return "team log: no robot heard"
        commit = max(int(c.get("commit", 0)) for c in logs.values())
        if seq:
            return f"team log: leader {seq[1]} (term {seq[0]}), {commit} decision(s) committed"
        worst = min(logs.values(), key=lambda c: int(c.get("reachable", 0)))
        return (f"team log: no leader heard; no quorum: {worst.get('reachable')} of {worst.get('team')} robots "
                f"reachable, {commit} decision(s) committed")

    def warnings(self) -> list[str]:
        """What must stay in view: robots whose clock is off this host's, and the alerts (clock_skew,
        key_compromise, team_mismatch events) heard."""
        out = [describe_skew(r, o, "this host's") for r, o in self.clocks.skewed().items()]
        out += [f"{a['kind']}: {a['sender']}: {a['message']}" for a in self.alerts.values()]
        return out

    def render(self, width: int = 160) -> str:
        now = self.t.monotonic()
        lines = [f"taskupdate watch  namespace {self.ns}  robots {len(self.robots)}"]
        tw = max([20] + [len(str(st.get("task_id") or "-")) for st in self.robots.values()])  # ids shown whole
        lines.append(f"{'robot':<10} {'status':<11} {'region':<10} {'step':>5}  {'phase':<7} {'progress':<9} "
                     f"{'task':<{tw}} assigned/satisfied")
        for rid in sorted(self.robots):
            st = self.robots[rid]
            prog = st.get("progress") or {}
            age = now - self.seen_at.get(rid, now)
            stale = f" (silent {age:.0f}s)" if age > max(3.0, 1.5 * quiet_cap(len(self.robots))) else ""
            i, n, c = prog.get("index", 0), prog.get("prefix_len", 0), max(1, prog.get("cycle_len", 1))
            p = f"{i}/{n}" if i < n else f"c {(i - n) % c + 1}/{c}"
            lines.append(f"{rid:<10} {st['status']:<11} {str(st.get('region')):<10} {st['step']:>5}  "
                         f"{st.get('phase', ''):<7} {p:<9} {str(st.get('task_id') or '-'):<{tw}} "
                         f"{st.get('assigned', [])}/{st.get('satisfied', [])}{stale}")
        lines.append(self._order_line())
        if self.token:
            lines.append(f"token: task {self.token['task_id']} -> {self.token['to']} (hop {self.token['hop']}), "
                         f"alpha {self.token['alpha']}")
        else:
            holders = [f"{r} (task {st['token']})" for r, st in sorted(self.robots.items()) if st.get("token")]
            lines.append("token: held by " + ", ".join(holders) if holders else "token: -")
        a = self.last_allocation
        if a:
            lines.append(f"last allocation: task {a['task_id']}  mode {a['mode']}  algorithm {a['algorithm']}  "
                         f"alpha {a['alpha']}  total cost {_fmt(a['total_cost'])}  "
                         f"({a['time_from_injection']:.2f} s from injection)")
            for r, subs in a["assignments"].items():
                names = ", ".join(f"{j}: {a['subtasks'][j]}" if j < len(a.get("subtasks", [])) else str(j)
                                  for j in subs) or "(none)"
                lines.append(f"  {r:<10} cost {_fmt(a['costs'].get(r)):>9}  {names}"[:width])
            if a["unassigned"]:
                lines.append(f"  unassigned: {a['unassigned']}")
            for key in ("token_result", "optimal_result"):
                if key in a:
                    lines.append(f"  {key.split('_')[0]}: alpha {a[key]['alpha']} total {_fmt(a[key]['total_cost'])}")
        else:
            lines.append("last allocation: -")
        for warning in self.warnings():
            lines.append(f"WARNING {warning}"[:width])
        if self.events:
            lines.append("events:")
            for e in list(self.events)[-6:]:
                lines.append(f"  [{e['level']}] {e['sender']}: {e['message']}"[:width])
        return "\n".join(lines)


def _cleaned(x: Any) -> Any:
    """Every string in ``x`` (keys too) without control characters."""
    if isinstance(x, str):
        return clean(x)
    if isinstance(x, dict):
        return {clean(k): _cleaned(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_cleaned(v) for v in x]
    return x


def _fmt(c: Any) -> str:
    return "inf" if c is None or (isinstance(c, float) and not math.isfinite(c)) else f"{c:.3f}"
