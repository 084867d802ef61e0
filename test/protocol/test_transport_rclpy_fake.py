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
import os
import signal
import sys
import threading
import time
import types
from collections import defaultdict
from pathlib import Path

import pytest
import yaml

from taskupdate_ros.kinds import KINDS
from taskupdate_ros.transport.base import QosProfile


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
        self.remap_ns: str | None = None
        self.marker_array = None
        self.signal_options = None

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

    class InvalidParameterValueException(Exception):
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
                world.published.append((self.topic, getattr(msg, "data", msg)))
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

    class SetParametersResult:
        def __init__(self, successful=False, reason=""):
            self.successful, self.reason = successful, reason

    class Node:
        def __init__(self, name, *, namespace=None):
            self.name, self.params, self.declared, self.logger = name, {}, [], Logger()
            self.namespace = world.remap_ns or namespace or "/"  # rcl: a __ns remap overrides the code's
            self.descriptors, self.on_set = {}, []
            self.subscriptions, self.timers, self.guards, self.publishers = [], [], [], []
            self.destroyed = 0
            self.context = types.SimpleNamespace(ok=lambda: world.ok)
            world.nodes.append(self)

        def declare_parameter(self, name, value, descriptor=None):
            v = world.overrides.get(name, value)
            if not (descriptor is not None and descriptor.dynamic_typing) and type(v) is not type(value):
                raise InvalidParameterTypeException(f"{name}: {type(v).__name__} override of a {type(value).__name__}")
            if descriptor is not None and not self._in_range(descriptor, v):
                raise InvalidParameterValueException(f"{name}: {v!r} is out of range")
            self.declared.append((name, value))
            self.descriptors[name] = descriptor
            self.params[name] = types.SimpleNamespace(value=v)

        @staticmethod
        def _in_range(d, v):
            for r in list(getattr(d, "floating_point_range", [])) + list(getattr(d, "integer_range", [])):
                if not r.from_value <= v <= r.to_value:
                    return False
            return True

        def add_on_set_parameters_callback(self, cb):
            self.on_set.append(cb)

        def set_parameters(self, params):
            """rclpy's order: read-only, type and range from the descriptor, then the on-set callbacks."""
            results = []
            for p in params:
                d, old = self.descriptors.get(p.name), self.params.get(p.name)
                if d is not None and d.read_only:
                    results.append(SetParametersResult(successful=False,
                                                       reason=f"Trying to set a read-only parameter: {p.name}."))
                    continue
                if old is not None and type(p.value) is not type(old.value):
                    results.append(SetParametersResult(successful=False, reason="Wrong parameter type"))
                    continue
                if d is not None and not self._in_range(d, p.value):
                    results.append(SetParametersResult(successful=False, reason="Parameter value out of range"))
                    continue
                res = SetParametersResult(successful=True)
                for cb in self.on_set:
                    res = cb([p])
                    if not res.successful:
                        break
                if res.successful:
                    self.params[p.name] = types.SimpleNamespace(value=p.value)
                results.append(res)
            return results

        def get_namespace(self):
            return self.namespace

        def _resolve(self, topic):
            return topic if topic.startswith("/") else self.namespace.rstrip("/") + "/" + topic

        def get_parameter(self, name):
            return self.params[name]

        def get_logger(self):
            return self.logger

        def get_clock(self):
            return types.SimpleNamespace(now=lambda: types.SimpleNamespace(nanoseconds=time.time_ns(),
                                                                           to_msg=lambda: "STAMP"))

        def create_publisher(self, msg_type, topic, qos_profile):
            assert msg_type is String and isinstance(qos_profile, QoSProfile) or msg_type is world.marker_array
            self.created_names = getattr(self, "created_names", []) + [topic]
            pub = Publisher(self._resolve(topic), qos_profile)
            self.publishers.append(pub)
            return pub

        def create_subscription(self, msg_type, topic, cb, qos_profile, callback_group=None):
            assert msg_type is String and isinstance(qos_profile, QoSProfile)
            topic = self._resolve(topic)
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

    def init(args=None, signal_handler_options=None):
        if world.ok:
            raise RuntimeError("Context.init() must only be called once")
        world.init_args = args
        world.signal_options = signal_handler_options
        world.remap_ns, world.overrides = None, {}
        toks = list(args or [])
        ros = toks[toks.index("--ros-args") + 1:] if "--ros-args" in toks else []
        for flag, value in zip(ros, ros[1:], strict=False):
            if flag == "-p":
                name, _, raw = value.partition(":=")
                world.overrides[name] = yaml.safe_load(raw)
            elif flag == "-r" and value.startswith("__ns:="):
                world.remap_ns = value.split(":=", 1)[1]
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
    rcl_msg.ParameterDescriptor = lambda dynamic_typing=False, **kw: types.SimpleNamespace(
        dynamic_typing=dynamic_typing, floating_point_range=[], integer_range=[], additional_constraints="",
        **{"read_only": False, "description": "", "name": "", **kw})
    rcl_msg.FloatingPointRange = lambda **kw: types.SimpleNamespace(**kw)
    rcl_msg.IntegerRange = lambda **kw: types.SimpleNamespace(**kw)
    rcl_msg.SetParametersResult = SetParametersResult
    sig = types.ModuleType("rclpy.signals")
    sig.SignalHandlerOptions = Enum("SignalHandlerOptions", "NO SIGINT SIGTERM ALL")
    std = types.ModuleType("std_msgs")
    std_msg = types.ModuleType("std_msgs.msg")
    std_msg.String = String
    return {"rclpy": rclpy, "rclpy.node": node_mod, "rclpy.signals": sig, "rclpy.executors": ex, "rclpy.qos": qos,
            "std_msgs": std,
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


def test_node_name_init_args_typed_parameters_qos_and_logging(fake_rclpy):
    from taskupdate_ros.nodes import ros_params

    mod, world = fake_rclpy
    assert mod.ros_node_name("taskupdate_robot-1.a") == "taskupdate_robot_1_a" and mod.ros_node_name("1x") == "_1x"
    argv = ["robot_node", "--ros-args", "-p", "robot_id:=robot7", "-p", "step_period:=0.5"]
    t = mod.RclpyTransport("tu_a", ros_args=argv)
    assert world.init_args == argv and t.node.name == "tu_a"
    assert world.signal_options.name == "NO"  # rclpy installs no handlers: the transport's own do
    values = t.declare_parameters(ros_params.ROBOT_PARAMS, lambda c: None, lambda c: None)
    assert [n for n, _ in t.node.declared] == [p.name for p in ros_params.ROBOT_PARAMS]
    assert values["robot_id"] == "robot7" and values["step_period"] == 0.5 and values["mode"] == "token+optimal"
    d = t.node.descriptors
    assert d["robot_id"].read_only and d["scenario"].read_only and d["namespace"].read_only and d["keys"].read_only
    assert not d["step_period"].read_only and not d["mode"].read_only
    assert "heartbeat" in d["step_period"].description and "token+optimal" in d["mode"].additional_constraints
    # the range in words, not a floating_point_range: rclpy would refuse in its own words before our callback
    assert d["step_period"].additional_constraints == "in [0.001, 60]" and not d["step_period"].floating_point_range
    assert d["wait_at_step"].additional_constraints == "in [-1, 1000000]" and not d["wait_at_step"].integer_range
    t.shutdown()


def test_a_wrong_type_or_out_of_range_override_is_one_line(fake_rclpy):
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.nodes import ros_params

    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a", ros_args=["x", "--ros-args", "-p", "step_period:=1"])
    with pytest.raises(TaskUpdateError, match=r"ROS parameter step_period: .*\(write a double, e.g. 1.0\)"):
        t.declare_parameters(ros_params.ROBOT_PARAMS, lambda c: None, lambda c: None)
    t.shutdown()
    u = mod.RclpyTransport("tu_b", ros_args=["x", "--ros-args", "-p", "step_period:=100.0"])
    values = u.declare_parameters(ros_params.ROBOT_PARAMS, lambda c: None, lambda c: None)
    u.shutdown()  # out of range: the node's start-up check refuses it, in the words of `--step-period 100`
    assert ros_params.refusal(values, ros_params.defaults(), starting=True) == _flag_refusal("--step-period", "100")


def test_topics_are_relative_to_the_node_namespace_and_follow_a_ns_remap(fake_rclpy):
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a", ros_args=["x", "--ros-args", "-r", "__ns:=/team2"])
    assert t.topic_namespace() == "/team2"
    t.advertise("/team2/token")
    t.subscribe("/team2/allocation", lambda d: None)
    t.advertise("/elsewhere/token")
    assert t.node.created_names == ["token", "/elsewhere/token"]  # relative: ROS resolves and remaps it
    assert t.node.subscriptions[-1].topic == "/team2/allocation"
    t.shutdown()
    u = mod.RclpyTransport("tu_b")
    assert u.topic_namespace() == "/taskupdate"  # the default namespace
    u.shutdown()


def test_qos_and_logging(fake_rclpy):
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a")
    for kind in KINDS.values():
        prof = kind.qos
        t.advertise(kind.topic_in("/tu", "r1" if kind.per_robot else None))
        t.subscribe(kind.topic_in("/tu", "r1" if kind.per_robot else None), lambda d: None)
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


def _record_ticks(monkeypatch):
    """The wall-clock times of the robot nodes' steps (RobotNode._tick)."""
    from taskupdate_ros.nodes.robot import RobotNode

    ticks: list[float] = []
    real_tick = RobotNode._tick

    def tick(node):
        ticks.append(time.time())
        real_tick(node)

    monkeypatch.setattr(RobotNode, "_tick", tick)
    return ticks


def test_robot_cmd_reads_ros_parameters(fake_rclpy, monkeypatch):
    """`ros2 run taskupdate_ros robot_node --ros-args -p ...`: the command line gives the declared defaults,
    ROS parameters fill in (or override) them, and the robot runs with the values read back from the node."""
    from taskupdate_ros.cli import main as cli_main

    _, world = fake_rclpy
    monkeypatch.setattr(cli_main, "ROS_ARGV", None)
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    ticks = _record_ticks(monkeypatch)
    sigterm = signal.getsignal(signal.SIGTERM)
    rc = cli_main.main(["robot", "--duration", "0.5", "--transport", "rclpy", "--mode", "token+optimal",
                        "--namespace", "/tu_params", "--ros-args", "-p", "robot_id:=robot2",
                        "-p", "scenario:=config/paper_example.yaml", "-p", "step_period:=0.05"])
    assert rc == 0
    node = world.nodes[0]
    assert node.name == "taskupdate_robot2" and node.namespace == "/taskupdate"  # unique name from -p robot_id
    declared = dict(node.declared)
    assert declared["robot_id"] == "" and declared["scenario"] == "" and declared["step_period"] == 0.2
    assert declared["mode"] == "token+optimal" and declared["namespace"] == "/tu_params"
    assert {"wait_at_step", "liveness_timeout", "token_retry", "stall_timeout", "startup_grace"} <= set(declared)
    states = world.messages("/tu_params/robot_state")
    # one step every step period: about 10 in 0.5 s at the overriding 0.05 s (2-3 at the declared 0.2 s); an
    # unchanged heartbeat goes out every quiet_beat only (nodes/heartbeat.py)
    assert len(ticks) >= 6 and states and {s["robot"] for s in states} == {"robot2"}
    assert node.destroyed == 1 and not world.ok
    assert signal.getsignal(signal.SIGTERM) == sigterm  # rclpy's SIGTERM handling is left alone


@pytest.fixture
def recorded_signals():
    """SIGINT/SIGTERM go to a recorder while the test runs (never to pytest's or the default handler)."""
    got: list[int] = []
    old = {sig: signal.signal(sig, lambda n, f: got.append(n)) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield got
    for sig, h in old.items():
        signal.signal(sig, h)


class SignalSender:
    """The threads of one test that signal this process later (a Ctrl-C, ``ros2 launch``'s SIGINT then SIGTERM):
    :meth:`close` (the fixture's finalizer, whatever the test's outcome) cancels those not sent yet and joins
    every one, so no signal outlives its test (one sent after a test that failed or ended early landed in a later
    test of the pytest worker, as a KeyboardInterrupt)."""

    def __init__(self) -> None:
        self.stop = threading.Event()  # set at the end of the test: nothing is sent after it
        self.threads: list[threading.Thread] = []

    def kill(self, *signals: int) -> None:
        """Send ``signals`` to this process now, unless the test is over."""
        for sig in signals:
            if not self.stop.is_set():
                os.kill(os.getpid(), sig)

    def sleep(self, seconds: float) -> bool:
        """Wait (a sender thread); False once the test is over (the thread should return)."""
        return not self.stop.wait(seconds)

    def later(self, delay: float, *signals: int, after=None, within: float = 30.0) -> None:
        """``signals`` (default SIGINT then SIGTERM, as under ros2 launch) ``delay`` seconds after ``after()`` is
        true (polled; None: from now; at most ``within`` seconds of waiting for it)."""
        def run() -> None:
            end = time.monotonic() + within
            while after is not None and not after() and time.monotonic() < end:
                if not self.sleep(0.02):
                    return
            if self.sleep(delay):
                self.kill(*(signals or (signal.SIGINT, signal.SIGTERM)))

        self.thread(run)

    def thread(self, target) -> threading.Thread:
        th = threading.Thread(target=target, daemon=True)
        self.threads.append(th)
        th.start()
        return th

    def close(self, timeout: float = 30.0) -> None:
        self.stop.set()  # (a thread started from now on returns at once)
        end = time.monotonic() + timeout
        i = 0
        while i < len(self.threads):  # (one may start another: the list grows while it is walked)
            self.threads[i].join(max(0.0, end - time.monotonic()))
            i += 1
        assert not [th for th in self.threads if th.is_alive()], "a signalling thread outlived its test"


@pytest.fixture
def signals_later(recorded_signals):
    """A :class:`SignalSender` whose threads are over before ``recorded_signals`` puts pytest's handlers back."""
    sender = SignalSender()
    yield sender
    sender.close()


def test_a_signal_scheduled_by_a_failing_test_never_reaches_the_next_test(tmp_path):
    """Two tests in a pytest subprocess: the first schedules a SIGINT (signals_later) and fails at once; the second
    (no signal fixture: pytest's own handler) runs past the signal's time: it passes, not interrupted (before the
    fixture, the first test's timer thread interrupted it: a KeyboardInterrupt, the session stopped)."""
    import subprocess

    (tmp_path / "test_inner.py").write_text(
        "import signal, time\n"
        "from test_transport_rclpy_fake import recorded_signals, signals_later  # noqa: F401\n"
        "def test_fails_before_its_signal(signals_later):\n"
        "    signals_later.later(0.3, signal.SIGINT)\n"
        "    assert False, 'fails at once'\n"
        "def test_next():\n"
        "    time.sleep(2.0)\n")
    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here), str(here.parent)])}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                           "test_inner.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert "1 failed, 1 passed" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "KeyboardInterrupt" not in proc.stdout


