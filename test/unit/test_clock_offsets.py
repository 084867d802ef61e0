"""ClockOffsets computes the median only when it can matter (issue 23: every node samples every peer's heartbeat);
what it reports and estimates is the plain rule's: the median of the last WINDOW samples, reported once when it
is beyond the bound, cleared once it is back within half of it."""

from __future__ import annotations

import random
import statistics
from collections import deque

from taskupdate_ros.nodes.clocks import MIN_SAMPLES, WINDOW, ClockOffsets


class Reference:
    """The rule as written before: a median at every sample."""

    def __init__(self, wall, bound):
        self.wall, self.bound = wall, bound
        self.samples: dict[str, deque] = {}
        self.offsets: dict[str, float] = {}
        self.reported: set[str] = set()

    def sample(self, peer, stamp):
        window = self.samples.setdefault(peer, deque(maxlen=WINDOW))
        window.append(float(stamp) - self.wall())
        if len(window) < MIN_SAMPLES:
            return None
        off = self.offsets[peer] = statistics.median(window)
        if abs(off) > self.bound:
            if peer not in self.reported:
                self.reported.add(peer)
                return off
        elif abs(off) <= self.bound / 2:
            self.reported.discard(peer)
        return None


def test_lazy_median_reports_and_estimates_as_the_plain_rule():
    rnd = random.Random(23)
    for trial in range(200):
        now = [1000.0]
        bound = rnd.choice([0.5, 5.0, 20.0])

        def wall(now: list[float] = now) -> float:
            return now[0]
        lazy, ref = ClockOffsets(wall, bound), Reference(wall, bound)
        peers = ["a", "b", "c"]
        drift = {p: rnd.choice([0.0, 0.1 * bound, 0.45 * bound, 0.6 * bound, 2 * bound, -3 * bound]) for p in peers}
        for _ in range(rnd.randint(1, 120)):
            p = rnd.choice(peers)
            if rnd.random() < 0.05:  # its clock jumps
                drift[p] = rnd.uniform(-3 * bound, 3 * bound)
            now[0] += rnd.uniform(0.0, 2.0)
            stamp = now[0] + drift[p] + rnd.uniform(-0.2, 0.2) * bound
            assert lazy.sample(p, stamp) == ref.sample(p, stamp), trial
            assert lazy.reported == ref.reported, trial
            if rnd.random() < 0.3:
                q = rnd.choice([*peers, "never", None])
                assert lazy.offset(q) == (ref.offsets.get(q, 0.0) if q is not None else 0.0), trial
                assert lazy.to_local(q, 5.0) == 5.0 - (ref.offsets.get(q, 0.0) if q is not None else 0.0)
        assert lazy.skewed() == {p: o for p, o in sorted(ref.offsets.items()) if abs(o) > bound}, trial
        for p in peers:
            assert lazy.offset(p) == ref.offsets.get(p, 0.0), trial
