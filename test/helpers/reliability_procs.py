"""Robot processes over Cyclone DDS for the reliability tests and the soak script.

``python test/helpers/reliability_procs.py --id robot1 --costs '{"": 1, "0": 3}' [--delay S] ...`` runs one robot
node (fixed-cost tables, ``--delay`` seconds of "synthesis") over the dds transport until SIGTERM/SIGKILL.
:class:`Fleet` starts such processes (or real ``taskupdate robot`` ones), kills and restarts them, and
watches the team from the test process with a :class:`~taskupdate_ros.nodes.monitor.Monitor` and an
:class:`~taskupdate_ros.nodes.injector.Injector` over dds.  Only loopback: the Cyclone configuration is
``config/cyclonedds_localhost.xml`` unless a caller passes its own environment.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

if not __package__:  # run by file path (``python test/helpers/reliability_procs.py``): make ``helpers`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from helpers.dds_domain import pick_domain  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "cyclonedds_localhost.xml"
NS = "/taskupdate"


def env_security(member: str | None, env: dict[str, str] | None = None) -> Any:
    """The keystore of ``$TASKUPDATE_KEYS`` (set for the session by conftest.py) for ``member``; None if unset."""
    from taskupdate_ros.security import load_security

    env = dict(os.environ) if env is None else env
    if not env.get("TASKUPDATE_KEYS"):
        return None
    return load_security(member=member, keys_dir=env["TASKUPDATE_KEYS"], need_key=member is not None, env=env)


def dds_env(domain: int | None = None, config: Path | str = CONFIG) -> dict[str, str]:
    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = config if isinstance(config, str) and config.startswith("file:") else Path(config).as_uri()
    env["ROS_DOMAIN_ID"] = str(domain if domain is not None else pick_domain())
    env["TASKUPDATE_TRANSPORT"] = "dds"
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("PYTHONPATH", "")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env["PYTHONPATH"]) if p)
    return env


class Fleet:
    """Robot processes plus an in-process monitor and injector on one DDS domain."""

    def __init__(self, costs: dict[str, dict[str, float]], delays: dict[str, float] | None = None,
                 step: float = 0.2, liveness: float = 1.5, retry: float = 0.5, grace: float = 1.0,
                 env: dict[str, str] | None = None, log_dir: Path | None = None, carry: bool = False,
                 state_root: Path | None = None) -> None:
        """``state_root``: each robot keeps its state in ``state_root/<robot>`` (its state_dir; default a fresh
        temporary folder: a robot restarted without its share of the committed log rejoins as a voter that lost its
        disk, which Raft does not tolerate and the leader does not resend to)."""
        self.carry = carry
        if state_root is None:
            import tempfile

            state_root = Path(tempfile.mkdtemp(prefix="fleet-state-"))
        self.state_root = state_root
        self.costs = costs
        self.delays = delays or {}
        self.step, self.liveness, self.retry, self.grace = step, liveness, retry, grace
        self.env = env or dds_env()
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen[Any]] = {}
        self.dead: set[str] = set()
        self.popen: Callable[..., subprocess.Popen[Any]] = subprocess.Popen
        self.t: Any = None
        self.mon: Any = None
        self.inj: Any = None

    # -- processes -------------------------------------------------------------------------------------
    def argv(self, rid: str) -> list[str]:
        return [sys.executable, str(Path(__file__).resolve()), "--id", rid, "--costs", json.dumps(self.costs[rid]),
                "--delay", str(self.delays.get(rid, 0.2)), "--step", str(self.step),
                "--liveness", str(self.liveness), "--retry", str(self.retry), "--grace", str(self.grace)] + (
                    ["--carry"] if self.carry else []) + (
                    ["--state-dir", str(self.state_root / rid)] if self.state_root is not None else []) + (
                    ["--voters", ",".join(self.costs)])

    def start(self, rid: str) -> None:
        out: Any = subprocess.DEVNULL
        if self.log_dir is not None:
            out = open(self.log_dir / f"{rid}.log", "a")  # noqa: SIM115 (the process owns it)
        self.procs[rid] = self.popen(self.argv(rid), env=self.env, stdout=out, stderr=subprocess.STDOUT)
        self.dead.discard(rid)

    def start_all(self) -> None:
        for rid in self.costs:
            self.start(rid)

    def kill(self, rid: str) -> None:
        p = self.procs.get(rid)
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait(timeout=10)
        self.dead.add(rid)

    def live(self) -> list[str]:
        return sorted(set(self.costs) - self.dead)

    def stop_all(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
        for p in self.procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        if self.t is not None:
            self.t.shutdown()

    # -- watching --------------------------------------------------------------------------------------
    def open_watch(self) -> None:
        """Monitor and injector in this process, on the fleet's domain (reads CYCLONEDDS_URI / ROS_DOMAIN_ID)."""
        from taskupdate_ros.nodes.injector import Injector
        from taskupdate_ros.nodes.monitor import Monitor
        from taskupdate_ros.transport.dds import DdsTransport

        old = {k: os.environ.get(k) for k in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID")}
        for k in old:
            os.environ[k] = self.env[k]
        try:
            self.t = DdsTransport(f"watch{os.getpid()}")
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.mon = Monitor(self.t, NS, max_events=50, security=env_security(None, self.env))
        self.inj = Injector(self.t, NS, security=env_security("injector", self.env))
        self.alloc_texts: dict[str, set[str]] = {}
        self.visits: set[tuple[str, str]] = set()  # (robot, region) seen in robot_state
        self.t.subscribe(f"{NS}/allocation", self._on_alloc_text)
        self.t.subscribe(f"{NS}/robot_state", self._on_state_text)

    def _on_state_text(self, data: str) -> None:
        try:
            msg = json.loads(data)
            self.visits.add((msg["robot"], str(msg.get("region"))))
        except Exception:
            return

    def _on_alloc_text(self, data: str) -> None:
        try:
            tid = json.loads(data)["task_id"]
        except Exception:
            return
        self.alloc_texts.setdefault(tid, set()).add(data)

    def spin(self, until: Callable[[], bool] | None = None, timeout: float = 30.0) -> bool:
        return bool(self.t.spin(until=until, timeout=timeout))

    def wait_robots(self, robots: list[str] | None = None, timeout: float = 30.0) -> bool:
        want = set(robots or self.live())
        now = self.t.monotonic
        return self.spin(lambda: all(r in self.mon.seen_at and now() - self.mon.seen_at[r] < 1.0 for r in want),
                         timeout)

    def events(self, kind: str, task_id: str | None = None) -> list[dict[str, Any]]:
        return [e for e in self.mon.all_events
                if e["kind"] == kind and (task_id is None or e.get("task_id") == task_id)]

    def state(self, rid: str) -> dict[str, Any]:
        return self.mon.robots.get(rid, {})

    def owners(self, task_id: str) -> dict[int, str | None]:
        """Final owner of each sub-task: the allocation, then its re-allocations (recursively)."""
        return self.mon.final_owners(task_id)

    def decisions(self, tid: str) -> set[str]:
        """The distinct allocation decisions the team took for ``tid`` (see :func:`decisions`)."""
        return decisions(tid, self.alloc_texts.get(tid, ()), self.mon.all_events, tid in self.mon.allocations)

    def check_invariants(self, task_ids: list[str]) -> None:
        for tid in task_ids:
            n = len(self.decisions(tid))
            assert n == 1, f"{tid}: {n} distinct allocations: {sorted(self.decisions(tid))}"
            owner = self.owners(tid)
            lost = [j for j, r in owner.items() if r is None]
            assert not lost, f"{tid}: sub-tasks {lost} lost ({owner})"
            dead_owned = {j: r for j, r in owner.items() if r in self.dead}
            assert not dead_owned, f"{tid}: sub-tasks owned by dead robots: {dead_owned}"


def decisions(tid: str, texts: Any, events: Any, watcher_decided: bool) -> set[str]:
    """The distinct allocation decisions for ``tid``: each ``allocation_committed`` event's (holder, stamp) is one
    committed decision (a leader announcing the same commit again names the same pair); an allocation message is
    a proposal (``decided_by: log``) and counts only through such an event, so two proposals of one task (two last
    holders after a re-route) are not two decisions.  A watcher that missed the events but decided from the
    robots' heartbeats (``watcher_decided``, nodes/commits.py) counts one."""
    out = {json.dumps(["commit", (e.get("details") or {}).get("holder"), (e.get("details") or {}).get("stamp")])
           for e in events if e.get("kind") == "allocation_committed" and e.get("task_id") == tid}
    for text in texts:
        a = json.loads(text)
        if a.get("decided_by") != "log":  # (not a proposal: an allocation message of another protocol)
            out.add(json.dumps([a["alpha"], a["assignments"], a.get("origin")], sort_keys=True))
    if not out and watcher_decided:
        out.add("decided from the heartbeats")
    return out


class Observer:
    """A monitor + injector in a separate process (e.g. inside a network namespace), driven over pipes.

    The process (``--observe``) prints one JSON line per message it sees ({"topic": ..., "data": ...}) and
    publishes the tasks written to its stdin ({"task_id": ..., "subtasks": [...]}, one per line)."""

    def __init__(self, proc: subprocess.Popen[Any]) -> None:
        import queue
        import threading

        self.proc = proc
        self.lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        self.allocations: dict[str, dict[str, Any]] = {}
        self.alloc_texts: dict[str, set[str]] = {}
        self.robots: dict[str, dict[str, Any]] = {}
        self.seen_at: dict[str, float] = {}
        self.events: list[dict[str, Any]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def pump(self, timeout: float = 0.1) -> None:
        import queue

        end = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                return
            try:
                rec = json.loads(line)
                msg = json.loads(rec["data"])
            except (ValueError, KeyError, TypeError):
                continue
            topic = rec["topic"]
            if topic == "allocation":
                self.allocations.setdefault(msg["task_id"], msg)
                self.alloc_texts.setdefault(msg["task_id"], set()).add(rec["data"])
            elif topic == "robot_state":
                self.robots[msg["robot"]] = msg
                self.seen_at[msg["robot"]] = time.monotonic()
            elif topic == "events":
                self.events.append(msg)

    def wait(self, pred: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump(0.1)
            if pred():
                return True
        return pred()

    def inject(self, task_id: str, subtasks: list[str]) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"task_id": task_id, "subtasks": subtasks}) + "\n")
        self.proc.stdin.flush()

    def fresh(self, rid: str, within: float = 1.0) -> bool:
        return rid in self.seen_at and time.monotonic() - self.seen_at[rid] < within

    def decisions(self, tid: str) -> set[str]:
        return decisions(tid, self.alloc_texts.get(tid, ()), self.events, False)


