"""Pricing a queued task ahead of its turn (issue 23, item 2).

A robot decides its tasks one at a time: while task k waits for its allocation, task k+1 waits in the
queue, and its tables used to be computed only once k's allocation had arrived: a backlog drained at one
synthesis per task.  :class:`PriceAhead` computes them while the robot waits, from the snapshot task k
was priced from (the robot holds position while a task is decided, so that is where it will be):

* **union** (both tasks together at most :data:`AHEAD_MAX_SUBTASKS` sub-tasks): the tables of k's and k+1's
  sub-tasks in ONE computation.  Whatever subset S of task k the allocation gives the robot, its tables for
  k+1 are then a projection: Γ_{k+1}(T) from the state after adopting S is Γ(S ∪ T) of the union, from the
  same robot state with the same current task (the adopted automata start where S's started in the union;
  the plan's roles are renamed: S's sub-tasks become ``current``).  No wait at all.
* **empty** (bigger tasks): the tables of k+1's sub-tasks alone, valid where the robot takes nothing of k
  (most robots of a team); a robot that took sub-tasks computes its tables as before.

:meth:`PriceAhead.take` is asked first by every real computation: a speculation for exactly this
snapshot (robot state, current task, its consistent automaton states, and the adopted sub-tasks starting
fresh) and these sub-tasks is used, waited for if still running; anything else is a miss and the real
computation runs as before.  The speculation runs on one daemon thread per robot, never alongside a real
job (it waits for it), under the robot's synthesis budget like any job; at most :data:`KEEP` are kept.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.tables import INF, RobotTables, Subset

log = logging.getLogger("taskupdate_ros.nodes.price_ahead")

AHEAD_MAX_SUBTASKS = 12  # union speculation up to 2^12 subsets (the joint search prices 2^16 in ~1 s)
KEEP = 2  # speculations kept per robot (the queue's next tasks)
WANTED = 16  # queued tasks remembered

Compute = Callable[[Any, Sequence[str]], RobotTables]


@dataclass
class _Job:
    base: Any  # the ExecutionState priced from
    current: list[str]  # the sub-tasks of the task being decided when it was queued ([]: none)
    subtasks: list[str]  # the queued task's
    union: bool
    done: threading.Event = field(default_factory=threading.Event)
    tables: RobotTables | None = None
    error: str | None = None
    running: bool = False
    budget: Any = None  # the budget it ran under (a speculation under another budget is not used)


class Projected(Mapping[Subset, Any]):
    """Behaviours of the union tables seen from the state after adopting ``S``: T -> plan of S ∪ (T + mk)."""

    def __init__(self, source: Mapping[Subset, Any], keys: dict[Subset, Subset], S: Subset, mk: int) -> None:
        self._source, self._keys, self._S, self._mk = source, keys, S, mk
        self._built: dict[Subset, Any] = {}

    def __getitem__(self, subset: Subset) -> Any:
        hit = self._built.get(subset)
        if hit is None:
            import dataclasses

            plan = self._source[self._keys[subset]]  # KeyError: no plan
            S, mk = self._S, self._mk
            roles = ["current" if r == "current" or r in S else r - mk for r in plan.roles]
            hit = self._built[subset] = dataclasses.replace(plan, roles=roles)
        return hit

    def __iter__(self) -> Iterator[Subset]:
        return iter([k for k, u in self._keys.items() if u in self._source])

    def __len__(self) -> int:
        return sum(1 for u in self._keys.values() if u in self._source)

    def __contains__(self, subset: object) -> bool:
        u = self._keys.get(subset)  # type: ignore[call-overload]
        return u is not None and u in self._source


def adopted_subset(base: Any, snapshot: Any, current: Sequence[str], first: Callable[[Any, int], tuple[int, ...]]
                   ) -> Subset | None:
    """The sub-tasks S of ``current`` that ``snapshot`` adopted on top of ``base`` (∅ included), or None where
    ``snapshot`` is not ``base`` plus S freshly started at the same robot state (then nothing priced from
    ``base`` applies).  ``first(automaton, robot_state)``: the automaton's states after reading that state."""
    rc = len(base.automata)
    if snapshot.robot_state != base.robot_state or len(snapshot.automata) < rc:
        return None
    if [a.formula for a in snapshot.automata[:rc]] != [a.formula for a in base.automata]:
        return None
    have, want = snapshot.consistent(), base.consistent()
    if [tuple(sorted(z)) for z in have[:rc]] != [tuple(sorted(z)) for z in want]:
        return None
    extra = list(zip(snapshot.automata[rc:], snapshot.roles[rc:], have[rc:], strict=False))
    S = [r for _, r, _ in extra]
    if len(S) != len(snapshot.automata) - rc or not all(isinstance(r, int) and 0 <= r < len(current) for r in S):
        return None
    if S != sorted(set(S)):
        return None
    for auto, r, zs in extra:
        if auto.formula != _formula(current[r]) or tuple(sorted(zs)) != tuple(first(auto, snapshot.robot_state)):
            return None
    return frozenset(S)


def _formula(text: str) -> str | None:
    from taskupdate_ros.synthesis import translate_cached

    return translate_cached(text).formula


def project(union: RobotTables, S: Subset, mk: int, m: int, robot: str) -> RobotTables:
    """Tables of the last ``m`` sub-tasks of ``union`` (after ``mk`` of the task before) once S is adopted."""
    from taskupdate_ros.nodes.scenario_planner import BudgetedTables

    keys: dict[Subset, Subset] = {}
    costs: dict[Subset, float] = {}
    for U, c in union.costs.items():
        if frozenset(i for i in U if i < mk) == S:
            T = frozenset(i - mk for i in U if i >= mk)
            keys[T] = U
            costs[T] = c
    for T in [frozenset(), *(frozenset([j]) for j in range(m))]:
        costs.setdefault(T, INF)
    zeta = [int(math.isfinite(costs[frozenset([j])])) for j in range(m)]
    failures = {j - mk: why for j, why in getattr(union, "failures", {}).items() if j >= mk}
    return BudgetedTables(robot, m, zeta, costs, Projected(union.behaviors, keys, S, mk), failures,
                          priced_ahead=True)


