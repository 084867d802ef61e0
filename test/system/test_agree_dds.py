"""Issue 21 over real DDS processes on loopback: robots minutes apart on the wall clock (libfaketime), a
recording of an earlier run replayed into a new run, a task id reused with other content, two live boots of
one robot, a stolen robot key, origin floods.

The recording and the replay use a plain cyclonedds reader and writer and no project code
(test/helpers/plain_dds.py, as the other attackers do); robots are test/helpers/reliability_procs.py processes
(the real RobotNode with fixed tables) or ``taskupdate robot`` processes with real synthesis for the paper's example.
"""


import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

from helpers.dds_domain import use_dds_domain  # noqa: E402
from helpers.plain_dds import PlainDds  # noqa: E402
from helpers.reliability_procs import Fleet, dds_env  # noqa: E402

from taskupdate_ros.kinds import KINDS  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.timeout(300)]
ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
TOPICS = ("new_task", "token", "allocation", "robot_state", "events", "tables", "raft")
FAKETIME_LIBS = [Path("/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1"),
                 Path("/usr/lib/aarch64-linux-gnu/faketime/libfaketime.so.1"),
                 Path("/usr/lib/faketime/libfaketime.so.1")]
COSTS = {
    "robot1": {"": 1, "0": 3, "1": 4, "2": 6, "0,1": 6, "0,2": 8, "1,2": 9, "0,1,2": 12},
    "robot2": {"": 1, "0": 5, "1": 3, "2": 3, "0,1": 7, "0,2": 7, "1,2": 5, "0,1,2": 11},
    "robot3": {"": 1, "0": 4, "1": 5, "2": 2, "0,1": 8, "0,2": 5, "1,2": 6, "0,1,2": 10},
}
TASK = ["F a", "F b", "F c"]


@pytest.fixture
def taps():
    """``taps(domain)`` -> a plain cyclonedds participant (no project code) reading every topic of TOPICS and
    writing any (transient-local, history 5000), closed after the test whatever happens."""
    made: list[PlainDds] = []

    def make(domain: int) -> PlainDds:
        made.append(PlainDds(domain, TOPICS, reader_depth=5000, writer_depth=5000))
        return made[-1]
    yield make
    for t in made:
        t.close()


def inject_cli(env, *args, timeout=120):
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "inject", "--transport", "dds", *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def logs(d: Path) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(d.glob("*.log")))


def faketime_lib() -> Path | None:
    return next((p for p in FAKETIME_LIBS if p.exists()), None)


def reports(text: str, robot: str, skew: float, side: str) -> bool:
    """``text`` says "<robot>'s clock is X s <side>" with X within 0.5 s of ``skew``: the estimate is the median of
    (stamp - arrival) over the last heartbeats and events, so a message's transit (tens of ms on a loaded machine)
    is in it, and "120.0" can read "119.9" (the figure to a tenth: a fragile test, seen in CI)."""
    m = re.search(rf"{re.escape(robot)}'s clock is ([0-9.]+) s {re.escape(side)}", text)
    return m is not None and abs(float(m.group(1)) - skew) <= 0.5


