"""Benchmark: the CPU a `taskupdate team` process spends on a quiet team (heartbeats only, no task).

    .venv/bin/python bench/team_idle.py [--step 1.0] [--per-process 25] [--measure 30] [--robots 100]

``--robots N`` hosts the first N robots only; ``--per-process 1`` gives every robot its own process (the
issue's "100 idle robots as 100 separate processes", item 3 of issue 23).

Hosts config/scale_100.yaml's 100 robots, ``--per-process`` to a `taskupdate team` process over Cyclone DDS on
loopback (config/cyclonedds_localhost.xml, and above 50 processes config/cyclonedds_large_team.xml after it, as
`taskupdate demo` gives them; ``--cyclone-config`` to choose), signed (a throw-away keystore); once every
process is up and ``--settle`` seconds later it reads each process's CPU time (utime + stime from /proc) over
``--measure`` seconds and prints the share of one core per process, with the robot_lost events and own-loop
stalls its log shows.  Every heartbeat of 100 robots reaches every node of
every process: this is the price of membership at n = 100, paid before any synthesis.  Not a test.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taskupdate_ros.cli._common import localhost_uri  # noqa: E402
from taskupdate_ros.cli.demo_cmd import robot_env  # noqa: E402
from taskupdate_ros.model import load_scenario  # noqa: E402
from taskupdate_ros.nodes.reliability import ReliabilityConfig  # noqa: E402
from taskupdate_ros.security.keys import write_keystore  # noqa: E402


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def machine_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs since boot (/proc/stat: everything but idle and iowait is busy)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle = fields[3] + fields[4]
    return float(sum(fields) - idle), float(sum(fields))


def counts(logs: list[Path]) -> list[tuple[int, int, int]]:
    """(robot_lost, stalls, quorum_lost) lines so far in each log."""
    out = []
    for log in logs:
        text = log.read_text()
        out.append((text.count("robot_lost"), text.count("stalled"), text.count("quorum_lost")))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=1.0, help="step (heartbeat) period of every robot")
    ap.add_argument("--per-process", type=int, default=25)
    ap.add_argument("--measure", type=float, default=30.0, help="seconds measured after 25 s of start-up")
    ap.add_argument("--liveness", type=float, default=None,
                    help="every robot's liveness timeout (default: the robots' own, max(3 s, 10 steps), and in a "
                         "team of more than 50 robots 0.16 s x n: 16 s at n = 100, docs/RELIABILITY.md)")
    ap.add_argument("--robots", type=int, default=100, help="host the first N robots of config/scale_100.yaml")
    ap.add_argument("--synthesis-workers", type=int, default=2,
                    help="worker processes per team process (idle: they never compute; 1 saves memory at n = 100)")
    ap.add_argument("--settle", type=float, default=25.0, help="seconds between every process up and measuring")
    ap.add_argument("--startup-timeout", type=float, default=180.0,
                    help="measure anyway after this many seconds if not every process is up (reported)")
    ap.add_argument("--stagger", type=float, default=0.0,
                    help="seconds between two process starts (100 interpreters at once took a shared 2-core "
                         "machine's load to 151)")
    ap.add_argument("--cyclone-config", type=Path, action="append", default=None,
                    help="a CYCLONEDDS_URI file of every process, in order (repeatable; default: what `taskupdate "
                         "demo` gives, config/cyclonedds_localhost.xml and for more than 50 processes "
                         "config/cyclonedds_large_team.xml after it)")
    args = ap.parse_args()
    team_cfg = ReliabilityConfig.from_options(args.step, liveness_timeout=args.liveness).for_team(args.robots)
    liveness = team_cfg.liveness_timeout
    given = [] if args.liveness is None else ["--liveness-timeout", str(args.liveness)]
    full = ROOT / "config" / "scale_100.yaml"
    ids = load_scenario(full).robot_ids[:args.robots]
    with tempfile.TemporaryDirectory() as tmp:
        # the team is the hosted robots: a scenario of those only (with all 100 as voters, 10 live robots have no
        # quorum, no leader and no log traffic: not an idle team)
        data = yaml.safe_load(full.read_text())
        data["robots"] = {r: spec for r, spec in data["robots"].items() if r in ids}
        path = Path(tmp) / f"idle_{len(ids)}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        write_keystore(f"{tmp}/keys", ids, ["bench"])
        env = robot_env(int(os.environ["ROS_DOMAIN_ID"]) if os.environ.get("ROS_DOMAIN_ID")
                        else random.randint(1, 200))
        processes = -(-len(ids) // args.per_process)
        env["CYCLONEDDS_URI"] = (",".join(c.resolve().as_uri() for c in args.cyclone_config) if args.cyclone_config
                                 else str(localhost_uri(processes)))
        env["TASKUPDATE_KEYS"] = f"{tmp}/keys"
        procs, logs = [], []
        try:
            for k in range(0, len(ids), args.per_process):
                log = Path(tmp) / f"team{k}.log"
                logs.append(log)
                with open(log, "w") as out:
                    procs.append(subprocess.Popen(
                        [sys.executable, "-m", "taskupdate_ros.cli.main", "team", str(path), "--robots",
                         ",".join(ids[k:k + args.per_process]), "--step-period", str(args.step), *given,
                         "--transport", "dds",
                         "--synthesis-workers", str(args.synthesis_workers)],
                        env=env, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True))
                time.sleep(args.stagger)
            # every process up (its "team of N robots up" line; on a loaded machine 30 interpreters take a while),
            # then 25 s for the team to settle (a leader, every heartbeat heard)
            t_start = time.monotonic()
            while (sum("robots up" in log.read_text() for log in logs) < len(logs)
                   and time.monotonic() - t_start < args.startup_timeout):
                time.sleep(0.5)
            up = time.monotonic() - t_start
            n_up = sum("robots up" in log.read_text() for log in logs)
            time.sleep(args.settle)
            events0, busy0 = counts(logs), machine_busy()
            before, t0 = [cpu_seconds(p.pid) for p in procs], time.monotonic()
            time.sleep(args.measure)
            after, dt = [cpu_seconds(p.pid) for p in procs], time.monotonic() - t0
            events1, busy1 = counts(logs), machine_busy()
        finally:
            for p in procs:
                p.terminate()
            deadline = time.monotonic() + 20.0  # then SIGKILL for the whole session (below)
            for p in procs:
                try:
                    p.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            for p in procs:  # each in its own session: its pool's forkserver and workers, which a process stopped
                try:  # before its pool was closed leaves behind
                    os.killpg(p.pid, signal.SIGKILL)
                except OSError:
                    pass
        shares = [round(100 * (b - a) / dt, 2) for a, b in zip(before, after, strict=True)]  # % of one core
        if len(shares) > 8:
            srt = sorted(shares)
            top = sorted(range(len(shares)), key=lambda i: -shares[i])[:3]
            shown = (f"median {srt[len(srt) // 2]} %, max {srt[-1]} %, min {srt[0]} %, "
                     f"sum {round(sum(srt) / 100, 2)} cores of {len(srt)}; largest: "
                     + ", ".join(f"{shares[i]} ({ids[i * args.per_process]})" for i in top))
        else:
            shown = str(shares)
        print(f"n={len(ids)} step={args.step} s liveness={liveness:g} s"
              f"{'' if given else ' (the default)'} quiet beat={team_cfg.quiet_beat:g} s, {len(procs)} processes of "
              f"{args.per_process}: CPU per process (% of one core) {shown} (load average "
              f"{os.getloadavg()[0]:.1f}; {n_up} of {len(logs)} processes up after {up:.0f} s)")
        window = [tuple(b - a for a, b in zip(e0, e1, strict=True)) for e0, e1 in zip(events0, events1, strict=True)]
        busy = (busy1[0] - busy0[0]) / max(1.0, busy1[1] - busy0[1])
        print(f"during the {dt:.0f} s measured: the machine {100 * busy:.0f} % busy (all its cores, every process); "
              f"robot_lost {sum(w[0] for w in window)}, stalls {sum(w[1] for w in window)}, quorum_lost "
              f"{sum(w[2] for w in window)} (all logs); since the start:")
        for log in logs:
            text = log.read_text()
            print(f"  {log.name}: {text.count('robot_lost')} robot_lost, {text.count('stalled')} stalls, "
                  f"{text.count('quorum_lost')} quorum_lost, {text.count('error')} lines with 'error'")
    return 0


if __name__ == "__main__":
    sys.exit(main())