def test_sigint_and_sigterm_in_quick_succession_end_spin_once_no_publish_after(fake_rclpy, recorded_signals,
                                                                             signals_later):
    mod, world = fake_rclpy
    recorder = signal.getsignal(signal.SIGINT)
    t = mod.RclpyTransport("tu_a")
    assert signal.getsignal(signal.SIGINT) == t._on_signal and signal.getsignal(signal.SIGTERM) == t._on_signal
    t.create_timer(0.01, lambda: t.publish("/taskupdate/robot_state", "beat"))
    signals_later.later(0.3)
    start = time.monotonic()
    assert t.spin(timeout=10) is False  # no KeyboardInterrupt: the transport's handler ended spin
    assert time.monotonic() - start < 2 and t.is_shutdown and t.node.destroyed == 1 and world.try_shutdowns == 1
    n = len(world.published)
    assert n >= 5
    t.publish("/taskupdate/robot_state", "late")
    assert len(world.published) == n  # nothing after shutdown began
    # signalled: the process is on its way out, so the handlers stay the transport's (a repeated SIGINT of
    # ros2 launch must be a no-op, not the old handler: rclpy_transport._restore_signal_handlers)
    assert signal.getsignal(signal.SIGINT) == t._on_signal != recorder
    assert recorded_signals == []  # both signals were the transport's


