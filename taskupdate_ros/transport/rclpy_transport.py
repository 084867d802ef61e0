"""rclpy transport: a real ROS 2 node (``std_msgs/msg/String`` topics, declared parameters, QoS profiles).

Threading (the contract of :mod:`taskupdate_ros.transport.base`): a
:class:`~rclpy.executors.SingleThreadedExecutor` runs the node's callbacks, and only inside
:meth:`RclpyTransport.spin`, on the thread that calls it.  ``spin`` alternates ``executor.spin_once()``
(which waits at most :data:`MAX_WAIT_S` and runs at most one ready callback in the calling thread: a
subscription, a timer, or the guard condition that drains the ``call_soon`` queue) with the ``until()``
predicate, so the predicate and every callback run on that one thread, one at a time.  Long work
(synthesis of ζ and Γ) runs in the shared thread pool (:class:`~taskupdate_ros.transport.base.ThreadPoolWorkers`);
its result comes back through ``call_soon``, i.e. the guard condition, on the spinning thread.

Names: the node lives in a namespace (default :data:`~taskupdate_ros.transport.base.DEFAULT_NAMESPACE`,
moved by ``--ros-args -r __ns:=/team2`` or launch's ``PushRosNamespace``) and every topic under it is created
by its *relative* name (``token``), so ROS resolves and remaps it; :meth:`RclpyTransport.topic_namespace` is
the namespace the nodes build their topic names from.

Parameters (:meth:`RclpyTransport.declare_parameters`): typed from their defaults, with description, the
accepted values in words and read-only flag; an on-set callback refuses a bad value with the reason the
caller's ``validate`` gives and applies an accepted one on the callback thread (``apply`` through ``call_soon``).

Signals: this transport handles SIGINT and SIGTERM itself (``rclpy.init`` with
``SignalHandlerOptions.NO``): the first one ends ``spin`` (it returns False) and the node, the executor and
the context are released in order on the spinning thread; a repeated one (``ros2 launch`` sends SIGINT after
the terminal did; a SIGTERM may follow) within :data:`REPEAT_GRACE_S` does nothing more, also after the release
(the handlers stay in place while the process exits), so the process exits 0 with no KeyboardInterrupt and no
traceback; a later one acts as the handler before would (a stuck exit can still be interrupted).  At interpreter
exit after a signal both are ignored (the middleware's teardown runs after Python's own handlers are gone).
Nothing is published once shutdown has begun (the heartbeat timer and the log handler check it).  When
the context goes down from elsewhere (``rclpy.shutdown``), ``spin_once`` raises
:class:`~rclpy.executors.ExternalShutdownException`: ``spin`` returns False and the transport is shut down.
A KeyboardInterrupt raised in a callback still shuts the transport down and propagates.

This module imports rclpy at import time; it is only imported when the rclpy transport is chosen.
"""

from __future__ import annotations

import atexit
import logging
import os
import re
import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport.base import (
    DEFAULT_NAMESPACE,
    QosProfile,
    ThreadPoolWorkers,
    Timer,
    Transport,
    qos_for,
    relative_topic,
)

MAX_WAIT_S = 0.1  # longest spin_once wait: spin's timeout and a shutdown() from another thread are seen this soon
REPEAT_GRACE_S = 3.0  # a SIGINT/SIGTERM this soon after the first is a no-op (ros2 launch repeats it; its SIGTERM
# escalation comes after 5 s, so a stuck exit still ends)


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
        self.closed = False  # set before the context goes: nothing is logged through rcutils after that

    def emit(self, record: logging.LogRecord) -> None:
        if self.closed:
            return
        try:
            msg = self.format(record)
            if record.levelno >= logging.ERROR:
                self._log.error(msg)
            elif record.levelno >= logging.WARNING:
                self._log.warning(msg)
            elif record.levelno >= logging.INFO:
                self._log.info(msg)
            else:
                self._log.debug(msg)
        except Exception:  # rcutils gone under us (context shut down elsewhere): drop the line, no traceback
            pass


