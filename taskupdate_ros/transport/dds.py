"""Cyclone DDS transport (cyclonedds-python), wire-compatible with ROS 2 ``std_msgs/msg/String`` topics.

ROS 2 conventions (measured against Jazzy's rmw_cyclonedds_cpp and rmw_fastrtps_dynamic_cpp):

* the DDS topic of the ROS topic ``/taskupdate/token`` is ``rt/taskupdate/token``;
* the DDS type is ``std_msgs::msg::dds_::String_`` with one string member ``data``, default *final*
  extensibility, so samples are XCDR1 (ROS readers reject XCDR2);
* participant and endpoint USER_DATA carry ``typehash=RIHS01_...;`` (std_msgs/msg/String's type hash in
  Jazzy), otherwise rmw_cyclonedds warns that it cannot parse the type hash;
* QoS follows the ROS profile of each topic (:data:`taskupdate_ros.transport.base.TOPIC_QOS`); a
  TRANSIENT_LOCAL writer gets DurabilityService history = its history depth, as rmw_cyclonedds sets it,
  or a late joiner receives only the last sample;
* the domain is ``ROS_DOMAIN_ID`` (default 0); Cyclone reads ``CYCLONEDDS_URI`` itself, and
  ``config/cyclonedds_localhost.xml`` (``Peer localhost``, automatic participant index, loopback only) is
  the configuration for hosts without multicast or ROS nodes run with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

Threading: :meth:`DdsTransport.spin` runs one loop on the thread that calls it (a WaitSet over every
reader's ReadCondition and a GuardCondition) that takes samples, fires timers, runs ``call_soon``
callbacks (worker results among them) and evaluates ``until()``, one at a time.  Listeners are not used:
Cyclone may call them from its receive thread before the reader object exists.
"""

from __future__ import annotations

