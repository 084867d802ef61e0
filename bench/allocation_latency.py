"""Benchmark: time from injection to published allocation, robot processes over Cyclone DDS on loopback.

    .venv/bin/python bench/allocation_latency.py [--runs 5] [--out docs/results/allocation_latency.md]

Scenarios: the paper's example (3 robots, 3 sub-tasks) and generated scenarios with 10 robots and
5 sub-tasks (experiments.generator, seeds given by --seeds).  For each run: start one `taskupdate robot`
process per robot (each executes new_task.after_steps steps and holds), wait until every robot's
heartbeat is seen and the robots' start-up grace has passed (process start-up, DDS discovery and the
2 s in which a just-started robot only listens are excluded), then publish the new task and
measure until the allocation arrives at the benchmark's own DDS reader.  Two figures per run:
``observed`` (injector clock: publish -> allocation received) and ``reported`` (the allocation's
``time_from_injection``, last holder's clock minus the task's stamp; same host, same clock).
"""

from __future__ import annotations

import argparse
import platform
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taskupdate_ros.cli.demo_cmd import robot_env, start_robots, stop_processes  # noqa: E402
from taskupdate_ros.experiments.generator import generate_scenario  # noqa: E402
from taskupdate_ros.model import load_scenario  # noqa: E402

STARTUP_GRACE_S = 2.0  # the robot node's default startup_grace with the default liveness timeout