@pytest.mark.parametrize("skew", [120, 600])
def test_robots_minutes_apart_allocate_the_papers_alpha_once_and_the_skew_is_reported(tmp_path, monkeypatch, skew):
    """robot2's wall clock ``skew`` s ahead (2 or 10 minutes), robot3's as far behind (libfaketime; monotonic
    clocks untouched, as on real hosts), robot1 and the operator on time; real synthesis: the paper's alpha
    [robot1, robot1, robot2], one allocation, every robot's clock_skew report, and inject's own line."""
    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.security import load_security
    from taskupdate_ros.transport.dds import DdsTransport

    lib = faketime_lib()
    if lib is None:
        pytest.skip("libfaketime is not installed (Debian: apt-get install faketime)")
    env = use_dds_domain(monkeypatch)
    domain = int(env["ROS_DOMAIN_ID"])
    sc = load_scenario(PAPER)
    procs = []
    for rid, fake in (("robot1", None), ("robot2", f"+{skew}"), ("robot3", f"-{skew}")):
        e = dict(env)
        if fake is not None:
            e.update(LD_PRELOAD=str(lib), FAKETIME=fake, FAKETIME_DONT_FAKE_MONOTONIC="1",
                     FAKETIME_DONT_RESET="1")
        procs += start_robots(str(PAPER), [rid], e, tmp_path, 0.2, "token", wait_at_step=sc.new_task.after_steps)
    t = DdsTransport("agree_skew_watch", domain_id=domain)
    try:
        mon = Monitor(t, max_events=500, security=load_security(need_key=False))
        deadline = time.monotonic() + 120
        while not all(r in mon.robots and mon.robots[r]["step"] >= sc.new_task.after_steps for r in sc.robot_ids):
            assert time.monotonic() < deadline and all(p.poll() is None for p in procs), logs(tmp_path)
            t.spin(timeout=0.2)
        out = inject_cli(env, "--file", str(PAPER), "--task-id", f"skew-{skew}", "--wait", "--json", "--robots", "3",
                         "--timeout", "120", timeout=150)
        assert out.returncode == 0, out.stderr + logs(tmp_path)
        alloc = json.loads(out.stdout.strip().splitlines()[1])
        assert alloc["alpha"] == ["robot1", "robot1", "robot2"], logs(tmp_path)
        assert 0 <= alloc["time_from_injection"] < 60
        assert reports(out.stderr, "robot2", skew, "ahead of this host's"), out.stderr
        assert reports(out.stderr, "robot3", skew, "behind this host's"), out.stderr
        deadline = time.monotonic() + 60
        while not mon.all_switched_and_complete(f"skew-{skew}", sc.robot_ids):
            assert time.monotonic() < deadline, json.dumps(mon.robots)[:2000] + logs(tmp_path)
            t.spin(timeout=0.2)
        t.spin(timeout=1.0)
        assert list(mon.allocations) == [f"skew-{skew}"]
        skews = {(e["sender"], e["details"]["robot"]): e["message"] for e in mon.all_events
                 if e["kind"] == "clock_skew"}
        assert reports(skews.get(("robot1", "robot2"), ""), "robot2", skew, "ahead of robot1's"), skews
        assert reports(skews.get(("robot1", "robot3"), ""), "robot3", skew, "behind robot1's"), skews
        assert reports(skews.get(("robot3", "robot2"), ""), "robot2", 2 * skew, "ahead of robot3's"), skews
        # (heartbeats queued in this process's reader while inject ran, taken late, sit in the monitor's window of
        # 15 until fresher ones replace them: an idle robot beats every 0.75 s, nodes/heartbeat.py)
        t.spin(until=lambda: any(reports(w, "robot2", skew, "ahead of this host's") for w in mon.warnings()),
               timeout=15)
        assert any(reports(w, "robot2", skew, "ahead of this host's") for w in mon.warnings()), mon.warnings()
        kinds = [e["kind"] for e in mon.all_events]
        for bad in ("robot_lost", "error", "quorum_lost", "auth_failed"):
            assert bad not in kinds, [e["message"] for e in mon.all_events if e["kind"] == bad]
    finally:
        t.shutdown()
        stop_processes(procs)


