"""RclpyTransport against a stand-in for the part of rclpy's Jazzy API it uses (runs where ROS 2 is absent).

The stand-in behaves like rclpy where the transport's logic depends on it and records what the transport
did: ``rclpy.init`` takes ``-p name:=value`` overrides from ``--ros-args`` (and, like rclpy, rejects an
override of another type unless the parameter was declared with dynamic typing); a
``SingleThreadedExecutor.spin_once`` waits for a ready entity and runs at most one callback in the calling
thread, and raises ``ExternalShutdownException`` once the context is shut down (as rclpy's signal handler
does on SIGINT/SIGTERM); guard conditions are triggered from any thread and refuse once destroyed.
test_transport_rclpy.py runs the transport against the real rclpy.
"""

import enum
import importlib
import json
import signal
import sys
import threading
import time
import types
from collections import defaultdict
from pathlib import Path

import pytest
import yaml

from taskupdate_ros.transport.base import TOPIC_QOS, QosProfile


class World:
    """The stand-in's process state: one (default) context, the topic graph, what was published."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.ok = False
        self.init_args: list[str] | None = None
        self.overrides: dict[str, object] = {}
        self.subs: dict[str, list] = defaultdict(list)
        self.published: list[tuple[str, str]] = []
        self.try_shutdowns = 0
        self.nodes: list = []
        self.executors: list = []

    def shutdown_context(self) -> None:
        """What rclpy's signal handler (and rclpy.shutdown) does: shut the context down, wake executors."""
        with self.cond:
            self.ok = False
            self.cond.notify_all()

    def messages(self, suffix: str) -> list[dict]:
        return [json.loads(d) for t, d in self.published if t.endswith(suffix)]


