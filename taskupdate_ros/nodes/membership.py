"""Who is on the team as one robot sees it: heartbeats, lost and restarted robots, quorum, coordinator.

Every rule that depends on who is live lives here, so "who is the coordinator" is written once
(:meth:`Membership.is_coordinator`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.nodes.clocks import DEFAULT_BOUND, ClockOffsets
from taskupdate_ros.nodes.reliability import ReliabilityConfig


@dataclass
class Peer:
    last_seen: float
    status: str = "?"
    info: dict[str, Any] = field(default_factory=dict)  # its latest robot_state message (read-only: in a team
    # process the same object for all nodes, nodes/decode_cache.py)


@dataclass(frozen=True)
class Heard:
    """What one heartbeat told: a robot seen for the first time, back after being lost, or restarted."""

    new: bool = False
    rejoined: bool = False
    restarted: bool = False
    skew: float | None = None  # its clock has just been found off mine by more than the bound (seconds)

    @property
    def appeared(self) -> bool:
        return self.new or self.rejoined or self.restarted


class Membership:
    """Peers and their liveness (a robot is live while its last heartbeat is younger than liveness_timeout)."""

    def __init__(self, robot_id: str, clock: Callable[[], float], config: ReliabilityConfig,
                 wall: Callable[[], float] | None = None, max_clock_offset: float = DEFAULT_BOUND) -> None:
        """``clock``: monotonic (every liveness decision); ``wall``: the wall clock (default ``clock``): ``boot``,
        the start stamp this robot's heartbeats carry, and the peers' clock offsets (reported beyond
        ``max_clock_offset`` seconds; :mod:`~taskupdate_ros.nodes.clocks`)."""
        self.robot_id = robot_id
        self.clock = clock
        self.config = config
        self.started = clock()
        self.boot = (wall or clock)()  # wall-clock stamp of this process's start (heartbeat ``boot``)
        self.clocks = ClockOffsets(wall or clock, max_clock_offset)
        self.peers: dict[str, Peer] = {robot_id: Peer(self.started, "executing")}
        self.voters: frozenset[str] = frozenset()  # the team's voters (set_voters): counted even when never heard
        self._sorted: list[str] = []  # sorted(self.peers) (peers are only ever added)
        self.lost: set[str] = set()  # robots declared lost (silent for longer than liveness_timeout)
        self.outsiders: dict[str, float] = {}  # robots whose team file differs -> last heard (note_outsider)
        self.restarts: dict[str, float] = {}  # robot -> boot stamp of its latest restart (its wall clock)
        self.previous_boots: dict[str, Any] = {}  # robot -> the boot it had before its latest restart
        self._quorum_since: float | None = self.started
        self._had_quorum = True  # (alone without voters it is its own quorum, from the start)
        self.last_tick = self.started  # when this robot's own loop last ran its watchdog
        self.last_beat = self.started  # when this robot last published its heartbeat
        self.stalls = 0  # own-loop stalls longer than liveness_timeout seen so far
        self.last_stall_at: float | None = None

    # ------------------------------------------------------------------------------------------ views
    def live(self) -> list[str]:
        now = self.clock()
        live = {r for r, p in self.peers.items() if now - p.last_seen <= self.config.liveness_timeout}
        live.add(self.robot_id)
        return sorted(live)

    def team(self) -> list[str]:
        """The robots the quorum is counted in: every robot heard from, less those lost for ``forget_after``;
        outsiders (a robot of my team file whose team file differs) count here but are never live, so neither
        side of a team-file mismatch decides alone."""
        now = self.clock()
        return sorted({self.robot_id} | {r for r, p in self.peers.items()
                                         if now - p.last_seen <= self.config.forget_after}
                      | {r for r, at in self.outsiders.items() if now - at <= self.config.forget_after})

    def note_outsider(self, robot: str) -> None:
        """A heartbeat of ``robot`` whose team file differs from mine: not a member (never live)."""
        self.outsiders[robot] = self.clock()  # (a member before keeps its entry: it goes lost if it stays so)
        while len(self.outsiders) > 1024:
            self.outsiders.pop(next(iter(self.outsiders)))

    def coordinator(self, excluding: str | None = None) -> str | None:
        """The first live robot (sorted ids) other than ``excluding``: it answers for what ``excluding``
        cannot (catch-up of a newcomer, re-allocation of a lost robot's sub-tasks); with no argument, the
        robot that starts tokens and recovers stalled ones.  (Asked at every heartbeat a waiting robot hears:
        the sorted ids are kept and scanned up to the first live one, not :meth:`live` built each time, which
        cost every robot O(n) per heartbeat, O(n^2) a second; issue 23.)"""
        if len(self._sorted) != len(self.peers):
            self._sorted = sorted(self.peers)
        return next((r for r in self._sorted if r != excluding and self.is_live(r)), None)

    def is_coordinator(self, excluding: str | None = None) -> bool:
        return self.coordinator(excluding) == self.robot_id

    def set_voters(self, voters: Sequence[str]) -> None:
        """The robots whose majority decides (the node's voters): a robot that hears none of them is not a
        team of one."""
        self.voters = frozenset(voters)
        if not self.has_quorum():  # it never had one: nothing to report as lost, nor "again" when it comes
            self._quorum_since, self._had_quorum = None, False

    def quorum_team(self) -> list[str]:
        """The robots the quorum is counted in: :meth:`team` and the voters, heard or not."""
        return sorted(set(self.team()) | self.voters)

    def has_quorum(self) -> bool:
        """More than half of the team is live (exactly half: the half with the smallest id); the team is the
        robots heard from and the voters, heard or not.

        Only a robot with a quorum starts a token, publishes an allocation or re-allocates sub-tasks, so a
        robot cut off from the others (a network partition) never allocates a task a second time, and a robot
        that has heard no one yet (just restarted, its heartbeat reader behind) never starts a token whose
        order is itself alone (its allocation would name no one else: the log would commit sub-tasks unassigned)."""
        team, live = self.quorum_team(), self.live()
        return 2 * len(live) > len(team) or (2 * len(live) == len(team) and team[0] in live)

    def up_for_grace(self) -> bool:
        return self.clock() - self.started >= self.config.startup_grace

    def settled(self) -> bool:
        """Up for startup_grace and in a quorum for startup_grace (time to hear the team's state first)."""
        now = self.clock()
        return (self.up_for_grace() and self._quorum_since is not None
                and now - self._quorum_since >= self.config.startup_grace and not self.self_silent()
                and self.has_quorum())

    def is_live(self, robot: str) -> bool:
        """As ``robot in self.live()``, without building the list."""
        if robot == self.robot_id:
            return True
        p = self.peers.get(robot)
        return p is not None and self.clock() - p.last_seen <= self.config.liveness_timeout

    def knows(self, robot: str) -> bool:
        return robot in self.peers

    def info(self, robot: str) -> dict[str, Any]:
        p = self.peers.get(robot)
        return p.info if p is not None else {}

    # ------------------------------------------------------------------------------------------ updates
    def heard(self, msg: dict[str, Any], at: float | None = None) -> Heard:
        """Record a peer's heartbeat (its robot_state message); ``at``: when it arrived, if it is checked only now
        (nodes/heartbeat.py, ``check_late``: its stamp is then no clock sample, and the peer's last heartbeat
        never moves back)."""
        rid = msg["robot"]
        self.outsiders.pop(rid, None)
        prev = self.peers.get(rid)
        now = self.clock()
        if at is not None:  # (never earlier than what is known: a stall of my own loop moved it forward, note_tick)
            now = max(at, prev.last_seen) if prev is not None else at
        self.peers[rid] = Peer(now, msg["status"], msg)
        rejoined = rid in self.lost
        old_boot = prev.info.get("boot") if prev is not None else None
        restarted = not rejoined and old_boot is not None and msg.get("boot") != old_boot
        stamp = msg.get("stamp")
        skew = self.clocks.sample(rid, stamp) if isinstance(stamp, (int, float)) and at is None else None
        if rejoined:
            self.lost.discard(rid)
        elif restarted:
            self.restarts[rid] = self.clocks.to_local(rid, float(msg.get("boot") or 0.0))
            self.previous_boots[rid] = old_boot
        return Heard(new=prev is None, rejoined=rejoined, restarted=restarted, skew=skew)

    def heard_again(self, rid: str, msg: dict[str, Any]) -> float | None:
        """:meth:`heard` for a heartbeat of a peer heard before, not lost, whose content is that of the last one
        :meth:`heard` took from it but for its stamp, seq and execution progress (nodes/heartbeat.py: it is
        neither new, nor back, nor restarted): its time, latest message and clock sample; returns the skew to
        report, as :attr:`Heard.skew`."""
        self.outsiders.pop(rid, None)
        p = self.peers[rid]
        p.last_seen, p.info = self.clock(), msg
        stamp = msg.get("stamp")
        return self.clocks.sample(rid, stamp) if isinstance(stamp, (int, float)) else None

    def previous_boot(self, robot: str) -> Any:
        """The boot ``robot`` had before its latest restart (None: none seen)."""
        return self.previous_boots.get(robot)

    def local_stamp(self, sender: str | None, stamp: float) -> float:
        """A stamp of ``sender``'s wall clock on mine (its estimated offset removed; 0 for an operator)."""
        return self.clocks.to_local(sender, stamp)

    def restarted_since(self, robot: str, stamp: float) -> bool:
        """``robot`` restarted after ``stamp`` (on my wall clock: :meth:`local_stamp`)."""
        return robot in self.restarts and stamp < self.restarts[robot]

    def note_tick(self) -> float:
        """Called first thing every step: if this robot's own loop stalled for longer than liveness_timeout
        (a frozen process, a machine under load), the time it could not listen does not count against the
        others: their last heartbeat is moved forward by the stall, so a stalled robot neither declares the
        whole team lost nor forgets it and finds itself a quorum of one.  Returns the stall (0 if none)."""
        now = self.clock()
        gap, self.last_tick = now - self.last_tick, now
        if gap <= self.config.liveness_timeout:
            return 0.0
        self.stalls += 1
        self.last_stall_at = now
        for rid, p in self.peers.items():
            if rid != self.robot_id:
                p.last_seen = min(now, p.last_seen + gap)
        return gap

    def note_beat(self) -> None:
        self.last_beat = self.clock()

    def stalled_lately(self) -> bool:
        """My own loop stalled (or my heartbeats paused) within ``stall_timeout``: the others may have counted
        me lost meanwhile (and a hand-over made then may still be resent)."""
        at = self.last_stall_at
        return self.self_silent() or (at is not None and self.clock() - at <= self.config.stall_timeout)

    def self_silent(self) -> bool:
        """My last heartbeat is older than liveness_timeout: the others may count me as lost right now and
        take over what is addressed to me; I publish a heartbeat and hear them first before acting on a token."""
        return self.clock() - self.last_beat > self.config.liveness_timeout

    def detect_lost(self) -> list[tuple[str, float]]:
        """Robots that have just become silent for longer than liveness_timeout, with how long."""
        now = self.clock()
        newly = [(r, now - p.last_seen) for r, p in sorted(self.peers.items())
                 if r != self.robot_id and r not in self.lost and now - p.last_seen > self.config.liveness_timeout]
        self.lost.update(r for r, _ in newly)
        return newly

    def update_quorum(self) -> str | None:
        """``"regained"`` or ``"lost"`` when this robot's view of the quorum has just changed, else None."""
        if self.has_quorum():
            if self._quorum_since is None:
                self._quorum_since = self.clock()
                first, self._had_quorum = not self._had_quorum, True
                return None if first else "regained"
        elif self._quorum_since is not None:
            self._quorum_since = None
            return "lost"
        return None