def test_robot_node_exits_0_without_traceback_on_sigint_and_sigterm(fake_rclpy, signals_later, monkeypatch,
                                                                     capfd):
    from taskupdate_ros.cli import main as cli_main

    _, world = fake_rclpy
    monkeypatch.setattr(cli_main, "ROS_ARGV", None)
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    # (once the node has published: 1 s from the start was not always enough for its first heartbeat under -n 2)
    signals_later.later(0.5, after=lambda: bool(world.messages("/taskupdate/robot_state")))
    start = time.monotonic()
    rc = cli_main.main(["robot", "--transport", "rclpy", "--robot-id", "robot1", "--scenario",
                        "config/paper_example.yaml", "--step-period", "0.05"])
    assert rc == 0 and time.monotonic() - start < 10
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert world.messages("/taskupdate/robot_state") and world.nodes[0].destroyed == 1 and not world.ok


def _flag_refusal(flag, text):
    """What `taskupdate robot FLAG TEXT` says is wrong with the value (argparse's "argument FLAG: " stripped)."""
    import argparse

    from taskupdate_ros.cli import robot_cmd

    p = argparse.ArgumentParser(exit_on_error=False)
    robot_cmd.add_arguments(p)
    with pytest.raises(argparse.ArgumentError) as err:
        p.parse_args([flag, text])
    return str(err.value).removeprefix(f"argument {flag}: ")


