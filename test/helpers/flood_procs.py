"""The flood of issue 11 item 3 over Cyclone DDS processes (shared by test_task_order_dds.py and bench/flood.py).

Robot processes (test/helpers/reliability_procs.py: the real RobotNode with fixed tables and a ``delay`` s
"synthesis") on one loopback domain; in this process a watcher and two operators.  Operator ``flooder``
publishes ``n`` valid tasks within ``flood_seconds``; ``last_after`` seconds later operator ``operator2``
publishes one more.  :func:`run_flood` waits for the last one's allocation and for every admitted task,
then measures what the goal asks: each task admitted xor rejected (reported), each admitted one allocated
exactly once, every robot's order the sequencer's, the last one's time from reaching the head of the queue
(its predecessor's allocation) to its own allocation.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from helpers.reliability_procs import NS, Fleet, dds_env, env_security

SUBTASKS = ["F a", "F b"]


def costs_for(robots: int) -> dict[str, dict[str, float]]:
    return {f"robot{i}": {"": 1.0, "0": 2.0 + i, "1": 3.0 + 0.5 * i, "0,1": 4.5 + 1.5 * i}
            for i in range(1, robots + 1)}


@dataclass
class FloodResult:
    n: int
    robots: int
    admitted: list[str] = field(default_factory=list)  # in seq order
    rejected: dict[str, str] = field(default_factory=dict)
    neither: list[str] = field(default_factory=list)
    foreign: list[str] = field(default_factory=list)  # in the order but not ours (another test on the domain?)
    both: list[str] = field(default_factory=list)
    decisions: dict[str, int] = field(default_factory=dict)  # admitted task -> distinct allocations
    robot_orders: dict[str, list[str]] = field(default_factory=dict)  # task_received events seen, per robot
    queue_snapshots: dict[str, int] = field(default_factory=dict)  # heartbeats showing >= 2 queued tasks
    order_ok: dict[str, bool] = field(default_factory=dict)
    rejected_events: int = 0
    publish_seconds: float = 0.0
    last_head_to_allocation: float | None = None
    last_injection_to_allocation: float | None = None
    all_allocated_after: float | None = None
    peak_rss_mib: dict[str, float] = field(default_factory=dict)
    wall_seconds: float = 0.0

    @property
    def last_allocated(self) -> bool:
        return self.last_head_to_allocation is not None

    def ok(self) -> bool:
        return (not self.neither and not self.both and all(v == 1 for v in self.decisions.values())
                and all(self.order_ok.values()) and self.last_allocated
                and self.last_head_to_allocation is not None and self.last_head_to_allocation < 10.0)

    def summary(self) -> dict[str, Any]:
        return {"tasks": self.n + 1, "robots": self.robots, "admitted": len(self.admitted),
                "reallocations": sum(1 for t in self.admitted if "/re-" in t), "foreign": self.foreign[:5],
                "rejected": len(self.rejected), "neither": len(self.neither), "both": len(self.both),
                "allocated_once": sum(1 for v in self.decisions.values() if v == 1),
                "allocated_twice_or_more": sum(1 for v in self.decisions.values() if v > 1),
                "not_allocated": sum(1 for v in self.decisions.values() if v == 0),
                "same_order": all(self.order_ok.values()),
                "task_received_seen": {r: len(o) for r, o in self.robot_orders.items()},
                "queue_snapshots": self.queue_snapshots,
                "rejected_events": self.rejected_events, "publish_s": round(self.publish_seconds, 3),
                "last_head_to_allocation_s": _r(self.last_head_to_allocation),
                "last_injection_to_allocation_s": _r(self.last_injection_to_allocation),
                "all_allocated_after_s": _r(self.all_allocated_after), "peak_rss_mib": self.peak_rss_mib,
                "wall_s": round(self.wall_seconds, 1), "ok": self.ok()}


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


def _is_subsequence(seen: list[str], order: list[str]) -> bool:
    pos = {t: k for k, t in enumerate(order)}
    ks = [pos.get(t, -1) for t in seen]
    return all(k >= 0 for k in ks) and ks == sorted(ks) and len(set(ks)) == len(ks)


def _vm_hwm_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        return None
    return None


def run_flood(n: int = 300, robots: int = 3, delay: float = 0.1, flood_seconds: float = 1.0,
              last_after: float = 1.0, timeout: float = 120.0, log_dir: Path | None = None,
              scenario: Path | None = None, per_operator: int | None = None) -> FloodResult:
    """``scenario``: real ``taskupdate robot`` processes of that scenario (real synthesis), every task its
    new_task's sub-tasks; otherwise fixed tables (``robots`` processes, ``delay`` s per synthesis).
    ``per_operator``: the robots' --max-queued-per-operator (scenario runs only; default theirs)."""
    from taskupdate_ros.nodes import messages
    from taskupdate_ros.nodes.injector import Injector

    t_start = time.monotonic()
    costs = costs_for(robots)
    subtasks = SUBTASKS
    domain = os.environ.get("ROS_DOMAIN_ID")  # honoured when set; a random domain otherwise
    if scenario is not None:
        import yaml

        data = yaml.safe_load(Path(scenario).read_text(encoding="utf-8"))
        costs = {str(r): {} for r in data["robots"]}
        subtasks = list(data["new_task"]["subtasks"])
    env = dds_env(int(domain) if domain and domain.isdigit() else None)
    if not env.get("TASKUPDATE_KEYS"):  # the benchmark outside pytest: a throw-away keystore of its own
        import tempfile

        from taskupdate_ros.security.keys import write_keystore

        env["TASKUPDATE_KEYS"] = tempfile.mkdtemp(prefix="taskupdate-flood-keys-")
        write_keystore(env["TASKUPDATE_KEYS"], list(costs), ["injector", "flooder", "operator2"])
    fleet = Fleet(costs, delays={r: delay for r in costs}, log_dir=log_dir, env=env)
    if scenario is not None:
        fleet.argv = lambda rid: [sys.executable, "-m", "taskupdate_ros.cli.main", "robot", "--transport", "dds",
                                  "--scenario", str(scenario), "--robot-id", rid, "--step-period", "0.2",
                                  "--liveness-timeout", "3", "--token-retry", "1"] + (
                                      ["--max-queued-per-operator", str(per_operator)] if per_operator else [])
    res = FloodResult(n, len(costs))
    order_msgs: list[dict[str, Any]] = []
    queues: dict[str, list[list[str]]] = {}  # robot -> [current task, *queued] of each heartbeat (2+ tasks)

    def on_state(data: str) -> None:
        try:
            m = json.loads(data)
            q = ([m["task_id"]] if m.get("task_id") and m.get("status") == "replanning" else []) + list(m["queued"])
        except (ValueError, KeyError, TypeError):
            return
        if len(q) >= 2:
            queues.setdefault(str(m["robot"]), []).append(q)
    try:
        fleet.start_all()
        fleet.open_watch()
        fleet.t.subscribe(f"{NS}/task_order", lambda d: order_msgs.append(json.loads(d)))
        fleet.t.subscribe(f"{NS}/robot_state", on_state)
        assert fleet.wait_robots(timeout=60), "robots did not come up"
        # the team is ready once its committed log has a leader (or, without a team file, its sequencer announced
        # its term)
        assert fleet.spin(lambda: fleet.inj.sequencer is not None or any(m.get("term") for m in order_msgs),
                          timeout=30), "no leader or sequencer"
        flooder = Injector(fleet.t, NS, sender="flooder", security=env_security("flooder", env))  # (its rejections)
        op2 = Injector(fleet.t, NS, sender="operator2", security=env_security("operator2", env))
        codec = messages.Codec(env_security("flooder", env), fleet.t.now)
        ids = [f"flood{k:04d}" for k in range(n)]
        # an attacker's script: the messages are ready (valid, schema-checked) and go out as fast as the
        # writer takes them, spread over flood_seconds; this process handles nothing meanwhile
        texts = [codec.encode("new_task", messages.make("new_task", "flooder", fleet.t.now(), task_id=tid,
                                                        subtasks=subtasks)) for tid in ids]
        t0, wall0 = time.monotonic(), fleet.t.now()
        chunk = max(1, n // 20)
        for k in range(0, n, chunk):
            for text in texts[k:k + chunk]:
                fleet.t.publish(f"{NS}/new_task", text)
            time.sleep(max(0.0, t0 + flood_seconds * (k + chunk) / n - time.monotonic()))
        res.publish_seconds = time.monotonic() - t0
        # not spin(): this process would first decode the whole flood (seconds) and publish `last` late
        time.sleep(max(0.0, t0 + res.publish_seconds + last_after - time.monotonic()))
        _, last_stamp = op2.publish(subtasks, task_id="last")
        mon = fleet.mon

        def seqs() -> dict[int, str]:
            out: dict[int, str] = {}
            for m in order_msgs:
                for e in m["entries"]:
                    if e["task_id"] is not None:
                        out.setdefault(e["seq"], e["task_id"])
            if not order_msgs:  # the committed log: tasks are allocated one at a time in its order
                decided = sorted(mon.allocations.values(), key=lambda a: float(a["stamp"]))
                out = {k: a["task_id"] for k, a in enumerate(decided, 1)}
            return out

        fleet.spin(lambda: "last" in mon.allocations or "last" in op2.admission_rejected, timeout=timeout)

        def settled() -> bool:
            s = seqs()
            if not order_msgs:  # every task allocated or refused
                return set(ids) | {"last"} <= set(mon.allocations) | set(flooder.admission_rejected) | set(
                    op2.admission_rejected)
            return all(t in mon.allocations for t in s.values())
        fleet.spin(settled, timeout=timeout)
        if settled():  # by the allocations' stamps (this process lags: it decodes the whole flood too)
            res.all_allocated_after = max(mon.allocations[t]["stamp"] for t in seqs().values()) - wall0
        fleet.spin(timeout=1.0)
        for rid, p in fleet.procs.items():
            hwm = _vm_hwm_mib(p.pid)
            if hwm is not None:
                res.peak_rss_mib[rid] = hwm
        res.peak_rss_mib["watcher+operators"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        by_seq = seqs()
        res.admitted = [by_seq[s] for s in sorted(by_seq)]
        everyone = set(ids) | {"last"}
        res.rejected = {t: r for inj in (flooder, op2) for t, r in inj.admission_rejected.items() if t in everyone}
        for m in order_msgs:
            for r in m.get("rejected") or []:
                res.rejected.setdefault(r["task_id"], r["reason"])
        admitted = set(res.admitted)
        res.neither = sorted(everyone - admitted - set(res.rejected))
        res.foreign = sorted(t for t in admitted - everyone if "/re-" not in t)
        res.both = sorted(admitted & set(res.rejected))
        res.decisions = {t: len(fleet.decisions(t)) for t in res.admitted}
        res.rejected_events = sum(1 for e in mon.all_events
                                  if e["kind"] == "task_rejected" and (e.get("details") or {}).get("admission"))
        for rid in costs:
            seen = [e["task_id"] for e in mon.all_events if e["sender"] == rid and e["kind"] == "task_received"
                    and e.get("task_id") in everyone]
            res.robot_orders[rid] = seen
            snaps = queues.get(rid, [])
            res.queue_snapshots[rid] = len(snaps)
            # its task_received events (those this process got) and every queue it showed in a heartbeat
            # follow the sequencer's order
            res.order_ok[rid] = (bool(seen) or bool(snaps)) and _is_subsequence(seen, res.admitted) and all(
                _is_subsequence(q, res.admitted) for q in snaps)
        if "last" in mon.allocations and "last" in admitted:
            last_alloc = mon.allocations["last"]["stamp"]
            res.last_injection_to_allocation = last_alloc - last_stamp
            pos = res.admitted.index("last")
            head = last_stamp
            if pos > 0 and res.admitted[pos - 1] in mon.allocations:
                head = max(head, mon.allocations[res.admitted[pos - 1]]["stamp"])
            res.last_head_to_allocation = last_alloc - head
    finally:
        fleet.stop_all()
        res.wall_seconds = time.monotonic() - t_start
    return res
