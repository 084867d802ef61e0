"""A hostile process on the domain, with no project code: plain cyclonedds, a hand-written std_msgs/String type.

It listens to the team's topics until it has a real message of each kind, then republishes copies of them with a
fresh sequence number and a signature of random bytes, ``--rate`` messages a second spread over every topic: each
copy is well-formed (it passes size, JSON and schema checks, claims a real member of the team), so a receiver has to
check its Ed25519 signature to find it forged.  ``--big N --big-mib M`` instead sends N samples of M MiB of text on
new_task.  Run as ``python test/helpers/sig_flood_proc.py --domain D --seconds S``; it prints JSON lines: progress
every 1,000 messages, then what it sent.
"""


import argparse
import base64
import json
import os
import random
import sys
import time
from pathlib import Path

from cyclonedds.pub import DataWriter
from cyclonedds.util import duration

if __package__ in (None, ""):  # run as a script: test/ on the path, for the helpers package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from helpers.plain_dds import PlainDds, Str  # noqa: E402 (plain cyclonedds, no project code)

TOPICS = ("robot_state", "token", "tables", "allocation", "new_task", "raft", "cancel", "events")


def _forge(rng: random.Random, obj: dict) -> str:
    """A copy of a real message with a new sequence number, a fresh stamp and a signature of random bytes."""
    obj = dict(obj)
    auth = dict(obj["auth"])
    auth["seq"] = int(auth.get("seq", 0)) + rng.randrange(1, 1_000_000)
    auth["sig"] = base64.b64encode(rng.randbytes(64)).decode()
    obj["auth"] = auth
    obj["stamp"] = time.time()
    return json.dumps(obj, separators=(",", ":"))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    ap.add_argument("--namespace", default="taskupdate")
    ap.add_argument("--rate", type=float, default=3400.0, help="forged messages a second, all topics together")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--big", type=int, default=0, help="send this many oversized samples on new_task instead")
    ap.add_argument("--big-mib", type=float, default=64.0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    # transient-local writers match every reader of the team
    dds = PlainDds(a.domain, TOPICS, namespace=a.namespace, reader_depth=100, writer_depth=64)
    dds.advertise(*TOPICS)
    end = time.monotonic() + a.seconds
    if a.big:
        return _big(dds.writer("new_task"), a.big, a.big_mib, end)
    return _flood(rng, dds, a.rate, end)


def _big(w: DataWriter, count: int, mib: float, end: float) -> int:
    while len(w.get_matched_subscriptions()) < 2 and time.monotonic() < end:  # discovery
        time.sleep(0.1)
    time.sleep(0.5)
    blob = "x" * int(mib * 1024 * 1024)
    for _ in range(count):
        w.write(Str(data=blob))
    acked = bool(w.wait_for_acks(duration(seconds=max(1.0, end - time.monotonic()))))
    print(json.dumps({"big": count, "mib": mib, "readers": len(w.get_matched_subscriptions()),
                      "acked": acked}), flush=True)
    return 0


def _learn(rng: random.Random, dds: PlainDds, templates: dict[str, list[dict]]) -> None:
    for name in TOPICS:  # keep learning: more senders, later steps
        for text in [s.data for s in dds.r[name].take(N=50)]:  # (not kept in dds.recorded: it runs for minutes)
            try:
                obj = json.loads(text)
            except ValueError:
                continue
            if isinstance(obj, dict) and isinstance(obj.get("auth"), dict):
                lst = templates.setdefault(name, [])
                if len(lst) < 20:
                    lst.append(obj)
                else:
                    lst[rng.randrange(20)] = obj


def _flood(rng: random.Random, dds: PlainDds, rate: float, end: float) -> int:
    templates: dict[str, list[dict]] = {}
    pool: list[tuple[str, str]] = []
    refresh = 0.0
    start = time.monotonic()
    sent = 0
    next_t = time.monotonic()
    period = 1.0 / rate if rate > 0 else 1.0
    while time.monotonic() < end:
        _learn(rng, dds, templates)
        if not templates:
            time.sleep(0.05)
            next_t = time.monotonic()
            continue
        if time.monotonic() >= refresh:  # a pool of forged texts, remade every second from the newest templates
            pool = [(name, _forge(rng, obj)) for name, objs in templates.items() for obj in objs
                    for _ in range(max(1, 2048 // max(1, len(objs) * len(templates))))]
            rng.shuffle(pool)
            refresh = time.monotonic() + 1.0
        batch_end = time.monotonic() + 0.05
        while time.monotonic() < batch_end:
            now = time.monotonic()
            if now < next_t:
                time.sleep(min(next_t - now, 0.002))
                continue
            name, text = pool[sent % len(pool)]
            dds.w[name].write(Str(data=text))
            sent += 1
            next_t += period
            if next_t < now - 0.5:  # fell behind: do not burst to catch up
                next_t = now
            if sent % 1000 == 0:
                print(json.dumps({"sent": sent, "at": round(time.monotonic() - start, 2)}), flush=True)
    print(json.dumps({"sent": sent, "topics": sorted(templates)}), flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