def make_fake_rclpy(world: World) -> dict[str, types.ModuleType]:
    class InvalidHandle(Exception):
        pass

    class InvalidParameterTypeException(Exception):
        pass

    class ExternalShutdownException(Exception):
        pass

    class Enum(enum.Enum):
        pass

    qos = types.ModuleType("rclpy.qos")
    qos.HistoryPolicy = Enum("HistoryPolicy", "KEEP_LAST KEEP_ALL")
    qos.ReliabilityPolicy = Enum("ReliabilityPolicy", "RELIABLE BEST_EFFORT")
    qos.DurabilityPolicy = Enum("DurabilityPolicy", "VOLATILE TRANSIENT_LOCAL")

    class QoSProfile:
        def __init__(self, *, history, depth, reliability, durability):
            self.history, self.depth, self.reliability, self.durability = history, depth, reliability, durability

    qos.QoSProfile = QoSProfile

    class String:
        def __init__(self):
            self.data = ""

    class Logger:
        def __init__(self):
            self.lines = []

        def debug(self, m):
            self.lines.append(("debug", m))

        def info(self, m):
            self.lines.append(("info", m))

        def warning(self, m):
            self.lines.append(("warning", m))

        def error(self, m):
            self.lines.append(("error", m))

    class Publisher:
        def __init__(self, topic, qos_profile):
            self.topic, self.qos, self.destroyed = topic, qos_profile, False

        def publish(self, msg):
            with world.cond:
                if self.destroyed:
                    raise InvalidHandle("publisher destroyed")
                world.published.append((self.topic, msg.data))
                for sub in world.subs[self.topic]:
                    sub.queue.append(msg)
                world.cond.notify_all()

    class Timer:
        def __init__(self, period, cb):
            self.period, self.callback, self.due, self.cancelled = period, cb, time.monotonic() + period, False

        def cancel(self):
            self.cancelled = True

    class GuardCondition:
        def __init__(self, cb):
            self.callback, self.triggered, self.destroyed = cb, False, False

        def trigger(self):
            with world.cond:
                if self.destroyed:
                    raise InvalidHandle("guard condition destroyed")
                self.triggered = True
                world.cond.notify_all()

    class Node:
        def __init__(self, name):
            self.name, self.params, self.declared, self.logger = name, {}, [], Logger()
            self.subscriptions, self.timers, self.guards, self.publishers = [], [], [], []
            self.destroyed = 0
            self.context = types.SimpleNamespace(ok=lambda: world.ok)
            world.nodes.append(self)

        def declare_parameter(self, name, value, descriptor=None):
            v = world.overrides.get(name, value)
            if not (descriptor is not None and descriptor.dynamic_typing) and type(v) is not type(value):
                raise InvalidParameterTypeException(f"{name}: {type(v).__name__} override of a {type(value).__name__}")
            self.declared.append((name, value))
            self.params[name] = types.SimpleNamespace(value=v)

        def get_parameter(self, name):
            return self.params[name]

        def get_logger(self):
            return self.logger

        def get_clock(self):
            return types.SimpleNamespace(now=lambda: types.SimpleNamespace(nanoseconds=time.time_ns()))

        def create_publisher(self, msg_type, topic, qos_profile):
            assert msg_type is String and isinstance(qos_profile, QoSProfile)
            pub = Publisher(topic, qos_profile)
            self.publishers.append(pub)
            return pub

        def create_subscription(self, msg_type, topic, cb, qos_profile, callback_group=None):
            assert msg_type is String and isinstance(qos_profile, QoSProfile)
            sub = types.SimpleNamespace(topic=topic, queue=[], callback=cb, qos=qos_profile)
            with world.cond:
                world.subs[topic].append(sub)
            self.subscriptions.append(sub)
            return sub

        def create_timer(self, period, cb, callback_group=None):
            t = Timer(period, cb)
            self.timers.append(t)
            return t

        def create_guard_condition(self, cb, callback_group=None):
            g = GuardCondition(cb)
            self.guards.append(g)
            return g

        def destroy_node(self):
            with world.cond:
                self.destroyed += 1
                for g in self.guards:
                    g.destroyed = True
                for p in self.publishers:
                    p.destroyed = True
                for s in self.subscriptions:
                    world.subs[s.topic].remove(s)
                self.subscriptions, self.timers, self.guards = [], [], []

    class SingleThreadedExecutor:
        def __init__(self, *, context=None):
            assert context is not None and context is world.nodes[-1].context  # the node's own context
            self.nodes, self.shutdown_calls, self.callback_threads = [], 0, set()
            world.executors.append(self)

        def add_node(self, node):
            self.nodes.append(node)
            return True

        def _take_ready(self):
            """One ready entity's work, in rclpy's order (timers, subscriptions, guard conditions)."""
            now = time.monotonic()
            for node in self.nodes:
                for t in node.timers:
                    if not t.cancelled and now >= t.due:
                        t.due = max(t.due + t.period, now)
                        return t.callback
                for s in node.subscriptions:
                    if s.queue:
                        msg = s.queue.pop(0)
                        return lambda s=s, msg=msg: s.callback(msg)
                for g in node.guards:
                    if g.triggered:
                        g.triggered = False
                        return g.callback
            return None

        def spin_once(self, timeout_sec=None):
            assert self.shutdown_calls == 0, "spin_once after executor.shutdown()"
            deadline = None if timeout_sec is None or timeout_sec < 0 else time.monotonic() + timeout_sec
            with world.cond:
                while True:
                    if not world.ok:
                        raise ExternalShutdownException()
                    work = self._take_ready()
                    if work is not None:
                        break
                    now = time.monotonic()
                    wait = None if deadline is None else deadline - now
                    if wait is not None and wait <= 0:
                        return
                    dues = [t.due - now for n in self.nodes for t in n.timers if not t.cancelled]
                    if dues:
                        wait = max(0.0, min(dues + ([wait] if wait is not None else [])))
                    world.cond.wait(wait)
            self.callback_threads.add(threading.get_ident())
            work()  # outside the lock, in the thread that called spin_once

        def shutdown(self, timeout_sec=None):
            self.shutdown_calls += 1
            return True

    def init(args=None):
        if world.ok:
            raise RuntimeError("Context.init() must only be called once")
        world.init_args = args
        toks = list(args or [])
        ros = toks[toks.index("--ros-args") + 1:] if "--ros-args" in toks else []
        for flag, value in zip(ros, ros[1:], strict=False):
            if flag == "-p":
                name, _, raw = value.partition(":=")
                world.overrides[name] = yaml.safe_load(raw)
        world.ok = True

    def try_shutdown():
        world.try_shutdowns += 1
        world.shutdown_context()

    rclpy = types.ModuleType("rclpy")
    rclpy.init, rclpy.ok, rclpy.try_shutdown = init, lambda: world.ok, try_shutdown
    node_mod = types.ModuleType("rclpy.node")
    node_mod.Node = Node
    ex = types.ModuleType("rclpy.executors")
    ex.SingleThreadedExecutor, ex.ExternalShutdownException = SingleThreadedExecutor, ExternalShutdownException
    rcl = types.ModuleType("rcl_interfaces")
    rcl_msg = types.ModuleType("rcl_interfaces.msg")
    rcl_msg.ParameterDescriptor = lambda dynamic_typing=False: types.SimpleNamespace(dynamic_typing=dynamic_typing)
    std = types.ModuleType("std_msgs")
    std_msg = types.ModuleType("std_msgs.msg")
    std_msg.String = String
    return {"rclpy": rclpy, "rclpy.node": node_mod, "rclpy.executors": ex, "rclpy.qos": qos, "std_msgs": std,
            "std_msgs.msg": std_msg, "rcl_interfaces": rcl, "rcl_interfaces.msg": rcl_msg}


