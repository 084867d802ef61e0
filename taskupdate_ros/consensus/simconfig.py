"""The simulator's settings (faults, run lengths), its result, and the workload it proposes."""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from taskupdate_ros.consensus.commands import AdmitTask, Allocate, Cancel, Command, DeclareLost, Reallocate, Resume


@dataclass(frozen=True)
class Faults:
    drop: float = 0.08
    duplicate: float = 0.04
    delay: float = 0.3  # share of messages delayed by 1..max_delay extra steps (others take 1 step)
    max_delay: int = 8
    partition: float = 0.01  # per step, when none is in force
    partition_steps: tuple[int, int] = (5, 80)
    link_cut: float = 0.01  # per step: one direction of one link cut (for partition_steps)
    crash: float = 0.006  # per robot and step
    crash_after_save: float = 0.004  # per processed Ready: crash after the save, before sending
    crash_after_vote: float = 0.2  # per vote granted: crash just after, back 1-3 steps later
    down_steps: tuple[int, int] = (1, 40)
    lose_disk: float = 0.3  # share of restarts without the disk (learners, at most N - majority)
    drift: tuple[float, float] = (0.5, 2.0)  # ticks per step of each robot's clock
    hostile: float = 0.02  # per step: mangled bytes (must be refused) or the replay of an old message


@dataclass(frozen=True)
class SimConfig:
    robots: int = 0  # 0: 3 or 5, from the seed
    steps: int = 250  # with faults
    settle: int = 250  # without, at the end (liveness within this bound)
    propose: float = 0.2  # per step
    wire: float = 0.25  # share of messages delivered through to_dict / message_from_dict
    compact_after: int = 12
    sqlite_dir: str | None = None  # robots keep SQLiteStorage there instead of MemoryStorage
    faults: Faults = field(default_factory=Faults)


@dataclass
class Result:
    seed: int
    violations: list[str]
    trace: list[str]
    committed: int = 0
    steps: int = 0
    settled_in: int | None = None  # steps from the end of the faults until the new proposal was applied everywhere

    @property
    def ok(self) -> bool:
        return not self.violations


def workload(rng: random.Random, tasks: list[str], team: tuple[str, ...]) -> Command:
    """A random decision to propose: mostly new tasks and allocations, also repeated ids (same or other
    content), second allocations, losses and resumes of a robot's boot (either first, for the same boots b0-b2),
    re-allocations (rightful or not) and cancellations."""
    k = len(tasks)
    roll = rng.random()
    if roll < 0.45 or not tasks:
        tid = f"t{k}" if rng.random() < 0.85 or not tasks else rng.choice(tasks)
        if tid == f"t{k}":
            tasks.append(tid)
        text = f"F(a{tid})" if rng.random() < 0.8 else f"G(b{rng.randint(0, 3)})"
        return AdmitTask.of(tid, rng.choice(("op1", "op2")), (text, "F(home)"))
    tid = rng.choice(tasks)
    if roll < 0.8:
        alpha = tuple(rng.choice((*team, None)) for _ in range(2))
        return Allocate(tid, AdmitTask.of(tid, "op1", (f"F(a{tid})", "F(home)")).digest, alpha, team[-1], team)
    if roll < 0.88:  # (a loss or a resume: the same draws either way, by the roll already drawn)
        robot, boot = rng.choice(team), rng.randint(0, 2)
        if roll < 0.85:
            return DeclareLost(robot, f"b{boot}")
        return Resume(robot, f"b{boot}", f"b{boot + 1}")
    if roll < 0.96:
        return Reallocate(f"{tid}/re{k}", tid, rng.choice(team), f"b{rng.randint(0, 2)}", (rng.randint(0, 1),))
    return Cancel(tid, rng.choice(("op1", "op2")))
