"""Benchmark: the cost of signed messages (issue 10) and of the compact tables (issue 11.2).

    .venv/bin/python bench/security_cost.py [--runs 5] [--out docs/results/security_cost.md]

1. Per message, in this process: encode + sign (``Codec.encode``) and decode + verify (``Codec.decode``)
   against plain encode / decode, for typical messages (a heartbeat, an event, a token at n = 3 and at
   n = 100 with m = 16, the paper's tables, a worst-case m = 16 tables message), median of many repetitions.
2. The paper example over Cyclone DDS (three `taskupdate robot` processes, as `bench/allocation_latency.py`
   runs them): injection-to-allocation latency signed vs ``--insecure``, ``--runs`` runs each, alternating.
Peak RSS of this process is reported (resource.getrusage).
"""

from __future__ import annotations

import argparse
import platform
import random
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from taskupdate_ros.allocation import new_token, token_turn  # noqa: E402
from taskupdate_ros.allocation.random_tables import random_tables  # noqa: E402
from taskupdate_ros.allocation.wire import encode_tables  # noqa: E402
from taskupdate_ros.nodes import messages  # noqa: E402
from taskupdate_ros.nodes.messages import Codec  # noqa: E402
from taskupdate_ros.security import Security, generate_team  # noqa: E402
from taskupdate_ros.tables import RobotTables  # noqa: E402


def samples(ids: list[str]) -> dict[str, tuple[str, dict]]:
    rng = random.Random(1)
    now = time.time()
    r = ids[0]
    hb = messages.make("robot_state", r, now, robot=r, status="executing", step=12, region="room3",
                       actions=["scan"], buchi_state=[1, 0], plan={"prefix": ["room1", "room3"], "cycle": ["room3"]},
                       phase="prefix", progress={"index": 1, "prefix_len": 2, "cycle_len": 1}, prefix_complete=False,
                       assigned=[0, 1], satisfied=[], tables_ready=True, token=None, queued=[], boot=now,
                       allocated=["t1"])
    ev = messages.make("event", r, now, level="info", kind="token_passed", message=f"{r} took its turn", task_id="t1",
                       details={"to": ids[1]})
    tok3 = new_token("t1", 3, ids[:3])
    for x in ids[:3]:
        tok3 = token_turn(tok3, random_tables(rng, x, 3))
    tokm = new_token("t1", 16, ids[:100])
    for i, x in enumerate(ids[:100]):
        tokm = token_turn(tokm, random_tables(rng, x, 16) if i < 2 else RobotTables(x, 16, [0] * 16,
                                                                                      {frozenset(): 1.0}))
    full = RobotTables(r, 16, [1] * 16, {frozenset(j for j in range(16) if mask >> j & 1): rng.uniform(0, 1e3)
                                         for mask in range(1 << 16)})
    return {
        "robot_state": ("robot_state", hb),
        "event": ("event", ev),
        "token n=3 m=3": ("token", messages.make("token", r, now, task_id="t1", to=ids[1], hop=3, injected_at=now,
                                                 token=tok3.to_wire())),
        "token n=100 m=16": ("token", messages.make("token", r, now, task_id="t1", to=ids[1], hop=100,
                                                    injected_at=now, token=tokm.to_wire())),
        "tables m=3": ("tables", messages.make("tables", r, now, task_id="t1",
                                               tables=encode_tables(random_tables(rng, r, 3)))),
        "tables m=16 (all 65,536 subsets)": ("tables", messages.make("tables", r, now, task_id="t1",
                                                                     tables=encode_tables(full))),
    }


