"""Cyclone DDS transport (cyclonedds-python), wire-compatible with ROS 2 ``std_msgs/msg/String`` topics.

ROS 2 conventions (measured against Jazzy's rmw_cyclonedds_cpp and rmw_fastrtps_dynamic_cpp):

* the DDS topic of the ROS topic ``/taskupdate/token`` is ``rt/taskupdate/token``;
* the DDS type is ``std_msgs::msg::dds_::String_`` with one string member ``data``, default *final*
  extensibility, so samples are XCDR1 (ROS readers reject XCDR2);
* participant and endpoint USER_DATA carry ``typehash=RIHS01_...;`` (std_msgs/msg/String's type hash in
  Jazzy), otherwise rmw_cyclonedds warns that it cannot parse the type hash;
* QoS follows the ROS profile of each topic (:data:`taskupdate_ros.kinds.KINDS`); a
  TRANSIENT_LOCAL writer gets DurabilityService history = its history depth, as rmw_cyclonedds sets it,
  or a late joiner receives only the last sample;
* the domain is ``ROS_DOMAIN_ID`` (default 0); Cyclone reads ``CYCLONEDDS_URI`` itself, and
  ``config/cyclonedds_localhost.xml`` (``Peer localhost``, automatic participant index, loopback only) is
  the configuration for hosts without multicast or ROS nodes run with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

Threading: :meth:`DdsTransport.spin` runs one loop on the thread that calls it (a WaitSet over every
reader's ReadCondition and a GuardCondition) that takes samples, fires timers, runs ``call_soon``
callbacks (worker results among them) and evaluates ``until()``, one at a time.  Listeners are not used:
Cyclone may call them from its receive thread before the reader object exists.

Batched topics: a topic whose message kind declares a ``receive_delay`` (kinds.py: ``robot_state``, 0.25 s) has
its ReadCondition outside the WaitSet, so its samples do not wake the loop; the loop takes them when they are
due (at most ``receive_delay`` after the reader was last found empty or drained: the loop's wait is bounded by
that instant while the reader holds samples) or at any earlier round that a sample of another topic woke, all
that are there at once.  Each wake of the loop cost an idle robot more than the heartbeat it took (issue 23 item
3); every other topic is taken as soon as it arrives, as before.
"""

from __future__ import annotations

import heapq
import itertools
import json
import os
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import unquote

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

from taskupdate_ros.transport.base import (
    KINDS,
    QosProfile,
    ThreadPoolWorkers,
    Timer,
    Transport,
    qos_for,
    receive_delay_for,
)
from taskupdate_ros.transport.std_msgs_string import STRING_TYPEHASH, STRING_TYPENAME, String_

__all__ = ["DdsTransport", "String_", "STRING_TYPENAME", "STRING_TYPEHASH", "USER_DATA", "dds_qos", "dds_topic_name"]

USER_DATA = f"typehash={STRING_TYPEHASH};".encode()
MAX_WAIT_S = 0.1  # the loop wakes at least this often (Ctrl-C stays responsive)
TAKE_MAX = 4096  # samples taken from one reader per round (the other readers and timers get their turn)
TAKE_BATCH = 256  # samples taken from one reader before the next reader's turn within a round
ROUND_BUDGET_S = 0.025  # a round of taking ends after this long: timers (heartbeats) and call_soon run on time
COALESCE_S = 0.005  # after a round that took samples, the loop lets more arrive for this long (batched takes)
# The middleware drops a sample whose serialized size exceeds this (Cyclone's Internal/MaxSampleSize), before it
# is reassembled or handed to Python: the largest message kind's own limit (kinds.py) and 10% for the encoding
MAX_SAMPLE_BYTES = KINDS.max_bytes * 11 // 10
QUARANTINE_AFTER = 16  # bad samples (forged, unsigned, malformed) from one DDS writer within QUARANTINE_WINDOW_S
QUARANTINE_WINDOW_S = 2.0
QUARANTINE_FIRST_S = 10.0  # then its samples are dropped unread for this long, doubling per repeat offence
QUARANTINE_MAX_S = 300.0
MAX_SOURCES = 4096  # writers tracked (the oldest entry goes first)


def dds_topic_name(ros_name: str) -> str:
    """``/taskupdate/token -> rt/taskupdate/token`` (a relative name is taken as absolute)."""
    return "rt/" + ros_name.lstrip("/")


def domain_id_from_env() -> int:
    """``ROS_DOMAIN_ID`` (unset: 0), parsed and checked by the one parser (taskupdate_ros.domain)."""
    from taskupdate_ros.domain import domain_id_from_env as parse

    value = parse()
    return 0 if value is None else value


