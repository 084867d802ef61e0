#!/usr/bin/env python3
"""Benchmark (not a test): time and peak memory to compute ζ and Γ for one robot.

10-region workspace (a 2x5 grid plus two diagonals), one robot with three capabilities
(arm: idle/pick_up/drop_off, scan, camera: 10 x 3 x 2 x 2 = 120 states), a current task
``F(room1 & scan)``, and m = 1..10 reach sub-tasks ``F(room_k & action)`` (every
combination feasible).  Methods: ``shared`` (the joint search, default, on the compiled kernel where it
is built), ``python`` (the same joint search on its pure-Python reference loop), ``levelwise`` (one search
per subset with pruning) and ``reference`` (one search per subset).

    .venv/bin/python bench/synthesis_tables.py [--max-m 10] [--methods shared,python,levelwise] [--out docs/results]
        [--generated robots-0-23:robot16:10,...] [--generated-python]

Writes synthesis_tables.csv / .md / .png under --out.  ``--generated SEED:ROBOT:M`` adds robots of the
allocation experiments' generator (``taskupdate_ros.experiments.generator``, scenario seed, robot,
number of new sub-tasks; e.g. the heaviest robots of the sweeps and 16 sub-tasks) as a second table,
with the built-in automata and, where ``import spot`` works, Spot's (``--generated-python``: also on the
pure-Python loop).  Times are wall and CPU seconds (CPU is what the code costs when the machine is shared),
memory the fresh process's peak RSS; "settled" and "edges" are the joint states the pair search expanded
and the joint moves it relaxed.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taskupdate_ros.model import scenario_from_dict  # noqa: E402
from taskupdate_ros.synthesis import compute_tables, current_plan, execute, translate_cached  # noqa: E402

ACTIONS = ["pick_up", "drop_off", "scan", "use_camera"]


def scenario(m: int) -> dict:
    regions = [f"room{i}" for i in range(1, 11)]
    moves = []
    for r in range(2):
        for c in range(5):
            i = r * 5 + c + 1
            if c < 4:
                moves.append([f"room{i}", f"room{i + 1}", 1.0 + 0.1 * c])
            if r == 0:
                moves.append([f"room{i}", f"room{i + 5}", 1.5])
    moves += [["room1", "room7", 2.0], ["room4", "room10", 2.0]]
    subtasks = []
    for k in range(m):
        room = regions[(3 * k + 2) % 10]
        subtasks.append(f"F({room} & {ACTIONS[k % len(ACTIONS)]})")
    return {
        "name": f"bench_m{m}",
        "workspace": {"regions": regions, "moves": moves, "stay_cost": 0.1},
        "capabilities": {
            "arm": {"initial": "idle", "states": {"idle": [], "pick_up": ["pick_up"], "drop_off": ["drop_off"]},
                    "transitions": [["idle", "pick_up", 0.5], ["pick_up", "idle", 0.0], ["idle", "drop_off", 0.5],
                                    ["drop_off", "idle", 0.0]]},
            "scan": {"initial": "idle", "states": {"idle": [], "scanning": ["scan"]},
                     "transitions": [["idle", "scanning", 0.3], ["scanning", "idle", 0.0]]},
            "camera": {"initial": "idle", "states": {"idle": [], "picture": ["use_camera"]},
                       "transitions": [["idle", "picture", 0.5], ["picture", "idle", 0.0]]},
        },
        "robots": {"robot1": {"capabilities": ["arm", "scan", "camera"], "start": {"region": "room6"},
                              "task": ["F(room1 & scan)"]}},
        "new_task": {"after_steps": 0, "subtasks": subtasks},
    }


def spot_available() -> bool:
    try:
        import spot  # noqa: F401
    except ImportError:
        return False
    return True


def run_generated(spec: str, backend: str) -> dict:
    """One generated robot (``SEED:ROBOT:M``), synthesized as the experiments do, with ``backend``'s automata."""
    import taskupdate_ros.ltl as ltl
    from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
    from taskupdate_ros.synthesis import api

    seed, robot, m = spec.split(":")
    n = int(robot.removeprefix("robot"))
    data = single_robot_scenario(generate_scenario(seed, n, int(m)), robot)
    translate = ltl.translate  # synthesis translates through ltl.translate ("auto": Spot when it imports)
    ltl.translate = lambda text, backend_=backend: translate(text, backend=backend_)  # type: ignore[misc]
    sc = scenario_from_dict(data, source=spec)
    t0, c0 = time.perf_counter(), time.process_time()
    tables, ctx = api.synthesize_robot(sc, robot)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"robot": spec, "backend": backend, "seconds": round(dt, 2), "cpu_seconds": round(dc, 2),
            "peak_mib": round(rss / 1024, 1), "feasible_subtasks": sum(tables.zeta),
            "feasible_subsets": sum(1 for c in tables.costs.values() if math.isfinite(c)),
            "joint_states": ctx.stats.get("joint_states", ""), "method": ctx.stats.get("method", ""),
            "joint_settled": ctx.stats.get("joint_settled", ""), "joint_edges": ctx.stats.get("joint_edges", ""),
            "kernel": ctx.stats.get("joint_kernel", ""),
            "robot_states": ctx.model.num_states, "capabilities": ",".join(data["robots"][robot]["capabilities"])}


