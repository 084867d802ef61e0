"""The wire under hostile samples and busy robots, over real Cyclone DDS processes on loopback.

* A raw cyclonedds writer (no project code on the sending side: its own ``String_`` type and the C layer's
  ``ddspy_write`` with hand-made XCDR1 bytes) puts a non-UTF-8 sample on every topic, and a live
  transient-local writer holds one on new_task for every robot that starts later: every robot and ``taskupdate
  watch`` stay up, each robot reports the drop as ``invalid_message``, and the paper's task still allocates to
  alpha [robot1, robot1, robot2].
* A robot whose synthesis takes longer than the liveness timeout keeps heartbeating (synthesis runs in a worker
  process) and is never declared lost.
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

from cyclonedds._clayer import ddspy_write  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from helpers.dds_domain import use_dds_domain
from helpers.paper_tasks import EXTRA, MORE  # noqa: E402
from helpers.plain_dds import Str as String_  # noqa: E402 (std_msgs/String written out once)
from helpers.reliability_procs import env_security  # noqa: E402

from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
TOPICS = ("new_task", "token", "allocation", "robot_state", "events")
TRANSIENT = ("new_task", "allocation")
NOT_UTF8 = b'{"schema_version":1,"type":"new_task","sender":"x\xff\xfe","stamp":1,"task_id":"bad\xc3\x28"}'




def xcdr1_string(payload: bytes) -> bytes:
    """A std_msgs/String sample as XCDR1 bytes: encapsulation CDR_LE, uint32 length (with the NUL), bytes, NUL."""
    body = len(payload + b"\0").to_bytes(4, "little") + payload + b"\0"
    raw = b"\x00\x01\x00\x00" + body
    return raw + b"\0" * (-len(raw) % 4)


@pytest.fixture
def dds_env(monkeypatch):
    env = use_dds_domain(monkeypatch)
    return env, int(env["ROS_DOMAIN_ID"])


class RawWriters:
    """Plain cyclonedds writers on the five topics, with the QoS the robots' readers request."""

    def __init__(self, domain: int) -> None:
        self.dp = DomainParticipant(domain)
        self.writers = {}
        for name in TOPICS:
            policies = [Policy.Reliability.Reliable(0), Policy.History.KeepLast(20),
                        Policy.DataRepresentation(use_cdrv0_representation=True)]
            if name in TRANSIENT:
                policies += [Policy.Durability.TransientLocal,
                             Policy.DurabilityService(cleanup_delay=0, history=Policy.History.KeepLast(20),
                                                      max_samples=-1, max_instances=-1, max_samples_per_instance=-1)]
            self.writers[name] = DataWriter(self.dp, Topic(self.dp, f"rt/taskupdate/{name}", String_),
                                            qos=Qos(*policies))

    def send_raw(self, name: str, payload: bytes) -> None:
        assert ddspy_write(self.writers[name]._ref, xcdr1_string(payload)) == 0


def logs(tmp_path):
    return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(tmp_path.glob("*.log")))


def spin_until(t, pred, timeout, what, tmp_path):
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}\n" + logs(tmp_path)
        t.spin(timeout=0.2)


def test_non_utf8_samples_on_every_topic_keep_every_robot_and_watch_up(dds_env, tmp_path):
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    env, domain = dds_env
    sc = load_scenario(PAPER)
    ids = sc.robot_ids
    raw = RawWriters(domain)
    raw.send_raw("new_task", NOT_UTF8)  # held by a live transient-local writer: replayed to every robot that starts
    procs = start_robots(str(PAPER), ids, env, tmp_path, 0.2, "token", wait_at_step=sc.new_task.after_steps)
    watch_log = open(tmp_path / "watch.log", "w")  # noqa: SIM115
    watch = subprocess.Popen([sys.executable, "-m", "taskupdate_ros.cli.main", "watch", "--json", "--interval", "1",
                              "--transport", "dds"], env=env, stdout=watch_log, stderr=subprocess.STDOUT)
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t, max_events=200, security=env_security(None))
        inj = Injector(t, security=env_security("injector"))
        spin_until(t, lambda: all(mon.robots.get(r, {}).get("step", -1) >= sc.new_task.after_steps for r in ids),
                   120, "robots up", tmp_path)
        for name in TOPICS:
            raw.send_raw(name, NOT_UTF8)
        raw.send_raw("new_task", b"\x80 not even JSON \xff")
        spin_until(t, lambda: mon.invalid >= 6, 20, "the monitor to drop the bad samples", tmp_path)
        # every robot reported the replayed sample and the live ones as invalid_message (rate-limited, so >= 1 each)
        spin_until(t, lambda: {e["sender"] for e in mon.all_events if e["kind"] == "invalid_message"
                               and "undecodable" in e["message"]} >= set(ids), 20, "invalid_message reports",
                   tmp_path)
        assert all(p.poll() is None for p in procs), logs(tmp_path)
        tid, _ = inj.publish(list(sc.new_task.subtasks), task_id="wire-bad-1")
        spin_until(t, lambda: tid in mon.allocations, 120, "the allocation", tmp_path)
        alloc = mon.allocations[tid]
        assert alloc["alpha"] == ["robot1", "robot1", "robot2"]
        assert alloc["assignments"] == {"robot1": [0, 1], "robot2": [2], "robot3": []}
        for name in TOPICS:  # and once more after the allocation
            raw.send_raw(name, NOT_UTF8)
        t.spin(timeout=2.0)
        now = t.monotonic()
        assert all(now - mon.seen_at[r] < 2.0 for r in ids), "a robot stopped heartbeating"
        assert all(p.poll() is None for p in procs), logs(tmp_path)
        assert watch.poll() is None, (tmp_path / "watch.log").read_text()[-2000:]
        assert len(mon.allocations) == 1
        assert not [e for e in mon.all_events if e["kind"] == "error"]
    finally:
        t.shutdown()
        stop_processes(procs + [watch])
        watch_log.close()




