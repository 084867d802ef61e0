"""How far each peer's wall clock is from this node's, estimated from its heartbeats.

A heartbeat's ``stamp`` is its sender's wall clock when it sent it; minus this node's wall clock when it
arrives, that is the offset plus the (small, positive) transit delay.  The estimate is the median of the last
WINDOW samples, so a delayed or reordered heartbeat does not move it.  Nothing is accepted or refused by it:
it is reported (a peer off by more than ``bound``, once, with the figure) and used to put a peer's stamps on
this node's clock where two stamps of different hosts are compared (``to_local``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

WINDOW = 15
MIN_SAMPLES = 3  # before that, the offset is taken as 0 and nothing is reported
DEFAULT_BOUND = 5.0  # seconds
MAX_PEERS = 1024


def describe(peer: str, offset: float, whose: str = "mine") -> str:
    """``"robot2's clock is 120.0 s ahead of robot1's"``."""
    side = "ahead of" if offset > 0 else "behind"
    return f"{peer}'s clock is {abs(offset):.1f} s {side} {whose}"


def _median(values: deque[float]) -> float:
    """``statistics.median`` (the same value), without its generality: every node samples every peer's heartbeat
    (issue 23)."""
    s = sorted(values)
    i = len(s) // 2
    return s[i] if len(s) % 2 else (s[i - 1] + s[i]) / 2


class ClockOffsets:
    """Peer -> estimated offset of its wall clock from ``wall`` (positive: the peer is ahead).

    The median is computed when it can matter: while every sample in a peer's window is within ``bound / 2``, so
    is their median (nothing to report, and a report is cleared), and it is computed when read (:meth:`offset`).
    Every node samples every peer's heartbeat (issue 23: 25 nodes of a team process hear 100 robots)."""

    def __init__(self, wall: Callable[[], float], bound: float = DEFAULT_BOUND) -> None:
        self.wall = wall
        self.bound = bound
        self._samples: dict[str, deque[float]] = {}
        self._far: dict[str, int] = {}  # peer -> samples of its window further than bound / 2 from 0
        self._offset: dict[str, float] = {}
        self._stale: set[str] = set()  # peers whose _offset is to be computed again from their window
        self.reported: set[str] = set()  # peers reported off by more than bound (again once back within bound/2)

    def sample(self, peer: str, stamp: float) -> float | None:
        """Record one heartbeat stamp; returns the offset when ``peer`` has just become known to be off by
        more than ``bound`` (report it once), else None."""
        window = self._samples.get(peer)
        if window is None:
            if len(self._samples) >= MAX_PEERS:
                return None
            window = self._samples[peer] = deque(maxlen=WINDOW)
            self._far[peer] = 0
        value = float(stamp) - self.wall()
        half = self.bound / 2
        far = self._far[peer]
        if len(window) == WINDOW and abs(window[0]) > half:
            far -= 1  # (the sample the append below pushes out)
        window.append(value)
        if abs(value) > half:
            far += 1
        self._far[peer] = far
        if len(window) < MIN_SAMPLES:
            return None
        if not far:  # every sample within bound / 2: their median too
            self._stale.add(peer)
            self.reported.discard(peer)
            return None
        self._stale.discard(peer)
        off = self._offset[peer] = _median(window)
        if abs(off) > self.bound:
            if peer not in self.reported:
                self.reported.add(peer)
                return off
        elif abs(off) <= half:
            self.reported.discard(peer)
        return None

    def offset(self, peer: str | None) -> float:
        """The estimate (0 for a peer not heard MIN_SAMPLES times, an operator, or None)."""
        if peer is None:
            return 0.0
        if peer in self._stale:
            self._stale.discard(peer)
            self._offset[peer] = _median(self._samples[peer])
        return self._offset.get(peer, 0.0)

    def to_local(self, peer: str | None, stamp: float) -> float:
        """``peer``'s wall-clock ``stamp`` on this node's wall clock."""
        return float(stamp) - self.offset(peer)

    def skewed(self) -> dict[str, float]:
        """The peers off by more than ``bound`` now."""
        for peer in list(self._stale):
            self.offset(peer)
        return {p: o for p, o in sorted(self._offset.items()) if abs(o) > self.bound}

    def forget(self, peer: str) -> None:
        self._samples.pop(peer, None)
        self._far.pop(peer, None)
        self._offset.pop(peer, None)
        self._stale.discard(peer)
