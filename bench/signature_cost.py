#!/usr/bin/env python3
"""Benchmark: CPU of one Ed25519 check and signature, libsodium against OpenSSL, and of a heartbeat's decode
(issue 23, item 3).

    .venv/bin/python bench/signature_cost.py [--reps 3000] [--rounds 5]

Takes a real signed heartbeat (the test suite's LocalTeam: five robots settled on the local bus, the last
``robot_state`` of robot5), then, for each path of taskupdate_ros.security.ed25519 (libsodium where PyNaCl imports;
``openssl``: the fallback, as with TASKUPDATE_NO_SODIUM=1), prints the CPU per operation (time.process_time,
the minimum over ``--rounds`` rounds of ``--reps`` operations each, so other load on the machine counts least):

* ``verify``: ed25519.verify of that heartbeat's canonical bytes (the package's one check);
* ``sign``: ed25519.signer's signature of the same bytes;
* ``decode``: a robot's ``Codec.decode`` of the heartbeat (size, JSON, schema, canonical encoding, signature,
  boot and replay check: what a robot process pays per heartbeat it receives), on ``--reps`` copies re-signed
  with new seqs, as the sender makes them (a fresh receiver per round);
* ``parse``: ``messages.decode`` alone (the same without the envelope), for the split.

Then the share of a core at ``--rate`` heartbeats a second received (25-40 at n = 100, idle, by the lead's
count; up to 124 more follower answers for the log's leader).  Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from helpers.local_team import LocalTeam  # noqa: E402

from taskupdate_ros.nodes import messages  # noqa: E402
from taskupdate_ros.security import Security, Signer, canonical, ed25519  # noqa: E402


def cpu_per_op(fn: Callable[[], object], reps: int, rounds: int) -> float:
    """Microseconds of CPU per call: the minimum over ``rounds`` rounds of ``reps`` calls."""
    best = float("inf")
    for _ in range(rounds):
        t0 = time.process_time()
        for _ in range(reps):
            fn()
        best = min(best, (time.process_time() - t0) / reps)
    return best * 1e6


def a_heartbeat() -> tuple[LocalTeam, dict]:
    robots = [f"robot{i}" for i in range(1, 6)]
    team = LocalTeam({r: {} for r in robots}, step=0.5, settle=2.0, liveness_timeout=10.0)
    team.run(duration=6.0)
    texts = [t for t in team.bus.messages("/robot_state") if json.loads(t)["sender"] == "robot5"]
    if not texts:
        raise SystemExit("no heartbeat of robot5 on the bus")
    return team, json.loads(texts[-1])


def measure(team: LocalTeam, beat: dict, reps: int, rounds: int) -> dict[str, float]:
    key = team.keys["robot5"]
    member = team.team.members["robot5"]
    raw, pub = member.public_raw(), member.public_key
    body = canonical(beat)
    sig = ed25519.signer(key)(body)
    assert ed25519.verify(raw, sig, body, pub)
    sign = ed25519.signer(key)
    sender = Signer("robot5", key, boot=int(beat["auth"]["boot"], 16))
    texts = []
    for _ in range(reps):
        m = dict(beat)
        m.pop("auth", None)
        sender.sign(m)
        texts.append(messages.encode("robot_state", m))
    row = {"verify": cpu_per_op(lambda: ed25519.verify(raw, sig, body, pub), reps, rounds),
           "sign": cpu_per_op(lambda: sign(body), reps, rounds)}
    best = float("inf")
    for _ in range(rounds):
        receiver = messages.Codec(Security.in_memory(team.team, team.keys, "robot1"), time.monotonic)
        t0 = time.process_time()
        for text in texts:
            receiver.decode("robot_state", text)
        best = min(best, (time.process_time() - t0) / reps)
    row["decode"] = best * 1e6
    row["parse"] = cpu_per_op(lambda: messages.decode("robot_state", texts[0]), reps, rounds)
    row["bytes"] = len(texts[0].encode())
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--rate", type=float, default=40.0, help="heartbeats received a second (default 40)")
    args = ap.parse_args()
    team, beat = a_heartbeat()
    rows = {}
    saved = os.environ.get(ed25519.ENV)
    for path in ("libsodium", "openssl"):
        if path == "openssl":
            os.environ[ed25519.ENV] = "1"
        ed25519.reset()
        if ed25519.backend() != path:
            print(f"{path}: not available here ({ed25519.backend()} chosen); skipped")
            continue
        rows[path] = measure(team, beat, args.reps, args.rounds)
    if saved is None:
        os.environ.pop(ed25519.ENV, None)
    else:
        os.environ[ed25519.ENV] = saved
    ed25519.reset()
    load = os.getloadavg()[0]
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on {platform.node()} "
          f"({platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} cores, load {load:.1f}), "
          f"Python {platform.python_version()}; --reps {args.reps} --rounds {args.rounds}; heartbeat "
          f"{next(iter(rows.values()))['bytes']} bytes")
    print("| path | verify us | sign us | Codec.decode us | messages.decode us (no envelope) | "
          f"% of a core at {args.rate:g} beats/s |")
    print("|---|---|---|---|---|---|")
    for path, r in rows.items():
        print(f"| {path} | {r['verify']:.1f} | {r['sign']:.1f} | {r['decode']:.1f} | {r['parse']:.1f} | "
              f"{r['decode'] * args.rate / 1e4:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