try:  # the serialized take: samples and their SampleInfo, deserialized by the caller (cyclonedds-python 11)
    from cyclonedds._clayer import ddspy_take as _ddspy_take  # type: ignore[import-not-found,unused-ignore]
except ImportError:  # pragma: no cover - another cyclonedds-python: the public take, one sample at a time
    _ddspy_take = None

_ANY_STATE = SampleState.Any | ViewState.Any | InstanceState.Any
_CDR_BE, _CDR_LE = b"\x00\x00", b"\x00\x01"  # XCDR1 plain CDR's encapsulation, big- and little-endian


def string_data(blob: bytes) -> Any:
    """The ``data`` of a serialized ``std_msgs/String`` sample: what ``String_.deserialize(blob).data`` gives
    (the same result and the same errors: a non-UTF-8 string raises UnicodeDecodeError), without the IDL
    machinery's per-sample Python work (its deserializer was an eighth of an idle robot's CPU at n = 30, issue 23
    item 3).  XCDR1 is a 4-byte encapsulation header, a uint32 length (the terminating NUL included) and the
    bytes; anything else (another encapsulation, a length past the end) goes to the library's deserializer."""
    head = blob[:2]
    if len(blob) >= 8 and (head == _CDR_LE or head == _CDR_BE):
        n = int.from_bytes(blob[4:8], "little" if head == _CDR_LE else "big")
        if 1 <= n <= len(blob) - 8:
            return blob[8:7 + n].decode("utf-8")
    return String_.deserialize(blob).data  # (not a str: the caller reports a sample without a string)


def _take_serialized(reader: DataReader, n: int) -> list[tuple[Any, Any]]:
    """Up to ``n`` samples of ``reader`` as (serialized bytes, SampleInfo), not yet deserialized."""
    if _ddspy_take is not None:
        ret = _ddspy_take(reader._ref, _ANY_STATE, n)
        if isinstance(ret, int):
            raise DDSException(ret, "while taking")
        return list(ret)
    out: list[tuple[Any, Any]] = []
    for _ in range(n):
        try:
            samples = reader.take(N=1)
        except DDSException:
            raise
        except Exception as exc:  # this sample is undecodable (the deserializer raised): the caller reports it
            out.append((exc, None))
            continue
        if not samples:
            break
        out += [(smp, getattr(smp, "sample_info", None)) for smp in samples]
    return out


def _has_samples(cond: ReadCondition) -> bool:
    """``cond``'s reader holds samples (on a middleware error: assume it does, the take reports it)."""
    try:
        return bool(cond.triggered)
    except DDSException:
        return True


def size_limit_config(max_bytes: int = MAX_SAMPLE_BYTES) -> str:
    """The Cyclone configuration fragment that makes the middleware drop samples over ``max_bytes``."""
    return (f'<CycloneDDS><Domain Id="any"><Internal><MaxSampleSize>{int(max_bytes)}B</MaxSampleSize>'
            '</Internal></Domain></CycloneDDS>')


def _with_size_limit(config: str) -> str:
    """``config`` (a CYCLONEDDS_URI value: URIs and XML fragments, comma-separated) followed by the size limit."""
    limit = size_limit_config()
    if limit in config:
        return config
    return f"{config},{limit}" if config.strip() else limit


def _apply_size_limit() -> None:
    """Make the domain this process creates next drop oversized samples.  Cyclone creates a domain implicitly from
    ``CYCLONEDDS_URI`` with its first participant and deletes it with the last: the limit is appended to that
    variable (idempotent; child processes inherit it, harmless).  A domain already running in this process keeps
    the configuration it was created with."""
    os.environ["CYCLONEDDS_URI"] = _with_size_limit(os.environ.get("CYCLONEDDS_URI", ""))


class _Source:
    """What one remote DDS writer has cost this process: bad samples in the current window, quarantine."""

    __slots__ = ("window_start", "bad", "until", "offences", "dropped")

    def __init__(self, now: float) -> None:
        self.window_start, self.bad, self.until, self.offences, self.dropped = now, 0, 0.0, 0, 0


class _Batch:
    """A batched reader's delay (its kind's ``receive_delay``), its ReadCondition and when it is due (monotonic):
    a delay after it was last found empty or drained, 0 while cut short."""

    __slots__ = ("delay", "cond", "due")

    def __init__(self, delay: float, cond: ReadCondition) -> None:
        self.delay, self.cond, self.due = delay, cond, time.monotonic() + delay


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


