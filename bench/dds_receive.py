"""Benchmark: the CPU a DdsTransport process spends per received sample, isolated samples from several writers.

    ROS_DOMAIN_ID=NN CYCLONEDDS_URI=file://$PWD/config/cyclonedds_localhost.xml \\
        .venv/bin/python bench/dds_receive.py [--topic robot_state] [--rate 40] [--writers 4] [--seconds 20]

``--writers`` processes (DdsTransport each) publish 800-byte strings on ``/bench/<topic>`` together ``--rate`` times a
second, each at random moments (a Poisson stream: the heartbeats of n = 100 peers arrive at about 40 a second, each
alone).  This process subscribes with a callback that only counts and spins DdsTransport's loop; it reports its
process CPU (all threads: Cyclone's recv and tev too) and its main thread's CPU (the spin loop) over ``--seconds``,
then the same over ``--seconds`` with the writers silent (the idle loop), and the difference per received sample.
The topic's kind (kinds.py) decides the transport's behaviour: ``robot_state`` is taken in batches
(``receive_delay``), ``events`` at once.  Also prints the spin loop's wakes (WaitSet waits that returned).  Not a test.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taskupdate_ros.transport.dds import DdsTransport  # noqa: E402


def writer(topic: str, rate: float, seconds: float, size: int, seed: int) -> int:
    t = DdsTransport(f"bench_writer{seed}")
    rng = random.Random(seed)
    payload = "x" * size
    try:
        t.advertise(topic)
        while t.matched_subscriptions(topic) < 1:
            time.sleep(0.05)
        print("matched", flush=True)
        sys.stdin.readline()  # "go"
        end = time.monotonic() + seconds
        i = 0
        while time.monotonic() < end:
            time.sleep(rng.expovariate(rate))
            t.publish(topic, f"{i:08d}{payload}")
            i += 1
    finally:
        t.shutdown()
    print(f"sent {i}", flush=True)
    return 0


def _thread_cpu() -> float:
    return time.thread_time()


def _proc_cpu() -> float:
    return time.process_time()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--topic", default="robot_state", help="the kind's topic (robot_state: batched; events: at once)")
    ap.add_argument("--rate", type=float, default=40.0, help="samples a second, all writers together")
    ap.add_argument("--writers", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument("--writer", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    topic = f"/bench/{args.topic}"
    if args.writer is not None:
        return writer(topic, args.rate / args.writers, args.seconds, args.size, args.writer)

    t = DdsTransport("bench_reader")
    got = [0]
    t.subscribe(topic, lambda _data: got.__setitem__(0, got[0] + 1))
    wakes = [0]
    ws = t._waitset
    real_wait = ws.wait

    def counting_wait(timeout: object) -> object:
        r = real_wait(timeout)
        wakes[0] += 1
        return r

    ws.wait = counting_wait  # type: ignore[method-assign]
    procs = [subprocess.Popen([sys.executable, __file__, "--topic", args.topic, "--rate", str(args.rate),
                               "--writers", str(args.writers), "--seconds", str(args.seconds), "--size",
                               str(args.size), "--writer", str(k + 1)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for k in range(args.writers)]
    try:
        for p in procs:
            assert p.stdout is not None and p.stdout.readline().strip() == "matched"
        t.spin(timeout=1.0)
        for p in procs:
            assert p.stdin is not None
            p.stdin.write("go\n")
            p.stdin.flush()
        n0, w0, c0, m0, t0 = got[0], wakes[0], _proc_cpu(), _thread_cpu(), time.monotonic()
        t.spin(timeout=args.seconds)
        n1, w1, c1, m1, t1 = got[0], wakes[0], _proc_cpu(), _thread_cpu(), time.monotonic()
        for p in procs:
            p.wait(timeout=30)
        t.spin(timeout=1.0)  # the last samples
        n2, w2, c2, m2, t2 = got[0], wakes[0], _proc_cpu(), _thread_cpu(), time.monotonic()
        t.spin(timeout=args.seconds)  # idle: nothing arrives
        n3, w3, c3, m3, t3 = got[0], wakes[0], _proc_cpu(), _thread_cpu(), time.monotonic()
    finally:
        for p in procs:
            p.kill()
        t.shutdown()
    busy, idle = t1 - t0, t3 - t2
    samples = n1 - n0
    idle_proc, idle_main = (c3 - c2) / idle, (m3 - m2) / idle
    per_proc = ((c1 - c0) - idle_proc * busy) / max(1, samples)
    per_main = ((m1 - m0) - idle_main * busy) / max(1, samples)
    print(f"topic {topic}: {samples} samples in {busy:.1f} s ({samples / busy:.1f}/s, {args.writers} writers), "
          f"{w1 - w0} wakes ({(w1 - w0) / busy:.1f}/s); idle ({n3 - n2} samples) {w3 - w2} wakes "
          f"({(w3 - w2) / idle:.1f}/s)")
    print(f"  process CPU {100 * (c1 - c0) / busy:.2f} % of a core receiving, {100 * idle_proc:.2f} % idle; "
          f"main thread {100 * (m1 - m0) / busy:.2f} % receiving, {100 * idle_main:.2f} % idle")
    print(f"  per sample (receiving less idle): process {1e6 * per_proc:.0f} us, main thread {1e6 * per_main:.0f} us"
          f" (load average {os.getloadavg()[0]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
