"""Soak (not a test): 10 robot processes over Cyclone DDS on loopback, 50 tasks injected over time, random
SIGKILLs and restarts, floods, undecodable samples and oversized tasks; reports tasks injected / allocated /
completed / lost (goal: 0 lost).

    .venv/bin/python bench/soak.py [--robots 10] [--tasks 50] [--interval 3] [--kill-every 9] [--seed 1]
                                   [--flood-every 30] [--flood-size 10] [--bad-every 5] [--out docs/results/soak.md]

Hostile traffic, from raw cyclonedds writers (hand-made XCDR1 bytes through ddspy_write) and the injector:
* every ``--bad-every`` s: one non-UTF-8 sample on each of the five topics, plus one transient-local one held
  on new_task for every robot that restarts;
* every ``--flood-every`` s: a flood of ``--flood-size`` valid tasks within half a second (counted like the
  others: each must be allocated) and 200 malformed messages (bad JSON, schema violations) on new_task and token;
* every 10th task is oversized: a sub-task of 470 characters (the 22-F-goal conjunction of the issue), plus one
  new_task over the 1 MB message limit and one with 17 sub-tasks (over the schema's 16), which must be dropped.

Robots run the real node (RobotNode over the dds transport) with fixed random cost tables (a "synthesis"
of 0.2-1.0 s each), so the soak exercises the protocol and the failure handling, not the synthesis.

Counting, per injected task (re-allocation tasks are followed through to their origin):
* allocated: an allocation was published (and exactly one distinct allocation decision for its task_id);
* unassignable: allocated with sub-tasks no robot can do (reported with a task_unassignable event);
* completed: every assigned sub-task was done by its final owner (robot_state showed it in the sub-task's
  region ``do:<sub-task>``: the robots keep unfinished sub-tasks when they replan for a new task);
* lost: not allocated by the end, more than one decision, or a sub-task whose final owner is dead and was not
  re-allocated;
* not yet completed: allocated, nothing lost, but some sub-task not done when the soak stopped;
* rejected: refused by the sequencer's admission control (the per-operator queue bound) and reported to the
  injector with ``task_rejected``: the operator knows, nothing is lost.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from helpers.reliability_procs import Fleet  # noqa: E402

from taskupdate_ros.nodes.monitor import final_owners  # noqa: E402

TOPICS = ("new_task", "token", "allocation", "robot_state", "events")
NOT_UTF8 = b'{"schema_version":1,"type":"new_task","sender":"x\xff\xfe","stamp":1,"task_id":"bad\xc3\x28"}'
ACTIONS = ("pick_up", "drop_off", "pull_lever", "scan", "use_camera")
BIG_FORMULA = " & ".join([f"F(room{r} & {a})" for a in ACTIONS for r in range(1, 6)][:22])  # 470 characters


def json_new_task(tid: str, subtasks: list[str]) -> bytes:
    import json

    return json.dumps({"schema_version": 1, "type": "new_task", "sender": "soak", "stamp": time.time(),
                       "task_id": tid, "subtasks": subtasks}).encode()


def oversized_new_task(tid: str) -> bytes:
    return json_new_task(tid, ["F a", "F b" + " " * 1_100_000])


class RawWriters:
    """Plain cyclonedds writers on the five topics writing hand-made XCDR1 bytes (ddspy_write)."""

    def __init__(self, domain: int, uri: str) -> None:
        import os

        from cyclonedds.core import Policy, Qos
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        from taskupdate_ros.transport.std_msgs_string import String_  # only its type name: bytes are hand-made

        os.environ["CYCLONEDDS_URI"] = uri
        self.dp = DomainParticipant(domain)
        self.writers = {}
        for name in TOPICS:
            pol = [Policy.Reliability.Reliable(0), Policy.History.KeepLast(20),
                   Policy.DataRepresentation(use_cdrv0_representation=True)]
            if name in ("new_task", "allocation"):
                pol += [Policy.Durability.TransientLocal,
                        Policy.DurabilityService(cleanup_delay=0, history=Policy.History.KeepLast(20),
                                                 max_samples=-1, max_instances=-1, max_samples_per_instance=-1)]
            self.writers[name] = DataWriter(self.dp, Topic(self.dp, f"rt/taskupdate/{name}", String_), qos=Qos(*pol))

    def send(self, name: str, payload: bytes) -> None:
        from cyclonedds._clayer import ddspy_write

        raw = b"\x00\x01\x00\x00" + len(payload + b"\0").to_bytes(4, "little") + payload + b"\0"
        ddspy_write(self.writers[name]._ref, raw + b"\0" * (-len(raw) % 4))


def random_costs(rng: random.Random, robots: list[str], m: int = 3) -> dict[str, dict[str, float]]:
    """Each robot can do each sub-task with probability 0.75 (additive costs), any feasible union too."""
    out = {}
    for r in robots:
        can = [j for j in range(m) if rng.random() < 0.75]
        price = {j: round(rng.uniform(1, 8), 2) for j in can}
        costs = {"": 1.0}
        for mask in range(1, 2**m):
            s = [j for j in range(m) if mask >> j & 1]
            if all(j in price for j in s):
                costs[",".join(map(str, s))] = round(1.0 + sum(price[j] for j in s), 2)
        out[r] = costs
    return out


FAKETIME_LIBS = ("/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1",
                 "/usr/lib/aarch64-linux-gnu/faketime/libfaketime.so.1", "/usr/lib/faketime/libfaketime.so.1")


def skewed_popen(robots: list[str], skew: float):
    """A Popen for Fleet: robot k's wall clock is ``skew`` s ahead (k % 3 == 1), behind (k % 3 == 2) or on time."""
    import subprocess

    lib = next((p for p in FAKETIME_LIBS if os.path.exists(p)), None)
    if lib is None:
        raise SystemExit("soak: --clock-skew needs libfaketime (Debian: apt-get install faketime)")

    def popen(argv, env=None, **kw):
        k = robots.index(argv[argv.index("--id") + 1]) % 3
        if k:
            env = {**(env or os.environ), "LD_PRELOAD": lib, "FAKETIME": f"{'+' if k == 1 else '-'}{skew:g}",
                   "FAKETIME_DONT_FAKE_MONOTONIC": "1", "FAKETIME_DONT_RESET": "1"}
        return subprocess.Popen(argv, env=env, **kw)
    return popen


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--tasks", type=int, default=50)
    ap.add_argument("--interval", type=float, default=3.0, help="seconds between injections")
    ap.add_argument("--kill-every", type=float, default=9.0, help="mean seconds between kills")
    ap.add_argument("--min-live", type=int, default=7)
    ap.add_argument("--kill-sequencer", type=float, default=0.0,
                    help="probability that a kill hits the team's sequencer (the injector's latest term holder)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--settle", type=float, default=40.0, help="seconds to wait after the last injection")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "soak.md"))
    ap.add_argument("--logs", default=None, help="directory for the robots' logs (with the task order's DEBUG lines)")
    ap.add_argument("--flood-every", type=float, default=30.0, help="seconds between floods (0: none)")
    ap.add_argument("--flood-size", type=int, default=10, help="valid tasks per flood")
    ap.add_argument("--bad-every", type=float, default=5.0, help="seconds between undecodable samples (0: none)")
    ap.add_argument("--clock-skew", type=float, default=0.0,
                    help="seconds: a third of the robots' wall clocks this far ahead, a third this far behind "
                         "(libfaketime; monotonic clocks untouched, as on real hosts)")
    args = ap.parse_args()

    rng = random.Random(args.seed)
    robots = [f"robot{i:02d}" for i in range(1, args.robots + 1)]
    costs = random_costs(rng, robots)
    delays = {r: round(rng.uniform(0.2, 1.0), 2) for r in robots}
    log_dir = Path(args.logs) if args.logs else None
    if log_dir:
        log_dir.mkdir(parents=True, exist_ok=True)
        os.environ["TASKUPDATE_DEBUG_ORDER"] = "1"  # robots log why they do or do not sequence (DEBUG)
    if not os.environ.get("TASKUPDATE_KEYS"):  # signed, as the product runs: a throw-away keystore
        from taskupdate_ros.security.keys import write_keystore

        keys = tempfile.mkdtemp(prefix="soak-keys-")
        write_keystore(keys, robots, ["injector", "flooder"])
        os.environ["TASKUPDATE_KEYS"] = keys
    fleet = Fleet(costs, delays, step=0.2, liveness=2.0, retry=0.5, grace=1.0, log_dir=log_dir, carry=True)
    if args.clock_skew:
        fleet.popen = skewed_popen(robots, args.clock_skew)
    kills: list[tuple[float, str, float]] = []  # (t, robot, down for)
    restarts_due: dict[str, float] = {}
    injected: dict[str, float] = {}
    t_start = time.monotonic()
    try:
        raw = RawWriters(int(fleet.env["ROS_DOMAIN_ID"]), fleet.env["CYCLONEDDS_URI"])
        raw.send("new_task", NOT_UTF8)  # held by a live transient-local writer: every (re)started robot gets it
        hostile = {"undecodable": 1, "malformed": 0, "oversized": 0, "flood_tasks": 0}
        fleet.start_all()
        fleet.open_watch()
        if not fleet.wait_robots(timeout=90):
            print(f"soak: robots not up: {sorted(fleet.mon.robots)}", file=sys.stderr)
            return 1
        fleet.spin(timeout=3)
        t0 = time.monotonic()
        next_inject, next_kill = t0, t0 + rng.expovariate(1 / args.kill_every)
        next_flood = t0 + args.flood_every if args.flood_every else float("inf")
        next_bad = t0 + args.bad_every if args.bad_every else float("inf")
        k = 0
        while k < args.tasks or restarts_due:
            now = time.monotonic()
            if now >= next_bad:
                for topic in TOPICS:
                    raw.send(topic, NOT_UTF8)
                hostile["undecodable"] += len(TOPICS)
                next_bad = now + args.bad_every
            if k < args.tasks and now >= next_flood:
                for i in range(args.flood_size):
                    tid = f"flood{k:03d}-{i:02d}"
                    fleet.inj.publish([f"F fa{k}{i}", f"F fb{k}{i}", f"F fc{k}{i}"], task_id=tid)
                    injected[tid] = time.monotonic() - t0
                    fleet.spin(timeout=0.5 / max(1, args.flood_size))
                hostile["flood_tasks"] += args.flood_size
                for i in range(100):
                    raw.send("new_task", b'{"schema_version":1,"type":"new_task","sender":"x","stamp":1,'
                                         b'"task_id":"m' + str(i).encode() + b'","subtasks":[1,2]}')
                    raw.send("token", b"{not json" + bytes([i]))
                hostile["malformed"] += 200
                next_flood = now + args.flood_every
            if k < args.tasks and now >= next_inject:
                tid = f"soak{k:03d}"
                if k % 10 == 9:  # oversized: a 470-character sub-task, and two messages that must be dropped
                    fleet.inj.publish([BIG_FORMULA, f"F b{k}", f"F c{k}"], task_id=tid)
                    raw.send("new_task", oversized_new_task(f"huge{k}"))
                    raw.send("new_task", json_new_task(f"wide{k}", [f"F w{i}" for i in range(17)]))
                    hostile["oversized"] += 2
                else:
                    fleet.inj.publish([f"F a{k}", f"F b{k}", f"F c{k}"], task_id=tid)
                injected[tid] = now - t0
                k += 1
                # now and then two tasks at once
                next_inject = now + (0.05 if rng.random() < 0.15 else args.interval * rng.uniform(0.5, 1.5))
            if k < args.tasks and now >= next_kill and len(fleet.live()) > args.min_live:
                victim = rng.choice(fleet.live())
                if args.kill_sequencer and rng.random() < args.kill_sequencer and fleet.inj.sequencer in fleet.live():
                    victim = fleet.inj.sequencer
                down = rng.choice([rng.uniform(0.3, 1.5), rng.uniform(4, 10)])  # back in time / counted lost
                fleet.kill(victim)
                restarts_due[victim] = now + down
                kills.append((round(now - t0, 1), victim, round(down, 1)))
                next_kill = now + rng.expovariate(1 / args.kill_every)
            for r, due in list(restarts_due.items()):
                if now >= due:
                    fleet.start(r)
                    del restarts_due[r]
            fleet.spin(timeout=0.1)
        t_last = time.monotonic()

        def settled() -> bool:
            return all(t in fleet.mon.allocations or t in fleet.inj.admission_rejected for t in injected)

        fleet.spin(settled, timeout=args.settle)
        fleet.spin(timeout=8)  # re-allocations and prefixes finish
        duration = time.monotonic() - t0
        report = tally(fleet, injected)
        report.update(kills=kills, duration=duration, inject_span=t_last - t0, robots=len(robots),
                      setup=time.monotonic() - t_start - duration, hostile=hostile,
                      invalid_reports=len(fleet.events("invalid_message")),
                      errors=len(fleet.events("error")),
                      rogue=sorted(t for t in fleet.mon.allocations if t.startswith(("huge", "wide", "m"))))
    finally:
        fleet.stop_all()
    text = render(report, args)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text, encoding="utf-8")
    print(text)
    return 0 if report["lost"] == 0 else 1


