"""Run one seed, shrink a failing fault schedule (delta debugging), render the result."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

from taskupdate_ros.sim import invariants
from taskupdate_ros.sim.faults import Fault, Workload, mix_name, schedule, workload
from taskupdate_ros.sim.world import CHECK_EVERY, DecodeCache, World

HORIZON = 12.0  # faults and tasks happen within the first HORIZON simulated seconds
ROBOTS = 3  # the team's size (None: drawn from the seed, 3-5)
SETTLE = 150.0  # then the team has this long to allocate every admitted task
QUIET = 6.0  # and the liveness check passes no earlier than this long after the last fault and task


@contextmanager
def quiet_logs() -> Iterator[None]:
    """The nodes' log lines off during a run (their events are on the bus; an internal error is a violation
    that carries its message); ``TASKUPDATE_SIM_LOG=1`` keeps them."""
    if os.environ.get("TASKUPDATE_SIM_LOG") == "1":
        yield
        return
    logger = logging.getLogger("taskupdate")
    old = logger.level
    logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        logger.setLevel(old)


@dataclass
class Result:
    seed: int
    kinds: tuple[str, ...]
    workload: Workload
    faults: list[Fault]  # the schedule run (all of it, or the kept subset)
    indices: list[int]  # their indices in the seed's full schedule
    violations: list[tuple[float, str, str]]
    trace: list[str]
    sim_time: float
    wall: float
    stats: dict[str, int] = field(default_factory=dict)
    horizon: float = HORIZON
    robots: int | None = ROBOTS
    forgeries: tuple[str, ...] | None = None
    per_operator: int | None = None

    @property
    def ok(self) -> bool:
        return not self.violations

    def replay(self, full: int) -> str:
        only = "" if len(self.indices) == full else f" --only {','.join(map(str, self.indices)) or 'none'}"
        planner = f" --planner {self.workload.planner}" if self.workload.planner != "tables" else ""
        size = "" if self.robots == ROBOTS else f" --robots {self.robots or 'any'}"
        horizon = f" --horizon {self.horizon:g}" if self.horizon != HORIZON else ""
        forged = f" --forgeries {','.join(self.forgeries)}" if self.forgeries else ""
        forged += f" --per-operator {self.per_operator}" if self.per_operator is not None else ""
        return (f"python -m taskupdate_ros.sim --seed {self.seed} {mix_name(self.kinds)}{only}{planner}{size}"
                f"{horizon}{forged}")


def run(seed: int, kinds: Sequence[str], only: Sequence[int] | None = None, planner: str | None = None,
        horizon: float = HORIZON, robots: int | None = ROBOTS, forgeries: tuple[str, ...] | None = None,
        per_operator: int | None = None) -> Result:
    """Run one seed with the fault kinds ``kinds`` (``only``: just these events of its schedule); ``horizon``:
    faults and tasks within that many simulated seconds; ``robots``: the team's size (None: drawn, 3-5)."""
    t0 = time.perf_counter()
    kinds = tuple(kinds)
    wl = workload(seed, planner, robots, horizon)
    full = schedule(seed, kinds, wl, horizon, forgeries)
    indices = list(range(len(full))) if only is None else [i for i in only if 0 <= i < len(full)]
    faults = [full[i] for i in indices]
    quiet_from = max([f.at + f.duration for f in faults] + [at for at, _, _ in wl.tasks] + [0.0])
    quiet_from += max([8.0 for f in faults if f.kind in ("crash", "powercut")] + [0.0]) + QUIET
    with DecodeCache(), quiet_logs():
        w = World(seed, wl, faults, kinds, per_operator)
        end = horizon + SETTLE
        while w.now() < end:
            w.bus.run(duration=CHECK_EVERY)
            invariants.check_step(w)
            if w.violations:
                break
            if w.now() >= quiet_from and not invariants.unsettled(w):
                break
        if not w.violations:
            for kind, what in invariants.unsettled(w):
                invariants.violate(w, kind, what)
        for life in w.lives.values():
            life.node.t.shutdown()
    stats: dict[str, int] = {"robots": len(wl.robots), "tasks": len(wl.tasks), "admitted": len(w.admitted),
             "rejected": len(w.rejected), "decided": len(w.decisions), "messages": len(w.bus.log),
             "lives": len(w.history)}
    return Result(seed, kinds, wl, faults, indices, list(w.violations), w.trace, w.now(),
                  time.perf_counter() - t0, stats, horizon, robots, forgeries, per_operator)


