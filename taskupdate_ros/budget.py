"""Explicit budgets for translation and synthesis (pure core: no I/O beyond reading the process's own RSS).

A :class:`Budget` caps what one piece of work may use: automaton states and transitions (LTL
translation), joint states (the shared synthesis search), resident memory and wall time.  Work is
metered by activating a budget around it::

    meter = budget.start()                    # the wall-time clock starts here
    with meter.section("sub-task 3"):         # the label that names the work in an error
        translate(text)                       # core loops call checkpoint(kind, count)

Core loops call :func:`checkpoint` once per iteration (a context-variable read when no budget is active);
past a limit it raises :class:`BudgetExceeded`, a ``TaskUpdateError`` whose one line says what ran over
("sub-task 3: automaton over 100,000 states").  A ``MemoryError`` raised inside a section is turned into
the same error ("... out of memory"), so a caller never sees a bare MemoryError.

Defaults (documented in docs/RELIABILITY.md, "Budgets") are sized for this project's tasks on a 2-core,
8 GB machine: the paper's formulas need a few dozen states; a conjunction of 14 F-goals is 16,384 states
and 4.4 M transitions and takes 24 s to build, so 100,000 states stop a formula that would take minutes and
gigabytes before it takes them; 1,000,000 transitions (13 F-goals need 1.5 M) stop the 22 F-goals conjunction after
about 4 s.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, replace
from typing import Any

from taskupdate_ros.errors import TaskUpdateError

__all__ = ["Budget", "BudgetExceeded", "DEFAULT_BUDGET", "Meter", "checkpoint", "rss_mb"]

KINDS = {  # kind -> (Budget field, what the error says)
    "automaton_states": ("automaton_states", "automaton over {limit:,} states"),
    "automaton_edges": ("automaton_edges", "automaton over {limit:,} transitions"),
    "joint_states": ("joint_states", "joint search over {limit:,} states"),
}
_MEMORY_EVERY_S = 0.05  # read the RSS at most this often


class BudgetExceeded(TaskUpdateError):
    """Work stopped at its budget; ``label`` names the work, ``reason`` what ran over."""

    def __init__(self, label: str, reason: str) -> None:
        self.label, self.reason = label, reason
        super().__init__(f"{label}: {reason}" if label else reason)


@dataclass(frozen=True)
class Budget:
    """Limits of one job; ``None`` (or 0) lifts a limit."""

    automaton_states: int | None = 100_000
    automaton_edges: int | None = 1_000_000
    joint_states: int | None = 8_000_000  # synthesis.tables.DEFAULT_STATE_BUDGET: ~3.5 GiB of joint states
    memory_mb: float | None = 4096.0  # resident set size of the process
    time_s: float | None = 300.0  # wall time of the whole job

    def __post_init__(self) -> None:
        for name in ("automaton_states", "automaton_edges", "joint_states", "memory_mb", "time_s"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                                  or v < 0):
                raise TaskUpdateError(f"budget {name} must be a non-negative number, got {v!r}")

    def limit(self, kind: str) -> int | float | None:
        v = getattr(self, KINDS[kind][0])
        return v or None

    def with_(self, **changes: int | float | None) -> Budget:
        """A copy with the given limits changed (``None`` values keep the current one)."""
        kept: dict[str, Any] = {k: v for k, v in changes.items() if v is not None}
        return replace(self, **kept)

    def start(self) -> Meter:
        return Meter(self)


DEFAULT_BUDGET = Budget()


def rss_mb() -> float:
    """Resident set size of this process in MiB (Linux /proc; 0 where unavailable)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


class Meter:
    """One job under a budget: the wall-time deadline and the label of the current section."""

    def __init__(self, budget: Budget) -> None:
        self.budget = budget
        self.started = time.monotonic()
        self.deadline = self.started + budget.time_s if budget.time_s else math.inf
        self.label = ""
        self._next_memory = 0.0

    @contextlib.contextmanager
    def section(self, label: str) -> Iterator[Meter]:
        """Meter the code inside (on this thread / task only); ``label`` names it in errors."""
        outer = self.label
        self.label = label
        token = _active.set(self)
        try:
            yield self
        except MemoryError:
            raise BudgetExceeded(label, "out of memory") from None
        finally:
            _active.reset(token)
            self.label = outer

    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def check(self, kind: str, count: int) -> None:
        limit = self.budget.limit(kind) if kind in KINDS else None
        if limit is not None and count > limit:
            raise BudgetExceeded(self.label, KINDS[kind][1].format(limit=int(limit)))
        now = time.monotonic()
        if now > self.deadline:
            raise BudgetExceeded(self.label, f"over the time budget of {self.budget.time_s:g} s")
        if self.budget.memory_mb and now >= self._next_memory:
            self._next_memory = now + _MEMORY_EVERY_S
            used = rss_mb()
            if used > self.budget.memory_mb:
                raise BudgetExceeded(self.label, f"over the memory budget of {self.budget.memory_mb:g} MiB "
                                                 f"({used:.0f} MiB resident)")


_active: ContextVar[Meter | None] = ContextVar("taskupdate_budget", default=None)


def checkpoint(kind: str, count: int = 0) -> None:
    """Called by core loops, once per iteration: raise :class:`BudgetExceeded` past the active budget."""
    meter = _active.get()
    if meter is not None:
        meter.check(kind, count)
