"""The simulator's fault schedule: named fault kinds, mixes of them, and the seeded list of fault events.

Everything is drawn from the seed (``random.Random(f"{seed}/faults")``), so a seed and a mix give the same
schedule every time.  A schedule is a list of :class:`Fault` events; the shrinker keeps a subset of them
(by index), and a run with that subset is exactly reproducible too (``--only``).

Kinds (``--faults`` takes a comma-separated list, ``--mix`` a name of :data:`MIXES`):

* ``drop``, ``dup``, ``delay`` (``net`` = all three): windows during which each delivery between two nodes
  is lost, delivered twice, or delayed (and so reordered after later messages) with some probability;
  ``drop`` loses only volatile samples (token, robot_state, raft, events): a reliable
  transient-local sample (new_task, allocation, tables, cancel) is retransmitted by DDS, not lost;
* ``loss``: like ``drop``, on every topic (what reliable DDS does not do: the protocol is not built for it);
* ``partition``: one robot (a minority) cut off from the others and the operator for a while, then healed;
  volatile samples across the cut are lost, durable ones delivered when it heals (DDS retransmission and
  transient-local replay on re-matching);
* ``crash``: one robot killed (its process gone: its volatile state and its transient-local history; its disk
  with its share of the committed log stays, except in 30 % of the crashes, ``disk=lost``: it starts again
  with an empty store, as without a state_dir) and
  started again as a new process, sometimes before the others count it as lost (a bounce);
* ``clock``: a robot's clock offset (tens of seconds) and drift (up to a few per mille);
* ``hostile``: a holder of a stolen robot key forges tables, allocations, tokens and re-allocation
  (``origin``) tasks in that robot's name while the real robot runs;
* ``flood``: well-formed messages with bad signatures at a high rate, each costing its receiver CPU;
* ``powercut``: every robot killed at once and started again: its processes' memory is gone, its disk (its
  share of the committed log) is not.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any

KINDS = ("drop", "loss", "dup", "delay", "partition", "crash", "clock", "hostile", "flood", "powercut")
GROUPS = {"net": ("drop", "dup", "delay")}
MIXES: dict[str, tuple[str, ...]] = {
    # what the current protocol is designed to survive: CI runs it
    "default": ("drop", "dup", "delay", "partition", "crash"),
    "net": ("drop", "dup", "delay"),
    "loss": ("loss",),
    "crash": ("crash",),
    "clock": ("clock",),
    "hostile": ("hostile",),
    "flood": ("flood",),
    "powercut": ("powercut",),
    "all": KINDS,
}
LOSE_DISK = 0.3  # share of crashes after which the robot starts again without its disk
HOSTILE_FORGERIES = ("alloc_self", "alloc_other", "token_skip", "origin_live", "origin_flood", "token_ghost",
                     "token_unknown", "token_baddigest", "token_early_digest")


def parse_faults(faults: str | None, mix: str | None) -> tuple[str, ...]:
    """The fault kinds of ``--faults a,b`` or ``--mix NAME`` (default: the default mix)."""
    if faults and mix:
        raise ValueError("give --faults or --mix, not both")
    if mix:
        if mix not in MIXES:
            raise ValueError(f"unknown mix {mix!r} (choose from {', '.join(MIXES)})")
        return MIXES[mix]
    if not faults:
        return MIXES["default"]
    out: list[str] = []
    for part in faults.split(","):
        part = part.strip()
        for k in GROUPS.get(part, (part,)):
            if k not in KINDS:
                raise ValueError(f"unknown fault kind {k!r} (choose from {', '.join((*KINDS, *GROUPS))})")
            if k not in out:
                out.append(k)
    return tuple(out)


def mix_name(kinds: tuple[str, ...]) -> str:
    """The name of the mix with exactly these kinds, else their list (for the replay line)."""
    for name, ks in MIXES.items():
        if set(ks) == set(kinds):
            return f"--mix {name}"
    return "--faults " + ",".join(kinds)


@dataclass(frozen=True)
class Fault:
    """One fault event: ``kind`` from ``at`` (simulated seconds after the start) for ``duration``."""

    kind: str
    at: float
    duration: float = 0.0
    robot: str | None = None
    params: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    def describe(self) -> str:
        p = " ".join(f"{k}={_fmt(v)}" for k, v in sorted(self.params.items()))
        who = f" {self.robot}" if self.robot else ""
        span = f" for {self.duration:.2f}s" if self.duration else ""
        return f"t={self.at:7.3f} {self.kind}{who}{span}{(' ' + p) if p else ''}"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        return ",".join(_fmt(x) for x in v)
    return str(v)


@dataclass(frozen=True)
class Workload:
    """The team and the operator's tasks of one seed (not faults: never shrunk)."""

    robots: tuple[str, ...]
    tasks: tuple[tuple[float, str, tuple[str, ...]], ...]  # (time, task_id, sub-tasks)
    planner: str  # "tables" (seeded random tables) | "moving" (and state-dependent) | "paper" (real synthesis)


