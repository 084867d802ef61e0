"""The robot node's timing: every reliability period, its default computed once from the step period.

A frozen value object so that no later line can overwrite a computed default (the ``token_retry`` default
was once replaced by the raw ``None`` argument, and a lost hand-over was never resent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from taskupdate_ros.errors import TaskUpdateError

QUIET_BEAT_MAX = 2.0  # seconds: an unchanged heartbeat at least this often (`watch` shows "silent" after 3 s)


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

    @property
    def quiet_beat(self) -> float:
        """How often a robot whose heartbeat has not changed sends it again (nodes/heartbeat.py): a quarter of
        liveness_timeout, at most QUIET_BEAT_MAX, at least one step."""
        return max(self.step_period, min(self.liveness_timeout / 4, QUIET_BEAT_MAX))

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
