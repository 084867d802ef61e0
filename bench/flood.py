"""Flood benchmark (not a test), issue 11 item 3: 2,000 valid tasks within one second from one operator, then
one more from another operator a second later, over Cyclone DDS robot processes on loopback.

    .venv/bin/python bench/flood.py [--tasks 2000] [--robots 3] [--delay 0.2] [--runs 1]
                                    [--out docs/results/flood.md]

Robots are the real RobotNode (test/helpers/reliability_procs.py) with fixed tables and a ``--delay`` s "synthesis"
per task, so the run measures admission, ordering and the token protocol, not synthesis.  The flood is
published from this process as fast as the writer takes it (pre-encoded messages).  Reported (see
test/helpers/flood_procs.py): tasks admitted / rejected (every refusal reported in the log leader's
task_rejected events) / neither; allocations per admitted task; whether every robot queued
the tasks in the log's order; the last task's time from reaching the head of the queue to its
allocation (goal < 10 s) and from injection; the time until every admitted task was allocated; peak RSS
per process (VmHWM).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from helpers.flood_procs import run_flood  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=2000)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--delay", type=float, default=0.2, help="seconds of 'synthesis' per task and robot")
    ap.add_argument("--flood-seconds", type=float, default=1.0)
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=240.0)
    ap.add_argument("--scenario", type=Path, default=None,
                    help="real `taskupdate robot` processes of this scenario (real synthesis; every task is its "
                         "new_task) instead of fixed tables")
    ap.add_argument("--max-queued-per-operator", type=int, default=None,
                    help="with --scenario: the robots' admission limit per operator (each admitted copy of the "
                         "scenario's task adds its sub-tasks to a robot's obligations, so synthesis grows with them)")
    ap.add_argument("--out", type=Path, default=None, help="write a Markdown report here")
    args = ap.parse_args()
    rows = []
    for k in range(args.runs):
        t0 = time.monotonic()
        r = run_flood(args.tasks, args.robots, args.delay, args.flood_seconds, 1.0, args.timeout,
                      scenario=args.scenario, per_operator=args.max_queued_per_operator)
        s = r.summary()
        s["run"] = k + 1
        rows.append(s)
        print(json.dumps(s), flush=True)
        print(f"run {k + 1}: {time.monotonic() - t0:.1f} s", file=sys.stderr)
    if args.out:
        load = os.getloadavg()
        lines = [
            "# Flood: 2,000 tasks in one second, then one more (issue 11 item 3)", "",
            f"Command: `.venv/bin/python bench/flood.py --tasks {args.tasks} --robots {args.robots} "
            f"--delay {args.delay} --runs {args.runs}" + (f" --scenario {args.scenario}" if args.scenario else "")
            + (f" --max-queued-per-operator {args.max_queued_per_operator}" if args.max_queued_per_operator else "")
            + f" --out {args.out}`", "",
            f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"load average at the end {load[0]:.1f} (other work shares the machine); "
            f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
            (f"The robot processes of `{args.scenario}` (`taskupdate robot`, real synthesis; every task is the "
             "scenario's new_task) over Cyclone DDS (loopback); " if args.scenario else
             f"{args.robots} robot processes over Cyclone DDS (loopback), fixed tables, {args.delay} s of "
             "'synthesis' per task and robot; ") +
            (f"admission limits {args.max_queued_per_operator} per operator, 128 in total. "
             if args.max_queued_per_operator else
             "default admission limits (32 unallocated tasks per operator, 128 in total). ") +
            f"Operator `flooder` publishes {args.tasks} valid tasks within {args.flood_seconds:g} s; 1 s later "
            "operator `operator2` publishes task `last`.", "",
            "| run | tasks | admitted | rejected (reported) | neither | allocated once | allocated twice+ | "
            "same order on every robot | flood published in (s) | last: head of queue to allocation (s) | "
            "last: injection to allocation (s) | all admitted allocated, after the flood began (s) | "
            "peak RSS per robot (MiB) | "
            "watcher+operators (MiB) | wall (s) | goal met |",
            "|" + "---|" * 16,
        ]
        for s in rows:
            rss = s["peak_rss_mib"]
            robots = ", ".join(f"{v:g}" for k2, v in rss.items() if k2.startswith("robot"))
            lines.append(
                f"| {s['run']} | {s['tasks']} | {s['admitted']} | {s['rejected']} | {s['neither']} | "
                f"{s['allocated_once']} | {s['allocated_twice_or_more']} | {s['same_order']} | {s['publish_s']} | "
                f"{s['last_head_to_allocation_s']} | {s['last_injection_to_allocation_s']} | "
                f"{s['all_allocated_after_s']} | {robots} | {rss.get('watcher+operators')} | {s['wall_s']} | "
                f"{s['ok']} |")
        lines += ["", "'Same order': for each robot, the `task_received` events this process received and the "
                  "queue (current task, then queued ones) shown by every heartbeat it received with two or more "
                  "tasks (`queue_snapshots`) follow the committed log's order (the allocations' order).",
                  "", "'admitted' counts the re-allocation tasks robots added to the order (a robot that "
                  "counted as lost under the load has its sub-tasks re-allocated: `reallocations` in the JSON).",

                  "", "Raw results (one JSON object per run):", "", "```"]
        lines += [json.dumps(s) for s in rows] + ["```", ""]
        args.out.write_text("\n".join(lines))
    return 0 if all(s["ok"] for s in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