def workload(seed: int, planner: str | None = None, robots: int | None = None, horizon: float = 12.0) -> Workload:
    """The seed's team (``robots``: its size, else 3-5 drawn) and tasks (injected within 80 % of ``horizon``)."""
    rng = random.Random(f"{seed}/workload")
    kind = planner or ("paper" if seed % 50 == 7 else "tables")
    if kind == "paper":
        from taskupdate_ros.sim.world import paper_scenario

        sc = paper_scenario()
        paper_robots = tuple(sorted(sc.robots))
        first = tuple(sc.new_task.subtasks)
        extra = ("F(room3 & pull_lever)", "F(room5 & use_camera)", "F(room4 & scan)")
        tasks = [(rng.uniform(2.5, 4.0), "paper-alpha", first)]
        t = tasks[0][0]
        for k in range(rng.randint(0, 2)):
            t += rng.uniform(1.0, 6.0)
            tasks.append((t, f"paper-{k + 1}", tuple(rng.sample(extra, rng.randint(1, 2)))))
        return Workload(paper_robots, tuple(tasks), kind)
    n = rng.choice((3, 3, 3, 4, 5)) if robots is None else robots
    names = tuple(f"robot{i + 1}" for i in range(n))
    tasks = []
    t = rng.uniform(1.0, 3.0)
    for k in range(rng.randint(2, 5)):
        m = rng.randint(1, 3)
        tasks.append((round(t, 3), f"t{k + 1}", tuple(f"F(p{k + 1}_{j})" for j in range(m))))
        t += rng.choice((0.05, 0.5, 1.5, 3.0, 5.0))
        if t > 0.8 * horizon:
            break
    return Workload(names, tuple(tasks), kind)


def schedule(seed: int, kinds: tuple[str, ...], wl: Workload, horizon: float,
             forgeries: tuple[str, ...] | None = None) -> list[Fault]:
    """The seeded fault events of ``kinds`` within ``[0, horizon]`` (sorted by time); ``forgeries``: the ones
    the stolen key's holder chooses from (default: all of HOSTILE_FORGERIES)."""
    rng = random.Random(f"{seed}/faults")
    robots = list(wl.robots)
    out: list[Fault] = []
    # one robot impaired (crashed or cut off) at a time: a majority stays up and connected
    busy: list[tuple[float, float]] = []

    def free_slot(dur: float) -> float | None:
        for _ in range(20):
            t = rng.uniform(1.0, horizon - dur)
            if all(t + dur + 1.0 < a or t > b + 1.0 for a, b in busy):
                busy.append((t, t + dur))
                return t
        return None

    for kind in ("drop", "loss", "dup", "delay"):
        if kind not in kinds:
            continue
        for _ in range(rng.randint(1, 3)):
            at = rng.uniform(0.0, horizon - 2.0)
            dur = rng.uniform(1.0, 8.0)
            params: dict[str, Any] = {"p": round(rng.uniform(0.05, 0.4), 3)}
            if rng.random() < 0.5:
                params["topic"] = rng.choice(("token", "robot_state", "raft") if kind == "drop" else (
                    "token", "allocation", "new_task", "cancel", "tables", "robot_state", "raft"))
            if kind == "delay":
                params["max"] = round(rng.uniform(0.1, 2.0), 3)
            out.append(Fault(kind, round(at, 3), round(min(dur, horizon - at), 3), params=params))
    if "crash" in kinds:
        disk_rng = random.Random(f"{seed}/disk")  # (its own draws: the schedule's stay those of the seed)
        for _ in range(rng.randint(1, 3)):
            down = rng.choice((0.3, 1.0, 2.0, 5.0, 8.0))  # some back before they count as lost (a bounce)
            slot = free_slot(down)
            if slot is not None:
                lost = disk_rng.random() < LOSE_DISK  # back without its share of the log (no state_dir)
                out.append(Fault("crash", round(slot, 3), down, robot=rng.choice(robots),
                                 params={"disk": "lost"} if lost else {}))
    if "partition" in kinds:
        for _ in range(rng.randint(1, 2)):
            dur = rng.uniform(1.0, 10.0)
            slot = free_slot(dur)
            if slot is not None:
                out.append(Fault("partition", round(slot, 3), round(dur, 3), robot=rng.choice(robots)))
    if "clock" in kinds:
        for r in robots:
            if rng.random() < 0.6:
                out.append(Fault("clock", 0.0, robot=r, params={
                    "offset": round(rng.choice((-1, 1)) * rng.uniform(5.0, 120.0), 3),
                    "drift": round(rng.uniform(-0.003, 0.003), 5)}))
    if "hostile" in kinds:
        stolen = rng.choice(robots)
        for _ in range(rng.randint(1, 4)):
            t_at, tid, subs = rng.choice(wl.tasks)
            forgery = rng.choice(forgeries or HOSTILE_FORGERIES)
            out.append(Fault("hostile", round(t_at + rng.uniform(0.05, 3.0), 3), robot=stolen,
                             params={"forgery": forgery, "task": tid,
                                     "victim": rng.choice([r for r in robots if r != stolen] or robots)}))
    if "flood" in kinds:
        for _ in range(rng.randint(1, 2)):
            at = rng.uniform(0.5, horizon - 4.0)
            out.append(Fault("flood", round(at, 3), round(rng.uniform(1.0, 4.0), 3), params={
                "rate": rng.choice((500, 1500, 3400)), "topic": rng.choice(("token", "robot_state", "new_task",
                                                                           "raft", "allocation")),
                "claims": rng.choice(robots + ["operator"])}))
    if "powercut" in kinds:
        at = rng.uniform(max(2.0, wl.tasks[0][0]), horizon - 3.0)
        out.append(Fault("powercut", round(at, 3), rng.choice((0.5, 2.0, 6.0))))
    out.sort(key=lambda f: (f.at, f.kind, f.robot or ""))
    return out
