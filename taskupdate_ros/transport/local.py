"""In-process transport: a deterministic bus with a simulated clock, for fast protocol tests.

Both clocks of a node are the bus's simulated time (:meth:`LocalTransport.monotonic`), the wall clock plus
an optional per-node ``wall_offset`` (a skewed host: :meth:`LocalTransport.wall`).

Every :class:`LocalTransport` attached to one :class:`LocalBus` sees the others' messages.  Nothing
runs concurrently: the bus keeps one event queue ordered by (simulated time, insertion order) and
:meth:`LocalBus.run` executes events one by one, so a test is exactly reproducible.

Faults are injected per delivery with ``bus.fault = fn(topic, data, sender, receiver) -> deliveries``
where ``deliveries`` is a list of delays in seconds: ``[]`` loses the message, ``[0.0, 0.0]`` duplicates
it, ``[0.5]`` delays it (and so reorders it after later messages).  ``None`` means the default
``[bus.latency]``.  Transient-local topics replay each live writer's last ``depth`` messages to late
subscribers, as DDS does: the history is the writer's, so it is gone with the writer's transport (a killed
robot's last allocation proposal is not replayed to its next process, as on the wire).

Each transport reads the bus clock through its own ``clock_offset`` (seconds) and ``drift`` (rate error:
0.001 runs 1 ms per second fast), as hosts without synchronized clocks do: ``now()`` is the node's local
time, and its timers' periods are in that local time.  Both default to 0 (every node on the bus clock).
"""

from __future__ import annotations

import heapq
import itertools
import logging
from collections import defaultdict, deque
from collections.abc import Callable
from typing import Any

from taskupdate_ros.transport.base import QosProfile, Timer, Transport, qos_for

FaultFn = Callable[[str, str, str, str], "list[float] | None"]


class LocalBus:
    """Simulated clock, event queue and topic registry shared by the local transports of one test."""

    def __init__(self, latency: float = 0.001, worker_delay: float = 0.0, start: float = 1_000_000.0) -> None:
        self.time = start
        self.start = start
        self.latency = latency
        self.worker_delay = worker_delay  # simulated duration of run_in_worker jobs
        self.fault: FaultFn | None = None
        self._events: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self._subs: dict[str, list[tuple[LocalTransport, Callable[[str], None], QosProfile]]] = defaultdict(list)
        # topic -> writer -> its last ``depth`` samples (a writer's history dies with it: detach)
        self._retained: dict[str, dict[LocalTransport, deque[str | bytes]]] = {}
        self.log: list[tuple[float, str, str, str]] = []  # (time, sender, topic, data) of every publish

    # -- scheduling ------------------------------------------------------------------------------------
    def schedule(self, delay: float, fn: Callable[[], None]) -> None:
        heapq.heappush(self._events, (self.time + max(0.0, delay), next(self._seq), fn))

    def run(self, until: Callable[[], bool] | None = None, duration: float | None = None,
            max_events: int = 2_000_000) -> bool:
        """Run events until ``until()`` holds (True) or ``duration`` simulated seconds pass / queue empties."""
        end = None if duration is None else self.time + duration
        for _ in range(max_events):
            if until is not None and until():
                return True
            if not self._events:
                return until is not None and until()
            t, _, fn = self._events[0]
            if end is not None and t > end:
                self.time = end
                return until is not None and until()
            heapq.heappop(self._events)
            self.time = max(self.time, t)
            fn()
        raise RuntimeError("LocalBus.run: event budget exhausted (livelock?)")

    # -- pub/sub ----------------------------------------------------------------------------------------
    def publish(self, sender: LocalTransport, topic: str, data: str | bytes) -> None:
        """``data`` as bytes is a raw payload (what a foreign writer may put on the wire, e.g. not UTF-8):
        receivers decode it as a middleware would, and drop and report it when that fails."""
        if isinstance(data, str):  # raw payloads are not project messages: kept out of the log tests read
            self.log.append((self.time, sender.node_name, topic, data))
        qos = qos_for(topic)
        if qos.durability == "transient_local":
            writers = self._retained.setdefault(topic, {})
            writers.setdefault(sender, deque(maxlen=qos.depth)).append(data)
        for receiver, cb, _ in list(self._subs.get(topic, ())):
            self._deliver(topic, data, sender.node_name, receiver, cb)

    def _deliver(self, topic: str, data: str | bytes, sender: str, receiver: LocalTransport,
                 cb: Callable[[str], None]) -> None:
        delays = self.fault(topic, data, sender, receiver.node_name) if self.fault and isinstance(data, str) else None
        if delays is None:
            delays = [self.latency]
        def deliver() -> None:
            if not receiver.is_shutdown:
                receiver._take(topic, data, cb)

        for d in delays:
            self.schedule(d, deliver)

    def subscribe(self, receiver: LocalTransport, topic: str, cb: Callable[[str], None], qos: QosProfile) -> None:
        self._subs[topic].append((receiver, cb, qos))
        if qos.durability == "transient_local":
            for writer, history in list(self._retained.get(topic, {}).items()):
                for data in list(history):
                    self._deliver(topic, data, writer.node_name, receiver, cb)

    def subscribed(self, topic: str) -> bool:
        """Somebody reads ``topic`` (a matched reader, as DDS would say)."""
        return bool(self._subs.get(topic))

    def detach(self, transport: LocalTransport) -> None:
        for topic in list(self._subs):
            self._subs[topic] = [s for s in self._subs[topic] if s[0] is not transport]
        for writers in self._retained.values():
            writers.pop(transport, None)

    def messages(self, topic_suffix: str) -> list[str]:
        """Every message published so far on topics ending with ``topic_suffix`` (for assertions)."""
        return [d for _, _, t, d in self.log if t.endswith(topic_suffix)]