class PriceAhead:
    """The speculations of one robot's planner (module docstring).  ``compute(snapshot, subtasks)`` is the
    planner's own computation (its worker, pool or thread, its budget); ``first`` as in
    :func:`adopted_subset`.

    ``ahead(subtasks)`` notes a queued task (at most :data:`WANTED` are remembered, in queue order); the
    first :data:`KEEP` of them are priced from the snapshot the current task was priced from.  When the
    next task's computation begins (:meth:`take`), the tasks queued before it are forgotten (they were
    skipped) and the rest are priced again from the new snapshot."""

    def __init__(self, robot: str, compute: Compute, first: Callable[[Any, int], tuple[int, ...]], *,
                 max_subtasks: int = AHEAD_MAX_SUBTASKS, keep: int = KEEP,
                 budget: Callable[[], Any] = lambda: None) -> None:
        self.robot = robot
        self._budget = budget
        self._compute = compute
        self._first = first
        self.max_subtasks = max_subtasks
        self.keep = keep
        self._cv = threading.Condition()
        self._wanted: list[list[str]] = []  # queued tasks' sub-tasks, in queue order
        self._jobs: list[_Job] = []  # for the first `keep` of them; queued, running or done
        self._real = 0  # real computations under way
        self._last: tuple[Any, list[str]] | None = None  # the snapshot and sub-tasks of the task being decided
        self._thread: threading.Thread | None = None
        self._closed = False
        self.hits = 0
        self.misses = 0
        self.computed = 0

    # -- the queue ----------------------------------------------------------------------------------
    def ahead(self, subtasks: Sequence[str]) -> None:
        """Price ``subtasks`` (a task queued behind the one being decided) in the background."""
        with self._cv:
            if self._closed:
                return
            self._wanted.append(list(subtasks))
            del self._wanted[:-WANTED]
            self._plan_jobs()

    def _plan_jobs(self) -> None:
        """(lock held) Jobs for the first ``keep`` wanted tasks from ``_last``; stale ones dropped."""
        if self._last is None:
            return
        base, current = self._last
        keepers: list[_Job] = []
        for texts in self._wanted[:self.keep]:
            job = next((j for j in self._jobs if j.subtasks == texts and j.base is base), None)
            if job is None:
                job = _Job(base, list(current), texts, len(current) + len(texts) <= self.max_subtasks)
            keepers.append(job)
        for j in self._jobs:
            if j not in keepers and not j.done.is_set() and not j.running:
                j.error = "dropped"
                j.done.set()
        self._jobs = keepers
        if self._thread is None and keepers:
            self._thread = threading.Thread(target=self._loop, name=f"price-ahead-{self.robot}", daemon=True)
            self._thread.start()
        self._cv.notify_all()

    def _next(self) -> _Job | None:
        return next((j for j in self._jobs if not j.done.is_set() and not j.running), None)

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._closed and (self._real or self._next() is None):
                    self._cv.wait()
                if self._closed:
                    return
                job = self._next()
                assert job is not None
                job.running = True
                job.budget = self._budget()
            texts = job.current + job.subtasks if job.union else job.subtasks
            try:
                job.tables = self._compute(job.base, texts)
            except Exception as exc:  # noqa: BLE001 - a speculation that fails is a miss, the real job reports
                job.error = f"{exc}"
                log.info("%s: pricing ahead failed (%s); the task is priced at its turn", self.robot, exc)
            with self._cv:
                self.computed += 1
                job.running = False
                job.done.set()
                self._cv.notify_all()

    # -- the real computations ----------------------------------------------------------------------
    def take(self, snapshot: Any, subtasks: Sequence[str]) -> RobotTables | None:
        """The priced-ahead tables for ``subtasks`` from ``snapshot`` (waited for if under way), or None.
        Either way ``snapshot`` and ``subtasks`` are what the tasks queued behind are priced from next."""
        texts = list(subtasks)
        if not texts:  # (re-planning the current task alone prices no queued task)
            return None
        with self._cv:
            cands = [j for j in self._jobs if j.subtasks == texts]
        out: RobotTables | None = None
        for job in cands:
            S = adopted_subset(job.base, snapshot, job.current, self._first)
            if S is None or (S and not job.union):
                continue
            job.done.wait()
            if job.tables is None or job.budget != self._budget():
                continue
            if job.union:
                out = project(job.tables, S, len(job.current), len(texts), self.robot)
            else:
                out = job.tables
                setattr(out, "priced_ahead", True)  # (BudgetedTables: the event says so)  # noqa: B010
            break
        with self._cv:
            if out is not None:
                self.hits += 1
            elif cands:
                self.misses += 1
            if texts in self._wanted:
                del self._wanted[:self._wanted.index(texts) + 1]
            self._last = (snapshot, texts)
            self._plan_jobs()
        return out

    def started(self) -> None:
        """A real computation begins (speculations wait for it to end)."""
        with self._cv:
            self._real += 1

    def finished(self) -> None:
        with self._cv:
            self._real -= 1
            self._cv.notify_all()

    def close(self) -> None:
        with self._cv:
            self._closed = True
            for job in self._jobs:
                if not job.running:
                    job.error = "closed"
                    job.done.set()
            self._jobs = []
            self._cv.notify_all()
