"""The simulated world of one seed: the whole team (real RobotNode, TeamLog, TokenProtocol code) on a local bus
with simulated time, an operator injecting signed tasks, and the fault schedule applied to it.

Nothing here runs concurrently and nothing reads the wall clock for a decision: the bus executes events in
(simulated time, insertion) order, keys and boot ids are derived from the seed, every random choice comes
from a ``random.Random`` seeded by the seed, so one seed gives one trace, byte for byte.  The trace is one
line per published message (time, sender, type, a digest of the message without its signature and the
wall-clock measurements it carries: ``timings``, ``compute_s``) plus one per fault action.

The checks of the invariants are in :mod:`taskupdate_ros.sim.invariants`; this module records what they read:
every allocation each robot adopts (wrapping its runner's ``on_allocation``), its tables, internal errors,
robot_lost / robot_restarted events, and what was admitted into the task order.
"""

from __future__ import annotations

import base64
import hashlib
import json
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from taskupdate_ros.allocation.random_tables import random_tables
from taskupdate_ros.allocation.wire import encode_tables
from taskupdate_ros.consensus import MemoryStorage
from taskupdate_ros.nodes import decode_cache, messages
from taskupdate_ros.nodes.admission import AdmissionLimits
from taskupdate_ros.nodes.behaviour_store import MemoryBehaviourStore
from taskupdate_ros.nodes.planner import Planner, TablePlanner
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.nodes.state import MemoryPeerBoots
from taskupdate_ros.security import Security
from taskupdate_ros.security.envelope import boot_text
from taskupdate_ros.security.keys import Member, Team
from taskupdate_ros.sim.faults import Fault, Workload
from taskupdate_ros.tables import RobotTables
from taskupdate_ros.transport.base import qos_for, topic_name
from taskupdate_ros.transport.local import LocalBus, LocalTransport

NS = "/taskupdate"
STEP = 0.25  # the robots' step period (liveness 3 s, token_retry 1.25 s, stall 5.5 s, grace 2 s, forget 30 s)
CHECK_EVERY = STEP  # the invariants are checked after every simulated step
LATENCY = 0.002
FLOOD_CPU = 0.0004  # simulated CPU seconds a receiver spends on each message under the flood mix (a verify)
OPERATOR = "operator"
ATTACKER = "mallory"  # the node name of the holder of a stolen key (it signs as the robot it stole from)
FLOODER = "flooder"
_SIG = re.compile(r'"sig":"[^"]*"')
_TIMINGS = re.compile(r'"timings":\{[^{}]*\}')
_QUOTED = re.compile(r'\\"(?:timings\\":\{[^{}]*\}|sig\\":\\"[^\\"]*\\")')  # in a quoted message (Allocate)
_KIND = re.compile(r'"kind":"([a-z_]+)"')