def parameter_descriptor(spec: Any) -> ParameterDescriptor:
    """A typed ParameterDescriptor for ``spec`` (:class:`taskupdate_ros.nodes.ros_params.ParamSpec`: name,
    description, read_only, and its accepted values in words as additional_constraints); the type is the
    default value's.  The range is not a floating_point_range / integer_range: rclpy would refuse an
    out-of-range value in its own words before the on-set callback, and a flag, a ``-p`` override and
    ``ros2 param set`` are to refuse the same values with the same message (ParamSpec.problem)."""
    d = ParameterDescriptor(name=spec.name, description=spec.description, read_only=bool(spec.read_only))
    d.additional_constraints = spec.constraints()
    return d


class _RosTimer(Timer):
    def __init__(self, timer: Any) -> None:
        self._timer = timer

    def cancel(self) -> None:
        try:
            self._timer.cancel()
        except Exception:  # destroyed with the node (the transport shut down first): nothing left to cancel
            pass


class RclpyTransport(ThreadPoolWorkers, Transport):
    name = "rclpy"
    handles_signals = True  # this transport installs its own SIGINT/SIGTERM handlers (rclpy's are off)

    def __init__(self, node_name: str, ros_args: list[str] | None = None,
                 namespace: str = DEFAULT_NAMESPACE, **_: Any) -> None:
        """``ros_args``: the process argv (``--ros-args -p robot_id:=robot1 -r __ns:=/team2 ...``) for
        rclpy.init; ``namespace``: the node's namespace unless ``__ns`` remaps it."""
        super().__init__(node_name)
        self._owns_context = not rclpy.ok()
        self._old_handlers: dict[int, Any] = {}
        self._signalled_at: float | None = None  # monotonic time of the first SIGINT/SIGTERM
        self._shutdown = threading.Event()  # set: no more callbacks, publishes are dropped
        self._release_once = threading.Lock()  # taken (never given back) by the one _release that runs
        if self._owns_context:
            rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
            # before the node exists: from the moment `ros2 node list` shows it, a signal ends spin (it found
            # Python's default handlers in the rest of this constructor: SIGINT+SIGTERM then exited -15)
            self._install_signal_handlers()
        try:
            self._create_node(node_name, namespace)
        except BaseException:
            if self._owns_context:
                rclpy.try_shutdown()
                self._restore_signal_handlers()
            raise

    def _create_node(self, node_name: str, namespace: str) -> None:
        self.node = Node(ros_node_name(node_name), namespace=namespace)
        self.logger = logging.getLogger(f"taskupdate.rclpy.{node_name}")
        self._log_handler = _RosLogHandler(self.node)
        self.logger.addHandler(self._log_handler)
        self.logger.propagate = False
        self.logger.setLevel(logging.INFO)
        self._context = self.node.context  # the default context
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._lock = threading.Lock()
        self._start_queue()
        self._guard = self.node.create_guard_condition(self._run_soon)
        self._start_workers(node_name)
        self._spinning = False
        self._state = threading.RLock()  # orders _spinning against shutdown() from another thread

    # -- signals ------------------------------------------------------------------------------------------
    def _install_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old_handlers[sig] = signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: Any) -> None:
        """SIGINT/SIGTERM: end spin (the release runs on the spinning thread); a repeated signal within
        REPEAT_GRACE_S of the first is a no-op, before or after the release."""
        first = self._signalled_at
        if first is not None and time.monotonic() - first < REPEAT_GRACE_S:
            return
        if first is not None or (self._release_once.locked() and signum in self._old_handlers):
            # a stuck exit, or released off the main thread without a signal: behave as the old handler would
            old = self._old_handlers.get(signum, signal.SIG_DFL)
            if callable(old):
                old(signum, frame)
            elif old == signal.SIG_DFL:
                signal.signal(signum, signal.SIG_DFL)
                os.kill(os.getpid(), signum)
            return
        self._signalled_at = time.monotonic()
        atexit.register(self._ignore_signals_at_exit)
        self._shutdown.set()
        self._wake()

    def _ignore_signals_at_exit(self) -> None:
        """After a signal, at interpreter exit: ignore SIGINT/SIGTERM.  Python's finalization puts SIG_DFL back
        for every signal with a Python handler (never for SIG_IGN), and the middleware's teardown after it can
        take a while (Fast DDS): the repeated SIGINT of ros2 launch killed the simulator there (exit -2)."""
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) == self._on_signal:
                signal.signal(sig, signal.SIG_IGN)

    def _restore_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread() or self._signalled_at is not None:
            return  # signalled: the process is on its way out; a repeated signal must still find _on_signal
        for sig, old in self._old_handlers.items():
            signal.signal(sig, old)
        self._old_handlers = {}

    # -- names and parameters -------------------------------------------------------------------------------
    def topic_namespace(self) -> str:
        """The node's namespace after remapping (``-r __ns:=/team2``, PushRosNamespace)."""
        return str(self.node.get_namespace())

    def ros_topic(self, topic: str) -> str:
        """The name to create ``topic`` by: relative when it lies under the node's namespace."""
        return relative_topic(self.topic_namespace(), topic)

    def parameter(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    def declare_parameters(self, specs: Sequence[Any], validate: Callable[[dict[str, Any]], str | None],
                           apply: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
        """Declare every parameter of ``specs`` (typed from its default, with its descriptor), then install
        the on-set callback: ``validate(changes)`` gives the reason a set is refused (``None``: accepted);
        accepted changes go to ``apply(changes)`` on the callback thread once they are set.  Returns the
        values the node starts with (overrides from ``-p`` / ``--params-file`` applied).  An override of the
        wrong type or out of range is one line (TaskUpdateError)."""
        for spec in specs:
            try:
                self.node.declare_parameter(spec.name, spec.default, parameter_descriptor(spec))
            except Exception as exc:  # rclpy's InvalidParameterTypeException / InvalidParameterValueException
                hint = " (write a double, e.g. 1.0)" if spec.type is float else ""
                raise TaskUpdateError(f"ROS parameter {spec.name}: {exc}{hint}") from None

        names = {spec.name for spec in specs}

        def on_set(params: list[Any]) -> Any:
            changes = {p.name: p.value for p in params if p.name in names}  # use_sim_time & co.: rclpy's own
            if not changes:
                return SetParametersResult(successful=True)
            reason = validate(changes)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            self.call_soon(lambda: apply(changes))  # runs after rclpy stored the values
            return SetParametersResult(successful=True)

        self.node.add_on_set_parameters_callback(on_set)
        return {spec.name: self.parameter(spec.name) for spec in specs}

    # -- pub/sub ------------------------------------------------------------------------------------------
    def advertise(self, topic: str, qos: QosProfile | None = None) -> None:
        with self._lock:
            if topic not in self._pubs:
                self._pubs[topic] = self.node.create_publisher(String, self.ros_topic(topic),
                                                               ros_qos(qos or qos_for(topic)))

    def publish_to(self, topic: str, inbox: str, data: str) -> None:
        """On ``inbox`` once a subscription is matched there, else on ``topic`` (base.Transport.publish_to)."""
        if self._shutdown.is_set():
            return
        self.advertise(inbox)
        pub = self._pubs.get(inbox)
        try:
            matched = pub is not None and pub.get_subscription_count() > 0
        except Exception:  # the context went meanwhile: publish() below decides
            matched = False
        self.publish(inbox if matched else topic, data)

    def publish(self, topic: str, data: str) -> None:
        if self._shutdown.is_set():
            return
        self.advertise(topic)
        msg = String()
        msg.data = data
        try:
            self._pubs[topic].publish(msg)
        except Exception:
            if self._shutdown.is_set() or not self._context.ok():  # the context went while we published
                return
            raise

    def subscribe(self, topic: str, callback: Callable[[str], None], qos: QosProfile | None = None) -> None:
        def on_msg(msg: String) -> None:
            if not self._shutdown.is_set():
                self._safe(callback, msg.data)

        self._subs.append(self.node.create_subscription(String, self.ros_topic(topic), on_msg,
                                                        ros_qos(qos or qos_for(topic))))

    def create_timer(self, period: float, callback: Callable[[], None]) -> Timer:
        def tick() -> None:
            if not self._shutdown.is_set():  # no heartbeat once shutdown has begun
                self._safe(callback)

        return _RosTimer(self.node.create_timer(period, tick))

    def _wake(self) -> None:
        """Trigger the guard condition: the executor wakes and runs :meth:`_run_soon` (thread-safe)."""
        try:
            self._guard.trigger()
        except Exception:  # already destroyed by shutdown (rclpy raises InvalidHandle)
            pass

    def wall(self) -> float:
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
            self._log_handler.closed = True
            self.logger.removeHandler(self._log_handler)
            if self._owns_context:
                rclpy.try_shutdown()
                self._restore_signal_handlers()

    @property
    def is_shutdown(self) -> bool:
        return self._shutdown.is_set()
