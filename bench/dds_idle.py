"""Benchmark: the CPU of n idle DDS participants laid out as n robot processes, with no robot in them.

    ROS_DOMAIN_ID=NN .venv/bin/python bench/dds_idle.py [--n 100] [--beat 4.0] [--stagger 0.3] [--settle 60]
        [--measure 30] [--cyclone-config config/cyclonedds_localhost.xml]

Each of ``--n`` processes opens one DdsTransport, as a robot node does: a writer and a reader on every team topic
of kinds.py (the robot's QoS for each) and a reader on its own raft inbox, and publishes an 800-byte string on
``robot_state`` every ``--beat`` seconds (a robot's quiet beat: 4 s at n = 100), at a random phase; its
callbacks only count.  No signature, no JSON, no robot: what is left is the middleware's own cost (Cyclone's
discovery, reliability and receive threads) and DdsTransport's loop.  After every process is up and ``--settle``
seconds, it reads each process's CPU (/proc) over ``--measure`` seconds, per thread name, and the machine's.
Compare with bench/team_idle.py (the same layout with the robots in it).  Not a test.
"""

from __future__ import annotations

import argparse
import collections
import os
import random
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NS = "/bench_idle"


def member(index: int, beat: float) -> int:
    """One participant: every team topic written and read, its inbox read, a heartbeat every ``beat``."""
    from taskupdate_ros.kinds import KINDS
    from taskupdate_ros.transport.dds import DdsTransport
    t = DdsTransport(f"idle{index}")
    got = [0]
    for kind in KINDS.team():
        topic = kind.topic_in(NS)
        t.advertise(topic)
        t.subscribe(topic, lambda _d: got.__setitem__(0, got[0] + 1))
        if kind.inbox:
            t.subscribe(kind.inbox_in(NS, f"robot{index}"), lambda _d: None)
    payload = "x" * 800
    state = KINDS["robot_state"].topic_in(NS)
    t.create_timer(beat, lambda: t.publish(state, payload))
    print("up", flush=True)
    t.spin()
    return 0


def threads(pids: list[int]) -> dict[tuple[int, str], float]:
    out: dict[tuple[int, str], float] = {}
    for p in pids:
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                stat = Path(f"/proc/{p}/task/{tid}/stat").read_text()
                name = stat[stat.index("(") + 1:stat.rindex(")")]
                f = stat.rsplit(")", 1)[1].split()
                out[(p, f"{tid}:{name}")] = (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
        except OSError:
            pass
    return out


def busy() -> tuple[float, float]:
    f = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    return float(sum(f) - f[3] - f[4]), float(sum(f))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--beat", type=float, default=4.0)
    ap.add_argument("--stagger", type=float, default=0.3)
    ap.add_argument("--settle", type=float, default=60.0)
    ap.add_argument("--measure", type=float, default=30.0)
    ap.add_argument("--cyclone-config", type=Path, action="append", default=None,
                    help="a CYCLONEDDS_URI file, in order (repeatable; default config/cyclonedds_localhost.xml)")
    ap.add_argument("--member", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.member is not None:
        time.sleep(random.Random(args.member).uniform(0, args.beat))
        return member(args.member, args.beat)
    configs = args.cyclone_config or [ROOT / "config" / "cyclonedds_localhost.xml"]
    env = dict(os.environ, CYCLONEDDS_URI=",".join(c.resolve().as_uri() for c in configs))
    env.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 200)))
    procs = []
    try:
        for i in range(args.n):
            procs.append(subprocess.Popen([sys.executable, __file__, "--member", str(i), "--beat", str(args.beat)],
                                          env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
            time.sleep(args.stagger)
        for p in procs:
            p.stdout.readline()  # "up"
        time.sleep(args.settle)
        pids = [p.pid for p in procs]
        a, b0, t0 = threads(pids), busy(), time.monotonic()
        time.sleep(args.measure)
        b, b1, dt = threads(pids), busy(), time.monotonic() - t0
    finally:
        for p in procs:
            p.kill()
    per_proc: dict[int, float] = collections.Counter()
    by_name: dict[str, float] = collections.Counter()
    for key, v in b.items():
        if key in a:
            per_proc[key[0]] += (v - a[key]) / dt
            by_name[key[1].split(":", 1)[1]] += (v - a[key]) / dt / len(procs)
    shares = sorted(100 * v for v in per_proc.values())
    print(f"n={args.n} beat={args.beat:g} s config={'+'.join(c.name for c in configs)}: per process median "
          f"{shares[len(shares) // 2]:.2f} % of a core (min {shares[0]:.2f}, max {shares[-1]:.2f}), sum "
          f"{sum(shares) / 100:.2f} cores; the machine {100 * (b1[0] - b0[0]) / max(1.0, b1[1] - b0[1]):.0f} % busy")
    print("per process by thread: " + ", ".join(f"{k} {100 * v:.2f} %" for k, v in
                                                sorted(by_name.items(), key=lambda kv: -kv[1]) if v > 0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
