#!/usr/bin/env python3
"""Benchmark (not a test): one robot's tables on the team path against the table path (issue 23).

The table path is ``synthesis.compute_tables`` in the calling process (bench/synthesis_tables.py); the team
path is what a robot node runs: ``nodes.scenario_planner.tables_under_budget`` in a synthesis worker process
(:class:`SynthesisProcess`, what ``taskupdate robot`` uses), the tables pickled back to the node, then the
behaviour of the allocated subset adopted (``switch_to``: the plan built in the node, on demand).  Per
generated robot ``SEED:ROBOT:M``, each in a fresh interpreter:

* ``table``: CPU s and peak RSS of ``compute_tables`` in-process;
* ``team``: wall s of ``SynthesisProcess.run`` (request -> tables in the node), the worker's CPU s and peak RSS
  (``/proc``), the pickle's size, the node's peak RSS and the ``switch_to`` time for the largest feasible subset;
* ``--eager``: the team path as it was (every plan built, ``dict(behaviors)``, before pickling), in-process.

    .venv/bin/python bench/team_path.py [--robots robots-0-0:robot4:16,...] [--eager] [--out docs/results]

Writes team_path.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NOTES = "<!-- notes: kept when the table above is regenerated -->"
DEFAULT = "robots-0-0:robot4:16,robots-0-23:robot16:10,robots-0-23:robot3:10,robots-0-4:robot2:10"


def _hwm_mib(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return round(int(line.split()[1]) / 1024, 1)
    return math.nan


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _planner(spec: str):
    from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
    from taskupdate_ros.model import scenario_from_dict

    seed, robot, m = spec.split(":")
    data = single_robot_scenario(generate_scenario(seed, int(robot.removeprefix("robot")), int(m)), robot)
    sc = scenario_from_dict(data, source=spec)
    return sc, robot


def one(spec: str, mode: str) -> dict:
    from taskupdate_ros.budget import DEFAULT_BUDGET
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner, tables_under_budget
    from taskupdate_ros.synthesis import compute_tables, translate_cached

    sc, robot = _planner(spec)
    subs = list(sc.new_task.subtasks)
    for f in subs:
        translate_cached(f)  # the automata are cached in every path: not timed
    out: dict = {"robot": spec, "mode": mode}
    if mode == "table":
        p = ScenarioPlanner(sc, robot)
        for _ in range(sc.new_task.after_steps):
            p.advance()
        c0 = time.process_time()
        t = compute_tables(p.model, p.snapshot(), subs, sc.suffix_weight)
        out["cpu_s"] = round(time.process_time() - c0, 3)
        out["peak_mib"] = _hwm_mib()
    elif mode == "eager":  # the team path before: every plan built and pickled
        p = ScenarioPlanner(sc, robot)
        for _ in range(sc.new_task.after_steps):
            p.advance()
        c0 = time.process_time()
        t = tables_under_budget(p.model, p.snapshot(), subs, sc.suffix_weight, "shared", DEFAULT_BUDGET)
        t.behaviors = dict(t.behaviors)
        blob = pickle.dumps(t)
        t = pickle.loads(blob)
        out["cpu_s"] = round(time.process_time() - c0, 3)
        out["pickle_mib"] = round(len(blob) / 2**20, 2)
        out["peak_mib"] = _hwm_mib()
    else:  # "team": a real worker process
        p = ScenarioPlanner(sc, robot, isolate=True)
        for _ in range(sc.new_task.after_steps):
            p.advance()
        snap = p.snapshot()
        p.compute_tables(snap, [])  # the worker started (forkserver) and warm: not timed
        worker = p._worker
        assert worker is not None
        pid = worker._proc.pid
        w0 = _cpu_s(pid)
        t0 = time.perf_counter()
        t = p.compute_tables(snap, subs)
        out["wall_s"] = round(time.perf_counter() - t0, 3)
        out["worker_cpu_s"] = round(_cpu_s(pid) - w0, 3)
        out["worker_peak_mib"] = _hwm_mib(pid)
        out["pickle_mib"] = round(len(pickle.dumps(t)) / 2**20, 2)
        feasible = [s for s, c in t.costs.items() if math.isfinite(c)]
        big = max(feasible, key=lambda s: (len(s), sorted(s)))
        t1 = time.perf_counter()
        p.switch_to(t, sorted(big), subs)
        out["switch_s"] = round(time.perf_counter() - t1, 4)
        out["switch_subset"] = len(big)
        out["node_peak_mib"] = _hwm_mib()
        p.close()
    out["subsets"] = len(t.costs)
    out["feasible"] = sum(1 for c in t.costs.values() if math.isfinite(c))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", default=DEFAULT)
    ap.add_argument("--eager", action="store_true", help="also the team path as it was (every plan built)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results"))
    ap.add_argument("--one", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one(*args.one)))
        return 0
    rows = []
    modes = ["table", "team"] + (["eager"] if args.eager else [])
    for spec in filter(None, args.robots.split(",")):
        for mode in modes:
            r = subprocess.run([sys.executable, __file__, "--one", spec, mode], capture_output=True, text=True,
                               check=True)
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
    kern = "c"
    from taskupdate_ros.synthesis import kernel

    if kernel.load() is None:
        kern = "python"
    lines = ["# One robot's tables: team path against table path (bench/team_path.py)", "",
             f"Generated by `bench/team_path.py --robots {args.robots}{' --eager' if args.eager else ''}` on "
             f"{platform.machine()}, Python {platform.python_version()} (joint-search kernel: {kern}); "
             f"load average at the end {os.getloadavg()[0]:.1f}.", "",
             "`table`: `compute_tables` in-process (CPU s, peak RSS).  `team`: `ScenarioPlanner(isolate=True)` as "
             "`taskupdate robot` runs it: request -> tables back in the node (wall s), the worker's CPU s and peak "
             "RSS, the pickled tables' size, `switch_to` of the largest feasible subset (its plan built in the "
             "node) and the node's peak RSS." + ("  `eager`: the team path as it was (every plan built and "
                                                 "pickled), in-process." if args.eager else ""), "",
             "| robot | path | CPU s | wall s | peak RSS MiB (worker) | pickle MiB | switch_to s (subset size) | "
             "node peak MiB | subsets | feasible |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cpu = r.get("cpu_s", r.get("worker_cpu_s", ""))
        peak = r.get("peak_mib", r.get("worker_peak_mib", ""))
        sw = f"{r['switch_s']} ({r['switch_subset']})" if "switch_s" in r else ""
        lines.append(f"| {r['robot']} | {r['mode']} | {cpu} | {r.get('wall_s', '')} | {peak} | "
                     f"{r.get('pickle_mib', '')} | {sw} | {r.get('node_peak_mib', '')} | {r['subsets']} | "
                     f"{r['feasible']} |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "team_path.md"
    notes = ""  # the hand-written reading below NOTES is kept
    if path.exists() and NOTES in path.read_text():
        notes = path.read_text()[path.read_text().index(NOTES):]
    path.write_text("\n".join(lines) + "\n" + ("\n" + notes if notes else ""))
    print(f"wrote {out / 'team_path.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