@lru_cache(maxsize=1)
def paper_scenario() -> Any:
    from taskupdate_ros.model import load_scenario

    return load_scenario(Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml")


def seeded_hex(*parts: object, n: int = 16) -> str:
    return hashlib.sha256("/".join(map(str, parts)).encode()).hexdigest()[:n]


def seeded_team(seed: int, robots: Sequence[str],
                operators: Sequence[str]) -> tuple[Team, dict[str, Ed25519PrivateKey]]:
    """The team file and keys of one seed (the same every run: signatures are deterministic with Ed25519)."""
    team, keys = Team(source=f"<sim seed {seed}>"), {}
    for role, ids in (("robot", robots), ("operator", operators)):
        for mid in ids:
            keys[mid] = Ed25519PrivateKey.from_private_bytes(hashlib.sha256(f"sim/{seed}/{mid}".encode()).digest())
            team.members[mid] = Member(mid, role, keys[mid].public_key())
    return team, keys


class SimPlanner(TablePlanner):
    """TablePlanner with seeded random tables per task (random_tables: feasible sets closed under subsets,
    monotone, non-additive costs).  ``moving``: the tables depend on the execution state too (the steps made),
    as synthesis computes them from where the robot is; else one robot's tables for a task are the same
    whenever it computes them (what the protocol tests' TablePlanner assumes: a restarted robot recomputes
    the tables it signed before)."""

    def __init__(self, seed: int, robot_id: str, moving: bool = False) -> None:
        super().__init__(robot_id, {"": 0.0})
        self.seed = seed
        self.moving = moving

    def compute_tables(self, snapshot: Any, subtasks: Sequence[str]) -> RobotTables:
        where = f"/{snapshot}" if self.moving else ""
        rng = random.Random(f"{self.seed}/tables/{self.robot_id}/{'|'.join(subtasks)}{where}")
        self.computed += 1
        return random_tables(rng, self.robot_id, len(subtasks), p_able=0.7)


class SimTransport(LocalTransport):
    """A local transport with a seeded synthesis time per job and, where ``cpu`` > 0, one callback thread of
    limited speed: every delivery and timer waits in one FIFO and costs ``cpu`` simulated seconds (a flood of
    bad signatures then delays this node's heartbeats, as on a real machine)."""

    def __init__(self, name: str, bus: LocalBus, *, compute: Callable[[], float] | None = None, cpu: float = 0.0,
                 clock_offset: float = 0.0, drift: float = 0.0) -> None:
        super().__init__(name, bus, clock_offset=clock_offset, drift=drift)
        self.compute = compute
        self.cpu = cpu
        self._inbox: list[Callable[[], None]] = []
        self._busy_until = 0.0
        self._draining = False

    def _run(self, fn: Callable[[], None]) -> None:
        if not self.cpu:
            fn()
            return
        self._inbox.append(fn)
        if not self._draining:
            self._draining = True
            self.bus.schedule(max(0.0, self._busy_until - self.bus.time), self._drain)

    def _drain(self) -> None:
        if self.is_shutdown:
            self._inbox.clear()
            return
        fn = self._inbox.pop(0)
        self._busy_until = self.bus.time + self.cpu
        fn()
        if self._inbox:
            self.bus.schedule(self.cpu, self._drain)
        else:
            self._draining = False

    def _take(self, topic: str, data: str | bytes, cb: Callable[[str], None]) -> None:
        self._run(lambda: LocalTransport._take(self, topic, data, cb))

    def create_timer(self, period: float, callback: Callable[[], None]) -> Any:
        return super().create_timer(period, lambda: self._run(callback))

    def run_in_worker(self, fn: Callable[[], Any], on_done: Callable[[Any, BaseException | None], None]) -> None:
        delay = self.compute() if self.compute is not None else 0.0

        def job() -> None:
            if self.is_shutdown:
                return
            try:
                result, err = fn(), None
            except Exception as exc:  # delivered to on_done, like a worker pool would
                result, err = None, exc
            self.bus.schedule(delay, lambda: None if self.is_shutdown else self._run(lambda: on_done(result, err)))

        self.bus.schedule(0.0, job)


class SimBus(LocalBus):
    def __init__(self, world: World) -> None:
        super().__init__(latency=LATENCY)
        self.world = world

    def publish(self, sender: LocalTransport, topic: str, data: str | bytes) -> None:
        if isinstance(data, str) and sender.node_name != FLOODER:
            self.world.on_publish(sender.node_name, topic, data)
        super().publish(sender, topic, data)


@dataclass
class Adoption:
    time: float
    robot: str
    life: int
    task_id: str
    decision: str  # alpha and assignments, canonical JSON
    turn_taken: bool
    seq: int | None


@dataclass
class Life:
    """One process of one robot: its node and what it adopted, in order."""

    robot: str
    n: int
    node: RobotNode
    started: float
    adopted: list[Adoption] = field(default_factory=list)
    position: dict[str, int] = field(default_factory=dict)  # task_id -> index among its turn-taken adoptions
    checked_tables: set[str] = field(default_factory=set)
    revocations_seen: set[tuple[str, str]] = field(default_factory=set)
    finished_upto: int = 0  # the highest seq whose behaviour's prefix this life completed


class World:
    """One seed's team, operator, faults and records (see the module docstring)."""

    def __init__(self, seed: int, wl: Workload, faults: Sequence[Fault], kinds: Sequence[str],
                 per_operator: int | None = None) -> None:
        """``per_operator``: the robots' admission bound per operator (None: AdmissionLimits' default)."""
        self.seed = seed
        self.limits = None if per_operator is None else AdmissionLimits(per_operator, max(8, 4 * per_operator))
        self.wl = wl
        self.faults = list(faults)
        self.kinds = tuple(kinds)
        self.bus = SimBus(self)
        self.t0 = self.bus.time
        self.trace: list[str] = []
        self.spare = f"robot{len(wl.robots) + 1}"  # in the team file, never started (a spare robot)
        self.team, self.keys = seeded_team(seed, [*wl.robots, self.spare], [OPERATOR])
        self.clock: dict[str, tuple[float, float]] = {f.robot: (float(f.params["offset"]), float(f.params["drift"]))
                                                      for f in self.faults if f.kind == "clock" and f.robot}
        self.cpu = FLOOD_CPU if "flood" in self.kinds else 0.0
        self.lives: dict[str, Life] = {}
        self.history: list[Life] = []
        self.down: set[str] = set()
        self.life_count: dict[str, int] = {}
        self.disks: dict[str, MemoryStorage] = {}  # each robot's disk: its share of the committed log
        self.behaviours: dict[str, MemoryBehaviourStore] = {}  # and its behaviour state (nodes/behaviour_store.py)
        self.peer_boots: dict[str, MemoryPeerBoots] = {}  # and the senders' boots it heard (nodes/state.py)
        self.decisions: dict[str, tuple[str, Adoption]] = {}  # task_id -> (decision, first adoption)
        self.seq_tasks: dict[int, str] = {}
        self.admitted: dict[str, float] = {}  # task ids the log admitted -> when first seen
        self.rejected: dict[str, str] = {}
        self.injected: dict[str, float] = {}
        self.lost_events: dict[str, list[float]] = {}  # robot -> times some robot declared it lost / restarted
        self.errors: dict[str, list[str]] = {}  # robot -> its internal error events' messages
        self.done: set[tuple[str, int]] = set()  # operator sub-tasks some life finished (invariants.held_subtasks)
        self.violations: list[tuple[float, str, str]] = []  # (time, kind, what)
        self.partitions: list[Fault] = []
        self.net_rng = random.Random(f"{seed}/net")
        self.compute_rng = random.Random(f"{seed}/compute")
        self.windows = [f for f in self.faults if f.kind in ("drop", "loss", "dup", "delay")]
        self.targeted: dict[str, str] = {}  # attacker message text -> the only receiver it reaches
        self.bus.fault = self._fault
        self.operator_t = SimTransport(OPERATOR, self.bus)
        self.operator = messages.Codec(Security.in_memory(self.team, self.keys, OPERATOR), self.operator_t.now)
        self._deterministic_boot(self.operator, OPERATOR, 0)
        from taskupdate_ros.sim.hostile import Attacker

        self.attacker: Attacker | None = None
        if any(f.kind == "hostile" for f in self.faults):
            stolen = next(f.robot for f in self.faults if f.kind == "hostile")
            assert stolen is not None
            self.attacker = Attacker(self, stolen)
        for rid in wl.robots:
            self.start(rid)
        for at, tid, subs in wl.tasks:
            self.bus.schedule(at, self._injection(tid, subs))
        for f in self.faults:
            self.bus.schedule(f.at, self._application(f))

    def _injection(self, tid: str, subs: Sequence[str]) -> Callable[[], None]:
        return lambda: self.inject(tid, subs)

    def _application(self, f: Fault) -> Callable[[], None]:
        return lambda: self.apply(f)

    # ------------------------------------------------------------------------------------------ time
    def now(self) -> float:
        return self.bus.time - self.t0

    def note(self, line: str) -> None:
        self.trace.append(f"{self.now():9.4f} {line}")

    # ------------------------------------------------------------------------------------------ robots
    def _deterministic_boot(self, codec: messages.Codec, who: str, life: int) -> None:
        """A boot epoch from the seed's world, not the host's clock: the life number (it increases across a
        robot's restarts, as its state_dir's boot.db makes it on a real host)."""
        if codec.signer is not None:
            codec.signer.epoch = life + 1
            codec.signer.boot = boot_text(life + 1)

    def planner(self, rid: str) -> Planner:
        if self.wl.planner == "paper":
            from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner

            return ScenarioPlanner(paper_scenario(), rid)
        return SimPlanner(self.seed, rid, moving=self.wl.planner == "moving")

    def compute_time(self) -> float:
        lo, hi = (0.2, 1.0) if self.wl.planner == "paper" else (0.01, 0.4)
        return round(self.compute_rng.uniform(lo, hi), 4)

    def start(self, rid: str, disk: bool = True) -> None:
        """``rid`` started (again); ``disk=False``: with an empty store (its disk lost, or no state_dir)."""
        n = self.life_count.get(rid, 0) + 1
        self.life_count[rid] = n
        offset, drift = self.clock.get(rid, (0.0, 0.0))
        tr = SimTransport(rid, self.bus, compute=self.compute_time, cpu=self.cpu, clock_offset=offset, drift=drift)
        if not disk:
            self.disks[rid] = MemoryStorage()
            self.behaviours[rid] = MemoryBehaviourStore()
            self.peer_boots[rid] = MemoryPeerBoots()
        store = self.disks.setdefault(rid, MemoryStorage())  # its share of the team's log survives its crashes
        behaviour = self.behaviours.setdefault(rid, MemoryBehaviourStore())  # (so does what it executes)
        peers = self.peer_boots.setdefault(rid, MemoryPeerBoots())  # (and the boots it heard: state.PeerBoots)
        node = RobotNode(tr, self.planner(rid), NS, STEP, security=Security.in_memory(self.team, self.keys, rid),
                         admission=self.limits, consensus_storage=store, behaviour=behaviour, peer_boots=peers)
        self._deterministic_boot(node.codec, rid, n)
        life = Life(rid, n, node, self.now())
        self.lives[rid] = life
        self.history.append(life)
        self.down.discard(rid)
        self._watch(life)
        if n > 1:
            self.note(f"restart {rid} (life {n}{'' if disk else ', without its disk'})")

    def kill(self, rid: str) -> None:
        life = self.lives.get(rid)
        if life is None or rid in self.down:
            return
        life.node.t.shutdown()
        self.down.add(rid)
        self.note(f"crash {rid}")

    def live(self) -> list[Life]:
        return [lf for r, lf in sorted(self.lives.items()) if r not in self.down]

    def _watch(self, life: Life) -> None:
        runner = life.node.runner
        orig = runner.on_allocation

        def on_allocation(msg: dict[str, Any], text: str | None) -> None:
            before = life.node.book.get(msg["task_id"])
            had = before is not None and before.allocation is not None
            orig(msg, text)
            rec = life.node.book.get(msg["task_id"])
            if not had and rec is not None and rec.allocation is msg:
                self.adopted(life, rec, msg)

        runner.on_allocation = on_allocation  # type: ignore[method-assign]

    def adopted(self, life: Life, rec: Any, msg: dict[str, Any]) -> None:
        from taskupdate_ros.sim import invariants

        a = Adoption(self.now(), life.robot, life.n, rec.task_id,
                     json.dumps(msg["alpha"]),
                     bool(rec.token.turn_taken), rec.seq)
        life.adopted.append(a)
        invariants.on_adoption(self, life, a)

    # ------------------------------------------------------------------------------------------ operator
    def inject(self, tid: str, subtasks: Sequence[str]) -> None:
        msg = messages.make("new_task", OPERATOR, self.operator_t.now(), task_id=tid, subtasks=list(subtasks))
        self.injected[tid] = self.now()
        self.operator_t.publish(topic_name(NS, "new_task"), self.operator.encode("new_task", msg))

    # ------------------------------------------------------------------------------------------ faults
    def apply(self, f: Fault) -> None:
        self.note(f"fault {f.describe()}")
        if f.kind == "crash" and f.robot:
            rid = f.robot
            self.kill(rid)
            if f.params.get("disk") == "lost" and self._may_lose_disk(rid):
                self.bus.schedule(f.duration, lambda: self.start(rid, disk=False))
            else:
                self.bus.schedule(f.duration, lambda: self.start(rid))
        elif f.kind == "powercut":
            for rid in list(self.wl.robots):
                self.kill(rid)
            self.bus.schedule(f.duration, self._restart_all)
        elif f.kind == "partition":
            self.partitions.append(f)
            self.bus.schedule(f.duration, lambda: self._heal(f))
        elif f.kind == "hostile" and self.attacker is not None:
            self.attacker.forge(f)
        elif f.kind == "flood":
            from taskupdate_ros.sim.hostile import flood

            flood(self, f)

    def _may_lose_disk(self, rid: str) -> bool:
        """A disk loss the protocol absorbs (docs/PROTOCOL.md, "Learners"): the robot is a learner until it
        has caught up, so the others running must be a majority of the team file without it (with the spare
        never started, a team of 3 has no robot to spare: its crash keeps the disk)."""
        voters = [r for r in self.wl.robots if r != rid and r not in self.down]
        return len(voters) >= (len(self.wl.robots) + 1) // 2 + 1

    def _restart_all(self) -> None:
        for r in self.wl.robots:
            if r in self.down:
                self.start(r)

    def _heal(self, f: Fault) -> None:
        self.partitions.remove(f)
        self.note(f"heal {f.robot}")

    def _fault(self, topic: str, data: str, sender: str, receiver: str) -> list[float] | None:
        if sender == receiver:
            return None
        only = self.targeted.get(data)
        if only is not None and receiver != only:
            return []
        kind = topic.rsplit("/", 1)[-1]
        durable = qos_for(topic).durability == "transient_local"
        now = self.now()
        for p in self.partitions:
            if (sender == p.robot) != (receiver == p.robot):
                # a reliable writer keeps what a cut-off reader has not acknowledged, and transient-local history
                # is replayed when they match again: durable samples arrive once the partition heals; volatile
                # ones (heartbeats, tokens, requests, events) are lost
                heal = p.at + p.duration - now + LATENCY
                if kind not in ("robot_state", "events"):
                    self.note(f"cut {kind} {sender}->{receiver}" + (f" (held {heal:.3f}s)" if durable else ""))
                return [heal] if durable else []
        delays: list[float] = [LATENCY]
        for w in self.windows:
            if not w.at <= now < w.at + w.duration or w.params.get("topic", kind) != kind:
                continue
            if w.kind == "drop" and durable:
                continue  # drop: volatile topics only (a reliable transient-local sample is retransmitted)
            if self.net_rng.random() >= float(w.params["p"]):
                continue
            if w.kind in ("drop", "loss"):
                delays = []
            elif w.kind == "dup" and delays:
                delays = delays + [LATENCY + round(self.net_rng.uniform(0.0, 0.5), 4)]
            elif w.kind == "delay" and delays:
                delays = [d + round(self.net_rng.uniform(0.0, float(w.params["max"])), 4) for d in delays]
            if kind not in ("robot_state", "events"):
                self.note(f"{w.kind} {kind} {sender}->{receiver} {','.join(f'{d:.3f}' for d in delays)}")
        return delays

    # ------------------------------------------------------------------------------------------ records
    def on_publish(self, sender: str, topic: str, data: str) -> None:
        kind = topic.rsplit("/", 1)[-1]
        norm = _QUOTED.sub("", _TIMINGS.sub('"timings":{}', _SIG.sub('"sig":""', data)))
        if kind == "events":
            m = _KIND.search(data)
            ev = m.group(1) if m else "?"
            norm = ev
            if ev in ("error", "robot_lost", "robot_restarted"):
                self._event(sender, ev, data)
        digest = hashlib.sha1(norm.encode()).hexdigest()[:12]
        self.trace.append(f"{self.now():9.4f} {sender} {kind} {digest}{summary(kind, data)}")

    def _event(self, sender: str, ev: str, data: str) -> None:
        msg = json.loads(data)
        if ev == "error":
            self.errors.setdefault(sender, []).append(str(msg.get("message")))
        else:
            robot = (msg.get("details") or {}).get("robot")
            if isinstance(robot, str):
                self.lost_events.setdefault(robot, []).append(self.now())


def summary(kind: str, data: str) -> str:
    """The few fields of a message a reader of the trace needs (heartbeats and events: none)."""
    if kind in ("robot_state", "events"):
        return ""
    try:
        m = json.loads(data)
    except ValueError:
        return " (not JSON)"
    tid = m.get("task_id")
    if kind == "token":
        tok = m.get("token") or {}
        return f" {tid} hop {m.get('hop')} -> {m.get('to')} visited {tok.get('visited')} alpha {tok.get('alpha')}"
    if kind == "allocation":
        return f" {tid} alpha {m.get('alpha')} turns {m.get('turns')}"
    if kind == "new_task":
        return f" {tid} {len(m.get('subtasks') or [])} sub-task(s)" + (f" origin {m['origin']}" if m.get("origin")
                                                                      else "")
    if kind == "tables":
        return f" {tid} of {(m.get('tables') or {}).get('robot')}"
    return f" {tid}" if tid else ""


def forged_tables(robot: str, m: int) -> dict[str, Any]:
    """Tables that claim every set of ``m`` sub-tasks feasible at no cost (a liar's)."""
    from itertools import combinations

    costs = {frozenset(c): 0.0 for k in range(m + 1) for c in combinations(range(m), k)}
    return encode_tables(RobotTables(robot, m, [1] * m, costs))


def bad_signature(seed: int, k: int) -> str:
    return base64.b64encode(hashlib.sha512(f"{seed}/flood/{k}".encode()).digest()).decode()


class DecodeCache:
    """decode_cache on for the run (every node of the process decodes and verifies each text once), restored
    after: what ``taskupdate team`` does for the robots it hosts."""

    def __enter__(self) -> DecodeCache:
        self.was = decode_cache.signatures() is not None
        if not self.was:
            decode_cache.enable()
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.was:
            decode_cache.disable()
