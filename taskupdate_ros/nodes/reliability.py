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
HEARD_PER_SECOND = QUIET_TEAM / QUIET_BEAT_MAX  # 25: the quiet peers' heartbeats a robot hears in a team of
# QUIET_TEAM, and at most, at its default liveness timeout, in any larger one; the log's leader hears at most as
# many Raft answers a second whatever the team's size (consensus_node.node_raft)
RESAMPLE = 0.45  # of the liveness timeout: how long an unchanged heartbeat needs no check (resample_after)


def quiet_cap(team_size: int) -> float:
    """The longest quiet beat for a team of ``team_size`` robots: QUIET_BEAT_MAX, times team_size / QUIET_TEAM
    above QUIET_TEAM robots, so that a robot hears at most QUIET_TEAM / QUIET_BEAT_MAX (25) unchanged heartbeats
    a second whatever the team's size (issue 23), where the liveness timeout allows it (quiet_beat)."""
    return QUIET_BEAT_MAX * max(1.0, team_size / QUIET_TEAM)


def default_liveness(step_period: float, team_size: int = 0) -> float:
    """The default liveness timeout: max(3 s, 10 steps), and in a team of more than QUIET_TEAM robots at least four
    of its quiet beats (4 x :func:`quiet_cap`: 16 s at n = 100, 0.16 s per robot), so that the quiet beat can grow
    with the team and a robot's heartbeat work stays bounded whatever n (issue 23, item 3); the failure detection
    time grows with the team instead (docs/RELIABILITY.md, "Failure detection")."""
    base = max(3.0, 10 * step_period)
    return base if team_size <= QUIET_TEAM else max(base, 4 * quiet_cap(team_size))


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
    # the periods as the user gave them (None: the default), so that for_team computes the defaults for the team's
    # size; None: built directly, every period as given
    given: tuple[float | None, ...] | None = None

    @property
    def quiet_beat(self) -> float:
        """How often a robot whose heartbeat has not changed sends it again (nodes/heartbeat.py): a quarter of
        liveness_timeout, at most :func:`quiet_cap` of the team (QUIET_BEAT_MAX up to QUIET_TEAM robots), at
        least one step."""
        return max(self.step_period, min(self.liveness_timeout / 4, quiet_cap(self.large_team)))

    @property
    def resample_after(self) -> float:
        """A peer's heartbeat that says what the last one this robot verified from it said (but for its stamp,
        seq and execution progress) and arrives sooner than this after it is dropped unverified
        (nodes/heartbeat.py, ``Heartbeats.unneeded``): RESAMPLE of the liveness timeout, so that a quiet peer
        (a beat every quarter of it) is verified every other beat, at least once in every RESAMPLE of it."""
        return RESAMPLE * self.liveness_timeout

    @property
    def log_tick(self) -> float:
        """The period of the team log's Raft tick (nodes/team_log.py): half a step, at most 0.1 s, at least 0.02 s;
        in a team of more than QUIET_TEAM robots at least a tenth of the quiet beat (0.4 s at n = 100 by default),
        since every tick wakes the robot's loop (an idle robot's own cost, 10 wakes a second at 0.1 s) and the
        leader's beat there is the quiet beat (nodes/consensus_node.node_raft): ten ticks a beat."""
        tick = max(0.02, min(0.1, self.step_period / 2))
        return max(tick, self.quiet_beat / 10) if self.large_team else tick

    def for_team(self, size: int) -> ReliabilityConfig:
        """This configuration in a team of ``size`` robots (the voters): up to QUIET_TEAM robots the same; above,
        a quiet beat that may grow with the team, and the periods left to their defaults computed for its size
        (:func:`default_liveness`, and what derives from it; docs/RELIABILITY.md, "Failure detection").  A period
        the user gave stays as given."""
        large = size if size > QUIET_TEAM else 0
        if self.given is None or large == self.large_team:
            return dataclasses.replace(self, large_team=large)
        liveness, retry, stall, grace, forget = self.given
        return ReliabilityConfig.from_options(self.step_period, liveness_timeout=liveness, token_retry=retry,
                                              stall_timeout=stall, startup_grace=grace, forget_after=forget,
                                              event_rate=self.event_rate, team_size=size)

    @classmethod
    def from_options(cls, step_period: float = 0.2, *, liveness_timeout: float | None = None,
                     token_retry: float | None = None, stall_timeout: float | None = None,
                     startup_grace: float | None = None, forget_after: float | None = None,
                     event_rate: float = 20.0, team_size: int = 0) -> ReliabilityConfig:
        """Fill every period that is ``None`` with its default:

        liveness_timeout max(3 s, 10 steps), in a team of ``team_size`` > QUIET_TEAM robots at least 4 quiet
        beats (:func:`default_liveness`); token_retry max(1 s, 5 steps); stall_timeout liveness_timeout +
        2 token_retry; startup_grace min(2 s, liveness_timeout); forget_after max(30 s, 10 liveness_timeout)."""
        _check("step period", step_period, positive=True)
        liveness = _given("liveness_timeout", liveness_timeout, default_liveness(step_period, team_size),
                          positive=True)
        retry = _given("token_retry", token_retry, max(1.0, 5 * step_period), positive=True)
        return cls(
            step_period=float(step_period),
            liveness_timeout=liveness,
            token_retry=retry,
            stall_timeout=_given("stall_timeout", stall_timeout, liveness + 2 * retry, positive=True),
            startup_grace=_given("startup_grace", startup_grace, min(2.0, liveness), positive=False),
            forget_after=_given("forget_after", forget_after, max(30.0, 10 * liveness), positive=True),
            event_rate=_given("event_rate", event_rate, 20.0, positive=True),
            large_team=team_size if team_size > QUIET_TEAM else 0,
            given=(liveness_timeout, token_retry, stall_timeout, startup_grace, forget_after),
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