def tally(fleet: Fleet, injected: dict[str, float]) -> dict:
    allocs = fleet.mon.allocations
    reallocs = {t: a for t, a in allocs.items() if a.get("origin")}

    def owners(tid: str) -> dict[int, tuple[str | None, str, int]]:
        """sub-task j -> (final owner, the task_id it owns it under, its index there)."""
        return final_owners(allocs, tid)

    rows = {"injected": len(injected), "allocated": 0, "completed": 0, "unassignable": 0, "pending": 0,
            "lost": 0, "multi_decision": 0, "reallocation_tasks": len(reallocs), "lost_ids": [], "latency": [],
            "rejected": 0, "rejected_reasons": {}}
    for tid in injected:
        if tid not in allocs and tid in fleet.inj.admission_rejected:  # refused by admission control and
            rows["rejected"] += 1  # reported to the operator (task_rejected): not lost, never run
            reason = fleet.inj.admission_rejected[tid]
            rows["rejected_reasons"][reason] = rows["rejected_reasons"].get(reason, 0) + 1
            continue
        if tid not in allocs:
            rows["lost"] += 1
            rows["lost_ids"].append(f"{tid} (never allocated)")
            continue
        rows["allocated"] += 1
        rows["latency"].append(allocs[tid]["time_from_injection"])
        if len(fleet.decisions(tid)) != 1:
            rows["multi_decision"] += 1
            rows["lost"] += 1
            rows["lost_ids"].append(f"{tid} ({len(fleet.decisions(tid))} decisions)")
            continue
        own = owners(tid)
        if any(r is None for r, _, _ in own.values()):
            rows["unassignable"] += 1
        dead = [j for j, (r, _, _) in own.items() if r is not None and r in fleet.dead]
        if dead:
            rows["lost"] += 1
            rows["lost_ids"].append(f"{tid} (sub-tasks {dead} with a dead robot)")
            continue
        def text(t: str, i: int) -> str:  # (an allocation need not repeat its sub-tasks: the task has them)
            subs = allocs[t].get("subtasks") or (fleet.mon.tasks.get(t) or {}).get("subtasks") or []
            return subs[i] if i < len(subs) else f"#{i}"

        complete = all(r is None or (r, f"do:{text(t, i)}") in fleet.visits for r, t, i in own.values())
        if complete:
            rows["completed"] += 1
        else:
            rows["pending"] += 1
    return rows