def test_robots_computing_longer_than_the_liveness_timeout_are_never_lost(dds_env, tmp_path):
    """16 sub-tasks on the paper robots (12 are priced within a second since the run-set joint search):
    each robot takes seconds, with a liveness timeout of 1 s; synthesis runs in a worker process, so the
    heartbeats never pause."""
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    env, _ = dds_env
    sc = load_scenario(PAPER)
    ids = sc.robot_ids
    liveness = 1.0
    # the pure-Python search: with the compiled kernel and the plans built on demand (not all 2^16 in the
    # worker) every paper robot prices its 16 sub-tasks well under the liveness timeout
    procs = start_robots(str(PAPER), ids, {**env, "TASKUPDATE_PURE_PYTHON": "1"}, tmp_path, 0.2, "token",
                         wait_at_step=sc.new_task.after_steps, extra=["--liveness-timeout", str(liveness)])
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t, max_events=200, security=env_security(None))
        inj = Injector(t, security=env_security("injector"))
        beats: dict[str, list[float]] = {r: [] for r in ids}
        t.subscribe("/taskupdate/robot_state",
                    lambda d: beats.get(json.loads(d)["robot"], []).append(time.monotonic()))
        spin_until(t, lambda: all(mon.robots.get(r, {}).get("step", -1) >= sc.new_task.after_steps for r in ids),
                   120, "robots up", tmp_path)
        t.spin(timeout=1.0)
        t0 = time.monotonic()
        tid, _ = inj.publish(list(sc.new_task.subtasks) + EXTRA + MORE, task_id="wire-busy-1")
        spin_until(t, lambda: tid in mon.allocations, 180, "the allocation", tmp_path)
        t.spin(timeout=1.0)
        took = {e["sender"]: e["details"]["compute_s"] for e in mon.all_events if e["kind"] == "tables_ready"}
        assert set(took) == set(ids)
        slow = [r for r, s in took.items() if s > liveness]
        assert len(slow) >= 1, took  # synthesis longer than the liveness timeout ...
        lost = [e for e in mon.all_events if e["kind"] in ("robot_lost", "token_rerouted", "token_recovered")]
        assert not lost, lost  # ... and nobody was counted as lost
        for r in ids:  # heartbeats kept coming while the robot computed (period 0.2 s)
            gaps = [b - a for a, b in zip(beats[r], beats[r][1:], strict=False) if a >= t0]
            assert gaps and max(gaps) < liveness, (r, max(gaps, default=None), took)
        assert len(mon.allocations) == 1 and len(mon.allocations[tid]["alpha"]) == 16
    finally:
        t.shutdown()
        stop_processes(procs)


