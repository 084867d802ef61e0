"""``python -m taskupdate_ros.sim --seed N``: run one seed of the deterministic team simulator.

Exit status 0 when every invariant held, 1 with the shortest failing trace found (the seed's fault
schedule minimized by delta debugging, and the command that replays it), 2 on bad arguments.
``--seeds A..B`` runs a range and prints one line per seed (and the first failure in full).
"""

from __future__ import annotations

import argparse
import sys

from taskupdate_ros.sim.faults import HOSTILE_FORGERIES, parse_faults, schedule, workload
from taskupdate_ros.sim.runner import HORIZON, ROBOTS, render, run, shrink


def _seeds(text: str) -> range:
    lo, sep, hi = text.partition("..")
    try:
        a = int(lo)
        b = int(hi) if sep else a
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or A..B, got {text!r}") from None
    if b < a:
        raise argparse.ArgumentTypeError(f"empty range {text!r}")
    return range(a, b + 1)


def _robots(text: str) -> int | None:
    if text == "any":
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 2 <= n <= 9:
        raise argparse.ArgumentTypeError(f"expected a team size 2-9 or any, got {text!r}")
    return n


def _only(text: str) -> list[int]:
    if text == "none":
        return []
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected fault indices like 0,3,7 (or none), got {text!r}") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m taskupdate_ros.sim", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--seed", type=int, help="the seed to run")
    g.add_argument("--seeds", type=_seeds, help="a range of seeds, A..B")
    p.add_argument("--mix", help="a named fault mix: default (what CI runs), net, crash, clock, hostile, flood, "
                   "powercut, all")
    p.add_argument("--faults", help="fault kinds, comma-separated: drop,dup,delay (net),partition,crash,clock,"
                   "hostile,flood,powercut")
    p.add_argument("--only", type=_only, help="run only these events of the seed's schedule (indices, as printed)")
    p.add_argument("--planner", choices=("tables", "moving", "paper"), help="the robots' planner (default: seeded "
                   "random tables per task and robot; the paper scenario's real synthesis for seeds = 7 mod 50); "
                   "moving: random tables that depend on where the robot is, too")
    p.add_argument("--robots", type=_robots, default=ROBOTS, metavar="N|any",
                   help=f"team size, 2-9 (default {ROBOTS}; any: drawn from the seed, 3-5)")
    p.add_argument("--horizon", type=float, default=HORIZON,
                   help=f"simulated seconds within which tasks and faults happen (default {HORIZON:g})")
    p.add_argument("--forgeries", type=lambda t: tuple(x for x in t.split(",") if x),
                   help="hostile: the forgeries the stolen key's holder chooses from (default all: "
                   + ",".join(HOSTILE_FORGERIES) + ")")
    p.add_argument("--per-operator", type=int, metavar="N", help="the robots' admission bound per operator "
                   "(default 32: never reached), and the admission invariant checked")
    p.add_argument("--no-shrink", action="store_true", help="report a failure without minimizing its schedule")
    p.add_argument("--trace", action="store_true", help="print the whole trace (heartbeats and events too)")
    p.add_argument("--schedule", action="store_true", help="print the seed's fault schedule and exit")
    args = p.parse_args(argv)
    try:
        kinds = parse_faults(args.faults, args.mix)
    except ValueError as exc:
        p.error(str(exc))
    unknown = sorted(set(args.forgeries or ()) - set(HOSTILE_FORGERIES))
    if unknown:
        p.error(f"unknown forgeries {', '.join(unknown)} (choose from {', '.join(HOSTILE_FORGERIES)})")
    if args.schedule:
        for s in args.seeds or [args.seed]:
            wl = workload(s, args.planner, args.robots, args.horizon)
            for i, f in enumerate(schedule(s, kinds, wl, args.horizon, args.forgeries)):
                print(f"seed {s} #{i}: {f.describe()}")
        return 0
    if args.seeds is not None:
        failed = 0
        for s in args.seeds:
            r = run(s, kinds, planner=args.planner, horizon=args.horizon, robots=args.robots, forgeries=args.forgeries,
                    per_operator=args.per_operator)
            first = r.violations[0] if r.violations else None
            print(f"seed {s}: {'ok' if r.ok else 'FAILED'} ({r.wall:.2f} s)"
                  + (f" [{first[1]}] {first[2][:200]}" if first else ""), flush=True)
            failed += not r.ok
        print(f"{len(args.seeds) - failed} of {len(args.seeds)} seeds ok")
        return 1 if failed else 0
    r = run(args.seed, kinds, only=args.only, planner=args.planner, horizon=args.horizon, robots=args.robots,
            forgeries=args.forgeries, per_operator=args.per_operator)
    full = len(schedule(args.seed, kinds, r.workload, args.horizon, args.forgeries))
    if r.ok or args.no_shrink:
        print(render(r, full, whole=args.trace))
        print(f"({r.wall:.2f} s wall)", file=sys.stderr)
        return 0 if r.ok else 1
    print(f"seed {args.seed} failed ([{r.violations[0][1]}] {r.violations[0][2][:300]}); shrinking its "
          f"{len(r.faults)} fault event(s) ...", flush=True)
    small, runs = shrink(r)
    print(f"shrunk to {len(small.faults)} fault event(s) in {runs} run(s)")
    print(f"({r.wall:.2f} s wall for the first run)", file=sys.stderr)
    print(render(small, full, whole=args.trace))
    return 1


if __name__ == "__main__":
    sys.exit(main())