def shrink(failing: Result, max_runs: int = 60, max_seconds: float = 120.0) -> tuple[Result, int]:
    """The smallest subset of ``failing``'s fault events (delta debugging, ddmin) that still fails with the
    same kind of violation, within the budgets; and how many runs it took."""
    kind = failing.violations[0][1]
    seed, kinds, planner = failing.seed, failing.kinds, failing.workload.planner
    best = failing
    runs = 0
    started = time.perf_counter()

    def fails(idx: list[int]) -> Result | None:
        nonlocal runs
        runs += 1
        r = run(seed, kinds, only=idx, planner=planner, horizon=failing.horizon, robots=failing.robots,
                forgeries=failing.forgeries, per_operator=failing.per_operator)
        return r if any(v[1] == kind for v in r.violations) else None

    def budget_left() -> bool:
        return runs < max_runs and time.perf_counter() - started < max_seconds

    c = list(failing.indices)
    if c:
        r = fails([])
        if r is not None:
            return r, runs
    n = 2
    while len(c) >= 2 and budget_left():
        size = max(1, len(c) // n)
        parts = [c[i:i + size] for i in range(0, len(c), size)]
        reduced = False
        for part in parts:
            r = fails(part) if budget_left() else None
            if r is not None:
                c, best, n, reduced = part, r, 2, True
                break
        if not reduced:
            for part in parts:
                rest = [x for x in c if x not in part]
                r = fails(rest) if budget_left() and rest else None
                if r is not None:
                    c, best, n, reduced = rest, r, max(n - 1, 2), True
                    break
        if not reduced:
            if n >= len(c):
                break
            n = min(len(c), 2 * n)
    if len(c) == 1 and best.indices != c:
        r = fails(c)
        if r is not None:
            best = r
    return best, runs


def render(r: Result, full: int, tail: int = 80, whole: bool = False) -> str:
    """The report of a run: seed, mix, workload, the fault events run, violations, the replay command and the
    trace (messages other than heartbeats and events, fault actions; the last ``tail`` lines unless ``whole``)."""
    wl = r.workload
    lines = [f"seed {r.seed} {mix_name(r.kinds)}: {'ok' if r.ok else 'FAILED'} after {r.sim_time:.2f} simulated s; "
             f"{len(wl.robots)} robots ({wl.planner} planner), "
             f"{len(wl.tasks)} operator task(s), {r.stats.get('admitted', 0)} admitted, "
             f"{r.stats.get('decided', 0)} allocated, {len(r.faults)} of {full} fault event(s)"]
    for i, f in zip(r.indices, r.faults, strict=True):
        lines.append(f"  fault #{i}: {f.describe()}")
    for at, _t, subs in wl.tasks:
        lines.append(f"  task {_t} at t={at:.3f}: {list(subs)}")
    for t, kind, what in r.violations:
        lines.append(f"VIOLATION at t={t:.3f} [{kind}] {what}")
    if not r.ok:
        lines.append(f"replay: {r.replay(full)}")
        shown = [ln for ln in r.trace if whole or not (" robot_state " in ln or " events " in ln)]
        if not whole and len(shown) > tail:
            lines.append(f"trace (last {tail} of {len(shown)} lines without heartbeats and events; --trace for all):")
            shown = shown[-tail:]
        else:
            lines.append("trace:")
        lines.extend("  " + ln for ln in shown)
    return "\n".join(lines)