class _LocalTimer(Timer):
    def __init__(self, bus: LocalBus, owner: LocalTransport, period: float, cb: Callable[[], None]) -> None:
        self.bus, self.owner, self.period, self.cb, self.cancelled = bus, owner, period, cb, False
        bus.schedule(period / (1.0 + owner.drift), self._fire)  # ``period`` of the owner's local clock

    def _fire(self) -> None:
        if self.cancelled or self.owner.is_shutdown:
            return
        self.bus.schedule(self.period / (1.0 + self.owner.drift), self._fire)  # first: the callback may cancel
        self.cb()

    def cancel(self) -> None:
        self.cancelled = True


class LocalTransport(Transport):
    name = "local"

    def __init__(self, node_name: str, bus: LocalBus, wall_offset: float = 0.0, clock_offset: float = 0.0,
                 drift: float = 0.0, **_: Any) -> None:
        """``wall_offset`` (or ``clock_offset``, the simulator's name; they add up): seconds this node's wall clock
        is ahead of the bus's simulated time (a skewed host clock).  ``drift``: the rate error of the node's
        clocks (0.001 runs 1 ms per second fast), on its monotonic clock (and so its timers) and its wall clock."""
        super().__init__(node_name)
        if not drift > -1.0:
            raise ValueError(f"drift must be above -1, got {drift!r}")
        self.bus = bus
        if not drift > -1.0:
            raise ValueError(f"drift must be above -1, got {drift!r}")
        self.wall_offset = float(wall_offset) + float(clock_offset)
        self.clock_offset = self.wall_offset
        self.drift = float(drift)
        self._shutdown = False
        self.logger = logging.getLogger(f"taskupdate.local.{node_name}")

    def publish(self, topic: str, data: str) -> None:
        if not self._shutdown:
            self.bus.publish(self, topic, data)

    def publish_to(self, topic: str, inbox: str, data: str) -> None:
        """On ``inbox`` if somebody subscribed to it, else on ``topic`` (as dds and rclpy do once matched)."""
        if not self._shutdown:
            self.bus.publish(self, inbox if self.bus.subscribed(inbox) else topic, data)

    def publish_raw(self, topic: str, payload: bytes) -> None:
        """Publish raw bytes, as a foreign writer could (tests of the receivers' take path)."""
        if not self._shutdown:
            self.bus.publish(self, topic, payload)

    def _take(self, topic: str, data: str | bytes, cb: Callable[[str], None]) -> None:
        """The take path: a payload that is not a string or not UTF-8 is dropped and reported, like dds does."""
        if isinstance(data, bytes):
            try:
                data = data.decode("utf-8")
            except UnicodeDecodeError as exc:
                self._invalid_sample(topic, f"undecodable sample (UnicodeDecodeError: {exc})")
                return
        if not isinstance(data, str):
            self._invalid_sample(topic, f"sample without a string 'data' ({type(data).__name__})")
            return
        cb(data)

    def subscribe(self, topic: str, callback: Callable[[str], None], qos: QosProfile | None = None) -> None:
        self.bus.subscribe(self, topic, callback, qos or qos_for(topic))

    def create_timer(self, period: float, callback: Callable[[], None]) -> Timer:
        return _LocalTimer(self.bus, self, period, callback)

    def call_soon(self, callback: Callable[[], None]) -> None:
        self.bus.schedule(0.0, lambda: self._unless_shutdown(callback))

    def _unless_shutdown(self, callback: Callable[..., None], *args: Any) -> None:
        if not self._shutdown:
            callback(*args)

    def run_in_worker(self, fn: Callable[[], Any], on_done: Callable[[Any, BaseException | None], None]) -> None:
        def job() -> None:
            if self._shutdown:
                return
            try:
                result, err = fn(), None
            except Exception as exc:  # delivered to on_done, like a thread pool would
                result, err = None, exc
            self.bus.schedule(self.bus.worker_delay, lambda: self._unless_shutdown(on_done, result, err))

        self.bus.schedule(0.0, job)

    def monotonic(self) -> float:
        """The bus clock, run at this node's rate (``drift`` since the bus started)."""
        if not self.drift:
            return self.bus.time
        return self.bus.time + self.drift * (self.bus.time - self.bus.start)

    def wall(self) -> float:
        return self.monotonic() + self.wall_offset

    def spin(self, until: Callable[[], bool] | None = None, timeout: float | None = None) -> bool:
        return self.bus.run(until=lambda: self._shutdown or (until is not None and until()),
                            duration=timeout) and not self._shutdown

    def shutdown(self) -> None:
        self._shutdown = True
        self.bus.detach(self)

    @property
    def is_shutdown(self) -> bool:
        return self._shutdown