def render(r: dict, args) -> str:
    lat = sorted(r["latency"])
    med = lat[len(lat) // 2] if lat else float("nan")
    p95 = lat[min(len(lat) - 1, int(0.95 * len(lat)))] if lat else float("nan")
    kills = ", ".join(f"{t}s {v} (down {d}s)" for t, v, d in r["kills"]) or "none"
    extra = (f" --kill-sequencer {args.kill_sequencer:g}" if args.kill_sequencer else "") + (
        f" --settle {args.settle:g}" if args.settle != 40 else "") + (
        f" --clock-skew {args.clock_skew:g}" if args.clock_skew else "")
    return f"""# Soak: {r['robots']} robots, {r['injected']} tasks, random kills and restarts

Command: `.venv/bin/python bench/soak.py --robots {args.robots} --tasks {args.tasks} --interval {args.interval:g} \
--kill-every {args.kill_every:g} --seed {args.seed} --flood-every {args.flood_every:g} --flood-size {args.flood_size} \
--bad-every {args.bad_every:g}{extra}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())},
{platform.machine()}, Python {platform.python_version()}, Cyclone DDS on loopback, 2 cores shared with other work).

Robot processes run the real node over the dds transport with fixed random cost tables (0.2-1.0 s per table
computation), step 0.2 s, liveness timeout 2 s, token retry 0.5 s.  Tasks of 3 sub-tasks every
~{args.interval:g} s (sometimes two at once), {len(r['kills'])} SIGKILLs, each robot restarted after 0.3-1.5 s
(back before it counts as lost) or 4-10 s (counted lost: its unfinished sub-tasks are re-allocated).

| tasks | count |
| --- | ---: |
| injected | {r['injected']} |
| allocated | {r['allocated']} |
| completed (every sub-task done by its final owner) | {r['completed']} |
| allocated with sub-tasks no robot can do (reported unassignable) | {r['unassignable']} |
| allocated, not yet completed when the soak stopped | {r['pending']} |
| rejected by admission control and reported to the injector (`task_rejected`) | {r['rejected']} |
| **lost** (never allocated, two decisions, or a sub-task left with a dead robot) | **{r['lost']}** |
| re-allocation tasks created for lost robots | {r['reallocation_tasks']} |

Time from injection to allocation: median {med:.2f} s, 95th percentile {p95:.2f} s (queueing behind earlier
tasks and failures included).  Injection span {r['inject_span']:.0f} s, run {r['duration']:.0f} s after start-up.

Lost: {', '.join(r['lost_ids']) or 'none'}.

Rejected: {'; '.join(f"{n} x {why}" for why, n in r['rejected_reasons'].items()) or 'none'}.

Hostile traffic: {r['hostile']['undecodable']} non-UTF-8 samples (raw cyclonedds writer, every topic, one held
transient-local on new_task), {r['hostile']['flood_tasks']} valid tasks in floods of {args.flood_size} (counted
above), {r['hostile']['malformed']} malformed messages, {r['hostile']['oversized']} oversized new_tasks (over 1 MB,
17 sub-tasks) besides the tasks with a 470-character sub-task; {r['invalid_reports']} invalid_message events seen
(rate-limited), {r['errors']} error events, allocations of rogue tasks: {r['rogue'] or 'none'}.

Kills: {kills}.
"""


if __name__ == "__main__":
    sys.exit(main())
