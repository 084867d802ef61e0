"""`taskupdate demo`: one robot process per robot over DDS, inject the new task, watch until every prefix is done.

Without ROS: the robots are separate processes (``taskupdate robot --transport dds``) on an isolated DDS
domain (``ROS_DOMAIN_ID``, random unless set) with the shipped loopback Cyclone configuration (unless
``CYCLONEDDS_URI`` is set).  Each robot executes ``new_task.after_steps`` steps of its current behaviour
and holds; then this command injects the scenario's new task, shows the monitor, and exits 0 once every
robot runs its new behaviour and has completed its prefix (the recurring part would run forever).

With ``--dashboard`` a `taskupdate dashboard` process runs beside the robots (the throw-away keystore has an
``operator`` key for it), and after the demo the team keeps running for the page until Ctrl-C or SIGTERM.

If a robot process exits, the demo stops with that robot's own last error line (exit status 2 for a robot that
rejected its input, 1 otherwise) and keeps the log directory; a temporary log directory of a demo that
succeeded is removed.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taskupdate_ros import validation
from taskupdate_ros.cli._common import localhost_uri
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.modes import DEFAULT_MODE
from taskupdate_ros.transport.base import DEFAULT_NAMESPACE

if TYPE_CHECKING:
    from taskupdate_ros.model.scenario import Scenario
    from taskupdate_ros.transport.base import Transport


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML with a new_task (e.g. config/paper_example.yaml)")
    from taskupdate_ros.cli.robot_cmd import add_param_arguments

    # the robots' own flags (their parameter specs), passed on to every robot process
    add_param_arguments(parser, ("step_period", "mode"), ros=False, fill_defaults=True)
    parser.add_argument("--namespace", type=validation.namespace, default=DEFAULT_NAMESPACE,
                        help=f"topic namespace of the robots (default {DEFAULT_NAMESPACE})")
    parser.add_argument("--timeout", type=validation.number(0.0, 86400.0, exclusive_minimum=True), default=180.0,
                        metavar="S", help="give up after this many seconds (exit 1; default 180)")
    parser.add_argument("--log-dir", default=None, metavar="DIR",
                        help="robot logs go here, kept (default: a new temporary directory, removed on success)")
    parser.add_argument("--quiet", action="store_true", help="print only the final view")
    parser.add_argument("--keys", default=None, metavar="DIR",
                        help="keystore to use (default: a throw-away one in the log directory, for robots and 'demo')")
    parser.add_argument("--insecure", action="store_true", help="run every process without signatures")
    parser.add_argument("--dashboard", action="store_true",
                        help="also run `taskupdate dashboard` (the web page, operator key 'operator') on "
                             "127.0.0.1:--dashboard-port, and keep the team running after the demo until Ctrl-C")
    parser.add_argument("--executor", choices=("sim", "topic"), default="sim",
                        help="sim (default): each robot advances its plan on its timer; topic: the robots send their "
                             "steps over the topic interface and a `taskupdate simulate` process plays their bodies "
                             "(docs/EXECUTION.md)")
    parser.add_argument("--sim-speed", type=validation.number(0.0, 1000.0, exclusive_minimum=True), default=4.0,
                        metavar="M_S", help="with --executor topic: the simulated robots' speed (default 4.0 m/s)")
    parser.add_argument("--dashboard-port", type=validation.integer(1, 65535), default=8080, metavar="N",
                        help="the dashboard's port (default 8080)")


def robot_env(domain_id: int | None = None, participants: int = 0) -> dict[str, str]:
    """Environment for the robot processes: dds transport, an isolated domain, the loopback config (unless
    CYCLONEDDS_URI is set), with the large-team settings for more than LARGE_HOST ``participants`` (processes)."""
    env = dict(os.environ)
    env["TASKUPDATE_TRANSPORT"] = "dds"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    if not env.get("CYCLONEDDS_URI"):
        uri = localhost_uri(participants)
        if uri is not None:
            env["CYCLONEDDS_URI"] = uri
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def start_robots(scenario: str, robot_ids: list[str], env: dict[str, str], log_dir: Path,
                 step_period: float = 0.2, mode: str = DEFAULT_MODE, namespace: str = DEFAULT_NAMESPACE,
                 wait_at_step: int | None = None, extra: list[str] | None = None,
                 transport: str = "dds") -> list[subprocess.Popen]:
    """One ``taskupdate robot`` process per id; stdout/stderr to ``log_dir/<id>.log``."""
    procs = []
    for rid in robot_ids:
        cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "robot", "--scenario", str(scenario),
               "--robot-id", rid, "--step-period", str(step_period), "--mode", mode, "--namespace", namespace,
               "--transport", transport]
        if wait_at_step is not None:
            cmd += ["--wait-at-step", str(wait_at_step)]
        cmd += extra or []
        log = open(log_path(log_dir, rid), "w")  # noqa: SIM115 (closed with the process)
        procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))
        log.close()
    return procs


def log_path(log_dir: Path, robot_id: str) -> Path:
    """``<log_dir>/<id>.log``; a wire id may hold ``/`` or ``:``, which a file name should not."""
    return log_dir / (robot_id.replace("/", "_").replace(":", "_") + ".log")


def stop_processes(procs: list[subprocess.Popen], grace: float = 3.0) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.model import load_scenario

    scenario = load_scenario(args.scenario)
    if not scenario.new_task.subtasks:
        raise TaskUpdateError(f"{args.scenario}: no new_task to inject")
    ids = scenario.robot_ids
    given = validation.domain_id_from_env()
    domain = given if given is not None else random.randint(1, 200)
    env = robot_env(domain, participants=len(ids) + 2)  # (+ the monitor and the dashboard)
    if args.log_dir:
        log_dir = Path(args.log_dir)
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
            (log_dir / ".taskupdate-write-test").touch()
            (log_dir / ".taskupdate-write-test").unlink()
        except OSError as exc:
            raise TaskUpdateError(f"--log-dir {log_dir}: cannot write there: {exc.strerror or exc}") from None
        temporary = False
    else:
        log_dir = Path(tempfile.mkdtemp(prefix="taskupdate-demo-"))
        temporary = True
    code = 1
    try:
        code = _demo(args, scenario, ids, domain, env, log_dir)
    finally:
        if temporary and code == 0:
            shutil.rmtree(log_dir, ignore_errors=True)
    return code


def _demo(args: argparse.Namespace, scenario: Scenario, ids: list[str], domain: int, env: dict[str, str],
          log_dir: Path) -> int:
    from taskupdate_ros.nodes.injector import Injector
    from taskupdate_ros.nodes.monitor import Monitor

    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "CYCLONEDDS_URI") if k in env})
    after = scenario.new_task.after_steps
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    member, security = _demo_security(args, ids, log_dir, env)
    say(f"demo: {len(ids)} robot processes ({', '.join(ids)}) over dds, ROS_DOMAIN_ID={domain}, logs in {log_dir}")
    topic = args.executor == "topic"
    procs = start_robots(args.scenario, ids, env, log_dir, args.step_period, args.mode, args.namespace, after,
                         extra=["--executor", "topic"] if topic else None)
    if topic:  # the robots' bodies: one `taskupdate simulate` process (watched like a robot)
        procs.append(start_simulator(args, env, log_dir))
        ids = [*ids, "simulate"]
    robots = [r for r in ids if r != "simulate"]
    board = start_dashboard(args, env, log_dir) if args.dashboard else None
    from taskupdate_ros.transport.dds import DdsTransport

    t = DdsTransport("taskupdate_demo", domain_id=domain)
    tty = sys.stdout.isatty() and not args.quiet
    deadline = time.monotonic() + args.timeout
    try:
        mon = Monitor(t, args.namespace, security=security)
        inj = Injector(t, args.namespace, sender=member, security=security)

        def show() -> None:
            if not args.quiet:
                print(("\x1b[H\x1b[2J" if tty else "") + mon.render() + ("" if tty else "\n"), flush=True)

        def ready() -> bool:  # every robot past the scenario's steps, and the team admits tasks
            return all(r in mon.robots and mon.robots[r]["step"] >= after for r in robots) and inj.sequencer is not None

        while not ready():
            if (exited := _exited_robot(procs, ids, log_dir)) is not None:
                return exited
            if time.monotonic() > deadline:
                return _fail(procs, log_dir, "robots did not come up")
            t.spin(timeout=0.5)
        say(f"demo: every robot executed {after} step(s) of its current task and {inj.sequencer} leads the "
            f"team's log; injecting the new task ({len(scenario.new_task.subtasks)} sub-tasks)")
        tid, _ = inj.publish(list(scenario.new_task.subtasks), task_id=f"{scenario.name}-demo")
        last = 0.0
        while not mon.all_switched_and_complete(tid, robots):
            if time.monotonic() > deadline:
                return _fail(procs, log_dir, "timed out before every robot completed its new prefix")
            if (exited := _exited_robot(procs, ids, log_dir)) is not None:
                return exited
            t.spin(timeout=0.2)
            if time.monotonic() - last > (0.5 if tty else 2.0):
                show()
                last = time.monotonic()
        print(mon.render(), flush=True)
        a = mon.allocations[tid]
        print(f"demo: done: allocation alpha={a['alpha']} total cost {a['total_cost']} "
              f"({a['time_from_injection']:.3f} s from injection); every robot completed the prefix of its new "
              "behaviour and is cycling", flush=True)
        if board is not None:
            return _keep_running(board, procs, ids, log_dir, t)
        return 0
    except KeyboardInterrupt:
        return 0 if board is not None else 130
    finally:
        t.shutdown()
        stop_processes(procs + ([board] if board is not None else []))


def _demo_security(args: argparse.Namespace, ids: list[str], log_dir: Path, env: dict[str, str]) -> tuple[str, Any]:
    """The demo's operator and its Security (a throw-away keystore unless --keys or --insecure); ``env`` gets
    the keystore (or the insecure flag) for the processes the demo starts."""
    from taskupdate_ros.security import load_security
    from taskupdate_ros.security.keys import write_keystore

    keys_dir = args.keys
    if not args.insecure and keys_dir is None:  # throw-away keystore: robots + the demo's own operator key
        keys_dir = str(log_dir / "keys")
        bodies = [f"{r}.body" for r in ids] if args.executor == "topic" else []  # the simulator's keys
        write_keystore(keys_dir, ids, ["demo", "operator"], bodies)  # operator: the dashboard's own key
    member = "demo" if args.insecure else demo_member(keys_dir, bool(args.dashboard))
    security = load_security(member=member, keys_dir=keys_dir, insecure=args.insecure, what="demo")
    if args.insecure:
        env["TASKUPDATE_INSECURE"] = "1"
    else:
        assert keys_dir is not None
        env["TASKUPDATE_KEYS"] = keys_dir
    return member, security


def demo_member(keys_dir: str | None, dashboard: bool) -> str:
    """The operator the demo injects as: ``demo`` where the keystore has it (the throw-away one does), else the
    ``operator`` of a keystore made by `taskupdate keys init` - unless the dashboard, which signs as
    ``operator``, runs too (two processes must not sign as one member: each would look like a replay of the
    other).  A keystore that has neither is one line saying how to make one."""
    from taskupdate_ros.security.keys import KEY_SUFFIX, TEAM_FILE, Team

    if keys_dir is None:
        return "demo"  # load_security names the missing keystore
    d = Path(keys_dir)
    if not (d / TEAM_FILE).is_file():
        return "demo"  # load_security says what is missing
    team = Team.load(d / TEAM_FILE)

    def has(mid: str) -> bool:
        return team.role(mid) == "operator" and (d / f"{mid}{KEY_SUFFIX}").is_file()

    if has("demo"):
        return "demo"
    if has("operator") and not dashboard:
        return "operator"
    need = "operators 'demo' (the demo) and 'operator' (the dashboard)" if dashboard else "an operator key"
    raise TaskUpdateError(f"demo: keystore {keys_dir} has no {'demo key' if dashboard else 'operator key'}: the "
                          f"demo needs {need}; make it with `taskupdate keys init SCENARIO --out DIR"
                          f"{' --operator demo --operator operator' if dashboard else ''}`")


def start_simulator(args: argparse.Namespace, env: dict[str, str], log_dir: Path) -> subprocess.Popen:
    """`taskupdate simulate` for every robot of the scenario (same domain, keystore, namespace)."""
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "simulate", str(args.scenario), "--transport", "dds",
           "--namespace", args.namespace, "--speed", str(args.sim_speed)]
    log = open(log_path(log_dir, "simulate"), "w")  # noqa: SIM115 (closed with the process)
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    log.close()
    return proc


def start_dashboard(args: argparse.Namespace, env: dict[str, str], log_dir: Path) -> subprocess.Popen:
    """`taskupdate dashboard` beside the robots (same domain, keystore, namespace), its output in the log dir."""
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "dashboard", str(args.scenario), "--transport", "dds",
           "--namespace", args.namespace, "--port", str(args.dashboard_port), "--bind", "127.0.0.1"]
    log = open(log_dir / "dashboard.log", "w")  # noqa: SIM115 (closed with the process)
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    log.close()
    print(f"demo: dashboard on http://127.0.0.1:{args.dashboard_port}/ (log {log_dir / 'dashboard.log'})", flush=True)
    return proc


def _keep_running(board: subprocess.Popen, procs: list[subprocess.Popen], ids: list[str], log_dir: Path,
                  t: Transport) -> int:
    """After the demo, with --dashboard: the team runs on (inject more from the page) until Ctrl-C / SIGTERM."""
    import signal

    signal.signal(signal.SIGTERM, lambda *_: t.shutdown())
    print("demo: the robots keep running for the dashboard; Ctrl-C to stop", flush=True)
    while not t.is_shutdown:
        if board.poll() is not None:
            why = validation.shorten(last_error_line(log_dir / "dashboard.log"), 300)
            print(f"taskupdate: error: the dashboard exited with code {board.returncode}: {why}", file=sys.stderr,
                  flush=True)
            return 1
        if (exited := _exited_robot(procs, ids, log_dir)) is not None:
            return exited
        t.spin(timeout=0.5)
    return 0


def last_error_line(log: Path) -> str:
    """The robot's own message: the last ``taskupdate: error:`` or ERROR line of its log (else the last line)."""
    try:
        lines = [ln.strip() for ln in log.read_text(encoding="utf-8", errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "(no log)"
    for ln in reversed(lines):
        if ln.startswith("taskupdate: error: "):
            return ln.removeprefix("taskupdate: error: ")
    for ln in reversed(lines):
        if " ERROR " in ln or "Error" in ln:
            return ln
    return lines[-1] if lines else "(empty log)"


def _exited_robot(procs: list[subprocess.Popen], ids: list[str], log_dir: Path) -> int | None:
    """A robot process that exited stops the demo with its own message: one line on stderr; the exit status
    is 2 where the robot rejected its input (its status 2), else 1.  None while every robot runs."""
    for rid, p in zip(ids, procs, strict=False):
        if p.poll() is not None:
            why = validation.shorten(last_error_line(log_path(log_dir, rid)), 300)
            print(f"taskupdate: error: robot {rid} exited with code {p.returncode}: {why} (robot logs in {log_dir})",
                  file=sys.stderr, flush=True)
            return 2 if p.returncode == 2 else 1
    return None


def _fail(procs: list[subprocess.Popen], log_dir: Path, why: str) -> int:
    print(f"demo: {why}; robot logs in {log_dir}", file=sys.stderr)
    for p in procs:
        if p.poll() is not None and p.returncode:
            print(f"demo: a robot exited with code {p.returncode}", file=sys.stderr)
    return 1