def observe_main(namespace: str) -> int:
    import threading

    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.transport.dds import DdsTransport

    t = DdsTransport(f"observer{os.getpid()}")
    signal.signal(signal.SIGTERM, lambda *_: t.shutdown())
    inj = Injector(t, namespace, security=env_security("injector"))
    for topic in ("allocation", "robot_state", "events"):
        t.subscribe(f"{namespace}/{topic}",
                    lambda d, topic=topic: print(json.dumps({"topic": topic, "data": d}), flush=True))

    def commands() -> None:
        for line in sys.stdin:
            try:
                cmd = json.loads(line)
            except ValueError:
                continue
            t.call_soon(lambda cmd=cmd: inj.publish(cmd["subtasks"], cmd["task_id"]))

    threading.Thread(target=commands, daemon=True).start()
    try:
        t.spin()
    except KeyboardInterrupt:
        pass
    finally:
        t.shutdown()
    return 0


class CarryPlanner:
    """Fixed tables like TablePlanner, but a new behaviour keeps the unfinished sub-tasks of the old one.

    The prefix visits one region ``do:<sub-task text>`` per pending sub-task (so an observer sees each
    sub-task being done), then cycles through ``home``.  Switching for a task replaces that task's own
    sub-tasks (re-allocation away from this robot drops them) and keeps everything else still pending."""

    def __init__(self, robot_id: str, costs: dict[str, float], compute_delay: float = 0.0) -> None:
        from taskupdate_ros.nodes.planner import TablePlanner

        self.robot_id = robot_id
        self.tables = TablePlanner(robot_id, costs, compute_delay=compute_delay)
        self.prefix: list[str] = []
        self.index = 0
        self.assigned: list[int] = []

    def view(self):
        from taskupdate_ros.nodes.planner import ExecView

        n = len(self.prefix)
        region = self.prefix[self.index] if self.index < n else "home"
        return ExecView(region, [], [self.index], list(self.prefix), ["home"], self.index, list(self.assigned),
                        list(self.assigned) if self.index >= n else [])

    def advance(self) -> None:
        self.index += 1

    def snapshot(self):
        return self.index

    def check_task(self, subtasks) -> None:
        self.tables.check_task(subtasks)

    def compute_tables(self, snapshot, subtasks):
        return self.tables.compute_tables(snapshot, subtasks)

    def switch_to(self, tables, subset, subtasks) -> None:
        remaining = [r for r in self.prefix[self.index:] if r.startswith("do:")]
        mine = {f"do:{subtasks[j]}" for j in subset}
        ours = {f"do:{t}" for t in subtasks}
        keep = [r for r in remaining if r not in ours]
        self.prefix = keep + sorted(mine)
        self.index = 0
        self.assigned = sorted(subset)


