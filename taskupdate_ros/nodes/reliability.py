"""The robot node's timing: every reliability period, its default computed once from the step period.

A frozen value object so that no later line can overwrite a computed default (the ``token_retry`` default
was once replaced by the raw ``None`` argument, and a lost hand-over was never resent).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from taskupdate_ros.errors import TaskUpdateError

QUIET_BEAT_MAX = 2.0  # seconds: an unchanged heartbeat at least this often in a team of up to QUIET_TEAM robots
QUIET_TEAM = 50  # robots: in a larger team the quiet beat may grow with it (ReliabilityConfig.quiet_beat)


def quiet_cap(team_size: int) -> float:
    """The longest quiet beat for a team of ``team_size`` robots: QUIET_BEAT_MAX, times team_size / QUIET_TEAM
    above QUIET_TEAM robots, so that a robot hears at most QUIET_TEAM / QUIET_BEAT_MAX (25) unchanged heartbeats
    a second whatever the team's size (issue 23), where the liveness timeout allows it (quiet_beat)."""
    return QUIET_BEAT_MAX * max(1.0, team_size / QUIET_TEAM)


@dataclass(frozen=True)
class ReliabilityConfig:
    """Periods in seconds (docs/RELIABILITY.md explains each)."""

    step_period: float
    liveness_timeout: float  # a robot silent for longer is lost
    token_retry: float  # the sender of a token that made no visible progress resends it this often
    stall_timeout: float  # the coordinator recovers a token whose sender is lost too after this long
    startup_grace: float  # a (re)started or reconnected robot listens this long before it allocates
    forget_after: float  # a robot lost for longer leaves the team the quorum is counted in
    event_rate: float = 20.0  # invalid_message / error events per second (a token bucket)
    large_team: int = 0  # the team's size when it has more than QUIET_TEAM robots (for_team), else 0

    @property
    def quiet_beat(self) -> float:
        """How often a robot whose heartbeat has not changed sends it again (nodes/heartbeat.py): a quarter of
        liveness_timeout, at most :func:`quiet_cap` of the team (QUIET_BEAT_MAX up to QUIET_TEAM robots), at
        least one step."""
        return max(self.step_period, min(self.liveness_timeout / 4, quiet_cap(self.large_team)))

    def for_team(self, size: int) -> ReliabilityConfig:
        """This configuration in a team of ``size`` robots (the voters): the same periods; above QUIET_TEAM
        robots a quiet beat that may grow with the team (docs/RELIABILITY.md, "Failure detection")."""
        return dataclasses.replace(self, large_team=size if size > QUIET_TEAM else 0)

    @classmethod
    def from_options(cls, step_period: float = 0.2, *, liveness_timeout: float | None = None,
                     token_retry: float | None = None, stall_timeout: float | None = None,
                     startup_grace: float | None = None, forget_after: float | None = None,
                     event_rate: float = 20.0) -> ReliabilityConfig:
        """Fill every period that is ``None`` with its default:

        liveness_timeout max(3 s, 10 steps); token_retry max(1 s, 5 steps); stall_timeout liveness_timeout +
        2 token_retry; startup_grace min(2 s, liveness_timeout); forget_after max(30 s, 10 liveness_timeout)."""
        _check("step period", step_period, positive=True)
        liveness = _given("liveness_timeout", liveness_timeout, max(3.0, 10 * step_period), positive=True)
        retry = _given("token_retry", token_retry, max(1.0, 5 * step_period), positive=True)
        return cls(
            step_period=float(step_period),
            liveness_timeout=liveness,
            token_retry=retry,
            stall_timeout=_given("stall_timeout", stall_timeout, liveness + 2 * retry, positive=True),
            startup_grace=_given("startup_grace", startup_grace, min(2.0, liveness), positive=False),
            forget_after=_given("forget_after", forget_after, max(30.0, 10 * liveness), positive=True),
            event_rate=_given("event_rate", event_rate, 20.0, positive=True),
        )


def _check(name: str, value: float, *, positive: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TaskUpdateError(f"{name} must be a finite number of seconds, got {value!r}")
    if positive and not value > 0:
        raise TaskUpdateError(f"{name} must be positive, got {value!r}")
    if not positive and value < 0:
        raise TaskUpdateError(f"{name} must not be negative, got {value!r}")


def _given(name: str, value: float | None, default: float, *, positive: bool) -> float:
    if value is None:
        return float(default)
    _check(name, value, positive=positive)
    return float(value)
