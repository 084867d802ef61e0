"""The experiment protocol: which sweep, which points, how many simulations (the paper's Sec. VI-B)."""

from __future__ import annotations

from dataclasses import dataclass

from taskupdate_ros.errors import InputError

ALGOS = ("token", "team", "optimal", "exhaustive")  # team: the nodes' default (allocation.team_allocate)


@dataclass(frozen=True)
class Protocol:
    """One sweep: which points, how many simulations, sizes."""

    kind: str                  # "robots" or "tasks"
    points: tuple[int, ...]    # n values (robots) or m values (tasks)
    fixed: int                 # m (robots sweep) or n (tasks sweep)
    sims: int = 30
    seed: int = 0
    regions: int = 5

    def team(self, point: int) -> tuple[int, int]:
        """(n, m) at a point."""
        return (point, self.fixed) if self.kind == "robots" else (self.fixed, point)

    def scenario_seed(self, sim: int) -> str:
        return f"{self.kind}-{self.seed}-{sim}"


def protocol(kind: str, quick: bool = False, sims: int | None = None, seed: int = 0) -> Protocol:
    """The paper's protocol, or with ``quick`` a CI-sized slice of it (3 points, 2 simulations, small m)."""
    if kind == "robots":
        p = Protocol("robots", tuple(range(1, 21)), 10, 30, seed)
        if quick:
            p = Protocol("robots", (1, 2, 3), 3, 2, seed)
    elif kind == "tasks":
        p = Protocol("tasks", tuple(range(1, 9)), 5, 30, seed)
        if quick:
            p = Protocol("tasks", (1, 2, 3), 2, 2, seed)
    else:
        raise InputError(f"unknown experiment {kind!r} (robots or tasks)")
    if sims is not None:
        p = Protocol(p.kind, p.points, p.fixed, sims, p.seed, p.regions)
    return p
