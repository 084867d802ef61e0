#!/usr/bin/env python3
"""Benchmark (not a test): ζ and Γ of every robot of the paper's two sweeps, CPU seconds per robot.

The allocation experiments (taskupdate_ros.experiments, docs/results/allocation_experiments.md) synthesize
robot j of simulation s once per number of sub-tasks m: the robots sweep robots 1..20 with m = 10, the
tasks sweep robots 1..5 with m = 1..8, 30 simulations each (``protocol("robots")``, ``protocol("tasks")``).
This script synthesizes exactly those robots as the runner does (``generate_scenario`` +
``single_robot_scenario`` + ``synthesize_robot``), one simulation per fresh interpreter (its peak RSS is
that simulation's), and reports the CPU seconds of each robot's ``synthesize_robot``:

    .venv/bin/python bench/sweep_synthesis.py [--sims 30] [--sweeps robots,tasks] [--out docs/results]

Writes synthesis_sweeps.csv (one row per robot) and synthesis_sweeps.md (summary, the heaviest robots).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def synth_keys(kind: str, sim: int) -> list[tuple[int, int]]:
    """(robot j, m) of one simulation of a sweep, as the experiment runner lists them."""
    from taskupdate_ros.experiments.protocol import protocol

    p = protocol(kind)
    keys: list[tuple[int, int]] = []
    for point in p.points:
        n, m = p.team(point)
        keys += [(j, m) for j in range(1, n + 1)]
    return list(dict.fromkeys(keys))


def run_sim(kind: str, sim: int) -> list[dict]:
    from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
    from taskupdate_ros.experiments.protocol import protocol
    from taskupdate_ros.model import scenario_from_dict
    from taskupdate_ros.synthesis import synthesize_robot

    p = protocol(kind)
    seed = p.scenario_seed(sim)
    rows = []
    for j, m in synth_keys(kind, sim):
        robot = f"robot{j}"
        data = single_robot_scenario(generate_scenario(seed, j, m, regions=p.regions), robot)
        sc = scenario_from_dict(data, source=f"{seed}:{robot}:{m}")
        c0, t0 = time.process_time(), time.perf_counter()
        tables, ctx = synthesize_robot(sc, robot)
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        st = ctx.stats
        rows.append({"sweep": kind, "sim": sim, "robot": f"{seed}:{robot}:{m}", "m": m,
                     "capabilities": ",".join(data["robots"][robot]["capabilities"]),
                     "cpu_seconds": round(cpu, 4), "seconds": round(wall, 4),
                     "feasible_subtasks": sum(tables.zeta),
                     "feasible_subsets": sum(1 for c in tables.costs.values() if math.isfinite(c)),
                     "joint_states": st.get("joint_states", ""), "joint_settled": st.get("joint_settled", ""),
                     "joint_edges": st.get("joint_edges", ""), "kernel": st.get("joint_kernel", ""),
                     "method": st.get("method", "")})
    peak = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    for r in rows:
        r["process_peak_mib"] = peak
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sims", type=int, default=30)
    ap.add_argument("--sweeps", default="robots,tasks")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results"))
    ap.add_argument("--limit", type=float, default=1.0, help="the per-robot goal in CPU seconds")
    ap.add_argument("--single", nargs=2, metavar=("SWEEP", "SIM"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.single:
        print(json.dumps(run_sim(args.single[0], int(args.single[1]))))
        return 0
    rows: list[dict] = []
    t0 = time.perf_counter()
    for kind in args.sweeps.split(","):
        for sim in range(args.sims):
            out = subprocess.run([sys.executable, __file__, "--single", kind, str(sim)], check=True,
                                 capture_output=True, text=True).stdout
            got = json.loads(out)
            rows += got
            worst = max(got, key=lambda r: r["cpu_seconds"])
            print(f"{kind} sim {sim:2d}: {len(got)} robots, {sum(r['cpu_seconds'] for r in got):7.2f} s CPU, "
                  f"heaviest {worst['robot']} {worst['cpu_seconds']:.3f} s, peak {got[0]['process_peak_mib']} MiB",
                  flush=True)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    fields = list(rows[0])
    with open(out_dir / "synthesis_sweeps.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    cpu = sorted(r["cpu_seconds"] for r in rows)

    def q(x: float) -> float:
        return cpu[min(len(cpu) - 1, int(x * len(cpu)))]

    over = [r for r in rows if r["cpu_seconds"] >= args.limit]
    kernels = sorted({r["kernel"] for r in rows if r["kernel"]})
    lines = ["# Synthesis of every robot of the paper's sweeps", "",
             f"Generated by `bench/sweep_synthesis.py --sims {args.sims} --sweeps {args.sweeps}` on "
             f"{platform.processor() or platform.machine()}, Python {platform.python_version()} "
             f"(joint-search kernel: {', '.join(kernels) or 'none needed'}); {time.perf_counter() - t0:.0f} s wall "
             "in all. Each robot as the experiment runner synthesizes it (`generate_scenario`, "
             "`single_robot_scenario`, `synthesize_robot`: its current plan, execution to `after_steps`, "
             "then ζ and Γ over all subsets); CPU seconds of `synthesize_robot` per robot, one simulation per "
             "fresh interpreter (peak RSS: that process's, all its robots).", "",
             "| robots | CPU s total | median | p90 | p99 | max | robots ≥ "
             f"{args.limit:g} s | max process peak RSS MiB |",
             "|---|---|---|---|---|---|---|---|",
             f"| {len(rows)} | {sum(cpu):.1f} | {statistics.median(cpu):.3f} | {q(0.9):.3f} | {q(0.99):.3f} | "
             f"{cpu[-1]:.3f} | {len(over)} | {max(r['process_peak_mib'] for r in rows)} |", "",
             "The heaviest robots:", "",
             "| robot (seed:robot:m) | capabilities | CPU s | feasible sub-tasks | feasible subsets | joint states | "
             "settled | edges |",
             "|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: -r["cpu_seconds"])[:12]:
        lines.append(f"| {r['robot']} | {r['capabilities']} | {r['cpu_seconds']} | {r['feasible_subtasks']} | "
                     f"{r['feasible_subsets']} | {r['joint_states']} | {r['joint_settled']} | {r['joint_edges']} |")
    (out_dir / "synthesis_sweeps.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
