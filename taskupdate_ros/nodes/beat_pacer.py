"""BeatPacer: when a robot's step sends its heartbeat (nodes/heartbeat.py builds it): at once when what the team acts
on changed, else every ``quiet_beat``.

Every robot hears, verifies and decodes every peer's heartbeat, so at one heartbeat per step a robot's idle cost
grew with the team at the step rate (issue 23, item 3: 10 robots at the default 5 Hz took 6 % of a core each). The
liveness beat is now decoupled from the execution step: a heartbeat goes out at a step only if a field the team acts
on changed since the last one sent (status, task, assigned and satisfied sub-tasks, prefix_complete, tables_ready,
token, queue, allocated tasks, the task report, boot, team digest, the view of the log, a body's report;
:data:`PROGRESS` excluded), if it asks for missing tables (``wants_tables``: that request's retry), or once
``quiet_beat`` has passed since the last one (``ReliabilityConfig.quiet_beat``: a quarter of the liveness timeout,
at most 2 s (2 s x n / 50 in a team of n > 50 robots), at least one step). The execution progress (step count,
region, actions, automaton states, position on the plan) changes at every step of a moving robot and only shows
where it is: it rides along on the next heartbeat (``watch`` and the dashboard see a robot's position every
``quiet_beat``, 0.75 s at the default 0.2 s step, instead of every step). Liveness (the monotonic time since a robot
was last heard) still sees at least four heartbeats per liveness timeout from a live robot; the failure detection
time is the liveness timeout as before (docs/RELIABILITY.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

# the fields of the execution's progress: they change at every step of a moving robot and nothing but the
# display reads them (robot_state.schema.json)
PROGRESS = frozenset({"step", "region", "actions", "buchi_state", "phase", "progress"})


def _acted_on(fields: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in fields.items() if k not in PROGRESS}


class BeatPacer:
    """Decides, at each step, whether the heartbeat built for it goes out."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self.last: dict[str, Any] | None = None  # the last heartbeat sent, less its PROGRESS fields
        self.last_at = float("-inf")
        self.skipped = 0  # step heartbeats not sent: nothing the team acts on changed (benchmarks, tests)
        self.sent_count = 0

    def due(self, fields: dict[str, Any], quiet_beat: float) -> bool:
        """Send this step's heartbeat ``fields``?  (True: the caller sends it and calls :meth:`sent`.)"""
        if (fields.get("wants_tables") or self.clock() - self.last_at >= quiet_beat
                or _acted_on(fields) != self.last):
            return True
        self.skipped += 1
        return False

    def sent(self, fields: dict[str, Any]) -> None:
        self.last, self.last_at = _acted_on(fields), self.clock()
        self.sent_count += 1