def test_a_recorded_run_replayed_into_the_next_run_changes_nothing(tmp_path, taps):
    """Run 1 (three robot processes with state directories) allocates old-1 while a plain reader records every
    topic; run 2 = new processes of the same team (same keystore, same state directories); the recording is
    replayed by a plain writer before and after run 2's robots meet, and its tail (robot2's and robot3's
    heartbeats after robot1 stopped) paced to robot1 alone: nothing of it adopted, no restart believed, and run 2's
    task allocated once."""
    env = dds_env()
    (tmp_path / "run1").mkdir()
    (tmp_path / "run2").mkdir()
    domain = int(env["ROS_DOMAIN_ID"])
    tap = taps(domain)
    fleet = Fleet(COSTS, env=env, log_dir=tmp_path / "run1", state_root=tmp_path / "state", liveness=6.0)
    try:
        fleet.start_all()
        fleet.open_watch()
        assert fleet.wait_robots(timeout=60), logs(tmp_path / "run1")
        fleet.spin(timeout=2.0)
        tid, _ = fleet.inj.publish(TASK, task_id="old-1")
        assert fleet.spin(lambda: all(fleet.state(r).get("allocated") == ["old-1"] for r in COSTS), 60), \
            logs(tmp_path / "run1")
        fleet.spin(timeout=1.0)
        # robot1 stops first: the recording's tail then holds 5.5 s of robot2's and robot3's heartbeats whose seqs
        # robot1 never stored (it cannot tell them from a live robot's by their seq): the case an earlier rule
        # (three beats of a known boot confirm it) took for live robots, then reported "restarted"; a 6 s liveness
        # timeout (quiet beat 1.5 s: three beats each) so that robot1 is not counted lost meanwhile
        fleet.procs["robot1"].terminate()
        fleet.procs["robot1"].wait(timeout=20)
        fleet.spin(timeout=5.5)
        tap.record(5000)
    finally:
        for p in fleet.procs.values():  # SIGTERM: they keep their state (close) as a normal stop does
            if p.poll() is None:
                p.terminate()
        for p in fleet.procs.values():
            p.wait(timeout=20)
        if fleet.t is not None:
            fleet.t.shutdown()
    recording = list(tap.recorded)
    assert {"allocation", "robot_state", "raft", "token", "tables"} <= {n for n, _ in recording}
    time.sleep(1.0)

    fleet2 = Fleet(COSTS, env=env, log_dir=tmp_path / "run2", state_root=tmp_path / "state", liveness=6.0)
    try:
        recorded_beats = (json.loads(t) for n, t in recording if n == "robot_state")
        old_boots = {m["sender"]: m["auth"]["boot"] for m in recorded_beats}

        def up(*robots: str) -> bool:  # heard from run 2's processes (the replay's heartbeats do not count)
            return all(fleet2.state(r).get("auth", {}).get("boot") not in (None, old_boots[r]) for r in robots)

        fleet2.start("robot1")
        fleet2.open_watch()
        assert fleet2.spin(lambda: up("robot1"), 60), logs(tmp_path / "run2")
        beats = [(topic, text) for topic, text in recording if topic == "robot_state"]
        for topic, text in beats[-40:]:  # to robot1 alone: the tail's heartbeats, paced as live ones (4 s)
            tap.send(topic, text)
            fleet2.spin(timeout=0.1)
        fleet2.start("robot2")
        fleet2.start("robot3")
        for topic, text in recording:  # while robot2 and robot3 start: before they hear each other
            tap.send(topic, text)
        assert fleet2.spin(lambda: up(*COSTS), 60), logs(tmp_path / "run2")
        for topic, text in recording:  # and once they did
            tap.send(topic, text)
        fleet2.spin(timeout=4.0)
        for r in COSTS:  # each knows old-1 from its own committed log (state_dir) as done, nothing from the replay
            st = fleet2.state(r)
            assert st.get("allocated") in ([], None, ["old-1"]) and st.get("queued") in ([], None), st
        # the events of run 2's processes (this test's monitor keeps no state: until it hears a robot's new boot
        # it shows the replayed events of its earlier one, as `watch` started during a replay would; the robots'
        # own logs say the same)
        boots = {r: fleet2.state(r)["auth"]["boot"] for r in COSTS}
        run2 = [e for e in fleet2.mon.all_events if e["auth"]["boot"] == boots.get(e["sender"])]
        kinds = [e["kind"] for e in run2]
        own = "\n".join(p.read_text() for p in sorted((tmp_path / "run2").glob("*.log")))
        for bad in ("robot_restarted", "caught_up", "task_received", "error"):
            assert bad not in kinds, [e["message"] for e in run2 if e["kind"] == bad]
            assert f" {bad}: " not in own, [line for line in own.splitlines() if f" {bad}: " in line]
        fleet2.inj.publish(TASK, task_id="new-1")
        assert fleet2.spin(lambda: all("new-1" in (fleet2.state(r).get("allocated") or []) for r in COSTS), 60), \
            logs(tmp_path / "run2")
        fleet2.spin(timeout=1.0)
        assert len(fleet2.decisions("new-1")) == 1
        # (this test's own monitor keeps no state: it shows the replayed old-1 allocation, the robots refuse it)
        assert all((fleet2.state(r).get("allocated") or [])[-1:] == ["new-1"] for r in COSTS)
    finally:
        fleet2.stop_all()


def test_a_task_id_reused_with_new_content_is_refused_and_inject_exits_2(tmp_path):
    env = dds_env()
    fleet = Fleet(COSTS, env=env, log_dir=tmp_path)
    try:
        fleet.start_all()
        fleet.open_watch()
        assert fleet.wait_robots(timeout=60), logs(tmp_path)
        fleet.spin(timeout=2.0)
        out = inject_cli(env, *TASK, "--task-id", "old-1", "--wait", "--json", "--robots", "3", "--timeout", "60")
        assert out.returncode == 0, out.stderr + logs(tmp_path)
        first = json.loads(out.stdout.strip().splitlines()[1])
        assert first["subtasks"] == TASK
        out = inject_cli(env, "F c", "F a", "--task-id", "old-1", "--wait", "--robots", "3", "--timeout", "30")
        assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
        assert "old-1 was used before for other sub-tasks" in out.stderr and out.stderr.count("\n") <= 3, out.stderr
        out = inject_cli(env, *TASK, "--task-id", "old-1", "--wait", "--json", "--robots", "3", "--timeout", "30")
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout.strip().splitlines()[1]) == first  # the same content: the existing result
        fleet.spin(timeout=1.0)
        assert len(fleet.decisions("old-1")) == 1
        assert all(fleet.state(r).get("allocated") == ["old-1"] for r in COSTS)
    finally:
        fleet.stop_all()


