"""A plain cyclonedds participant on the team's topics, with no project code: what any process on the domain could
run (the attackers, recorders and flooders of the DDS tests).

``std_msgs/String`` is written out by hand (:class:`Str`, the ROS 2 DDS type name and its one ``data`` member), the
topic names follow the ROS 2 convention (``rt/<namespace>/<topic>``) and the QoS is chosen here, not taken from
the project: this module must never import ``taskupdate_ros`` (a test checks it), so a hostile publisher built on
it shows what the middleware alone lets through.

``PlainDds(domain, readers=[...])``: a volatile reliable reader per topic named (what :meth:`record` and
:meth:`take` read), writers made on first use or by :meth:`advertise` (transient-local by default, so they match
every reader of the team, durable or not).  Also run from test/helpers/sig_flood_proc.py as a script.
"""

import json
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from cyclonedds.core import Entity, Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Str(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


def reliable(durability: str = "volatile", depth: int = 100) -> Qos:
    """Reliable (1 s blocking), KEEP_LAST ``depth``, ``durability`` "volatile" or "transient_local"."""
    durable = Policy.Durability.TransientLocal if durability == "transient_local" else Policy.Durability.Volatile
    return Qos(Policy.Reliability.Reliable(duration(seconds=1)), durable, Policy.History.KeepLast(depth))


class PlainDds:
    """One participant: readers on ``readers``, writers on demand; ``recorded``: (topic, text) as read."""

    def __init__(self, domain: int, readers: Iterable[str] = (), *, namespace: str = "taskupdate",
                 reader_depth: int = 1000, writer_durability: str = "transient_local", writer_depth: int = 100) -> None:
        self.dp: DomainParticipant | None = DomainParticipant(domain)
        self.namespace = namespace.strip("/")
        self.writer_qos = reliable(writer_durability, writer_depth)
        self._topics: dict[str, Topic] = {}
        self.w: dict[str, DataWriter] = {}
        self.r: dict[str, DataReader] = {n: DataReader(self.dp, self._topic(n), qos=reliable("volatile", reader_depth))
                                         for n in readers}
        self.recorded: list[tuple[str, str]] = []

    def _topic(self, name: str) -> Topic:
        if name not in self._topics:
            self._topics[name] = Topic(self.dp, f"rt/{self.namespace}/{name}", Str)
        return self._topics[name]

    def writer(self, topic: str) -> DataWriter:
        if topic not in self.w:
            self.w[topic] = DataWriter(self.dp, self._topic(topic), qos=self.writer_qos)
        return self.w[topic]

    def advertise(self, *topics: str) -> None:
        """Make the writers now (discovery starts before the first send)."""
        for t in topics:
            self.writer(t)

    def send(self, topic: str, obj: Any) -> None:
        """Write ``obj`` on ``topic``: a text as it is, anything else as its JSON."""
        self.writer(topic).write(Str(data=obj if isinstance(obj, str) else json.dumps(obj)))

    def take(self, topic: str, n: int = 1000) -> list[str]:
        """Up to ``n`` texts waiting on ``topic``'s reader (kept in :attr:`recorded` too)."""
        texts = [s.data for s in self.r[topic].take(N=n)]
        self.recorded += [(topic, t) for t in texts]
        return texts

    def record(self, n: int = 1000) -> None:
        """Take what waits on every reader into :attr:`recorded`."""
        for topic in self.r:
            self.take(topic, n)

    def texts(self, topic: str) -> list[str]:
        """Every text recorded on ``topic``, in the order read."""
        return [t for name, t in self.recorded if name == topic]

    def close(self) -> None:
        """Delete the participant (and its writers' transient-local history) now: a later test on the same domain
        must not receive this one's samples."""
        dp, self.dp, self.w, self.r, self._topics = self.dp, None, {}, {}, {}
        if dp is not None:
            Entity.__del__(dp)