@pytest.fixture
def fake_rclpy(monkeypatch):
    world = World()
    for k, v in make_fake_rclpy(world).items():
        monkeypatch.setitem(sys.modules, k, v)
    monkeypatch.delitem(sys.modules, "taskupdate_ros.transport.rclpy_transport", raising=False)
    mod = importlib.import_module("taskupdate_ros.transport.rclpy_transport")
    yield mod, world
    sys.modules.pop("taskupdate_ros.transport.rclpy_transport", None)


def spin_in_thread(t, **kw):
    """Run ``t.spin(**kw)`` on a fresh thread; returns (thread, result dict with 'value' and 'thread')."""
    out: dict = {}

    def run():
        out["thread"] = threading.get_ident()
        try:
            out["value"] = t.spin(**kw)
        except BaseException as exc:  # noqa: BLE001 (reported to the test)
            out["error"] = exc

    th = threading.Thread(target=run)
    th.start()
    return th, out


def test_node_name_init_args_parameters_qos_and_logging(fake_rclpy):
    mod, world = fake_rclpy
    assert mod.ros_node_name("taskupdate_robot-1.a") == "taskupdate_robot_1_a" and mod.ros_node_name("1x") == "_1x"
    argv = ["robot_node", "--ros-args", "-p", "robot_id:=robot7", "-p", "step_period:=1"]
    t = mod.RclpyTransport("tu_a", ros_args=argv, parameters={"robot_id": "", "step_period": 0.2, "mode": "token"})
    assert world.init_args == argv and t.node.name == "tu_a"
    # declared with the given defaults; the int override of a float default is accepted (dynamic typing)
    assert t.node.declared == [("robot_id", ""), ("step_period", 0.2), ("mode", "token")]
    assert (t.parameter("robot_id"), t.parameter("step_period"), t.parameter("mode")) == ("robot7", 1, "token")
    for name, prof in TOPIC_QOS.items():
        t.advertise(f"/tu/{name}")
        t.subscribe(f"/tu/{name}", lambda d: None)
        for ros in (t.node.publishers[-1].qos, t.node.subscriptions[-1].qos):
            assert ros.history.name == "KEEP_LAST" and ros.depth == prof.depth
            assert ros.reliability.name == prof.reliability.upper()
            assert ros.durability.name == prof.durability.upper()
    t.subscribe("/tu/other", lambda d: None, QosProfile("best_effort", "volatile", 3))
    ros = t.node.subscriptions[-1].qos
    assert (ros.reliability.name, ros.durability.name, ros.depth) == ("BEST_EFFORT", "VOLATILE", 3)
    t.logger.info("hello")
    t.logger.warning("careful")
    t.logger.error("broken")
    t.logger.debug("noise")  # below the transport's INFO level
    assert t.node.logger.lines == [("info", "hello"), ("warning", "careful"), ("error", "broken")]
    t.shutdown()


