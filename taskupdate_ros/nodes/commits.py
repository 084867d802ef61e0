"""Which allocation the team decided, as a watcher (``watch``, ``inject``, the dashboard) learns it.

An allocation message is a proposal of the token's last holder (nodes/team_log.py; robots mark it ``decided_by:
log``); the team's log commits one per task id (stored by a majority of the team file's robots, docs/PROTOCOL.md)
and every robot adopts that one only.  Nothing counts as it arrives: an unmarked allocation (the sequencer
protocol's, gone) counted so, and a thief with a robot's key made `watch` and `inject --wait` show its forgery as
the team's decision while every robot refused it (test_agree_dds, the stolen robot3 key).  A proposal counts

* once the log leader's signed ``allocation_committed`` event names it (its holder and stamp): the leader publishes
  it when the entry commits (and again when the same task is injected again, ``TeamLog.announce``); the event
  counts once a majority of the voters' heartbeats (as below) name its sender the log's leader (``consensus.leader``),
  until then it is kept (any robot's event counted before: a stolen key's, naming its forgery, was shown by a live
  watcher; a watcher that hears no heartbeats, the dashboard's injector, still takes the sender's word), or
* for a watcher that missed that event (started later: ``status``, ``cancel``, a dashboard opened later), on the
  robots' signed heartbeats alone, when they show a quorum decision and bind the proposal to it
  (:meth:`Commits.on_state`): a **majority of the log's voters** (``floor(N/2) + 1``, never of the robots heard, as
  the log counts; N the largest ``consensus.team`` a robot of the team file announces, at most the team file's
  robots, and at least two robots where the team file has two) list its task as ``allocated`` (an honest robot
  lists only what it adopted from the committed log: with one stolen key, at least one of them is honest),
  **every sub-task the proposal assigns is confirmed by the robot it names** (that robot's heartbeat reports it as
  its own, ``mine``, or cancelled, in its ``tasks`` entry for the task), **no robot heard reports holding a
  sub-task the proposal gives to another**, and it is the **only** proposal heard for the task that passes.
  One robot's heartbeat and a lone proposal counted before this, so a watcher started after the real allocation
  had left its holder's history showed a stolen key's forgery (test/protocol/test_commits_local.py).

What the heartbeats cannot bind (they name the tasks a robot adopted, not which message): the proposal's fields
beyond its assignment (costs, timings), and the share of a robot the watcher has not heard report (a forgery may
give a thief's key the share of a robot that is silent, or that no longer reports it).  A proposal whose holders do
not all report their share (moved by a re-allocation, a robot restarted without its disk, a task older than the
latest 20 a robot reports) is not counted from heartbeats: the watcher shows the task unallocated until it hears
the leader's event.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from collections.abc import Iterable
from typing import Any

MAX_TASKS = 4096  # task ids whose proposals, commits or heartbeat reports a watcher keeps
PER_TASK = 8  # proposals kept per task id
MAX_REPORTERS = 256  # robots whose reports of one task are kept (without a team file: any sender)

Report = tuple[frozenset[int], frozenset[int]]  # a robot's (mine, cancelled) for one task, from its heartbeat


class Commits:
    def __init__(self, robots: Iterable[str] | None = None, heartbeats: bool = True) -> None:
        """``robots``: the team file's robots, the only senders whose heartbeats count; None (no team file): any
        robot's, unauthenticated like everything else then.  ``heartbeats``: this watcher hears the robots'
        heartbeats (False: the dashboard's injector, whose monitor hears them: an event's sender is taken as the
        log's leader unchecked)."""
        self.robots = frozenset(robots) if robots is not None else None
        self.heartbeats = heartbeats
        self.claims: dict[str, int] = {}  # robot -> the number of voters its heartbeat's ``consensus.team`` gives
        self.leaders: dict[str, str] = {}  # robot -> the log's leader its latest heartbeat names
        # (task id, sender) -> (holder, stamp): allocation_committed events whose sender is not confirmed leader yet
        self.events: OrderedDict[tuple[str, str], tuple[str, float]] = OrderedDict()
        self.event_senders: Counter[str] = Counter()  # how many of them each sender has
        self.proposals: OrderedDict[str, list[dict[str, Any]]] = OrderedDict()
        self.decided: OrderedDict[str, tuple[str, float]] = OrderedDict()  # task id -> (holder, stamp)
        self.listed: OrderedDict[str, set[str]] = OrderedDict()  # task id -> voters whose heartbeat lists it allocated
        self.reports: OrderedDict[str, dict[str, Report]] = OrderedDict()  # task id -> robot -> its latest report

    def on_allocation(self, msg: dict[str, Any]) -> dict[str, Any] | None:
        """An allocation message: the decided allocation of its task if it is (or already was) known as one."""
        tid = msg["task_id"]
        d = self.decided.get(tid)
        if d is not None and d == (msg["sender"], float(msg["stamp"])):
            return msg
        kept = self.proposals.setdefault(tid, [])
        if len(kept) < PER_TASK:
            kept.append(msg)
        _bound(self.proposals)
        return self._decide(tid)  # (the heartbeats may have come first: a late watcher's transient-local replay)

    def on_state(self, state: dict[str, Any]) -> list[dict[str, Any]]:
        """A robot's heartbeat (signed, of a robot of the team): record which tasks it lists as ``allocated`` and
        which sub-tasks it reports holding; return the proposals this makes decided (the module's rule)."""
        robot = state.get("robot")
        if not isinstance(robot, str) or state.get("sender") != robot:
            return []
        if self.robots is not None and robot not in self.robots:
            return []  # not a robot of the team file: its word counts for nothing here
        c = state.get("consensus")
        if isinstance(c, dict) and (robot in self.claims or len(self.claims) < MAX_REPORTERS):
            if isinstance(c.get("team"), int) and c["team"] > 0:
                self.claims[robot] = c["team"]
            if isinstance(c.get("leader"), str):
                self.leaders[robot] = c["leader"]
            else:
                self.leaders.pop(robot, None)
        out = self._confirmed_events() if self.events else []
        touched: list[str] = []
        for entry in state.get("tasks") or []:
            tid = entry.get("task_id") if isinstance(entry, dict) else None
            if isinstance(tid, str) and tid not in self.decided:
                got = self.reports.setdefault(tid, {})
                if robot in got or len(got) < MAX_REPORTERS:
                    got[robot] = (_indices(entry.get("mine")), _indices(entry.get("cancelled")))
                    touched.append(tid)
        for tid in state.get("allocated") or []:
            if isinstance(tid, str) and tid not in self.decided:
                who = self.listed.setdefault(tid, set())
                if robot in who or len(who) < MAX_REPORTERS:
                    who.add(robot)
                    touched.append(tid)
        _bound(self.reports)
        _bound(self.listed)
        return out + [msg for msg in map(self._decide, dict.fromkeys(touched)) if msg is not None]

    def _decide(self, tid: str) -> dict[str, Any] | None:
        msg = self._proven(tid)
        if msg is not None:
            del self.proposals[tid]
            self.reports.pop(tid, None)
            self.listed.pop(tid, None)
            self.decided[tid] = (msg["sender"], float(msg["stamp"]))
            _bound(self.decided)
        return msg

    def _proven(self, tid: str) -> dict[str, Any] | None:
        """The one proposal for ``tid`` the heartbeats heard bind to a quorum decision, if there is exactly one."""
        kept = self.proposals.get(tid)
        if not kept or tid in self.decided or not self.claims:
            return None
        if len(self.listed.get(tid, ())) < self.quorum():
            return None  # no majority of the voters has adopted a committed allocation of it (as far as heard)
        reports = self.reports.get(tid, {})
        fits = [msg for msg in kept if _confirmed(msg, reports)]
        return fits[0] if len(fits) == 1 else None

    def quorum(self) -> int:
        """A majority of the log's voters: their number is what the robots' heartbeats give (``consensus.team``: a
        robot's voters are its scenario's robots, which a watcher does not know), the largest heard, so a stolen key
        cannot lower it below what an honest robot says; at most the team file's robots.  And at least two robots
        where the team file has two: a watcher that has heard only a thief (claiming a team of one) counts nothing."""
        n = max(self.claims.values(), default=0)
        if self.robots is None:
            return n // 2 + 1
        return max(min(n, len(self.robots)) // 2 + 1, min(2, len(self.robots)))

    def _leads(self, robot: str) -> bool:
        """A majority of the log's voters (:meth:`quorum`) name ``robot`` the log's leader in their heartbeats."""
        return sum(1 for leader in self.leaders.values() if leader == robot) >= self.quorum()

    def _confirmed_events(self) -> list[dict[str, Any]]:
        """The kept events whose sender the heartbeats now confirm as the leader: their proposals, if heard (one
        count of the leaders per heartbeat; the kept events are walked only when one of their senders leads)."""
        q = self.quorum()
        leading = {r for r, k in Counter(self.leaders.values()).items() if k >= q} & set(self.event_senders)
        if not leading:
            return []
        out = []
        for (tid, sender), (holder, stamp) in list(self.events.items()):
            if sender in leading:
                self._forget_event(tid, sender)
                msg = self._accept(tid, holder, stamp) if tid not in self.decided else None
                if msg is not None:
                    out.append(msg)
        return out

    def _forget_event(self, tid: str, sender: str) -> None:
        del self.events[(tid, sender)]
        self.event_senders[sender] -= 1
        if self.event_senders[sender] <= 0:
            del self.event_senders[sender]

    def on_event(self, event: dict[str, Any]) -> dict[str, Any] | None:
        """An event: for ``allocation_committed``, the proposal it names, if heard (else kept until it is), once
        its sender is the log's leader as a majority of the voters' heartbeats name it (until then the event is
        kept: a stolen key's event naming its forgery counts for nothing while the team follows another robot)."""
        if event.get("kind") != "allocation_committed":
            return None
        det = event.get("details") or {}
        tid, holder, stamp = event.get("task_id"), det.get("holder"), det.get("stamp")
        sender = event.get("sender")
        if not isinstance(tid, str) or not isinstance(holder, str) or not isinstance(stamp, (int, float)) or \
                not isinstance(sender, str) or tid in self.decided:
            return None
        if not self.heartbeats or self._leads(sender):
            return self._accept(tid, holder, float(stamp))
        if (tid, sender) not in self.events:  # (kept: its sender may be confirmed as the leader by later heartbeats)
            self.event_senders[sender] += 1
        self.events[(tid, sender)] = (holder, float(stamp))
        while len(self.events) > MAX_TASKS:
            self._forget_event(*next(iter(self.events)))
        return None

    def _accept(self, tid: str, holder: str, stamp: float) -> dict[str, Any] | None:
        """The log leader's event for ``tid``: its (holder, stamp) is the decision; the proposal, if heard."""
        self.decided[tid] = (holder, stamp)
        _bound(self.decided)
        self.reports.pop(tid, None)
        self.listed.pop(tid, None)
        for msg in self.proposals.get(tid, []):
            if (msg["sender"], float(msg["stamp"])) == (holder, stamp):
                del self.proposals[tid]
                return msg
        return None


def voters(security: Any) -> list[str] | None:
    """The robots whose heartbeats a watcher with ``security`` (a :class:`~taskupdate_ros.security.Security`, or
    None) counts: its team file's (the log's voters are among them); None without a team file (insecure)."""
    team = getattr(security, "team", None)
    return None if team is None or getattr(security, "insecure", False) else list(team.robots())


def _confirmed(msg: dict[str, Any], reports: dict[str, Report]) -> bool:
    """Every sub-task ``msg`` assigns is reported held (or cancelled) by the robot it names, and no robot reports
    holding one it gives to another."""
    alpha = msg.get("alpha")
    if not isinstance(alpha, list):
        return False
    for robot, (mine, _) in reports.items():
        if any(j >= len(alpha) or alpha[j] != robot for j in mine):
            return False
    for j, robot in enumerate(alpha):
        if robot is None:
            continue
        rep = reports.get(robot) if isinstance(robot, str) else None
        if rep is None or (j not in rep[0] and j not in rep[1]):
            return False
    return True


def _indices(v: Any) -> frozenset[int]:
    return frozenset(j for j in v if isinstance(j, int) and not isinstance(j, bool)) if isinstance(v, list) else \
        frozenset()


def _bound(d: OrderedDict[str, Any]) -> None:
    while len(d) > MAX_TASKS:
        d.popitem(last=False)