def one_run(path: Path, step_period: float, mode: str, log_dir: Path, insecure: bool = False) -> dict:
    import os

    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore
    from taskupdate_ros.transport.dds import DdsTransport

    sc = load_scenario(path)
    domain = random.randint(1, 200)
    env = robot_env(domain)
    keys = tempfile.mkdtemp(prefix="bench-keys-")  # signed, as `taskupdate demo` runs (insecure: no keys)
    write_keystore(keys, sc.robot_ids, ["bench"])
    env.pop("TASKUPDATE_KEYS", None)
    env["TASKUPDATE_KEYS" if not insecure else "TASKUPDATE_INSECURE"] = keys if not insecure else "1"
    security = load_security(member="bench", keys_dir=keys, insecure=insecure)
    env["CYCLONEDDS_URI"] = (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()
    os.environ["CYCLONEDDS_URI"] = env["CYCLONEDDS_URI"]
    procs = start_robots(str(path), sc.robot_ids, env, log_dir, step_period, mode,
                         wait_at_step=sc.new_task.after_steps)
    t = DdsTransport("bench", domain_id=domain)
    try:
        mon = Monitor(t, security=security)
        inj = Injector(t, sender="bench", security=security)
        deadline = time.monotonic() + 120
        while not all(r in mon.robots and mon.robots[r]["step"] >= sc.new_task.after_steps for r in sc.robot_ids):
            if time.monotonic() > deadline:
                raise RuntimeError("robots did not come up")
            t.spin(timeout=0.1)
        # start-up excluded: a robot starts no token in its first startup_grace seconds (default
        # min(2 s, liveness timeout), docs/RELIABILITY.md), so let that pass before the clock starts
        settle = time.monotonic() + STARTUP_GRACE_S + 0.5
        while time.monotonic() < settle:
            t.spin(timeout=0.1)
        t0 = time.perf_counter()
        tid, _ = inj.publish(list(sc.new_task.subtasks))
        alloc = inj.wait_for_allocation(tid, 60)
        observed = time.perf_counter() - t0
        if alloc is None:
            raise RuntimeError("no allocation within 60 s")
        t.spin(timeout=0.3)  # the last tables_ready events
        synth = [e["details"].get("compute_s", 0.0) for e in mon.all_events
                 if e["kind"] == "tables_ready" and e.get("task_id") == tid]
        return {"observed": observed, "reported": alloc["time_from_injection"], "alpha": alloc["alpha"],
                "unassigned": alloc["unassigned"], "synth_max": max(synth, default=0.0)}
    finally:
        t.shutdown()
        stop_processes(procs)


def offline_slowest(path: Path) -> float:
    """The slowest robot's synthesis run alone in this process, one robot at a time (no contention)."""
    from taskupdate_ros.synthesis import synthesize_robot

    sc = load_scenario(path)
    worst = 0.0
    for r in sc.robot_ids:
        t0 = time.perf_counter()
        synthesize_robot(sc, r)
        worst = max(worst, time.perf_counter() - t0)
    return worst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per scenario (default 5)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5],
                    help="generator seeds of the 10-robot scenarios (one run each per --runs cycle)")
    ap.add_argument("--step-period", type=float, default=0.2)
    ap.add_argument("--mode", default="token", choices=("token", "token+optimal"))
    ap.add_argument("--out", default=None, help="write a Markdown report here")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="taskupdate-bench-"))
    cases = [("paper example, 3 robots, 3 sub-tasks", ROOT / "config" / "paper_example.yaml", 2.0)]
    for s in args.seeds:
        p = work / f"gen10_seed{s}.yaml"
        p.write_text(yaml.safe_dump(generate_scenario(s, 10, 5)))
        cases.append((f"generated seed {s}, 10 robots, 5 sub-tasks", p, 10.0))
    rows = []
    load_start = ", ".join(f"{x:.1f}" for x in __import__("os").getloadavg())
    for name, path, goal in cases:
        alone = offline_slowest(path)
        runs = args.runs if "paper" in name else max(1, args.runs // len(args.seeds) or 1)
        res = []
        for i in range(runs):
            r = one_run(path, args.step_period, args.mode, work)
            res.append(r)
            print(f"{name} run {i + 1}: observed {r['observed']:.3f} s, reported {r['reported']:.3f} s, "
                  f"slowest synthesis {r['synth_max']:.3f} s, alpha {r['alpha']}", flush=True)
        obs = [r["observed"] for r in res]
        rep = [r["reported"] for r in res]
        syn = max(r["synth_max"] for r in res)
        rows.append((name, len(res), statistics.median(obs), max(obs), statistics.median(rep), max(rep), syn, alone,
                     goal, res[0]["alpha"]))
    lines = ["| scenario | runs | observed median (s) | observed max (s) | reported median (s) | reported max (s) "
             "| slowest robot's synthesis in its process (s) | slowest robot's synthesis alone (s) "
             "| goal (s) | alpha |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, n, om, ox, rm, rx, syn, alone, goal, alpha in rows:
        ok = "met" if ox < goal else "MISSED"
        lines.append(f"| {name} | {n} | {om:.3f} | {ox:.3f} | {rm:.3f} | {rx:.3f} | {syn:.3f} | {alone:.3f} | "
                     f"< {goal:g} ({ok}) | {alpha} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        import os

        load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
        info = (f"{platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs "
                f"(load average {load_start} at the start, {load} at the end: the machine is shared), "
                f"step period {args.step_period} s, mode {args.mode}")
        Path(args.out).write_text(REPORT.format(table=table, info=info, runs=args.runs,
                                                seeds=" ".join(map(str, args.seeds))))
    return 0


REPORT = """# Allocation latency over DDS

Time from injection of a new task to the published allocation, with one `taskupdate robot` process per
robot over Cyclone DDS on loopback (`config/cyclonedds_localhost.xml`).  Process start-up and discovery
are excluded: the clock starts when every robot's heartbeat has been seen and the robots' start-up grace
(2 s in which a just-started robot only listens, docs/RELIABILITY.md) has passed; then the task is
published.

Produced by:

    .venv/bin/python bench/allocation_latency.py --runs {runs} --seeds {seeds} --out docs/results/allocation_latency.md

Machine: {info}.

{table}

*observed*: the benchmark's clock from publishing `new_task` to receiving the allocation on its own
reader.  *reported*: the allocation's `time_from_injection` (the last token holder's clock at publication
minus the task's stamp; all processes share the host clock).  The time covers: delivery of the task,
every robot's synthesis of ζ and Γ from its snapshot (in parallel, in each process's worker), the token's
hops robot to robot (sorted ids), the last holder's allocation.  The token cannot pass a robot before
that robot's tables are ready, so the latency is bounded below by the slowest robot's synthesis (its
own column: wall time inside that robot's worker, which competes for the CPUs with the other robot
processes); the protocol itself adds the hops (milliseconds each on loopback).  *alone*: the same
slowest synthesis run in the benchmark process with nothing else of ours running (translation caches are
per process, as in the robots), i.e. what a robot with a core to itself would need.
Goals from issue 5: under 2 s with 3 robots, under 10 s with 10 robots.
"""

if __name__ == "__main__":
    sys.exit(main())
