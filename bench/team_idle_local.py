#!/usr/bin/env python3
"""Benchmark: CPU of an idle signed team on the deterministic local bus, one process (issue 23, item 3).

    .venv/bin/python bench/team_idle_local.py [--robots 10] [--seconds 10] [--step 0.2] [--shared] [--profile]

Starts ``--robots`` robot nodes with the test suite's LocalTeam (a throw-away team file: every node signs, the
committed log elects a leader), lets them settle, then runs ``--seconds`` simulated seconds of heartbeats at the
default step (0.2 s) and prints the CPU time, the share of a core per robot, and how many samples were
delivered and signatures checked (``--profile``: the top of cProfile's cumulative listing as well).  ``--step``:
the step period (the liveness timeout max(3 s, 10 steps), as bench/team_idle.py; 1.0 is the n100m10 layout's);
``--shared``: the nodes share the process's decode and signature memo (nodes/decode_cache.py) as the nodes of a
`taskupdate team` process do, and the figure to read is the CPU per node-heartbeat (every heartbeat handed to
every other node).  No DDS: it measures the nodes' own work per message, not the middleware's.  Not a test.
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

from taskupdate_ros.nodes import decode_cache  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds measured")
    ap.add_argument("--step", type=float, default=0.2, help="step period of every robot (default 0.2 s)")
    ap.add_argument("--shared", action="store_true",
                    help="one decode and signature memo for all nodes, as in a `taskupdate team` process")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    if args.shared:
        decode_cache.enable()
    team = LocalTeam({f"robot{i}": {} for i in range(args.robots)}, step=args.step, settle=max(2.0, 4 * args.step),
                     liveness_timeout=max(3.0, 10 * args.step))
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
    sent = sum(n.heartbeats.pacer.sent_count - sent0[r] for r, n in team.nodes.items())
    beats = sent / args.robots / args.seconds
    node_beats = sent * (args.robots - 1)  # every heartbeat reaches every other node (the local bus drops nothing)
    leader = [r for r, n in team.nodes.items() if n.order.status().get("role") == "leader"]
    print(f"n={args.robots} step={args.step} shared={args.shared}: {cpu:.2f} CPU s for {args.seconds} simulated s, "
          f"{cpu / args.seconds / args.robots:.4f} of a core per robot; {checks[0]} signature checks by the robots; "
          f"{beats:.2f} heartbeats a second per robot; {node_beats} node-heartbeats, "
          f"{1e6 * cpu / max(1, node_beats):.0f} us CPU per node-heartbeat (all work included); leader {leader}")
    if pr is not None:
        pstats.Stats(pr).sort_stats("cumulative").print_stats(30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