def test_two_live_boots_of_one_robot_are_reported_by_every_robot(tmp_path):
    """A second process with robot3's key (a copied key) while robot3 runs: every robot, robot3 included,
    reports key_compromise; a restart of robot2 before it is not one."""
    env = dds_env()
    fleet = Fleet(COSTS, env=env, log_dir=tmp_path)
    copy = None
    try:
        fleet.start_all()
        fleet.open_watch()
        assert fleet.wait_robots(timeout=60), logs(tmp_path)
        fleet.kill("robot2")
        fleet.start("robot2")
        assert fleet.wait_robots(timeout=60), logs(tmp_path)
        fleet.spin(timeout=5.0)
        assert not fleet.events("key_compromise")
        with open(tmp_path / "robot3-copy.log", "w") as out:
            copy = subprocess.Popen(fleet.argv("robot3"), env=env, stdout=out, stderr=subprocess.STDOUT)

        def reporters() -> set[str]:
            # robot3 itself reports it too, but its event may be refused by this watcher once the copy's newer
            # boot fenced the original's (every receiver does that: "older than its boot"): its log says it
            said = {e["sender"] for e in fleet.events("key_compromise") if e["details"].get("robot") == "robot3"}
            own = (tmp_path / "robot3.log").read_text(errors="replace")
            return said | ({"robot3"} if "key_compromise: robot3's key is used by two live processes" in own else set())
        assert fleet.spin(lambda: reporters() >= set(COSTS), 60), (reporters(), logs(tmp_path))
        assert any(w.startswith("key_compromise") for w in fleet.mon.warnings())
    finally:
        if copy is not None and copy.poll() is None:
            copy.kill()
            copy.wait(timeout=10)
        fleet.stop_all()