def participant_index_hint(uri: str, domain_id: int) -> str:
    """What a failed participant start most likely means under a configuration with ``ParticipantIndex`` auto
    (config/cyclonedds_localhost.xml): that host's index space for the domain is full (Cyclone logs "Failed to
    find a free participant index" and raises a non-specific error).  ``uri`` is CYCLONEDDS_URI's form: file
    URIs and inline XML, comma-separated; '' where no part sets the index to auto."""
    texts = []
    for part in (p.strip() for p in re.split(r",(?=\s*(?:file:|<))", uri or "")):
        if part.startswith("file://"):
            try:
                texts.append(Path(unquote(part[len("file://"):])).read_text(errors="replace"))
            except OSError:
                continue
        elif part.startswith("<"):
            texts.append(part)
    text = "\n".join(texts)
    if not re.search(r"<ParticipantIndex>\s*auto\s*</ParticipantIndex>", text):
        return ""
    found = re.findall(r"<MaxAutoParticipantIndex>\s*(\d+)\s*</MaxAutoParticipantIndex>", text)
    top = int(found[-1]) if found else 9  # Cyclone's default; N admits N participants (indices 0 .. N-1, measured)
    return (f" (with ParticipantIndex auto at most {top} DDS processes can join domain {domain_id} on this "
            f"host: if that many run already, raise MaxAutoParticipantIndex in the configuration or use another "
            f"ROS_DOMAIN_ID)")


