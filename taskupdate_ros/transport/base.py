"""The one pub/sub interface the nodes are written against; every topic's QoS comes from :mod:`taskupdate_ros.kinds`.

A transport moves JSON strings (``std_msgs/String``'s ``data``) on ROS topic names such as
``/taskupdate/token``.  Every implementation guarantees that *all* callbacks it runs (subscriptions,
timers, :meth:`Transport.call_soon`, the completion of :meth:`Transport.run_in_worker`) and the ``until``
predicate of :meth:`Transport.spin` run one at a time, only inside ``spin`` and on the thread that called it
(the callback thread), so node logic needs no locks; long computations go to :meth:`Transport.run_in_worker`
and never block message handling or timers.
"""

from __future__ import annotations

import logging
import os
import queue
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

# QosProfile and topic_name are the registry's (re-exported: the transports and nodes take them from here)
from taskupdate_ros.kinds import KINDS, QosProfile, topic_name

__all__ = ["DEFAULT_NAMESPACE", "KINDS", "TRANSPORTS", "CallbackQueue", "QosProfile", "ThreadPoolWorkers", "Timer",
           "Transport", "choose_namespace", "make_transport", "qos_for", "receive_delay_for", "relative_topic",
           "remapped_namespace", "resolve_transport_name", "topic_name"]

DEFAULT_NAMESPACE = "/taskupdate"
TRANSPORTS = ("auto", "rclpy", "dds", "local")


def relative_topic(namespace: str, topic: str) -> str:
    """A topic name relative to ``namespace`` when it lies under it (``("/team2", "/team2/token") -> "token"``),
    else unchanged: what a ROS node creates, so that its namespace and remapping rules apply."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return topic[len(ns) + 1:] if topic.startswith(ns + "/") and len(topic) > len(ns) + 1 else topic


def remapped_namespace(argv: list[str] | None) -> str | None:
    """The namespace a ``--ros-args -r __ns:=/team2`` (or ``--remap``) in ``argv`` gives, else None."""
    if not argv or "--ros-args" not in argv:
        return None
    found = None
    for flag, value in zip(argv, argv[1:], strict=False):
        if flag in ("-r", "--remap") and value.startswith("__ns:="):
            found = value.split(":=", 1)[1]
    return None if found is None else "/" + found.strip("/")


def qos_for(name: str) -> QosProfile:
    """QoS profile of a full topic name: its message kind's (chosen by the last segment), ROS default otherwise."""
    return KINDS.qos_for(name)


def receive_delay_for(name: str) -> float:
    """Seconds a receiver may leave a full topic name's samples waiting (its message kind's ``receive_delay``, 0
    otherwise): the dds transport takes such a topic in batches, at most that late (transport/dds.py)."""
    return KINDS.receive_delay_for(name)


class Timer(ABC):
    @abstractmethod
    def cancel(self) -> None: ...


