"""Benchmark of the deterministic team simulator: many seeds of one fault mix, violations and seeds per second.

    .venv/bin/python bench/sim.py --seeds 1..10000                  # the defaults of --seed N (3 robots, 12 s)
    .venv/bin/python bench/sim.py --seeds 1..500 --mix clock

Prints one line per failing seed (its first violation and the command that replays and shrinks it) and, at the
end, a markdown summary: seeds run, seeds ok, violations by invariant, simulated and wall time, seeds per
second.  Results: docs/results/sim.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from taskupdate_ros.sim import parse_faults, run  # noqa: E402
from taskupdate_ros.sim.__main__ import _robots, _seeds  # noqa: E402
from taskupdate_ros.sim.runner import HORIZON, ROBOTS  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=_seeds, default=_seeds("1..10000"))
    p.add_argument("--mix")
    p.add_argument("--faults")
    p.add_argument("--robots", type=_robots, default=ROBOTS)
    p.add_argument("--horizon", type=float, default=HORIZON)
    p.add_argument("--planner", choices=("tables", "moving", "paper"))
    args = p.parse_args()
    kinds = parse_faults(args.faults, args.mix)
    started = time.perf_counter()
    by_kind: Counter[str] = Counter()
    failing: list[int] = []
    sim = 0.0
    done = 0
    for s in args.seeds:
        r = run(s, kinds, planner=args.planner, horizon=args.horizon, robots=args.robots)
        done += 1
        sim += r.sim_time
        if not r.ok:
            failing.append(s)
            by_kind.update({k for _, k, _ in r.violations})
            print(f"seed {s}: [{r.violations[0][1]}] {r.violations[0][2][:240]} | replay: {r.replay(len(r.faults))}",
                  flush=True)
        if done % 500 == 0:
            el = time.perf_counter() - started
            print(f"... {done} seeds, {len(failing)} failing, {done / el:.2f} seeds/s", flush=True)
    wall = time.perf_counter() - started
    size = f" --robots {args.robots or 'any'}"
    mix = f"--mix {args.mix}" if args.mix else (f"--faults {args.faults}" if args.faults else "--mix default")
    print()
    print(f"command: `.venv/bin/python bench/sim.py --seeds {args.seeds.start}..{args.seeds.stop - 1} {mix}{size} "
          f"--horizon {args.horizon:g}`" + (f" --planner {args.planner}" if args.planner else ""))
    print()
    print("| seeds | ok | failing | violations by invariant (seeds) | simulated s | wall s | seeds/s |")
    print("|---|---|---|---|---|---|---|")
    kinds_txt = ", ".join(f"{k} {n}" for k, n in sorted(by_kind.items())) or "-"
    print(f"| {done} | {done - len(failing)} | {len(failing)} | {kinds_txt} | {sim:.0f} | {wall:.0f} | "
          f"{done / wall:.2f} |")
    print(f"\nfailing seeds: {failing}")
    print(f"(load average at the end: {os.getloadavg()[0]:.1f})")
    return 1 if failing else 0


if __name__ == "__main__":
    sys.exit(main())