def per_message(reps: int) -> list[dict]:
    ids = [f"robot{i}" for i in range(1, 101)]
    team, keys = generate_team(ids, ["operator"])
    out = []
    for name, (kind, msg) in samples(ids).items():
        n = reps if "m=16 (" not in name else max(3, reps // 100)
        plain_sender, plain_receiver = Codec(None, time.time), Codec(None, time.time)
        signer = Codec(Security.in_memory(team, keys, ids[0]), time.time)
        row = {"message": name}
        for label, enc, dec in (("plain", plain_sender, plain_receiver), ("signed", signer, None)):
            times_e, times_d = [], []
            for _ in range(n):
                m = dict(msg, stamp=time.time())
                t0 = time.perf_counter()
                text = enc.encode(kind, m)
                t1 = time.perf_counter()
                receiver = dec or Codec(Security.in_memory(team, keys, ids[1]), time.time)  # fresh replay state
                t2 = time.perf_counter()
                receiver.decode(kind, text)
                t3 = time.perf_counter()
                times_e.append(t1 - t0)
                times_d.append(t3 - t2)
            row[f"{label}_encode_ms"] = statistics.median(times_e) * 1e3
            row[f"{label}_decode_ms"] = statistics.median(times_d) * 1e3
            row["bytes"] = len(text.encode())
        row["sign_ms"] = row["signed_encode_ms"] - row["plain_encode_ms"]
        row["verify_ms"] = row["signed_decode_ms"] - row["plain_decode_ms"]
        out.append(row)
    return out


def latency(runs: int, log_dir: Path) -> dict[str, list[dict]]:
    from allocation_latency import one_run

    paper = ROOT / "config" / "paper_example.yaml"
    res: dict[str, list[dict]] = {"signed": [], "insecure": []}
    for i in range(runs):
        for label in (("signed", "insecure") if i % 2 == 0 else ("insecure", "signed")):
            d = log_dir / f"{label}{i}"
            d.mkdir(parents=True, exist_ok=True)
            res[label].append(one_run(paper, 0.2, "token", d, insecure=label == "insecure"))
            print(f"  {label} run {i + 1}: {res[label][-1]['observed']:.3f} s", flush=True)
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--reps", type=int, default=2000, help="repetitions per small message (default 2000)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "security_cost.md"))
    args = ap.parse_args()
    t_start = time.perf_counter()
    rows = per_message(args.reps)
    lat = latency(args.runs, Path(tempfile.mkdtemp(prefix="bench-security-")))
    wall = time.perf_counter() - t_start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines = ["# Cost of signed messages (issue 10) and compact tables (issue 11.2)", "",
             f"`.venv/bin/python bench/security_cost.py --runs {args.runs} --reps {args.reps}` on {platform.node()} "
             f"({platform.processor() or platform.machine()}, {len(__import__('os').sched_getaffinity(0))} cores, "
             f"shared with other work), Python {platform.python_version()}; "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
             f"Whole run {wall:.0f} s, peak RSS of the benchmark process {peak:.0f} MiB.", "",
             "## Per message (median; sign = signed encode - plain encode, verify = signed decode - plain decode)", "",
             "| message | bytes (signed) | plain encode ms | signed encode ms | plain decode ms | signed decode ms "
             "| sign ms | verify ms |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['message']} | {r['bytes']:,} | {r['plain_encode_ms']:.3f} | {r['signed_encode_ms']:.3f} | "
                     f"{r['plain_decode_ms']:.3f} | {r['signed_decode_ms']:.3f} | {r['sign_ms']:.3f} | "
                     f"{r['verify_ms']:.3f} |")
    lines += ["", "## Paper example over DDS: injection to allocation (3 robot processes, step 0.2 s)", "",
              "| mode | runs | median s | min s | max s | alpha |", "|---|---|---|---|---|---|"]
    med = {}
    for label, rs in lat.items():
        obs = [r["observed"] for r in rs]
        med[label] = statistics.median(obs)
        lines.append(f"| {label} | {len(obs)} | {med[label]:.3f} | {min(obs):.3f} | {max(obs):.3f} | "
                     f"{rs[0]['alpha']} |")
    lines += ["", f"Signed / insecure median: {med['signed'] / med['insecure']:.3f} "
              f"({(med['signed'] / med['insecure'] - 1) * 100:+.1f} %)."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
