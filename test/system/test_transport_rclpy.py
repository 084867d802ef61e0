"""rclpy transport: runs unchanged where ROS 2 Jazzy is sourced; skipped (with the reason) elsewhere."""

import pytest

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: source a ROS 2 Jazzy install to run these")
pytestmark = pytest.mark.rclpy


def test_pubsub_params_worker_and_shutdown():
    import time

    from rclpy.parameter import Parameter

    from taskupdate_ros.nodes import ros_params
    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    a = RclpyTransport("tu_test_a")
    b = RclpyTransport("tu_test_b")
    try:
        applied = []
        values = a.declare_parameters(ros_params.ROBOT_PARAMS, lambda c: ros_params.refusal(c, ros_params.defaults()),
                                      applied.append)
        assert values["robot_id"] == "" and a.parameter("step_period") == 0.2
        res = a.node.set_parameters([Parameter("mode", value="bogus"), Parameter("robot_id", value="robot9"),
                                     Parameter("step_period", value=0.5)])
        assert [r.successful for r in res] == [False, False, True] and "token+optimal" in res[0].reason
        assert a.parameter("step_period") == 0.5 and a.parameter("robot_id") == ""
        got, ticks, done = [], [], []
        b.subscribe("/tu_test/allocation", got.append)
        a.publish("/tu_test/allocation", '{"x": 1}')  # transient local: b catches up even if late
        b.create_timer(0.05, lambda: ticks.append(1))
        b.run_in_worker(lambda: time.sleep(0.5) or 3, lambda r, e: done.append(r))
        b.spin(until=lambda: bool(got) and bool(done), timeout=10)
        assert got == ['{"x": 1}'] and done == [3] and len(ticks) >= 5
        a.spin(until=lambda: bool(applied), timeout=5)
        assert applied == [{"step_period": 0.5}]
    finally:
        b.shutdown()  # b joined a's context: destroy it before a shuts the context down
        a.shutdown()



def test_until_and_callbacks_run_on_the_spinning_thread():
    import threading
    import time

    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    t = RclpyTransport("tu_test_thread")
    try:
        threads: dict[str, set[int]] = {"cb": set(), "until": set(), "job": set()}
        active, overlaps, got, done = [0], [], [], []

        def on(kind):
            def cb(*_):
                threads[kind].add(threading.get_ident())
                active[0] += 1
                overlaps.extend([kind] if active[0] > 1 else [])
                time.sleep(0.001)
                active[0] -= 1
            return cb

        def on_msg(d):
            on("cb")()
            got.append(d)

        def on_done(r, e):
            on("cb")()
            done.append(r)

        t.subscribe("/tu_test/token", on_msg)
        t.create_timer(0.01, lambda: (on("cb")(), t.publish("/tu_test/token", "m")))  # volatile: sent until matched
        t.run_in_worker(lambda: threads["job"].add(threading.get_ident()) or 1, on_done)
        for _ in range(20):
            t.call_soon(on("cb"))

        def until():
            on("until")()
            return bool(done) and len(got) >= 5

        out = {}
        th = threading.Thread(target=lambda: out.update(ok=t.spin(until=until, timeout=10), tid=threading.get_ident()))
        th.start()
        th.join(15)
        assert out["ok"] and overlaps == []
        assert threads["cb"] == threads["until"] == {out["tid"]} and out["tid"] not in threads["job"]
    finally:
        t.shutdown()


def test_external_shutdown_ends_spin_cleanly():
    import threading
    import time

    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    t = RclpyTransport("tu_test_external")
    threading.Timer(0.3, rclpy.try_shutdown).start()  # what rclpy's SIGINT/SIGTERM handler does
    start = time.monotonic()
    assert t.spin(timeout=10) is False and time.monotonic() - start < 5
    assert t.is_shutdown and not rclpy.ok()
    t.publish("/tu_test/token", "late")  # dropped
    t.shutdown()  # idempotent


EXITING = """
import atexit, signal, sys, time
from taskupdate_ros.transport.rclpy_transport import RclpyTransport
# registered first, so it runs last: after it Python's finalization and the middleware's teardown are left
atexit.register(lambda: print("at exit:", [signal.getsignal(s) == signal.SIG_IGN for s in (signal.SIGINT,
                                                                                         signal.SIGTERM)]))
t = RclpyTransport("tu_test_exiting")
print("up", flush=True)
assert t.spin(timeout=60) is False  # the first signal ends spin and releases the node and the context
print("released", flush=True)
time.sleep(1.5)  # what the robot does after spin: close its node, body and planner
print("exit", flush=True)
"""


@pytest.mark.parametrize("repeats", [("SIGINT",), ("SIGINT", "SIGTERM")])
def test_a_signal_repeated_after_the_release_is_a_no_op(repeats):
    """ros2 launch forwards the terminal's SIGINT (and may send SIGTERM) while the process is already on its
    way out: after the release, the old handlers must not be back (Fast DDS: exit code 130, or -15)."""
    import os
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", EXITING], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        proc.send_signal(signal.SIGINT)
        assert proc.stdout.readline().strip() == "released"
        for name in repeats:
            os.kill(proc.pid, getattr(signal, name))
        out, _ = proc.communicate(timeout=30)
        # at exit both ignored: Python's finalization resets its handlers to SIG_DFL and Fast DDS's teardown after
        # it took long enough for the repeated SIGINT of ros2 launch to kill the simulator (exit code -2)
        assert proc.returncode == 0 and "Traceback" not in out and out.split() == ["exit", "at", "exit:", "[True,",
                                                                                   "True]"], out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_signal_handlers_are_in_place_before_the_node_is_visible(monkeypatch):
    """`ros2 node list` shows the node from its creation: a SIGINT + SIGTERM sent then (test_launch_ros does)
    must find the transport's handlers, not Python's defaults (it exited -15 when they came last)."""
    import signal

    from taskupdate_ros.transport import rclpy_transport

    seen = []
    real = rclpy_transport.Node

    def node(*args, **kwargs):
        seen.append((signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)))
        return real(*args, **kwargs)

    monkeypatch.setattr(rclpy_transport, "Node", node)
    before = signal.getsignal(signal.SIGTERM)
    t = rclpy_transport.RclpyTransport("tu_test_handlers_first")
    try:
        assert seen == [(t._on_signal, t._on_signal)]
    finally:
        t.shutdown()
    assert signal.getsignal(signal.SIGTERM) == before  # put back: no signal came
