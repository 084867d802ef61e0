"""rclpy transport: a real ROS 2 node (``std_msgs/msg/String`` topics, declared parameters, QoS profiles).

Threading (the contract of :mod:`taskupdate_ros.transport.base`): a
:class:`~rclpy.executors.SingleThreadedExecutor` runs the node's callbacks, and only inside
:meth:`RclpyTransport.spin`, on the thread that calls it.  ``spin`` alternates ``executor.spin_once()``
(which waits at most :data:`MAX_WAIT_S` and runs at most one ready callback in the calling thread: a
subscription, a timer, or the guard condition that drains the ``call_soon`` queue) with the ``until()``
predicate, so the predicate and every callback run on that one thread, one at a time.  Long work
(synthesis of ζ and Γ) runs in the shared thread pool (:class:`~taskupdate_ros.transport.base.ThreadPoolWorkers`);
its result comes back through ``call_soon``, i.e. the guard condition, on the spinning thread.

Signals are rclpy's: ``rclpy.init`` installs its SIGINT and SIGTERM handlers (the default
``SignalHandlerOptions.ALL`` for the default context), which shut the context down and wake the executor;
this module installs none (``handles_signals``).  When the context goes down (SIGTERM, or ``rclpy.shutdown``
elsewhere) ``spin_once`` raises :class:`~rclpy.executors.ExternalShutdownException`: ``spin`` returns False and
the transport is shut down.  Ctrl-C also raises KeyboardInterrupt in the main thread (rclpy chains to
Python's handler): ``spin`` shuts the transport down and lets it propagate, as the other transports do.

This module imports rclpy at import time; it is only imported when the rclpy transport is chosen.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from taskupdate_ros.transport.base import QosProfile, ThreadPoolWorkers, Timer, Transport, qos_for

MAX_WAIT_S = 0.1  # longest spin_once wait: spin's timeout and a shutdown() from another thread are seen this soon


def ros_node_name(name: str) -> str:
    """A valid ROS node name (letters, digits, underscores; not starting with a digit)."""
    clean = re.sub(r"[^A-Za-z0-9_]", "_", name) or "taskupdate"
    return clean if not clean[0].isdigit() else "_" + clean


def ros_qos(profile: QosProfile) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=profile.depth,
        reliability=ReliabilityPolicy.RELIABLE if profile.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


class _RosLogHandler(logging.Handler):
    """Forward the project's Python logging to the node's rcutils logger (``ros2 run`` console, /rosout)."""

    def __init__(self, node: Node) -> None:
        super().__init__()
        self._log = node.get_logger()

    def emit(self, record: logging.LogRecord) -> None:
        msg = self.format(record)
        if record.levelno >= logging.ERROR:
            self._log.error(msg)
        elif record.levelno >= logging.WARNING:
            self._log.warning(msg)
        elif record.levelno >= logging.INFO:
            self._log.info(msg)
        else:
            self._log.debug(msg)


class _RosTimer(Timer):
    def __init__(self, timer: Any) -> None:
        self._timer = timer

    def cancel(self) -> None:
        self._timer.cancel()


class RclpyTransport(ThreadPoolWorkers, Transport):
    name = "rclpy"
    handles_signals = True  # rclpy.init installed rclpy's SIGINT/SIGTERM handlers

    def __init__(self, node_name: str, ros_args: list[str] | None = None,
                 parameters: dict[str, Any] | None = None, **_: Any) -> None:
        """``ros_args``: the process argv (``--ros-args -p robot_id:=robot1 -r __node:=...``) for rclpy.init;
        ``parameters``: name -> default value, declared on the node (read back with :meth:`parameter`)."""
        super().__init__(node_name)
        self._owns_context = not rclpy.ok()
        if self._owns_context:
            rclpy.init(args=ros_args)
        self.node = Node(ros_node_name(node_name))
        self.logger = logging.getLogger(f"taskupdate.rclpy.{node_name}")
        self._log_handler = _RosLogHandler(self.node)
        self.logger.addHandler(self._log_handler)
        self.logger.propagate = False
        self.logger.setLevel(logging.INFO)
        for name, default in (parameters or {}).items():  # dynamic typing: `-p step_period:=1` (an int) is fine
            self.node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
        self._context = self.node.context  # the default context, which rclpy's signal handler shuts down
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._lock = threading.Lock()
        self._start_queue()
        self._guard = self.node.create_guard_condition(self._run_soon)
        self._start_workers(node_name)
        self._shutdown = threading.Event()  # set: no more callbacks, publishes are dropped
        self._spinning = False
        self._state = threading.RLock()  # orders _spinning against shutdown() from another thread
        self._release_once = threading.Lock()  # taken (never given back) by the one _release that runs

    def parameter(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    def advertise(self, topic: str, qos: QosProfile | None = None) -> None:
        with self._lock:
            if topic not in self._pubs:
                self._pubs[topic] = self.node.create_publisher(String, topic, ros_qos(qos or qos_for(topic)))

    def publish(self, topic: str, data: str) -> None:
        if self._shutdown.is_set():
            return
        self.advertise(topic)
        msg = String()
        msg.data = data
        self._pubs[topic].publish(msg)

    def subscribe(self, topic: str, callback: Callable[[str], None], qos: QosProfile | None = None) -> None:
        def on_msg(msg: String) -> None:
            self._safe(callback, msg.data)

        self._subs.append(self.node.create_subscription(String, topic, on_msg, ros_qos(qos or qos_for(topic))))

    def create_timer(self, period: float, callback: Callable[[], None]) -> Timer:
        return _RosTimer(self.node.create_timer(period, lambda: self._safe(callback)))

    def _wake(self) -> None:
        """Trigger the guard condition: the executor wakes and runs :meth:`_run_soon` (thread-safe)."""
        try:
            self._guard.trigger()
        except Exception:  # already destroyed by shutdown (rclpy raises InvalidHandle)
            pass

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds / 1e9

    def spin(self, until: Callable[[], bool] | None = None, timeout: float | None = None) -> bool:
        end = None if timeout is None else time.monotonic() + timeout
        with self._state:
            self._spinning = True
        try:
            return self._spin(until, end)
        except ExternalShutdownException:  # the context went down (rclpy's SIGTERM/SIGINT handler, rclpy.shutdown)
            self._shutdown.set()
            return False
        except KeyboardInterrupt:  # Ctrl-C: rclpy's handler shuts the context down as well
            self._shutdown.set()
            raise
        finally:
            with self._state:
                self._spinning = False
            if self._shutdown.is_set():
                self._release()

    def _spin(self, until: Callable[[], bool] | None, end: float | None) -> bool:
        while not self._shutdown.is_set():
            if until is not None and until():
                return True
            if not self._context.ok():  # shut down while no wait was under way
                raise ExternalShutdownException()
            wait = MAX_WAIT_S
            if end is not None:
                wait = min(wait, end - time.monotonic())
                if wait <= 0:
                    return False
            self._executor.spin_once(timeout_sec=wait)
        return False

    def shutdown(self) -> None:
        """Idempotent.  Called while :meth:`spin` runs (from a callback, or another thread) it only ends
        ``spin``, which releases the node, the executor and the context on its way out."""
        with self._state:
            self._shutdown.set()
            spinning = self._spinning
        if spinning:
            self._wake()
        else:
            self._release()

    def _release(self) -> None:
        if not self._release_once.acquire(blocking=False):
            return
        self._stop_workers()
        try:
            self._executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self.logger.removeHandler(self._log_handler)
            if self._owns_context:
                rclpy.try_shutdown()

    @property
    def is_shutdown(self) -> bool:
        return self._shutdown.is_set()
