"""Sequencer churn (not a test): 10 robot processes over Cyclone DDS on loopback, a task every 0.5-2 s, and
every 4-9 s a SIGKILL, 80 % of the time of the team's sequencer (the committed log's leader), 75 % of
the time back in 0.3-1.5 s (before anyone counts it lost), else in 4-8 s.  Stops at the first stall: no task
decided (allocated, or rejected and reported) for ``--stall`` seconds while some are undecided; exit 3.

    .venv/bin/python bench/sequencer_churn.py [--seed 1] [--duration 300] [--stall 40] [--logs DIR]

``--logs DIR`` keeps each robot's log with the team log's DEBUG lines: how session 5 found the soak's seed-2 stall
of the sequencer the committed log replaced (docs/results/soak.md).  Robots as in bench/soak.py (fixed random cost
tables, CarryPlanner), signed with a throw-away keystore.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))
sys.path.insert(0, str(ROOT / "bench"))

from helpers.reliability_procs import Fleet  # noqa: E402
from soak import random_costs  # noqa: E402

from taskupdate_ros.security.keys import write_keystore  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=300.0, help="seconds of churn")
    ap.add_argument("--stall", type=float, default=40.0, help="seconds without a decision that count as a stall")
    ap.add_argument("--logs", default=None, help="directory for the robots' logs (with the task order's DEBUG lines)")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    robots = [f"robot{i:02d}" for i in range(1, 11)]
    costs = random_costs(rng, robots)
    delays = {r: round(rng.uniform(0.2, 1.0), 2) for r in robots}
    log_dir = Path(args.logs) if args.logs else None
    if log_dir:
        log_dir.mkdir(parents=True, exist_ok=True)
        os.environ["TASKUPDATE_DEBUG_ORDER"] = "1"
    if not os.environ.get("TASKUPDATE_KEYS"):
        keys = tempfile.mkdtemp(prefix="churn-keys-")
        write_keystore(keys, robots, ["injector"])
        os.environ["TASKUPDATE_KEYS"] = keys
    fleet = Fleet(costs, delays, step=0.2, liveness=2.0, retry=0.5, grace=1.0, log_dir=log_dir, carry=True)
    try:
        fleet.start_all()
        fleet.open_watch()
        if not fleet.wait_robots(timeout=90):
            print("churn: robots not up", file=sys.stderr)
            return 1
        fleet.spin(timeout=3)
        t0 = time.monotonic()
        injected: dict[str, float] = {}
        due: dict[str, float] = {}
        kills = 0
        decided = 0
        last_progress = t0
        next_inject, next_kill = t0, t0 + 4
        while time.monotonic() - t0 < args.duration:
            now = time.monotonic()
            if now >= next_inject:
                tid = f"c{len(injected):03d}"
                k = len(injected)
                fleet.inj.publish([f"F a{k}", f"F b{k}", f"F c{k}"], task_id=tid)
                injected[tid] = now
                next_inject = now + rng.uniform(0.5, 2.0)
            if now >= next_kill and fleet.inj.sequencer in fleet.live() and len(fleet.live()) > 7:
                victim = fleet.inj.sequencer if rng.random() < 0.8 else rng.choice(fleet.live())
                down = rng.uniform(0.3, 1.5) if rng.random() < 0.75 else rng.uniform(4, 8)
                fleet.kill(victim)
                due[victim] = now + down
                kills += 1
                print(f"{now - t0:6.1f} s: kill {victim} for {down:.1f} s (sequencer {fleet.inj.sequencer})",
                      flush=True)
                next_kill = now + rng.uniform(4, 9)
            for r, at in list(due.items()):
                if now >= at:
                    fleet.start(r)
                    del due[r]
            fleet.spin(timeout=0.1)
            n = sum(1 for t in injected if t in fleet.mon.allocations or t in fleet.inj.admission_rejected)
            if n > decided:
                decided, last_progress = n, now
            if now - last_progress > args.stall and decided < len(injected):
                print(f"STALL at {now - t0:.1f} s: {decided} of {len(injected)} decided, the last "
                      f"{now - last_progress:.0f} s ago; the log: "
                      + ", ".join(f"{r} {fleet.state(r).get('consensus')}" for r in robots), flush=True)
                return 3
        print(f"no stall: {len(injected)} tasks injected, {decided} decided (the rest in flight), {kills} kills in "
              f"{args.duration:g} s", flush=True)
        return 0
    finally:
        fleet.stop_all()


if __name__ == "__main__":
    sys.exit(main())