def run(m: int, method: str) -> dict:
    sc = scenario_from_dict(scenario(m), source=f"bench m={m}")
    model = sc.robot_model("robot1")
    autos = [translate_cached(f) for f in sc.robots["robot1"].task]
    subs = [translate_cached(f) for f in sc.new_task.subtasks]
    state = execute(model, current_plan(model, autos), 0)
    stats: dict = {}
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0, c0 = time.perf_counter(), time.process_time()
    tables = compute_tables(model, state, subs, 0.0, method="shared" if method == "python" else method, stats=stats,
                            kernel=False if method == "python" else None)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    feasible = sum(1 for c in tables.costs.values() if math.isfinite(c))
    return {"m": m, "method": method, "seconds": round(dt, 3), "cpu_seconds": round(dc, 3),
            "peak_mib": round(rss1 / 1024, 1),
            "growth_mib": round((rss1 - rss0) / 1024, 1),
            "subsets": len(tables.costs), "feasible": feasible, "searches": stats.get("searches"),
            "joint_states": stats.get("joint_states", ""), "joint_settled": stats.get("joint_settled", ""),
            "joint_edges": stats.get("joint_edges", ""), "kernel": stats.get("joint_kernel", ""),
            "robot_states": model.num_states,
            "robot_moves": model.num_transitions(),
            "costs": {",".join(map(str, sorted(k))): c for k, c in tables.costs.items()}}