def test_pubsub_timers_call_soon_workers_and_failing_callbacks(fake_rclpy):
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a")
    got, ticks, done, order = [], [], [], []

    def on_msg(d):
        if d == "bad":
            raise ValueError("bad message")
        got.append(d)

    t.subscribe("/tu/allocation", on_msg)
    t.publish("/tu/allocation", "bad")  # logged, the loop goes on
    t.publish("/tu/allocation", "hello")
    timer = t.create_timer(0.02, lambda: ticks.append(1))
    t.call_soon(lambda: order.append("soon"))
    t.run_in_worker(lambda: time.sleep(0.1) or 5, lambda r, e: done.append((r, e)))
    t.run_in_worker(lambda: 1 / 0, lambda r, e: done.append((r, type(e).__name__)))
    assert t.spin(until=lambda: len(done) == 2 and len(ticks) >= 3, timeout=5)
    assert got == ["hello"] and order == ["soon"] and done == [(None, "ZeroDivisionError"), (5, None)]
    assert any(level == "error" and "callback failed" in m and "bad message" in m for level, m in t.node.logger.lines)
    timer.cancel()
    n = len(ticks)
    assert t.spin(timeout=0.1) is False and len(ticks) == n  # a cancelled timer stays quiet
    assert world.published == [("/tu/allocation", "bad"), ("/tu/allocation", "hello")]
    t.shutdown()
    assert world.try_shutdowns == 1 and not world.ok and t.is_shutdown and t.node.destroyed == 1
    assert t.spin(timeout=0.1) is False


def test_until_and_every_callback_run_on_the_spinning_thread_one_at_a_time(fake_rclpy):
    """Subscriptions, timers, call_soon, worker results and ``until`` share the thread calling spin (here
    not the main thread), never overlap, while other threads publish and call call_soon meanwhile."""
    mod, _ = fake_rclpy
    t = mod.RclpyTransport("tu_a")
    active, overlaps, threads = [0], [], defaultdict(set)

    def enter(kind):
        threads[kind].add(threading.get_ident())
        active[0] += 1
        if active[0] > 1:
            overlaps.append(kind)

    def leave():
        active[0] -= 1

    def slow(kind):
        def cb(*_):
            enter(kind)
            time.sleep(0.001)
            leave()
        return cb

    got, done, until_calls = [], [], [0]

    def on_msg(d):
        enter("sub")
        got.append(d)
        time.sleep(0.001)
        leave()

    def job():
        threads["worker job"].add(threading.get_ident())
        time.sleep(0.05)
        return 1

    def on_done(r, e):
        enter("worker result")
        done.append(r)
        leave()

    def until():
        enter("until")
        until_calls[0] += 1
        try:
            return len(done) == 3 and len(got) >= 30 and bool(threads["timer"]) and bool(threads["soon"])
        finally:
            leave()

    t.subscribe("/tu/token", on_msg)
    t.create_timer(0.005, slow("timer"))
    for _ in range(3):
        t.run_in_worker(job, on_done)
    stop = threading.Event()

    def feeder():
        for i in range(300):
            if stop.is_set():
                return
            t.publish("/tu/token", f"m{i}")
            t.call_soon(slow("soon"))
            time.sleep(0.001)

    fd = threading.Thread(target=feeder)
    sp, out = spin_in_thread(t, until=until, timeout=10)
    fd.start()
    sp.join(15)
    stop.set()
    fd.join()
    t.shutdown()
    assert out.get("value") is True, out
    assert overlaps == [] and until_calls[0] > 1
    for kind in ("sub", "timer", "soon", "worker result", "until"):
        assert threads[kind] == {out["thread"]}, kind
    assert out["thread"] not in threads["worker job"] and threading.get_ident() not in threads["until"]
    assert t._executor.callback_threads == {out["thread"]}


def test_external_shutdown_ends_spin_cleanly(fake_rclpy):
    """SIGTERM/SIGINT under rclpy: its handler shuts the context down; spin_once raises
    ExternalShutdownException, spin returns False and the transport is released, no signal handler of ours."""
    mod, world = fake_rclpy
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    t = mod.RclpyTransport("tu_a")
    assert t.handles_signals
    ticks = []
    t.create_timer(0.01, lambda: ticks.append(1))
    threading.Timer(0.2, world.shutdown_context).start()
    start = time.monotonic()
    assert t.spin(timeout=10) is False
    assert time.monotonic() - start < 2 and ticks
    assert t.is_shutdown and t.node.destroyed == 1 and t._executor.shutdown_calls == 1
    t.publish("/tu/token", "late")  # dropped, no error (the fake's publisher refuses once destroyed)
    t.call_soon(lambda: None)  # the guard condition is gone: no error either
    t.run_in_worker(lambda: 1, lambda r, e: None)
    t.shutdown()
    assert t.node.destroyed == 1 and t._executor.shutdown_calls == 1 and world.try_shutdowns == 1
    assert t.spin(timeout=0.1) is False
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers
    assert world.published == []