def test_sigterm_during_synthesis_exits_within_two_seconds(dds_env, tmp_path):
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    env, _ = dds_env
    sc = load_scenario(PAPER)
    # the pure-Python search: with the compiled kernel robot3's 16 sub-tasks take well under a second
    procs = start_robots(str(PAPER), ["robot3"], {**env, "TASKUPDATE_PURE_PYTHON": "1"}, tmp_path, 0.2, "token",
                         wait_at_step=1)
    # robot2 (the kernel: done in well under a second) makes robot3 and it a majority of the team's three, so the
    # task is admitted and robot3 computes
    procs += start_robots(str(PAPER), ["robot2"], env, tmp_path, 0.2, "token", wait_at_step=1)
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t, max_events=200, security=env_security(None))
        inj = Injector(t, security=env_security("injector"))
        spin_until(t, lambda: mon.robots.get("robot3", {}).get("step", -1) >= 1, 120, "robot3 up", tmp_path)
        inj.publish(list(sc.new_task.subtasks) + EXTRA + MORE, task_id="wire-term-1")  # robot3: seconds
        spin_until(t, lambda: mon.robots.get("robot3", {}).get("status") == "replanning", 30, "synthesis", tmp_path)
        # inside its computation: the pure-Python search takes robot3 about 1.3 s here; this waited 1 s, and a run
        # of the whole suite in pure Python (TASKUPDATE_PURE_PYTHON=1 TASKUPDATE_NO_SODIUM=1) had its tables first
        t.spin(timeout=0.1)
        assert procs[0].poll() is None
        t0 = time.monotonic()
        procs[0].send_signal(signal.SIGTERM)
        procs[0].wait(timeout=10)
        assert time.monotonic() - t0 < 2.0, logs(tmp_path)
        assert not [e for e in mon.all_events if e["kind"] == "tables_ready" and e["sender"] == "robot3"]  # computing
    finally:
        t.shutdown()
        stop_processes(procs)


def test_token_of_a_stopped_robot_is_taken_over_by_exactly_one_robot(tmp_path):
    """robot2 holds the token (its tables take 2 s) and is stopped (SIGSTOP) past the liveness timeout: robot1,
    which sent it, passes it on; robot2, continued (SIGCONT) while robot3 still computes, drops its copy."""
    from helpers.reliability_procs import Fleet

    costs = {
        "robot1": {"": 1, "0": 3, "1": 4, "2": 6, "0,1": 6, "0,2": 8, "1,2": 9, "0,1,2": 12},
        "robot2": {"": 1, "0": 5, "1": 3, "2": 3, "0,1": 7, "0,2": 7, "1,2": 5, "0,1,2": 11},
        "robot3": {"": 1, "0": 4, "1": 5, "2": 2, "0,1": 8, "0,2": 5, "1,2": 6, "0,1,2": 10},
        "robot4": {"": 1, "0": 6, "1": 6, "2": 6, "0,1": 11, "0,2": 11, "1,2": 11, "0,1,2": 16},
    }
    f = Fleet(costs, {"robot1": 0.2, "robot2": 2.0, "robot3": 8.0, "robot4": 0.2}, step=0.2, liveness=1.5,
              retry=0.5, grace=1.0, log_dir=tmp_path)
    f.start_all()
    try:
        f.open_watch()
        assert f.wait_robots(timeout=40), f"robots not up: {sorted(f.mon.robots)}"
        f.spin(timeout=1.5)
        f.inj.publish(["F a", "F b", "F c"], task_id="s1")
        assert f.spin(lambda: f.state("robot2").get("token") == "s1", 15)
        f.procs["robot2"].send_signal(signal.SIGSTOP)
        try:
            assert f.spin(lambda: bool(f.events("token_rerouted", "s1")), 10)
            f.spin(timeout=0.5)
        finally:
            f.procs["robot2"].send_signal(signal.SIGCONT)
        assert "s1" not in f.mon.allocations
        assert f.spin(lambda: "s1" in f.mon.allocations, 30)
        f.spin(timeout=2)
        takeovers = [e["sender"] for e in f.mon.all_events
                     if e["kind"] in ("token_rerouted", "token_recovered") and e.get("task_id") == "s1"]
        assert takeovers == ["robot1"], takeovers
        # robot2 drops its copy (token_superseded) or, when it had passed it on just before it stopped and that
        # hand-over lost the race, takes its turn on the surviving chain (token_returned): never both, never twice
        back = f.events("token_superseded", "s1") + f.events("token_returned", "s1")
        assert [e["sender"] for e in back] == ["robot2"], back
        f.check_invariants(["s1"])
    finally:
        f.stop_all()


def test_parse_robot_ranges():
    from taskupdate_ros.cli.team_cmd import parse_robots
    from taskupdate_ros.errors import TaskUpdateError

    known = [f"robot{i}" for i in range(1, 101)]
    assert parse_robots("robot1..robot3,robot7", known) == ["robot1", "robot2", "robot3", "robot7"]
    assert parse_robots("robot98..100, robot99", known) == ["robot98", "robot99", "robot100"]
    for bad, msg in (("robot5..robot2", "bad robot range 'robot5..robot2'"), ("robot1..x", "bad robot range"),
                     ("robot101", "no robot 'robot101' in the scenario"), (" , ", "names no robot")):
        with pytest.raises(TaskUpdateError, match=msg):
            parse_robots(bad, known)