class DdsTransport(ThreadPoolWorkers, Transport):
    name = "dds"

    def __init__(self, node_name: str, domain_id: int | None = None, config: str | None = None, **_: Any) -> None:
        super().__init__(node_name)
        self.domain_id = domain_id_from_env() if domain_id is None else int(domain_id)
        # CYCLONEDDS_URI is read by Cyclone itself; ``config`` (URI or XML text) overrides it for this process.
        try:
            if not config:
                _apply_size_limit()
            self._domain = Domain(self.domain_id, _with_size_limit(config)) if config else None
            self.participant = DomainParticipant(self.domain_id, qos=Qos(Policy.Userdata(USER_DATA)))
        except DDSException as exc:
            from taskupdate_ros.errors import TaskUpdateError

            uri = config or os.environ.get("CYCLONEDDS_URI", "")
            raise TaskUpdateError(f"cannot start Cyclone DDS on domain {self.domain_id}"
                                  + (f" with configuration {uri!r}" if uri else "") + f": {exc}"
                                  + participant_index_hint(uri, self.domain_id)) from None
        self._lock = threading.RLock()
        self._topics: dict[str, Topic] = {}
        self._writers: dict[str, DataWriter] = {}
        self._readers: list[tuple[DataReader, ReadCondition, list[Callable[[str], None]]]] = []
        self._reader_topic: dict[int, str] = {}  # id(reader) -> its ROS topic name
        # callback -> the bytes a sample must contain for it (only_mentioning); a callback without: all
        self._mentions: dict[Callable[[str], None], bytes] = {}
        self._reader_by_topic: dict[str, int] = {}
        # id(reader) -> the batched readers (kinds.py receive_delay), not on the WaitSet
        self._batched: dict[int, _Batch] = {}
        self._waitset = WaitSet(self.participant)
        self._guard = GuardCondition(self.participant)
        self._waitset.attach(self._guard)
        self._start_queue()
        self._timers: list[tuple[float, int, _DdsTimer]] = []
        self._tseq = itertools.count()
        self._start_workers(node_name)
        self._shutdown = threading.Event()
        self._sources: dict[int, _Source] = {}
        self._next_reader = 0
        self._last_round_took = False
        self._current_source: int | None = None  # the writer of the sample being dispatched
        self._current_charged = False
        self._current_topic = "?"
        self.quarantined_samples = 0  # samples dropped unread because their writer is quarantined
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

    def publish_to(self, topic: str, inbox: str, data: str) -> None:
        """On ``inbox`` once a reader is matched there (discovery takes a moment after the first use), else on
        ``topic`` (transport.base.Transport.publish_to)."""
        if self._shutdown.is_set():
            return
        self.advertise(inbox)
        writer = self._writers.get(inbox)
        if writer is not None and writer.get_matched_subscriptions():
            writer.write(String_(data=data))
        else:
            self.publish(topic, data)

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
            delay = receive_delay_for(topic)
            if delay > 0:
                self._batched[id(reader)] = _Batch(delay, cond)
            else:
                self._waitset.attach(cond)
            self._reader_by_topic[topic] = len(self._readers)
            self._reader_topic[id(reader)] = topic
            self._readers.append((reader, cond, [callback]))

    def only_mentioning(self, topic: str, callback: Callable[[str], None], name: str) -> None:
        """``callback`` (subscribed to ``topic``) is called only for samples that contain the JSON string ``name``
        (quoted, as ``json.dumps`` writes it): a byte search in the serialized sample before it is decoded.  The
        raft topic's answers of n - 1 followers to their leader, dropped unverified by every other robot after a
        JSON look, cost each robot O(n) decodes per heartbeat round (issue 23, item 3); now they are skipped at
        the price of a ``bytes.find``."""
        with self._lock:
            self._mentions[callback] = json.dumps(name).encode()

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
        """Take the samples of every reader; a sample that cannot be taken or decoded is dropped on its own.

        Samples are taken one by one (a batch take deserializes all of them and raises on the first bad
        one, losing the rest): a non-UTF-8 string raises UnicodeDecodeError inside cyclonedds' deserializer,
        after the sample has left the reader, so the next take gets the next sample.  A middleware error
        while taking ends this round for that reader (the WaitSet wakes the loop again).

        Fairness under load: readers take turns, :data:`TAKE_BATCH` samples each, in subscription order; the
        round ends after :data:`ROUND_BUDGET_S` (the loop then fires timers and call_soon, and the next round
        starts with the reader after the one that was cut short), so a flood on one topic can neither starve
        the others nor delay the heartbeat timer.  A sample from a quarantined writer (:meth:`reject_sample`)
        is dropped before any callback sees it.

        A batched reader (a kind's ``receive_delay``: the module's docstring) takes part only when it is due or
        when another reader had samples this round; the same turns, budget and quarantine apply to it, and one
        cut short (the budget, :data:`TAKE_MAX`) stays due, so the next round takes it again."""
        readers = list(self._readers)
        self._last_round_took = False
        if not readers:
            return
        now = time.monotonic()
        deadline = now + ROUND_BUDGET_S
        start = self._next_reader % len(readers)
        order = readers[start:] + readers[:start]
        taken = {id(r[0]): 0 for r in readers}
        batched = self._batched
        # only the readers with samples (their ReadCondition triggered): a take of an empty reader cost an idle
        # robot more than its samples did (8 readers, a round at every timer; issue 23, item 3)
        active = [r for r in order if id(r[0]) not in batched and _has_samples(r[1])]
        if batched:
            woken = bool(active)  # (a round another topic's sample woke: the batched ones come along)
            for r in order:
                slot = batched.get(id(r[0]))
                if slot is None or not (woken or slot.due <= now):
                    continue
                if _has_samples(r[1]):
                    active.append(r)
                else:
                    slot.due = now + slot.delay  # empty when due: due again a delay later
            if woken and len(active) > 1:
                rank = {id(r[0]): k for k, r in enumerate(order)}
                active.sort(key=lambda r: rank[id(r[0])])  # (the round's turns stay in subscription order)
        while active:
            still = []
            for i, (reader, _cond, callbacks) in enumerate(active):
                more = self._take_batch(reader, callbacks, taken)
                slot = batched.get(id(reader))
                if slot is not None:  # drained: due a delay from now; cut short: due now (the next round)
                    drained = not more and taken[id(reader)] < TAKE_MAX
                    slot.due = time.monotonic() + slot.delay if drained else 0.0
                if time.monotonic() >= deadline:
                    # the next round starts with the reader after this one, cut short or not (starting again with
                    # a flooded reader whose one batch outlasts the budget left every reader after it unread for
                    # as long as the flood lasted: a token, raft, behind robot_state)
                    self._next_reader = (readers.index(active[i]) + 1) % len(readers)
                    return
                if more:
                    still.append((reader, _cond, callbacks))
            active = still
        self._next_reader = 0

    def _batched_wait(self, now: float) -> float:
        """Seconds until the first batched reader that holds samples is due (inf: none holds any)."""
        wait = float("inf")
        for slot in self._batched.values():
            if slot.due - now < wait and _has_samples(slot.cond):
                wait = slot.due - now
        return max(0.0, wait)

    def _take_batch(self, reader: DataReader, callbacks: list[Callable[[str], None]],
                    taken: dict[int, int]) -> bool:
        """Take up to TAKE_BATCH samples of one reader; True if it may have more (and is under TAKE_MAX).

        The serialized samples are taken in one call and deserialized one by one, after their writer was
        checked: a quarantined writer's sample costs no deserialization, a bad sample is dropped on its own."""
        topic = self._topic_of(reader)
        n = min(TAKE_BATCH, TAKE_MAX - taken[id(reader)])
        if n <= 0:
            return False
        try:
            raw = _take_serialized(reader, n)
        except DDSException as exc:
            self._invalid_sample(topic, f"middleware error while taking: {exc}")
            return False
        taken[id(reader)] += len(raw)
        if raw and id(reader) not in self._batched:  # (a batched reader's samples were let wait already)
            self._last_round_took = True
        mentions = self._mentions
        needles = [mentions.get(cb) for cb in callbacks]
        filtered = any(nd is not None for nd in needles)
        for blob, info in raw:
            handle = getattr(info, "publication_handle", None)
            if handle is not None and self._quarantined(handle):
                continue
            if not getattr(info, "valid_data", True):
                continue  # an instance-state change (a writer went away), not a message
            wanted = callbacks
            if filtered and isinstance(blob, bytes):
                wanted = [cb for cb, nd in zip(callbacks, needles, strict=True) if nd is None or nd in blob]
                if not wanted:
                    continue  # names none of this process's callbacks (only_mentioning): not decoded
            self._current_source, self._current_charged, self._current_topic = handle, False, topic
            try:
                try:
                    if isinstance(blob, Exception):
                        raise blob
                    data = string_data(blob) if isinstance(blob, bytes) else blob.data
                except Exception as exc:  # the deserializer's error (not UTF-8, ...): this one sample is bad
                    self._invalid_sample(topic, f"undecodable sample ({type(exc).__name__}: {exc})"[:300])
                    self.reject_sample("undecodable")
                    continue
                if isinstance(data, str):
                    for cb in list(wanted):
                        self._safe(cb, data)
                else:
                    self._invalid_sample(topic, f"sample without a string 'data' ({type(data).__name__})")
                    self.reject_sample("not a string")
            finally:
                self._current_source = None
        return len(raw) == n

    # -- writers that send garbage ------------------------------------------------------------------------
    def reject_sample(self, reason: str) -> None:
        """The sample being dispatched is forged or malformed (called by a node's callback): its writer is
        charged once per sample; :data:`QUARANTINE_AFTER` charges within :data:`QUARANTINE_WINDOW_S` quarantine
        it (its later samples are dropped unread) for :data:`QUARANTINE_FIRST_S`, doubling per offence.  A real
        node's writer only ever sends signed, well-formed messages, so only a hostile writer is quarantined."""
        handle = self._current_source
        if handle is None or self._current_charged:
            return
        self._current_charged = True
        now = time.monotonic()
        src = self._sources.get(handle)
        if src is None:
            if len(self._sources) >= MAX_SOURCES:
                self._sources.pop(next(iter(self._sources)))
            src = self._sources[handle] = _Source(now)
        if now - src.window_start > QUARANTINE_WINDOW_S:
            src.window_start, src.bad = now, 0
        src.bad += 1
        if src.bad >= QUARANTINE_AFTER and now >= src.until:
            period = min(QUARANTINE_MAX_S, QUARANTINE_FIRST_S * 2 ** src.offences)
            src.offences += 1
            src.until, src.bad = now + period, 0
            self._invalid_sample(self._current_topic, f"a DDS writer (instance handle {handle}) sent "
                                 f"{QUARANTINE_AFTER} forged or malformed samples within {QUARANTINE_WINDOW_S:g} s "
                                 f"(last: {reason}); "
                                 f"its samples are dropped unread for {period:g} s")

    def _quarantined(self, handle: int) -> bool:
        src = self._sources.get(handle)
        if src is None or src.until == 0.0:
            return False
        if time.monotonic() < src.until:
            src.dropped += 1
            self.quarantined_samples += 1
            return True
        if src.dropped:
            self.logger.warning("dds: quarantine of writer %d ended; %d of its samples were dropped unread",
                                handle, src.dropped)
            src.dropped = 0
        src.until = 0.0
        return False

    def _topic_of(self, reader: DataReader) -> str:
        return self._reader_topic.get(id(reader), "?")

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
            if self._batched:
                wait = min(wait, self._batched_wait(now))
            if wait > 0:
                if self._last_round_took:  # samples come in bursts: take the next ones in one round, not one each
                    # (an Event wait, not time.sleep: under libfaketime clock_nanosleep fails with EINVAL)
                    self._shutdown.wait(min(wait, COALESCE_S))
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
            self._batched.clear()
            self._reader_topic.clear()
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