class Transport(ABC):
    """Publish/subscribe on ROS topic names, timers, a worker pool, logging, a clock and shutdown."""

    name: str = "abstract"
    # True where the middleware installed its own SIGINT/SIGTERM handlers (rclpy.init does): callers then
    # install none, and an external shutdown ends spin() instead
    handles_signals: bool = False

    def __init__(self, node_name: str) -> None:
        self.node_name = node_name
        self.logger: logging.Logger = logging.getLogger(f"taskupdate.{node_name}")
        self.invalid_samples = 0  # samples the middleware could not take or decode (dropped)
        self._invalid_handlers: list[Callable[[str, str], None]] = []

    def on_invalid_sample(self, handler: Callable[[str, str], None]) -> None:
        """Call ``handler(topic, reason)`` (on the callback thread) for every sample dropped because it could not
        be taken or decoded (not UTF-8, not a ``std_msgs/String``, a middleware error while taking); the nodes
        report it as ``invalid_message``.  Without a handler such samples are logged (at most one line a second)."""
        self.__dict__.setdefault("_invalid_handlers", []).append(handler)  # (also where __init__ was not called)

    def _invalid_sample(self, topic: str, reason: str) -> None:
        """Count and report one dropped sample; never raises (called from a transport's take path)."""
        self.invalid_samples = getattr(self, "invalid_samples", 0) + 1
        handlers = self.__dict__.get("_invalid_handlers") or []
        if not handlers:
            now = time.monotonic()
            if now >= getattr(self, "_invalid_log_at", 0.0):
                self._invalid_log_at = now + 1.0
                self.logger.warning("dropped an undecodable sample on %s (%d so far): %s", topic,
                                    self.invalid_samples, reason)
            return
        for h in list(handlers):
            try:
                h(topic, reason)
            except Exception:  # a reporting bug must not take the node down either
                self.logger.exception("invalid-sample handler failed")

    def reject_sample(self, reason: str) -> None:  # noqa: B027 (optional hook)
        """The sample whose callback is running is forged or malformed (a bad signature, no signature, an unknown
        sender, not the schema): a transport that knows the sample's writer may stop spending time on that writer
        (dds: quarantine); others ignore it.  Called only from inside a subscription callback."""

    @abstractmethod
    def publish(self, topic: str, data: str) -> None:
        """Publish one string on a ROS topic name (thread-safe)."""

    def publish_to(self, topic: str, inbox: str, data: str) -> None:
        """Publish ``data``, meant for one reader only, on its ``inbox`` topic, a topic only that reader subscribes
        to (kinds.MessageKind.inbox), so the middleware delivers it there alone; on ``topic``, where everyone reads,
        while nobody is matched on ``inbox`` yet (discovery) or where the transport cannot tell (this default; dds,
        rclpy and the local bus override it).  Receivers subscribe to both."""
        self.publish(topic, data)

    def advertise(self, topic: str, qos: QosProfile | None = None) -> None:  # noqa: B027 (optional hook)
        """Create the publisher of ``topic`` now (discovery starts before the first publish); optional."""

    @abstractmethod
    def subscribe(self, topic: str, callback: Callable[[str], None], qos: QosProfile | None = None) -> None:
        """Call ``callback(data)`` for every message on ``topic`` (default QoS: :func:`qos_for`)."""

    def only_mentioning(self, topic: str, callback: Callable[[str], None], name: str) -> None:  # noqa: B027
        """Optional: ``callback`` (subscribed to ``topic``) wants only samples whose text contains the JSON string
        ``name`` (``json.dumps(name)``); a transport may skip the others before decoding them (dds: a byte search
        in the serialized sample).  The callback still checks what it gets (others call it for every sample)."""

    @abstractmethod
    def create_timer(self, period: float, callback: Callable[[], None]) -> Timer:
        """Call ``callback()`` every ``period`` seconds (of :meth:`monotonic`'s clock)."""

    @abstractmethod
    def call_soon(self, callback: Callable[[], None]) -> None:
        """Run ``callback()`` on the callback thread, after the current callback (thread-safe)."""

    @abstractmethod
    def run_in_worker(self, fn: Callable[[], Any], on_done: Callable[[Any, BaseException | None], None]) -> None:
        """Run ``fn()`` off the callback thread; then ``on_done(result, error)`` on the callback thread."""

    def monotonic(self) -> float:
        """Seconds on a clock that never jumps (``time.monotonic``; simulated for ``local``): every timeout,
        liveness and rate decision of the nodes is made on it.  Only differences of its values mean anything,
        and only within one process."""
        return time.monotonic()

    def wall(self) -> float:
        """Seconds since the UNIX epoch on this host's clock (simulated for ``local``, plus the node's
        ``wall_offset``): used only for the ``stamp`` of outgoing messages, for display and for estimating a
        peer's clock offset; no acceptance or timing decision depends on it."""
        return time.time()

    def now(self) -> float:
        """The wall clock (:meth:`wall`); kept for callers that only stamp or display.  Time a timeout on
        :meth:`monotonic`."""
        return self.wall()

    @abstractmethod
    def spin(self, until: Callable[[], bool] | None = None, timeout: float | None = None) -> bool:
        """Process callbacks until ``until()`` is true (True), ``timeout`` elapses or shutdown (False).

        ``until()`` is evaluated on the calling thread between callbacks, never concurrently with one.
        Ctrl-C raises KeyboardInterrupt out of ``spin``; the caller still calls :meth:`shutdown`."""

    @abstractmethod
    def shutdown(self) -> None:
        """Stop spinning and release middleware resources (idempotent; from a callback it ends ``spin``)."""

    @property
    def is_shutdown(self) -> bool:
        return False

    def topic_namespace(self) -> str | None:
        """The namespace the middleware put this node in (rclpy: after ``__ns`` remapping); None: none."""
        return None


