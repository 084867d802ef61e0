"""The consensus simulator over many seeds (not a test), issue 21 item 4: every invariant of docs/PROTOCOL.md
after every step, under the default fault mix (taskupdate_ros/consensus/simulate.py).

    .venv/bin/python bench/consensus_sim.py [--seeds 10000] [--start 0] [--out docs/results/consensus_sim.md]

Reports the seeds that violated an invariant (goal 0; each replays with
``python -m taskupdate_ros.consensus.simulate --seed N``), seeds per second (one process, CPU time and wall
time), and what the runs covered (robots, committed entries, crashes, restarts without the disk,
partitions, hostile messages refused).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taskupdate_ros.consensus.simulate import Sim  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=10_000)
    p.add_argument("--start", type=int, default=0)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    wall, cpu = time.perf_counter(), time.process_time()
    failed: list[tuple[int, str]] = []
    settled: list[int] = []
    totals = {"robots 3": 0, "robots 5": 0, "steps": 0, "committed entries": 0, "crashes": 0,
              "crashes after a save, before sending": 0, "restarts without the disk": 0, "partitions": 0,
              "mangled messages refused": 0, "old messages replayed": 0}
    for seed in range(a.start, a.start + a.seeds):
        sim = Sim(seed)
        res = sim.run()
        totals[f"robots {len(sim.team)}"] += 1
        totals["steps"] += res.steps
        totals["committed entries"] += res.committed
        for line in res.trace:
            totals["crashes"] += " crash " in line
            totals["crashes after a save, before sending"] += "before sending" in line
            totals["restarts without the disk"] += "WITHOUT its disk" in line
            totals["partitions"] += ": partition [" in line
        if res.settled_in is not None:
            settled.append(res.settled_in)
        totals["mangled messages refused"] += sim.refused
        totals["old messages replayed"] += sim.replayed
        if not res.ok:
            failed.append((seed, res.violations[0]))
            print(f"seed {seed}: {res.violations[0]}", flush=True)
        if (seed - a.start + 1) % 1000 == 0:
            print(f"{seed - a.start + 1} seeds, {len(failed)} failed, {time.perf_counter() - wall:.0f} s", flush=True)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    lines = [
        "# Consensus simulator: invariants over many seeds",
        "",
        f"`.venv/bin/python bench/consensus_sim.py --seeds {a.seeds} --start {a.start}` "
        f"({platform.python_implementation()} {platform.python_version()}, one process on a shared 2-core machine).",
        "",
        "Each seed: 3 or 5 robots (`RaftNode` + `TeamLedger` + `MemoryStorage`), 250 steps of faults (drop 8 %, "
        "duplicate 4 %, 30 % of messages delayed 1-8 steps, every delivery reordered, partitions of 5-80 steps, "
        "one-way link cuts, crashes at a step, after a save before sending and right after granting a vote, "
        "restarts after 1-40 steps (1-3 after a vote), 30 % of them without the disk (learners by the protocol until "
        "caught up; drawn within PROTOCOL.md's assumption), clocks ticking "
        "0.5-2x, mangled and replayed messages; snapshots in chunks of 300, 3,000 or 200,000 characters), then up "
        "to 250 steps without "
        "faults in which a new proposal must commit and apply on every robot. The invariants of docs/PROTOCOL.md "
        "are checked after every step.",
        "",
        "| | |",
        "| --- | --- |",
        f"| seeds | {a.seeds} |",
        f"| **seeds with a violation** | **{len(failed)}** |",
        f"| seeds per second (wall) | {a.seeds / wall:.1f} |",
        f"| seeds per second (CPU) | {a.seeds / cpu:.1f} |",
    ] + [f"| {k} | {v} |" for k, v in totals.items()]
    if settled:
        settled.sort()
        q = [settled[min(len(settled) - 1, int(f * len(settled)))] for f in (0.5, 0.99)]
        lines.append(f"| steps from the end of the faults to a new proposal applied on every robot | median {q[0]}, "
                     f"p99 {q[1]}, max {settled[-1]} (bound {250}) |")
    if failed:
        lines += ["", "Failing seeds (replay: `python -m taskupdate_ros.consensus.simulate --seed N`):", ""]
        lines += [f"* {s}: {v}" for s, v in failed[:50]]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out is not None:
        a.out.write_text(text)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