def _sign(key, msg: dict, boot: str, seq: int) -> str:
    """Sign as the protocol does, written out here (the thief uses no project code)."""
    import base64

    msg = dict(msg, auth={"boot": boot, "seq": seq})
    text = json.dumps(msg, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    msg["auth"]["sig"] = base64.b64encode(key.sign(text)).decode()
    return json.dumps(msg)


def test_a_stolen_robot3_key_self_declares_no_right(tmp_path, taps):
    """robot3's key is stolen while robot3 runs (the thief reads robot3's boot off the wire and signs ahead of
    its seq): an allocation with its own turns listing everyone (alpha [robot1]*3), sent 0.3 s after the
    injection before any token; a token that skips live robot1; 300 origin tasks; then an origin task naming
    live robot1 under the right id.  None adopted or admitted, no internal error, the tasks allocated as
    without the thief (alpha [robot1, robot2, robot3])."""
    from taskupdate_ros.security import load_security

    env = dds_env()
    domain = int(env["ROS_DOMAIN_ID"])
    tap = taps(domain)
    key = load_security(member="robot3", keys_dir=env["TASKUPDATE_KEYS"]).key
    fleet = Fleet(COSTS, delays={r: 1.5 for r in COSTS}, env=env, log_dir=tmp_path)  # (tables take 1.5 s)
    try:
        tap.advertise("allocation", "token", "new_task")  # (matched before the race below)
        fleet.start_all()
        fleet.open_watch()
        assert fleet.wait_robots(timeout=60), logs(tmp_path)
        fleet.spin(timeout=2.0)
        tap.record(5000)
        beats = [json.loads(t) for n, t in tap.recorded if n == "robot_state" and '"sender":"robot3"' in t]
        boot, seq = beats[-1]["auth"]["boot"], beats[-1]["auth"]["seq"] + 2000

        def send(kind: str, **body) -> None:
            nonlocal seq
            seq += 1
            msg = {"schema_version": 2, "type": kind, "sender": "robot3", "stamp": time.time(), **body}
            tap.send(KINDS[kind].topic, _sign(key, msg, boot, seq))

        fleet.inj.publish(TASK, task_id="t1")
        fleet.spin(timeout=0.3)
        send("allocation", task_id="t1", mode="token", injected_at=time.time(), time_from_injection=0.0,
             order=["robot1", "robot2", "robot3"], turns=["robot1", "robot2", "robot3"], digests={},
             alpha=["robot1"] * 3, assignments={"robot1": [0, 1, 2], "robot2": [], "robot3": []}, unassigned=[],
             costs={"robot1": 12.0}, total_cost=12.0, algorithm="token", subtasks=TASK)
        send("token", task_id="t1", to="robot3", hop=1, injected_at=time.time(),
             token={"version": 2, "task_id": "t1", "m": 3, "order": ["robot1", "robot2", "robot3"],
                    "alpha": [None] * 3, "visited": ["robot2"], "digests": {}})
        assert fleet.spin(lambda: all(fleet.state(r).get("allocated") == ["t1"] for r in COSTS), 60), logs(tmp_path)
        fleet.spin(timeout=1.0)
        switched = {e["sender"]: e["details"]["assigned"] for e in fleet.events("behaviour_switched", "t1")}
        decided = fleet.mon.allocations["t1"]  # what the team's log committed (nodes/commits.py)
        assert decided.get("costs") != {"robot1": 12.0} and decided.get("digests"), decided  # not the forgery
        held = {r: [j for j, a in enumerate(decided["alpha"]) if a == r] for r in COSTS}
        assert {r: a for r, a in switched.items() if a} == {r: a for r, a in held.items() if a}, (switched, held)
        if not fleet.events("robot_lost") and not fleet.events("token_rerouted"):  # (a loaded machine may count a
            assert switched == {"robot1": [0], "robot2": [1], "robot3": [2]}, switched  # robot lost: re-routed)
        rejected = " | ".join(e["message"] for e in fleet.events("message_rejected"))
        assert "skips robot1" in rejected and "had no turn on its token" in rejected, rejected[:3000]
        for k in range(300):
            send("new_task", task_id=f"t1/re-x{k}", subtasks=["F a"],
                 origin={"task_id": "t1", "robot": "robot1", "subtasks": [0]})
        fleet.spin(timeout=3.0)  # (the rate-limited events' budget refills)
        send("new_task", task_id="t1/re-robot1", subtasks=["F a"],
             origin={"task_id": "t1", "robot": "robot1", "subtasks": [0]})
        fleet.spin(timeout=2.0)
        fleet.inj.publish(["F b"], task_id="t2")
        assert fleet.spin(lambda: all(fleet.state(r).get("allocated") == ["t1", "t2"] for r in COSTS), 60), \
            logs(tmp_path)
        fleet.spin(timeout=1.0)
        assigned = {r: fleet.state(r).get("assigned") for r in COSTS}
        for r in COSTS:
            assert fleet.state(r).get("status") != "error" and not fleet.state(r).get("queued"), fleet.state(r)
        kinds = [e["kind"] for e in fleet.mon.all_events]
        assert "error" not in kinds, [e["message"] for e in fleet.mon.all_events if e["kind"] == "error"]
        received = {e["task_id"] for e in fleet.mon.all_events if e["kind"] == "task_received"}
        assert received == {"t1", "t2"}, sorted(received)[:10]
        assert assigned, assigned
        rejected = " | ".join(e["message"] for e in fleet.events("message_rejected"))
        # re-allocations are entries of the committed log: a message claiming one is refused whatever it names
        assert "task t1/re-robot1 from robot3 claims to re-allocate robot1's sub-tasks" in rejected, rejected[:3000]
        # the 300 are refused (none received above) and reported, rate-limited (nodes/events.py: 20 a second with a
        # burst of 20): which of them get an event depends on what the robot reported just before, so the first
        # one is not always among them (it was not in a CI run)
        assert re.search(r"task t1/re-x\d+ from robot3 claims to re-allocate", rejected), rejected[:3000]
    finally:
        fleet.stop_all()


def test_a_power_cut_of_the_whole_team_mid_stream_loses_no_accepted_task_and_reruns_none(tmp_path):
    """Three robot processes with state directories get a stream of 10 tasks; every robot is SIGKILLed at once
    while tasks are still arriving and being allocated, then all restart with their state directories (the
    operator's writer stays up, as an operator would).  Every task is allocated exactly once (one committed
    decision, announced once), no task accepted before the cut is admitted or priced again after it, and every
    robot resumes its own unfinished share of the tasks decided before the cut (nothing re-allocated)."""
    env = dds_env()
    (tmp_path / "logs").mkdir()
    fleet = Fleet(COSTS, env=env, log_dir=tmp_path / "logs", state_root=tmp_path / "state")
    tasks = [f"p{k}" for k in range(10)]
    try:
        fleet.start_all()
        fleet.open_watch()
        assert fleet.wait_robots(timeout=60), logs(tmp_path / "logs")
        fleet.spin(timeout=2.0)
        for tid in tasks[:6]:
            fleet.inj.publish(["F a", "F b"], task_id=tid)
            fleet.spin(timeout=0.15)
        assert fleet.spin(lambda: len(fleet.events("allocation_committed")) >= 2, 60), logs(tmp_path / "logs")
        for rid in COSTS:  # the power cut: every robot at once
            p = fleet.procs[rid]
            p.send_signal(signal.SIGKILL)
        for rid in COSTS:
            fleet.procs[rid].wait(timeout=10)
        fleet.spin(timeout=0.5)
        before = {e["task_id"] for e in fleet.events("allocation_committed")}
        accepted = {e["task_id"] for e in fleet.events("task_received")}
        n_before = len(fleet.mon.all_events)
        assert before and before <= accepted <= set(tasks[:6]), (before, accepted)
        for tid in tasks[6:]:  # the operator goes on injecting while the team is down
            fleet.inj.publish(["F a", "F b"], task_id=tid)
        for rid in COSTS:
            fleet.start(rid)
        assert fleet.wait_robots(timeout=60), logs(tmp_path / "logs")
        assert fleet.spin(lambda: all(set(tasks) <= set(fleet.state(r).get("allocated") or []) for r in COSTS),
                          90), ({r: fleet.state(r).get("allocated") for r in COSTS}, logs(tmp_path / "logs"))
        fleet.spin(timeout=2.0)
        after = list(fleet.mon.all_events)[n_before:]
        committed: dict[str, set] = {}
        for e in fleet.events("allocation_committed"):
            committed.setdefault(e["task_id"], set()).add((e["details"]["holder"], e["details"]["stamp"]))
        assert set(committed) == set(tasks) and all(len(v) == 1 for v in committed.values()), committed
        alphas = {e["task_id"]: e["details"]["alpha"] for e in fleet.events("allocation_committed")}
        for tid in tasks:  # (a proposal made before the cut and never committed may differ: it decided nothing)
            assert fleet.mon.allocations[tid]["alpha"] == alphas[tid], (tid, fleet.decisions(tid))
        again = {(e["sender"], e["task_id"]) for e in after
                 if e["kind"] in ("task_received", "tables_ready", "token_started") and e.get("task_id") in before}
        assert not again, (sorted(again), [(e["sender"], e["kind"], e["message"]) for e in after
                                           if e.get("task_id") in before][:20], logs(tmp_path / "logs")[-6000:])
        assert not [e for e in after if e["kind"] == "error"], [e["message"] for e in after if e["kind"] == "error"]
        # each robot restarted with its disk resumes its share (docs/PROTOCOL.md, "Resume"): its claim committed,
        # nothing re-allocated, and what it held unfinished of the last task decided before the cut it executes
        assert all((fleet.state(r).get("resume") or {}).get("resumed") is True for r in COSTS), \
            {r: fleet.state(r).get("resume") for r in COSTS}
        assert not [t for t in fleet.mon.allocations if "/re-" in t] and not fleet.events("subtasks_reallocated")
        resumed = {e["sender"]: e["details"]["tasks"] for e in after if e["kind"] == "share_resumed"}
        assert set(resumed) == set(COSTS), resumed
        index = {e["task_id"]: e["details"]["index"] for e in fleet.events("allocation_committed")}
        last = max(before, key=lambda t: index[t])
        for r, tasks in resumed.items():
            for tid, subs in tasks.items():  # only its own share of a task decided before the cut (committed there,
                # maybe not announced: the leader's allocation_committed event can die with it)
                assert tid in accepted and subs and set(subs) <= set(fleet.mon.allocations[tid]["assignments"][r]), \
                    (r, tid, subs)
                assert any(e["kind"] == "behaviour_switched" and e["sender"] == r and e.get("task_id") == tid
                           for e in after), (r, tid)  # re-planned from where it is, then executed
            done = any(e["kind"] == "prefix_complete" and e["sender"] == r and e.get("task_id") == last
                       for e in list(fleet.mon.all_events)[:n_before])
            if fleet.mon.allocations[last]["assignments"].get(r) and not done:
                assert last in tasks, (r, last, tasks)
    finally:
        fleet.stop_all()