def choose_namespace(explicit: str | None, transport: Transport, ros_argv: list[str] | None = None) -> str:
    """The topic namespace of a node: ``--namespace`` / the ``namespace`` parameter when given, else the
    node's namespace (rclpy), else a ``-r __ns:=`` of the ROS arguments (the dds transport honours it
    too), else :data:`DEFAULT_NAMESPACE`."""
    if explicit:
        return "/" + explicit.strip("/")
    return transport.topic_namespace() or remapped_namespace(ros_argv) or DEFAULT_NAMESPACE


class CallbackQueue:
    """``call_soon`` for the middleware transports: a thread-safe queue that the callback loop drains
    (:meth:`_run_soon`) after :meth:`_wake` woke it; :meth:`_safe` logs a failing callback instead of
    ending the loop."""

    logger: logging.Logger
    _soon: queue.SimpleQueue[Callable[[], None]]

    def _start_queue(self) -> None:
        self._soon = queue.SimpleQueue()

    def _wake(self) -> None:
        """Wake the callback loop (thread-safe; a no-op once the middleware is gone)."""
        raise NotImplementedError

    def call_soon(self, callback: Callable[[], None]) -> None:
        self._soon.put(callback)
        self._wake()

    def _run_soon(self) -> None:
        while True:
            try:
                cb = self._soon.get_nowait()
            except queue.Empty:
                return
            self._safe(cb)

    def _safe(self, cb: Callable[..., Any], *args: Any) -> None:
        try:
            cb(*args)
        except Exception:  # a bug in one callback must not stop the node's loop
            self.logger.exception("callback failed")


class ThreadPoolWorkers(CallbackQueue):
    """``run_in_worker`` for the middleware transports: a small thread pool whose results come back
    through ``call_soon``, so completions run on the callback thread like every other callback."""

    _pool: ThreadPoolExecutor

    def _start_workers(self, node_name: str, max_workers: int = 2) -> None:
        self._pool = ThreadPoolExecutor(max_workers=max_workers, thread_name_prefix=f"{node_name}-worker")

    def _stop_workers(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

    def run_in_worker(self, fn: Callable[[], Any], on_done: Callable[[Any, BaseException | None], None]) -> None:
        def job() -> None:
            try:
                result, err = fn(), None
            except Exception as exc:
                result, err = None, exc
            self.call_soon(lambda: on_done(result, err))

        try:
            self._pool.submit(job)
        except RuntimeError:  # the pool is stopped: the transport is shut down, the job is dropped (as local does)
            pass


def resolve_transport_name(name: str | None) -> str:
    """``--transport`` or ``TASKUPDATE_TRANSPORT``; ``auto`` is rclpy when it imports, else dds."""
    name = (name or os.environ.get("TASKUPDATE_TRANSPORT") or "auto").strip().lower()
    if name not in TRANSPORTS:
        from taskupdate_ros.errors import TaskUpdateError

        raise TaskUpdateError(f"unknown transport {name!r} (choose from {', '.join(TRANSPORTS)})")
    if name == "auto":
        try:
            import rclpy  # noqa: F401
        except ImportError:
            return "dds"
        return "rclpy"
    return name


def make_transport(name: str | None, node_name: str, **kwargs: Any) -> Transport:
    """Build the chosen transport; ``kwargs`` go to the implementation (e.g. ``bus`` for local)."""
    chosen = resolve_transport_name(name)
    if chosen == "dds":
        from taskupdate_ros.transport.dds import DdsTransport

        return DdsTransport(node_name, **kwargs)
    if chosen == "rclpy":
        from taskupdate_ros.transport.rclpy_transport import RclpyTransport

        return RclpyTransport(node_name, **kwargs)
    from taskupdate_ros.transport.local import LocalBus, LocalTransport

    bus = kwargs.pop("bus", None) or LocalBus()
    return LocalTransport(node_name, bus, **kwargs)