def run_isolated(m: int | str, method: str, flag: str = "--single", pure: bool = False) -> dict:
    """One measurement in a fresh interpreter (so the peak RSS is this run's)."""
    env = dict(os.environ, TASKUPDATE_PURE_PYTHON="1") if pure else None
    out = subprocess.run([sys.executable, __file__, flag, str(m), method], check=True,
                         capture_output=True, text=True, env=env).stdout
    return json.loads(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-m", type=int, default=10)
    ap.add_argument("--methods", default="shared,levelwise")
    ap.add_argument("--levelwise-max-m", type=int, default=7, help="largest m for the per-subset methods")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results"))
    ap.add_argument("--generated", default="", help="comma-separated SEED:ROBOT:M generated robots")
    ap.add_argument("--generated-python", action="store_true", help="generated robots on the pure-Python loop too")
    ap.add_argument("--single", nargs=2, metavar=("M", "METHOD"), help=argparse.SUPPRESS)
    ap.add_argument("--single-generated", nargs=2, metavar=("SPEC", "BACKEND"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.single:
        print(json.dumps(run(int(args.single[0]), args.single[1])))
        return 0
    if args.single_generated:
        print(json.dumps(run_generated(*args.single_generated)))
        return 0
    backends = ["builtin"] + (["spot"] if spot_available() else [])
    generated = []
    for spec in filter(None, args.generated.split(",")):
        for backend in backends:
            for pure in [False, True] if args.generated_python else [False]:
                row = run_isolated(spec, backend, "--single-generated", pure)
                generated.append(row)
                print(f"{spec:<24} {backend:<8} {row['kernel']:<6} {row['seconds']:8.2f} s wall "
                      f"{row['cpu_seconds']:8.2f} s CPU  peak {row['peak_mib']:7.1f} MiB  "
                      f"joint states {row['joint_states']} settled {row['joint_settled']} "
                      f"edges {row['joint_edges']}", flush=True)
    rows = []
    for m in range(1, args.max_m + 1):
        ref = None
        for method in args.methods.split(","):
            if method not in ("shared", "python") and m > args.levelwise_max_m:
                continue
            row = run_isolated(m, method)
            if ref is None:
                ref = row["costs"]
            else:
                same = set(ref) == set(row["costs"]) and all(abs(ref[k] - row["costs"][k]) < 1e-9 for k in ref)
                if not same:
                    print(f"m={m}: {method} disagrees with {args.methods.split(',')[0]}", file=sys.stderr)
                    return 1
            rows.append(row)
            print(f"m={m:2d} {method:<10} {row['seconds']:8.3f} s  {row['cpu_seconds']:8.3f} s CPU  "
                  f"peak {row['peak_mib']:7.1f} MiB  "
                  f"subsets {row['subsets']:5d} feasible {row['feasible']:5d}  joint states {row['joint_states']}",
                  flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fields = ["m", "method", "seconds", "cpu_seconds", "peak_mib", "growth_mib", "subsets", "feasible", "searches",
              "joint_states", "joint_settled", "joint_edges", "kernel", "robot_states", "robot_moves"]
    with open(out / "synthesis_tables.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    lines = ["# Synthesis benchmark: ζ and Γ for one robot", "",
             f"Generated by `bench/synthesis_tables.py` on {platform.processor() or platform.machine()}, "
             f"Python {platform.python_version()}. One robot, {rows[0]['robot_states']} states, "
             f"{rows[0]['robot_moves']} moves; current task `F(room1 & scan)`; m reach sub-tasks "
             "`F(room_k & action)`, every combination feasible. Wall time of `compute_tables` (ζ by single "
             "searches, then Γ for all 2^m subsets) and the process's peak resident memory (each run in a fresh "
             "interpreter; growth = peak RSS increase during `compute_tables`).", "",
             "| m | method | kernel | seconds | CPU s | peak RSS MiB | growth MiB | subsets | feasible | searches | "
             "joint states | settled | edges |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['m']} | {r['method']} | {r['kernel']} | {r['seconds']} | {r['cpu_seconds']} | "
                     f"{r['peak_mib']} | {r['growth_mib']} | {r['subsets']} | "
                     f"{r['feasible']} | {r['searches']} | {r['joint_states']} | {r['joint_settled']} | "
                     f"{r['joint_edges']} |")
    if generated:
        spot = ("Spot's automata: " + ("the `spot` rows." if "spot" in backends else
                "not measured, `import spot` fails on this machine (Spot is not installable from the registries "
                "reachable here), so there is no Spot column."))
        lines += ["", "## Generated robots (the allocation experiments' generator)", "",
                  "`SEED:ROBOT:M`: scenario seed, robot and number of new sub-tasks of "
                  "`taskupdate_ros.experiments.generator`, synthesized as the experiments do (execution to "
                  f"`after_steps`, then ζ and Γ). {spot}", "",
                  "| robot | automata | kernel | capabilities | robot states | seconds | CPU s | peak RSS MiB | "
                  "feasible sub-tasks | feasible subsets | joint states | settled | edges | method |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in generated:
            lines.append(f"| {r['robot']} | {r['backend']} | {r['kernel']} | {r['capabilities']} | "
                         f"{r['robot_states']} | {r['seconds']} | {r['cpu_seconds']} | {r['peak_mib']} | "
                         f"{r['feasible_subtasks']} | {r['feasible_subsets']} | {r['joint_states']} | "
                         f"{r['joint_settled']} | {r['joint_edges']} | {r['method']} |")
    (out / "synthesis_tables.md").write_text("\n".join(lines) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for method in args.methods.split(","):
            pts = [(r["m"], r["seconds"]) for r in rows if r["method"] == method]
            if pts:
                ax.plot(*zip(*pts, strict=True), marker="o", label=method)
        ax.set_yscale("log")
        ax.set_xlabel("new sub-tasks m (all 2^m subsets priced)")
        ax.set_ylabel("seconds (one robot)")
        ax.set_title("ζ and Γ for one robot, 10 regions x arm x scan x camera")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "synthesis_tables.png", dpi=120)
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
