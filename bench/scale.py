"""Benchmark: injection to allocation over Cyclone DDS at scale, robots hosted by `taskupdate team` processes.

    .venv/bin/python bench/scale.py [--cases n10m10,n30m10,n100m10,n10m16,p30m6] [--per-process 25]
                                    [--step 1.0] [--out docs/results/scale.md]

Cases ``nXmY``: a generated scenario (``experiments.generator.generate_scenario(7, X, Y)``; n = 100, m = 10 is
``config/scale_100.yaml``) with X robots hosted ``--per-process`` to a `taskupdate team` process (dealt
round-robin in the token's order, sorted ids), Y new sub-tasks.  ``pXmY``: X separate `taskupdate robot` processes
(the issue's 30-process run), Y sub-tasks.
Every robot executes ``new_task.after_steps`` steps and holds; once every heartbeat is seen and the start-up
grace has passed, the benchmark publishes the new task and measures, from its own DDS reader:

* ``latency``: publish -> allocation received;
* ``synthesis``: publish -> the last robot's ``tables_ready`` (robots compute in parallel, on the shared
  workers), with the slowest robot's own ``compute_s``;
* ``protocol``: last ``tables_ready`` -> allocation (the token's remaining hops, encoding, validation);
* hops (the allocation's order length), the largest token / allocation / robot_state message in bytes;
* peak RSS (VmHWM) of each hosting process and of its synthesis workers.

Not a test: results go to docs/results/scale.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import random
import subprocess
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


def descendants(pid: int) -> list[int]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for c in kids.get(p, []):
            out.append(c)
            todo.append(c)
    return out


def hwm_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def scenario_for(case: str, tmp: Path) -> tuple[Path, str, int]:
    kind, rest = case[0], case[1:]
    n, m = (int(x) for x in rest.split("m"))
    if kind == "n" and (n, m) == (100, 10):
        return ROOT / "config" / "scale_100.yaml", kind, n
    path = tmp / f"{case}.yaml"
    path.write_text(yaml.safe_dump(generate_scenario(7, n, m)))
    return path, kind, n


def one_case(case: str, per: int, step: float, tmp: Path, timeout: float, liveness: float | None = None) -> dict:
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    path, kind, n = scenario_for(case, tmp)
    sc = load_scenario(path)
    ids = sc.robot_ids
    domain = int(os.environ["ROS_DOMAIN_ID"]) if os.environ.get("ROS_DOMAIN_ID") else random.randint(1, 200)
    env = robot_env(domain)
    env["CYCLONEDDS_URI"] = (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()
    os.environ["CYCLONEDDS_URI"] = env["CYCLONEDDS_URI"]
    liveness = max(3.0, 10 * step) if liveness is None else liveness
    log_dir = tmp / case
    log_dir.mkdir(exist_ok=True)
    # signed, as the product runs: a throw-away keystore for the robots and the benchmark's operator key
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore

    keys = log_dir / "keys"
    write_keystore(str(keys), ids, ["bench"])
    env["TASKUPDATE_KEYS"] = str(keys)
    env.pop("TASKUPDATE_INSECURE", None)
    security = load_security(member="bench", keys_dir=str(keys), insecure=False, what="bench")
    if kind == "p":
        procs = start_robots(str(path), ids, env, log_dir, step, "token", wait_at_step=sc.new_task.after_steps)
    else:
        procs = []
        # the robots dealt round-robin in the token's order (sorted ids) to ceil(n / per) processes: process k
        # hosts the token's k-th, (k + P)-th, ... robots, so the processes' tables come ready in the order the
        # token needs them, as robots on their own computers would all be ready at once (contiguous blocks left
        # 66-79 hops after the last tables at n = 100, issue 23)
        procs_n = math.ceil(n / per)
        for k in range(procs_n):
            spec = ",".join(sorted(ids)[k::procs_n])
            log = open(log_dir / f"team{k}.log", "w")  # noqa: SIM115
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "taskupdate_ros.cli.main", "team", str(path), "--robots", spec,
                 "--step-period", str(step), "--wait-at-step", str(sc.new_task.after_steps),
                 "--liveness-timeout", str(liveness), "--transport", "dds"],
                env=env, stdout=log, stderr=subprocess.STDOUT))
            log.close()
    t = DdsTransport("bench_scale", domain_id=domain)
    sizes = {"token": 0, "allocation": 0, "robot_state": 0}
    peaks: dict[int, float] = {}

    def sample_memory() -> None:
        for p in procs:
            for pid in [p.pid, *descendants(p.pid)]:
                peaks[pid] = max(peaks.get(pid, 0.0), hwm_mb(pid))

    try:
        mon = Monitor(t, max_events=10, security=security)
        inj = Injector(t, sender="bench", security=security)
        for topic in sizes:
            t.subscribe(f"/taskupdate/{topic}",
                        lambda d, topic=topic: sizes.__setitem__(topic, max(sizes[topic], len(d.encode()))))
        ready: dict[str, float] = {}
        compute: dict[str, float] = {}
        t.subscribe("/taskupdate/events", lambda d: _on_event(d, ready, compute))
        hops: list[tuple[float, int, str]] = []  # (arrival, hop, addressee) of every token message

        def on_token(d: str) -> None:
            try:
                msg = json.loads(d)
                hops.append((time.monotonic(), int(msg["hop"]), str(msg["to"])))
            except (ValueError, KeyError, TypeError):
                pass
        t.subscribe("/taskupdate/token", on_token)
        t0 = time.monotonic()
        while not all(mon.robots.get(r, {}).get("step", -1) >= sc.new_task.after_steps for r in ids):
            if time.monotonic() - t0 > 300:
                raise RuntimeError(f"{case}: robots did not come up ({len(mon.robots)} of {n})")
            t.spin(timeout=0.2)
        if not inj.wait_for_sequencer(timeout=120):
            raise RuntimeError(f"{case}: no sequencer in office")
        up = time.monotonic() - t0
        sizes["robot_state"] = 0
        cpu0 = {pid: cpu_s(pid) for p in procs for pid in [p.pid, *descendants(p.pid)]}
        load0 = os.getloadavg()[0]
        tid, _ = inj.publish(list(sc.new_task.subtasks), task_id=f"scale-{case}")
        t_inj = time.monotonic()
        ok = t.spin(lambda: tid in mon.allocations, timeout=timeout)
        t_alloc = time.monotonic()
        sample_memory()
        cpu1 = {pid: cpu_s(pid) for p in procs for pid in [p.pid, *descendants(p.pid)]}
        hosts = {p.pid for p in procs}
        spent = {pid: c - cpu0.get(pid, 0.0) for pid, c in cpu1.items()}  # (a worker started since: from 0)
        lost = [e for e in mon.all_events if e["kind"] == "robot_lost"]
        if not ok:
            return {"case": case, "n": n, "m": len(sc.new_task.subtasks), "ok": False, "up_s": up,
                    "ready": len(ready), "lost_events": len(lost), "sizes": dict(sizes),
                    "peak_host_mb": max((peaks.get(p.pid, 0) for p in procs), default=0)}
        a = mon.allocations[tid]
        last_ready = max(ready.values(), default=t_inj)
        # the protocol share, split: token hops after the last robot's tables were ready (each one a receive,
        # checks, Alg. 3's turn, encode, sign, send), and the last holder's final allocation
        late = sorted(h for h in hops if h[0] >= last_ready)
        gaps = [b[0] - a_[0] for a_, b in zip(late, late[1:], strict=False)]
        last_hop = max((h[0] for h in hops), default=last_ready)
        host = [peaks.get(p.pid, 0.0) for p in procs]
        workers = [v for pid, v in peaks.items() if pid not in {p.pid for p in procs}]
        return {"case": case, "n": n, "m": len(sc.new_task.subtasks), "ok": True, "up_s": round(up, 1),
                "processes": len(procs), "latency_s": round(t_alloc - t_inj, 2),
                "synthesis_s": round(last_ready - t_inj, 2), "slowest_compute_s": round(max(compute.values(),
                                                                                          default=0), 2),
                "protocol_s": round(t_alloc - max(last_ready, t_inj), 2), "hops": len(a["order"]),
                "hops_after_ready": len(late),
                "median_hop_s": round(sorted(gaps)[len(gaps) // 2], 3) if gaps else None,
                "max_hop_s": round(max(gaps), 3) if gaps else None,
                "last_hop_to_allocation_s": round(t_alloc - max(last_hop, last_ready), 2),
                "reported_s": round(a["time_from_injection"], 2), "unassigned": len(a["unassigned"]),
                "token_bytes": sizes["token"], "allocation_bytes": sizes["allocation"],
                "robot_state_bytes": sizes["robot_state"], "lost_events": len(lost),
                "synthesis_failed": sum(1 for k in compute if k.startswith("failed:")),
                "peak_host_mb": round(max(host), 0), "peak_worker_mb": round(max(workers, default=0), 0),
                "host_cpu_s": round(sum(c for pid, c in spent.items() if pid in hosts), 1),
                "worker_cpu_s": round(sum(c for pid, c in spent.items() if pid not in hosts), 1),
                "load_at_injection": round(load0, 1)}
    finally:
        t.shutdown()
        stop_processes(procs, grace=5.0)


def _on_event(data: str, ready: dict[str, float], compute: dict[str, float]) -> None:
    try:
        e = json.loads(data)
    except ValueError:
        return
    if e.get("kind") == "tables_ready":
        ready.setdefault(e["sender"], time.monotonic())
        compute[e["sender"]] = float(e.get("details", {}).get("compute_s", 0.0))
    elif e.get("kind") == "synthesis_failed":  # done too, without tables (counted in synthesis_failed)
        ready.setdefault(e["sender"], time.monotonic())
        compute.setdefault("failed:" + e["sender"], 0.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="n10m10,n30m10,n100m10,n10m16,p30m6")
    ap.add_argument("--per-process", type=int, default=25)
    ap.add_argument("--step", type=float, default=1.0, help="step period of every robot (heartbeat period)")
    ap.add_argument("--liveness", type=float, default=None,
                    help="every robot's liveness timeout (default max(3 s, 10 steps), 10 s at the 1 s step); above 8 s "
                         "a team of more than 50 robots beats less often (its quiet beat: docs/RELIABILITY.md)")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--logs", default=None, help="keep the processes' logs (and scenarios) in this directory")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        work = Path(args.logs) if args.logs else Path(d)
        work.mkdir(parents=True, exist_ok=True)
        for case in args.cases.split(","):
            t0 = time.monotonic()
            r = one_case(case, args.per_process, args.step, work, args.timeout, args.liveness)
            r["wall_s"] = round(time.monotonic() - t0, 1)
            print(json.dumps(r), flush=True)
            rows.append(r)
    if args.out:
        write_md(Path(args.out), rows, args)
    return 0


def write_md(path: Path, rows: list[dict], args: argparse.Namespace) -> None:
    cols = ["case", "n", "m", "processes", "ok", "latency_s", "synthesis_s", "slowest_compute_s", "protocol_s",
            "hops_after_ready", "median_hop_s", "max_hop_s", "last_hop_to_allocation_s", "hops", "unassigned",
            "synthesis_failed", "token_bytes", "allocation_bytes", "robot_state_bytes", "lost_events",
            "peak_host_mb", "peak_worker_mb", "host_cpu_s", "worker_cpu_s", "load_at_injection"]
    lines = ["# Scale: injection to allocation over DDS (bench/scale.py)", "",
             f"Command: `.venv/bin/python bench/scale.py --cases {args.cases} --per-process {args.per_process} "
             f"--step {args.step}{'' if args.liveness is None else f' --liveness {args.liveness}'} --out {path}`", "",
             f"Machine: {platform.platform()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
             f"load average at the end {os.getloadavg()[0]:.1f} (shared with other jobs).", "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(str(r.get(c, "")) if not (isinstance(r.get(c), float)
                                                                 and math.isnan(r[c])) else "" for c in cols) + " |")
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
