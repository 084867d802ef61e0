#!/usr/bin/env python3
"""Benchmark: CPU of an idle signed team on the deterministic local bus, one process (issue 23, item 3).

    .venv/bin/python bench/team_idle_local.py [--robots 10] [--seconds 10] [--profile]

Starts ``--robots`` robot nodes with the test suite's LocalTeam (a throw-away team file: every node signs, the
committed log elects a leader), lets them settle, then runs ``--seconds`` simulated seconds of heartbeats at the
default step (0.2 s) and prints the CPU time, the share of a core per robot, and how many samples were
delivered and signatures checked (``--profile``: the top of cProfile's cumulative listing as well).  No DDS:
it measures the nodes' own work per message, not the middleware's.  Not a test.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from helpers.local_team import LocalTeam  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds measured")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    team = LocalTeam({f"robot{i}": {} for i in range(args.robots)}, step=0.2, settle=2.0)
    checks = [0]
    for node in team.nodes.values():
        v = node.codec.verifier
        if v is not None:
            inner = v.verify

            def counted(*a, inner=inner, **kw):
                checks[0] += 1
                return inner(*a, **kw)
            v.verify = counted  # type: ignore[method-assign]
    sent0 = {r: n.heartbeats.pacer.sent_count for r, n in team.nodes.items()}
    pr = cProfile.Profile() if args.profile else None
    t0 = time.process_time()
    if pr is not None:
        pr.enable()
    team.bus.run(duration=args.seconds)
    if pr is not None:
        pr.disable()
    cpu = time.process_time() - t0
    beats = sum(n.heartbeats.pacer.sent_count - sent0[r] for r, n in team.nodes.items()) / args.robots / args.seconds
    leader = [r for r, n in team.nodes.items() if n.order.status().get("role") == "leader"]
    print(f"n={args.robots}: {cpu:.2f} CPU s for {args.seconds} simulated s, {cpu / args.seconds / args.robots:.4f} "
          f"of a core per robot; {checks[0]} signature checks by the robots; {beats:.2f} heartbeats a second per "
          f"robot; leader {leader}")
    if pr is not None:
        pstats.Stats(pr).sort_stats("cumulative").print_stats(30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