# ---------------------------------------------------------------------------------------------------- process
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--observe", action="store_true", help="run an observer (see Observer) instead of a robot")
    ap.add_argument("--id")
    ap.add_argument("--costs", help="JSON {subset_key: cost}")
    ap.add_argument("--delay", type=float, default=0.2, help="seconds each table computation takes")
    ap.add_argument("--step", type=float, default=0.2)
    ap.add_argument("--liveness", type=float, default=1.5)
    ap.add_argument("--retry", type=float, default=0.5)
    ap.add_argument("--grace", type=float, default=1.0)
    ap.add_argument("--namespace", default=NS)
    ap.add_argument("--state-dir", default=None, help="the robot's state_dir (boot epoch, peers' boots)")
    ap.add_argument("--voters", default=None, help="the robots whose majority decides (comma-separated; default: the "
                    "team file's)")
    ap.add_argument("--carry", action="store_true", help="CarryPlanner (keeps unfinished sub-tasks) instead of "
                    "TablePlanner")
    args = ap.parse_args(argv)
    if args.observe:
        return observe_main(args.namespace)
    if not args.id or not args.costs:
        ap.error("--id and --costs are required")
    import logging

    from taskupdate_ros.nodes.planner import TablePlanner
    from taskupdate_ros.nodes.robot import RobotNode
    from taskupdate_ros.transport.dds import DdsTransport

    logging.basicConfig(level=logging.INFO, format=f"[%(asctime)s] {args.id} %(levelname)s %(message)s")
    if os.environ.get("TASKUPDATE_DEBUG_ORDER"):  # the soak's --logs: the team log's decisions
        logging.getLogger("taskupdate_ros.nodes.team_log").setLevel(logging.DEBUG)
    t = DdsTransport(f"robot_{args.id}")
    signal.signal(signal.SIGTERM, lambda *_: t.shutdown())
    cls = CarryPlanner if args.carry else TablePlanner
    node = RobotNode(t, cls(args.id, json.loads(args.costs), compute_delay=args.delay), args.namespace, args.step,
                     liveness_timeout=args.liveness, token_retry=args.retry, startup_grace=args.grace,
                     security=env_security(args.id), state_dir=args.state_dir,
                     voters=args.voters.split(",") if args.voters else None)
    try:
        t.spin()
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        t.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
