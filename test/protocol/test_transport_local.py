"""The in-process bus: ordering, transient-local replay, timers, workers and injected faults."""

from taskupdate_ros.kinds import KINDS
from taskupdate_ros.transport.base import make_transport, qos_for, resolve_transport_name, topic_name
from taskupdate_ros.transport.local import LocalBus, LocalTransport


def test_topic_names_and_qos():
    assert topic_name("/taskupdate", "token") == "/taskupdate/token"
    assert topic_name("taskupdate/", "token") == "/taskupdate/token"
    assert topic_name("/", "token") == "/token"
    assert qos_for("/taskupdate/new_task").durability == "transient_local"
    assert qos_for("/x/allocation").durability == "transient_local"
    assert qos_for("/x/token").durability == "volatile"
    assert all(k.qos.reliability == "reliable" for k in KINDS.values())
    assert qos_for("/x/robot1/step_command") == KINDS["step_command"].qos  # a per-robot topic: its kind's
    assert qos_for("/x/events") == KINDS["event"].qos and qos_for("/x/other").depth == 10  # ROS default


def test_transport_selection(monkeypatch):
    monkeypatch.setenv("TASKUPDATE_TRANSPORT", "local")
    assert resolve_transport_name(None) == "local"
    assert resolve_transport_name("dds") == "dds"
    monkeypatch.delenv("TASKUPDATE_TRANSPORT")
    try:
        import rclpy  # noqa: F401
        expected = "rclpy"
    except ImportError:
        expected = "dds"
    assert resolve_transport_name("auto") == expected
    assert isinstance(make_transport("local", "n"), LocalTransport)


def test_delivery_order_self_delivery_and_replay():
    bus = LocalBus()
    a, b = LocalTransport("a", bus), LocalTransport("b", bus)
    got_a, got_b = [], []
    a.subscribe("/t/token", got_a.append)
    b.subscribe("/t/token", got_b.append)
    for i in range(3):
        a.publish("/t/token", f"m{i}")
    a.publish("/t/allocation", "done")  # transient local: replayed to a late subscriber
    bus.run()
    assert got_a == got_b == ["m0", "m1", "m2"]
    late = []
    b.subscribe("/t/allocation", late.append)
    bus.run()
    assert late == ["done"]


def test_timers_workers_and_clock():
    bus = LocalBus(worker_delay=0.5)
    t = LocalTransport("a", bus)
    ticks, done = [], []
    start = t.now()
    timer = t.create_timer(0.2, lambda: ticks.append(round(t.now() - start, 6)))
    t.run_in_worker(lambda: 7, lambda r, e: done.append((r, e, round(t.now() - start, 6))))
    t.run_in_worker(lambda: 1 / 0, lambda r, e: done.append((r, type(e).__name__)))
    bus.run(duration=1.0)
    timer.cancel()
    bus.run(duration=1.0)
    assert ticks == [0.2, 0.4, 0.6, 0.8, 1.0]
    assert done[0] == (7, None, 0.5) and done[1] == (None, "ZeroDivisionError")


def test_fault_injection_loss_duplication_delay():
    bus = LocalBus()
    a, b = LocalTransport("a", bus), LocalTransport("b", bus)
    got = []
    b.subscribe("/t/token", got.append)
    plan = {"lose": [], "dup": [0.0, 0.0], "late": [1.0]}
    bus.fault = lambda topic, data, sender, receiver: plan.get(data)
    for m in ("late", "lose", "dup", "ok"):
        a.publish("/t/token", m)
    bus.run()
    assert got == ["dup", "dup", "ok", "late"]


def test_shutdown_stops_delivery():
    bus = LocalBus()
    a, b = LocalTransport("a", bus), LocalTransport("b", bus)
    got = []
    b.subscribe("/t/token", got.append)
    a.publish("/t/token", "x")
    b.shutdown()
    bus.run()
    assert got == [] and b.is_shutdown


def test_per_node_clock_offset_and_drift():
    """A node's local clock: the bus clock plus its offset and drift; its timers run in that local time."""
    bus = LocalBus()
    plain = LocalTransport("plain", bus)
    ahead = LocalTransport("ahead", bus, clock_offset=120.0)
    fast = LocalTransport("fast", bus, clock_offset=-5.0, drift=0.25)
    t0 = bus.time
    assert plain.now() == t0 and ahead.now() == t0 + 120.0 and fast.now() == t0 - 5.0
    ticks: list[float] = []
    fast.create_timer(1.0, lambda: ticks.append(round(fast.now() - (t0 - 5.0), 6)))
    bus.run(duration=4.2)
    assert round(plain.now() - t0, 6) == 4.2 and round(ahead.now() - t0, 6) == 124.2
    assert round(fast.now() - (t0 - 5.0), 6) == 5.25  # 4.2 s of bus time are 5.25 s of its clock
    assert ticks == [1.0, 2.0, 3.0, 4.0, 5.0]  # every local second (0.8 s of bus time)
    try:
        LocalTransport("bad", bus, drift=-1.0)
    except ValueError as exc:
        assert "drift" in str(exc)
    else:
        raise AssertionError("a drift of -1 (a stopped clock) must be refused")