def test_context_down_before_spin_counts_as_external_shutdown(fake_rclpy):
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a")
    world.shutdown_context()
    assert t.spin(until=lambda: False, timeout=5) is False and t.is_shutdown and t.node.destroyed == 1


def test_keyboard_interrupt_releases_and_propagates(fake_rclpy):
    """Ctrl-C: Python's SIGINT handler (chained by rclpy's) raises KeyboardInterrupt in the spinning thread."""
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a")

    def interrupted():
        raise KeyboardInterrupt

    t.call_soon(interrupted)
    with pytest.raises(KeyboardInterrupt):
        t.spin(timeout=5)
    assert t.is_shutdown and t.node.destroyed == 1 and world.try_shutdowns == 1
    t.shutdown()
    assert t.node.destroyed == 1


def test_shutdown_from_a_callback_or_another_thread_ends_spin(fake_rclpy):
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a")
    seen = []

    def stop_now():
        t.shutdown()
        seen.append(t.node.destroyed)  # still alive: the callback is running on it

    t.create_timer(0.02, stop_now)
    assert t.spin(timeout=5) is False
    assert seen == [0] and t.node.destroyed == 1 and t.is_shutdown

    u = mod.RclpyTransport("tu_b")  # a fresh context: t released the first one
    threading.Timer(0.1, u.shutdown).start()
    start = time.monotonic()
    assert u.spin(timeout=10) is False and time.monotonic() - start < 2
    assert u.node.destroyed == 1 and world.try_shutdowns == 2


def test_a_transport_that_joined_the_context_leaves_it_up(fake_rclpy):
    mod, world = fake_rclpy
    a = mod.RclpyTransport("tu_a")
    b = mod.RclpyTransport("tu_b")  # rclpy.ok() already: no second rclpy.init
    got = []
    b.subscribe("/tu/token", got.append)
    a.publish("/tu/token", "x")
    assert b.spin(until=lambda: got == ["x"], timeout=5)
    b.shutdown()
    assert world.ok and world.try_shutdowns == 0 and b.node.destroyed == 1
    a.shutdown()
    assert not world.ok and world.try_shutdowns == 1


def test_robot_cmd_reads_ros_parameters(fake_rclpy, monkeypatch):
    """`ros2 run taskupdate_ros robot_node --ros-args -p ...`: the command line gives the declared defaults,
    ROS parameters fill in (or override) them, and the robot runs with the values read back from the node."""
    from taskupdate_ros.cli import main as cli_main

    _, world = fake_rclpy
    monkeypatch.setattr(cli_main, "ROS_ARGV", None)
    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    sigterm = signal.getsignal(signal.SIGTERM)
    rc = cli_main.main(["robot", "--duration", "0.5", "--transport", "rclpy", "--mode", "token+optimal",
                        "--namespace", "/tu_params", "--ros-args", "-p", "robot_id:=robot2",
                        "-p", "scenario:=config/paper_example.yaml", "-p", "step_period:=0.05"])
    assert rc == 0
    node = world.nodes[0]
    declared = dict(node.declared)
    assert declared["robot_id"] == "" and declared["scenario"] == "" and declared["step_period"] == 0.2
    assert declared["mode"] == "token+optimal" and declared["namespace"] == "/tu_params"
    assert {"wait_at_step", "liveness_timeout", "token_retry", "stall_timeout", "startup_grace"} <= set(declared)
    states = world.messages("/tu_params/robot_state")
    # one heartbeat a step: about 10 in 0.5 s at the overriding 0.05 s (2-3 at the declared 0.2 s)
    assert len(states) >= 6 and {s["robot"] for s in states} == {"robot2"}
    assert node.destroyed == 1 and not world.ok
    assert signal.getsignal(signal.SIGTERM) == sigterm  # rclpy's SIGTERM handling is left alone


def test_launch_file_declares_the_robot_parameters():
    """The launch file itself needs ROS 2 to run; here: it parses and passes every node parameter."""
    import ast

    src = (Path(__file__).resolve().parents[1] / "launch" / "paper_example.launch.py").read_text()
    ast.parse(src)
    for name in ("robot_id", "scenario", "namespace", "step_period", "mode", "wait_at_step", "robot_node"):
        assert f'"{name}"' in src