import heapq
import itertools
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from cyclonedds.core import (
    DDSException,
    Entity,
    GuardCondition,
    InstanceState,
    Policy,
    Qos,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from taskupdate_ros.transport.base import QosProfile, ThreadPoolWorkers, Timer, Transport, qos_for
from taskupdate_ros.transport.std_msgs_string import STRING_TYPEHASH, STRING_TYPENAME, String_

__all__ = ["DdsTransport", "String_", "STRING_TYPENAME", "STRING_TYPEHASH", "USER_DATA", "dds_qos", "dds_topic_name"]

USER_DATA = f"typehash={STRING_TYPEHASH};".encode()
MAX_WAIT_S = 0.1  # the loop wakes at least this often (Ctrl-C stays responsive)
TAKE_MAX = 4096  # samples taken from one reader per round (the other readers and timers get their turn)


def dds_topic_name(ros_name: str) -> str:
    """``/taskupdate/token -> rt/taskupdate/token`` (a relative name is taken as absolute)."""
    return "rt/" + ros_name.lstrip("/")


def domain_id_from_env() -> int:
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError as exc:
        from taskupdate_ros.errors import TaskUpdateError

        raise TaskUpdateError(f"ROS_DOMAIN_ID={raw!r} is not an integer") from exc
    if not 0 <= value <= 232:
        from taskupdate_ros.errors import TaskUpdateError

        raise TaskUpdateError(f"ROS_DOMAIN_ID={value} is outside 0..232")
    return value


def dds_qos(profile: QosProfile, writer: bool) -> Qos:
    """The Cyclone QoS rmw_cyclonedds would create for a ROS 2 profile."""
    policies: list[Any] = [
        Policy.Reliability.Reliable(duration(milliseconds=100)) if profile.reliability == "reliable"
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if profile.durability == "transient_local" else Policy.Durability.Volatile,
        Policy.History.KeepLast(profile.depth),
        Policy.Userdata(USER_DATA),
        Policy.DataRepresentation(use_cdrv0_representation=True),  # XCDR1 only, as rmw_cyclonedds sets it
    ]
    if writer and profile.durability == "transient_local":
        policies.append(Policy.DurabilityService(cleanup_delay=0, history=Policy.History.KeepLast(profile.depth),
                                                 max_samples=-1, max_instances=-1, max_samples_per_instance=-1))
    return Qos(*policies)


class _DdsTimer(Timer):
    def __init__(self, period: float, cb: Callable[[], None]) -> None:
        self.period, self.cb, self.cancelled = period, cb, False
        self.due = time.monotonic() + period

    def cancel(self) -> None:
        self.cancelled = True


class DdsTransport(ThreadPoolWorkers, Transport):
    name = "dds"

    def __init__(self, node_name: str, domain_id: int | None = None, config: str | None = None, **_: Any) -> None:
        super().__init__(node_name)
        self.domain_id = domain_id_from_env() if domain_id is None else int(domain_id)
        # CYCLONEDDS_URI is read by Cyclone itself; ``config`` (URI or XML text) overrides it for this process.
        try:
            self._domain = Domain(self.domain_id, config) if config else None
            self.participant = DomainParticipant(self.domain_id, qos=Qos(Policy.Userdata(USER_DATA)))
        except DDSException as exc:
            from taskupdate_ros.errors import TaskUpdateError

            uri = config or os.environ.get("CYCLONEDDS_URI", "")
            raise TaskUpdateError(f"cannot start Cyclone DDS on domain {self.domain_id}"
                                  + (f" with configuration {uri!r}" if uri else "") + f": {exc}") from None
        self._lock = threading.RLock()
        self._topics: dict[str, Topic] = {}
        self._writers: dict[str, DataWriter] = {}
        self._readers: list[tuple[DataReader, ReadCondition, list[Callable[[str], None]]]] = []
        self._reader_by_topic: dict[str, int] = {}
        self._waitset = WaitSet(self.participant)
        self._guard = GuardCondition(self.participant)
        self._waitset.attach(self._guard)
        self._start_queue()
        self._timers: list[tuple[float, int, _DdsTimer]] = []
        self._tseq = itertools.count()
        self._start_workers(node_name)
        self._shutdown = threading.Event()
        self._spinning = False

    # -- entities -------------------------------------------------------------------------------------
    def _topic(self, ros_name: str) -> Topic:
        t = self._topics.get(ros_name)
        if t is None:
            t = self._topics[ros_name] = Topic(self.participant, dds_topic_name(ros_name), String_)
        return t

    def advertise(self, topic: str, qos: QosProfile | None = None) -> None:
        """Create the writer now so discovery runs before the first publish."""
        if self._shutdown.is_set():
            return
        with self._lock:
            if topic not in self._writers:
                self._writers[topic] = DataWriter(self.participant, self._topic(topic),
                                                  qos=dds_qos(qos or qos_for(topic), writer=True))

    def publish(self, topic: str, data: str) -> None:
        if self._shutdown.is_set():
            return
        self.advertise(topic)
        writer = self._writers.get(topic)
        if writer is not None:  # (None: shut down meanwhile, by another thread)
            writer.write(String_(data=data))

    def matched_subscriptions(self, topic: str) -> int:
        self.advertise(topic)
        w = self._writers.get(topic)
        return len(w.get_matched_subscriptions()) if w is not None else 0

    def wait_for_acks(self, topic: str, timeout: float) -> bool:
        """Block until every matched reliable reader acknowledged ``topic``'s samples (or timeout)."""
        w = self._writers.get(topic)
        return True if w is None else bool(w.wait_for_acks(duration(seconds=timeout)))

    def subscribe(self, topic: str, callback: Callable[[str], None], qos: QosProfile | None = None) -> None:
        if self._shutdown.is_set():
            return
        with self._lock:
            idx = self._reader_by_topic.get(topic)
            if idx is not None:
                self._readers[idx][2].append(callback)
                return
            reader = DataReader(self.participant, self._topic(topic), qos=dds_qos(qos or qos_for(topic), writer=False))
            cond = ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any)
            self._waitset.attach(cond)
            self._reader_by_topic[topic] = len(self._readers)
            self._readers.append((reader, cond, [callback]))

    # -- callbacks --------------------------------------------------------------------------------------
    def create_timer(self, period: float, callback: Callable[[], None]) -> Timer:
        t = _DdsTimer(period, callback)
        self.call_soon(lambda: heapq.heappush(self._timers, (t.due, next(self._tseq), t)))
        return t

    def _wake(self) -> None:
        try:
            self._guard.set(True)
        except Exception:  # participant already deleted during shutdown
            pass

    def monotonic(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()

    def _take_all(self) -> None:
        """Take every sample of every reader; a sample that cannot be taken or decoded is dropped on its own.

        Samples are taken one by one (a batch take deserializes all of them and raises on the first bad
        one, losing the rest): a non-UTF-8 string raises UnicodeDecodeError inside cyclonedds' deserializer,
        after the sample has left the reader, so the next take gets the next sample.  A middleware error
        while taking ends this round for that reader (the WaitSet wakes the loop again)."""
        for reader, _cond, callbacks in list(self._readers):
            topic = self._topic_of(reader)
            for _ in range(TAKE_MAX):
                try:
                    samples = reader.take(N=1)
                except DDSException as exc:
                    self._invalid_sample(topic, f"middleware error while taking: {exc}")
                    break
                except Exception as exc:  # the deserializer's error: this one sample is bad
                    self._invalid_sample(topic, f"undecodable sample ({type(exc).__name__}: {exc})"[:300])
                    continue
                if not samples:
                    break
                for s in samples:
                    data = getattr(s, "data", None)
                    if isinstance(data, str):
                        for cb in list(callbacks):
                            self._safe(cb, data)
                    elif getattr(s, "sample_info", None) is not None and getattr(s.sample_info, "valid_data", True):
                        self._invalid_sample(topic, f"sample without a string 'data' ({type(data).__name__})")

    def _topic_of(self, reader: DataReader) -> str:
        for name, idx in self._reader_by_topic.items():
            if self._readers[idx][0] is reader:
                return name
        return "?"

    def _fire_timers(self) -> None:
        now = time.monotonic()
        while self._timers and self._timers[0][0] <= now:
            _, _, t = heapq.heappop(self._timers)
            if t.cancelled:
                continue
            t.due = max(t.due + t.period, now)  # no burst of catch-up ticks after a stall
            heapq.heappush(self._timers, (t.due, next(self._tseq), t))
            self._safe(t.cb)

    def spin(self, until: Callable[[], bool] | None = None, timeout: float | None = None) -> bool:
        self._spinning = True
        try:
            return self._spin(until, timeout)
        finally:
            self._spinning = False
            if self._shutdown.is_set():
                self._release()

    def _spin(self, until: Callable[[], bool] | None, timeout: float | None) -> bool:
        end = None if timeout is None else time.monotonic() + timeout
        while not self._shutdown.is_set():
            self._guard.set(False)  # cleared before draining: a later call_soon re-triggers the wait
            self._run_soon()
            self._take_all()
            self._fire_timers()
            self._run_soon()
            if until is not None and until():
                return True
            now = time.monotonic()
            if end is not None and now >= end:
                return False
            wait = MAX_WAIT_S
            if self._timers:
                wait = min(wait, max(0.0, self._timers[0][0] - now))
            if end is not None:
                wait = min(wait, max(0.0, end - now))
            if wait > 0:
                self._waitset.wait(duration(seconds=wait))
        return False

    def shutdown(self) -> None:
        if self._shutdown.is_set():
            return
        self._shutdown.set()
        self._stop_workers()
        self._wake()
        if not self._spinning:  # (from a callback: spin releases the participant when it returns)
            self._release()

    def _release(self) -> None:
        """Delete the participant now (its readers, writers and their transient-local history): a process
        that goes on (a test, the dashboard) must not keep serving this node's history on the domain."""
        with self._lock:
            participant, self._writers, self._readers = self.participant, {}, []
            self._reader_by_topic.clear()
            if getattr(self, "_released", False):
                return
            self._released = True
        try:
            Entity.__del__(participant)
        except Exception:  # already gone with the domain, or Cyclone refuses: nothing more to release
            pass

    @property
    def is_shutdown(self) -> bool:
        return self._shutdown.is_set()