def test_parameters_set_live_or_refused_with_a_reason(fake_rclpy, monkeypatch, signals_later):
    """`ros2 param set`: step_period changes the heartbeat rate of the running node, a queue bound the
    sequencer's limits, a budget the planner's; read-only identity, a bad mode or an invalid period are refused
    with a reason and change nothing."""
    from taskupdate_ros.cli import main as cli_main

    _, world = fake_rclpy
    monkeypatch.setattr(cli_main, "ROS_ARGV", None)
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    results: dict[str, object] = {}
    marks: dict[str, float] = {}

    def set_(name, value):
        node = world.nodes[0]
        (res,) = node.set_parameters([types.SimpleNamespace(name=name, value=value)])
        key = name
        while key in results:
            key += "2"
        results[key] = res

    ticks = _record_ticks(monkeypatch)

    def later():
        deadline = time.monotonic() + 30
        while len(ticks) < 10 and time.monotonic() < deadline:
            if not signals_later.sleep(0.05):  # the node is up and stepping at 0.05 s
                return  # (the test is over)
        world.nodes[0].params["use_sim_time"] = types.SimpleNamespace(value=False)  # rclpy declares it itself
        set_("use_sim_time", True)
        set_("robot_id", "robot9")
        set_("mode", "bogus")
        set_("liveness_timeout", -0.5)
        set_("step_period", "not_a_number")
        set_("step_period", 100.0)  # out of range: refused in the parameter's own words, as the flag is
        set_("event_rate", 0.05)
        marks["set"] = time.time()
        set_("step_period", 0.4)
        set_("mode", "token+optimal")
        set_("max_queued_per_operator", 3)  # read-only: the ledger every robot runs applies it
        set_("max_joint_states", 5)  # a budget: the next tables the planner computes
        if signals_later.sleep(2.5):
            signals_later.kill(signal.SIGINT)  # Ctrl-C ends the node

    from taskupdate_ros.nodes.robot import RobotNode

    limits_set, nodes = [], []
    real_retune = RobotNode.retune

    def retune(node, config=None, mode=None):
        real_retune(node, config, mode)
        limits_set.append(node.order.limits)
        nodes.append(node)

    monkeypatch.setattr(RobotNode, "retune", retune)
    signals_later.thread(later)
    rc = cli_main.main(["robot", "--duration", "60", "--transport", "rclpy", "--ros-args", "-p", "robot_id:=robot2",
                        "-p", "scenario:=config/paper_example.yaml", "-p", "step_period:=0.05"])
    assert rc == 0
    reasons = {k: (r.successful, r.reason) for k, r in results.items()}
    assert reasons["robot_id"] == (False, "Trying to set a read-only parameter: robot_id.")
    assert reasons["mode"] == (False, "mode must be one of token, token+optimal, got 'bogus'")
    assert reasons["liveness_timeout"] == (False, "liveness_timeout must be positive (or -1 for the default), got -0.5")
    assert reasons["step_period"][0] is False
    assert reasons["step_period2"] == (False, _flag_refusal("--step-period", "100.0"))
    assert reasons["step_period2"][1] == "step_period must be in [0.001, 60], got 100.0"
    assert reasons["event_rate"] == (False, _flag_refusal("--event-rate", "0.05"))
    assert reasons["step_period22"] == (True, "") and reasons["mode2"] == (True, "")
    assert reasons["use_sim_time"] == (True, "")  # not ours: left to rclpy
    assert reasons["max_queued_per_operator"][0] is False and "read-only" in reasons["max_queued_per_operator"][1]
    assert reasons["max_joint_states"] == (True, "")
    assert nodes and nodes[-1].planner.budget.joint_states == 5
    assert limits_set and limits_set[-1].per_operator == 32 and limits_set[-1].total == 128  # unchanged
    params = world.nodes[0].params
    assert params["step_period"].value == 0.4 and params["robot_id"].value == "robot2"
    assert params["liveness_timeout"].value == -1.0 and params["mode"].value == "token+optimal"
    stamps = list(ticks)  # (the steps: an unchanged heartbeat goes out every quiet_beat only)
    before = [b - a for a, b in zip(stamps, stamps[1:], strict=False) if b < marks["set"]]
    after = [b - a for a, b in zip(stamps, stamps[1:], strict=False) if a > marks["set"] + 0.5]
    assert len(before) >= 8 and sorted(before)[len(before) // 2] <= 0.2  # ~0.05 s apart
    assert len(after) >= 2 and min(after) >= 0.3  # 0.4 s apart once set


def test_viz_node_publishes_marker_arrays_of_the_team(fake_rclpy, signals_later, monkeypatch):
    """`ros2 run taskupdate_ros viz -p scenario:=...`: MarkerArray on <namespace>/markers, robots drawn where
    their robot_state says, its plan as line strips; the scenario parameter is required (one line, exit 2)."""
    from test_viz_markers import MarkerArray, RosMarker, V

    from taskupdate_ros.cli import viz_node
    from taskupdate_ros.nodes import messages

    _, world = fake_rclpy
    world.marker_array = MarkerArray
    vis, geo = types.ModuleType("visualization_msgs"), types.ModuleType("geometry_msgs")
    vis_msg, geo_msg = types.ModuleType("visualization_msgs.msg"), types.ModuleType("geometry_msgs.msg")
    vis_msg.Marker, vis_msg.MarkerArray, geo_msg.Point = RosMarker, MarkerArray, lambda: V(x=0.0, y=0.0, z=0.0)
    for k, v in {"visualization_msgs": vis, "visualization_msgs.msg": vis_msg, "geometry_msgs": geo,
                 "geometry_msgs.msg": geo_msg}.items():
        monkeypatch.setitem(sys.modules, k, v)
    five = Path(__file__).resolve().parents[2] / "config" / "five_robots.yaml"
    assert viz_node.main(["viz"]) == 2  # no scenario
    state = messages.make("robot_state", "lifter", time.time(), robot="lifter", status="executing", task_id=None,
                          step=3, region="aisle2", actions=[], buchi_state=[], plan={"prefix": ["aisle1", "aisle2"],
                          "cycle": ["aisle2"]}, phase="prefix", progress={"index": 1, "prefix_len": 2, "cycle_len": 1},
                          prefix_complete=False, assigned=[], satisfied=[], tables_ready=False, token=None, queued=[],
                          boot=1.0, allocated=[])

    def feed():
        if not signals_later.sleep(0.3):
            return
        with world.cond:
            for sub in world.subs["/team2/robot_state"]:
                sub.queue.append(types.SimpleNamespace(data=messages.encode("robot_state", state)))
            world.cond.notify_all()
        signals_later.later(1.2)

    signals_later.thread(feed)
    assert viz_node.main(["viz", "--ros-args", "-p", f"scenario:={five}", "-p", "period:=0.2",
                          "-r", "__ns:=/team2"]) == 0
    arrays = [d for t, d in world.published if t == "/team2/markers"]
    assert len(arrays) >= 3 and world.nodes[-1].name == "taskupdate_viz"
    last = arrays[-1].markers
    assert last[0].action == RosMarker.DELETEALL and last[0].header.stamp == "STAMP"
    lifter = next(m for m in last if m.ns == "robots" and m.id == 1)
    assert abs(lifter.pose.position.x - 4.0) <= 0.3  # in aisle2, as its robot_state said
    prefix = next(m for m in last if m.ns == "prefix")
    assert prefix.type == RosMarker.LINE_STRIP and len(prefix.points) == 2


def test_a_signal_after_a_release_off_the_main_thread_goes_to_the_old_handler(fake_rclpy, recorded_signals):
    mod, world = fake_rclpy
    t = mod.RclpyTransport("tu_a")
    th = threading.Thread(target=t.shutdown)  # released here: signal.signal cannot run off the main thread
    th.start()
    th.join()
    assert t.node.destroyed == 1 and signal.getsignal(signal.SIGINT) == t._on_signal
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.05)
    assert recorded_signals == [signal.SIGINT]  # not swallowed by the released transport