def test_team_processes_host_a_generated_ten_robot_scenario(dds_env, tmp_path):
    """Two `taskupdate team` processes of five robots each (one transport, shared synthesis workers each)."""
    import yaml

    from taskupdate_ros.experiments.generator import generate_scenario
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    env, _ = dds_env
    path = tmp_path / "gen10.yaml"
    path.write_text(yaml.safe_dump(generate_scenario(2, 10, 5)))
    sc = load_scenario(path)
    procs = []
    for spec in ("robot1..robot5", "robot6..robot10"):
        log = open(tmp_path / f"team-{spec}.log", "w")  # noqa: SIM115
        procs.append(subprocess.Popen([sys.executable, "-m", "taskupdate_ros.cli.main", "team", str(path),
                                       "--robots", spec, "--step-period", "0.2", "--wait-at-step",
                                       str(sc.new_task.after_steps), "--transport", "dds"],
                                      env=env, stdout=log, stderr=subprocess.STDOUT))
        log.close()
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t, max_events=500, security=env_security(None))
        inj = Injector(t, security=env_security("injector"))
        spin_until(t, lambda: all(mon.robots.get(r, {}).get("step", -1) >= sc.new_task.after_steps
                                  for r in sc.robot_ids), 120, "ten robots up", tmp_path)
        t.spin(timeout=2.5)  # start-up grace
        tid, _ = inj.publish(list(sc.new_task.subtasks), task_id="wire-team-1")
        spin_until(t, lambda: tid in mon.allocations, 120, "the allocation", tmp_path)
        a = mon.allocations[tid]
        assert len(a["alpha"]) == 5 and sorted(a["order"]) == sorted(sc.robot_ids)
        t.spin(timeout=1.0)
        assert len(mon.allocations) == 1 and all(p.poll() is None for p in procs), logs(tmp_path)
        assert not [e for e in mon.all_events if e["kind"] in ("error", "robot_lost")]
    finally:
        t.shutdown()
        stop_processes(procs)


def test_the_22_goal_formula_injected_gives_one_allocation_with_the_reason(dds_env, tmp_path):
    """The paper's task plus the 22-F-goal conjunction (470 characters) as sub-task 3, default budgets: every robot
    stops translating it at the transition limit (seconds, not 31 s and a MemoryError), keeps heartbeating, and
    the team publishes ONE allocation: the paper's alpha for sub-tasks 0-2, sub-task 3 unassigned with the reason."""
    from test_budget import big_formula

    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.dds import DdsTransport

    env, _ = dds_env
    sc = load_scenario(PAPER)
    ids = sc.robot_ids
    procs = start_robots(str(PAPER), ids, env, tmp_path, 0.2, "token", wait_at_step=sc.new_task.after_steps)
    t = DdsTransport("test_monitor")
    try:
        mon = Monitor(t, max_events=200, security=env_security(None))
        inj = Injector(t, security=env_security("injector"))
        spin_until(t, lambda: all(mon.robots.get(r, {}).get("step", -1) >= sc.new_task.after_steps for r in ids),
                   120, "robots up", tmp_path)
        t.spin(timeout=1.0)
        big = big_formula()
        assert len(big) == 470
        tid, _ = inj.publish(list(sc.new_task.subtasks) + [big], task_id="wire-big-1")
        spin_until(t, lambda: tid in mon.allocations, 150, "the allocation", tmp_path)
        t.spin(timeout=1.5)
        a = mon.allocations[tid]
        assert a["alpha"] == ["robot1", "robot1", "robot2", None] and a["unassigned"] == [3]
        assert len(mon.allocations) == 1
        over = [e for e in mon.all_events if e["kind"] == "subtask_over_budget"]
        assert {e["sender"] for e in over} == set(ids)
        assert all(e["details"]["reason"] == "sub-task 3: automaton over 1,000,000 transitions" for e in over)
        un = [e for e in mon.all_events if e["kind"] == "task_unassignable" and e.get("task_id") == tid]
        assert len(un) == 1 and un[0]["details"]["reasons"] == {"3": "sub-task 3: automaton over 1,000,000 "
                                                                       "transitions"}
        assert not [e for e in mon.all_events if e["kind"] in ("robot_lost", "synthesis_failed", "error")]
        assert all(p.poll() is None for p in procs)
    finally:
        t.shutdown()
        stop_processes(procs)
