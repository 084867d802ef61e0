"""`taskupdate experiment robots|tasks`: the paper's allocation experiments (its Figs. 3-4).

``robots``: n = 1..20 robots with 10 new sub-tasks; ``tasks``: m = 1..8 new sub-tasks with 5 robots;
30 seeded random simulations per point.  Writes ``<kind>_raw.csv`` (one row per point and
simulation), ``<kind>_summary.csv`` (per point: mean/min/max cost and time of token, optimal and
exhaustive, mean and worst token/optimal ratio) and ``<kind>_cost.png`` / ``<kind>_time.png`` into
``--out``.  ``--quick`` runs a CI-sized slice (3 points, 2 simulations, small teams).
See docs/EXPERIMENTS.md.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from taskupdate_ros import validation
from taskupdate_ros.errors import TaskUpdateError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("kind", choices=("robots", "tasks"),
                        help="robots: n = 1..20 with m = 10; tasks: m = 1..8 with n = 5")
    parser.add_argument("--out", default="experiment_results", metavar="DIR",
                        help="output directory for CSV and PNG files (default ./experiment_results)")
    parser.add_argument("--quick", action="store_true", help="a CI-sized slice: 3 points, 2 simulations")
    parser.add_argument("--sims", type=validation.integer(1, 100_000), default=None, metavar="N",
                        help="simulations per point (default 30, the paper's; 2 with --quick)")
    parser.add_argument("--seed", type=validation.integer(0, 2**63 - 1), default=0, metavar="N",
                        help="base seed of the random scenarios (default 0)")
    parser.add_argument("--jobs", type=validation.integer(1, 256), default=1, metavar="J",
                        help="worker processes (default 1)")
    parser.add_argument("--exhaustive-limit", type=validation.number(0.0, 86400.0, exclusive_minimum=True),
                        default=1.0, metavar="S",
                        help="time limit of one exhaustive run in seconds (default 1)")
    parser.add_argument("--cache", default=None, metavar="DIR",
                        help="directory of cached tables (default DIR/cache under --out)")
    parser.add_argument("--no-cache", action="store_true", help="synthesize everything afresh, store nothing")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _make_dir(path: Path, flag: str) -> None:
    """Create (or reuse) a writable directory before any work, one line naming the flag otherwise."""
    if path.exists() and not path.is_dir():
        raise TaskUpdateError(f"{flag} {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TaskUpdateError(f"{flag} {path}: cannot create the directory: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise TaskUpdateError(f"{flag} {path}: directory is not writable")


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.experiments import protocol, run_experiment

    proto = protocol(args.kind, quick=args.quick, sims=args.sims, seed=args.seed)
    out = Path(args.out)
    _make_dir(out, "--out")
    cache = None if args.no_cache else (args.cache or str(out / "cache"))
    if cache is not None:
        _make_dir(Path(cache), "--cache" if args.cache else "--out (its cache/)")
    result = run_experiment(proto, out, jobs=args.jobs, exhaustive_limit=args.exhaustive_limit, cache_dir=cache,
                            progress=not args.no_progress, log=lambda s: print(s, file=sys.stderr))
    label = "n" if proto.kind == "robots" else "m"
    print(f"{'point':>6} {'token/opt mean':>14} {'worst':>7} {'token incompl.':>14} {'token s':>9} "
          f"{'optimal s':>9} {'exhaustive s':>12} {'timed out':>9}")
    for r in result["summary"]:
        ratio = "-" if math.isnan(r["ratio_mean"]) else f"{r['ratio_mean']:.4f}"
        worst = "-" if math.isnan(r["ratio_worst"]) else f"{r['ratio_worst']:.3f}"
        print(f"{label}={r[label]:<4} {ratio:>14} {worst:>7} {r['token_incomplete']:>14} {r['token_time_mean']:>9.2e} "
              f"{r['optimal_time_mean']:>9.2e} {r['exhaustive_time_mean']:>12.2e} {r['exhaustive_timed_out']:>9}")
    print(f"wrote {', '.join(result['files'])} in {result['seconds']:.1f} s")
    return 0
