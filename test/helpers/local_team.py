"""A robot team on the deterministic local bus, with its monitor and injector (shared by the node tests)."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from taskupdate_ros.consensus import MemoryStorage
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.planner import Planner, TablePlanner
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.security import Security, generate_team
from taskupdate_ros.transport.local import LocalBus, LocalTransport

NS = "/taskupdate"
ROOT = Path(__file__).resolve().parents[2]


class LocalTeam:
    """Robot nodes (one per entry of ``costs``, a TablePlanner each unless ``planner`` builds another),
    a monitor and an injector on one LocalBus; ``settle`` simulated seconds of heartbeats first.

    Every node signs: a throw-away team (``self.team``, ``self.keys``) with one key per robot of ``costs``
    and ``extra_robots``, and the operator ``injector``; ``insecure=True`` runs without signatures."""

    def __init__(self, costs: Mapping[str, Any], *, step: float = 0.2, bus: LocalBus | None = None,
                 planner: Callable[[str], Planner] | None = None, settle: float = 1.0, insecure: bool = False,
                 extra_robots: tuple[str, ...] = (), team_keys: Any = None, state_root: Path | None = None,
                 started: tuple[str, ...] | None = None, disks: bool = True, **kw: Any) -> None:
        """``team_keys``: (team, keys) of an earlier team (a new run of the same team); ``state_root``: each
        robot keeps its state in ``state_root/<robot>`` (the state_dir parameter); ``started``: the robots of
        ``costs`` started now (default all; the others are in the team file and start later: :meth:`start`);
        ``disks``: each robot keeps its share of the committed log across its restarts (in memory, like a
        state_dir; False: a restarted robot starts with an empty log)."""
        self.bus = bus or LocalBus()
        self.insecure = insecure
        self.state_root = state_root
        self.team, self.keys = team_keys or generate_team([*costs, *extra_robots], ["injector"])
        self.costs = dict(costs)
        self.extra_robots = extra_robots
        self.step = step
        self.kw = kw
        self.planner = planner
        self.nodes: dict[str, RobotNode] = {}
        self.disks: dict[str, MemoryStorage] | None = {} if disks else None
        self.dead: set[str] = set()
        for rid in (started if started is not None else self.costs):
            self.start(rid)
        self.mon = Monitor(LocalTransport("watch", self.bus), NS, security=self.security(None))
        self.inj = Injector(LocalTransport("inject", self.bus), NS, security=self.security("injector"))
        self.bus.run(duration=settle)
        # ready once the team's sequencer is in office (startup_grace after boot): tasks injected before wait
        self.bus.run(until=self.sequencer, duration=10.0)

    def sequencer(self) -> str | None:
        """The robot leading the team's committed log now (nodes/team_log.py), if any."""
        return next((r for r, n in self.nodes.items() if r not in self.dead and n.order.leader), None)

    def security(self, member: str | None, role: str = "robot") -> Security | None:
        if self.insecure:
            return None
        if member is not None and member not in self.keys:  # a newcomer: in the team file from the start
            extra, keys = generate_team([member], []) if role == "robot" else generate_team([], [member])
            self.team.members.update(extra.members)
            self.keys.update(keys)
        return Security.in_memory(self.team, self.keys, member)

    def transport(self, rid: str) -> LocalTransport:
        return LocalTransport(rid, self.bus)

    def start(self, rid: str, **kw: Any) -> RobotNode:
        planner = self.planner(rid) if self.planner else TablePlanner(rid, self.costs[rid])
        kw = {"security": self.security(rid), **self.kw, **kw}
        if self.insecure:  # no team file: the robots of the scenario vote
            kw.setdefault("voters", [*self.costs, *self.extra_robots])
        if self.state_root is not None:
            kw.setdefault("state_dir", str(self.state_root / rid))
        elif self.disks is not None:  # its share of the team's log survives its restarts, as on a real disk
            kw.setdefault("consensus_storage", self.disks.setdefault(rid, MemoryStorage()))
        self.nodes[rid] = RobotNode(self.transport(rid), planner, NS, self.step, **kw)
        self.dead.discard(rid)
        return self.nodes[rid]

    def kill(self, rid: str) -> None:
        self.nodes[rid].t.shutdown()
        self.dead.add(rid)

    def live(self) -> list[str]:
        return sorted(set(self.nodes) - self.dead)

    def run(self, until: Callable[[], bool] | None = None, duration: float = 30.0) -> bool:
        return self.bus.run(until=until, duration=duration)

    def allocations(self) -> list[dict[str, Any]]:
        """Every allocation message published, in order."""
        return [json.loads(d) for d in self.bus.messages("/allocation")]

    def allocation_texts(self) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {}
        for d in self.bus.messages("/allocation"):
            out.setdefault(json.loads(d)["task_id"], set()).add(d)
        return out

    def events(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.mon.all_events if e["kind"] == kind]


class SlowTransport(LocalTransport):
    """A local transport whose worker jobs take ``delay`` simulated seconds (per robot synthesis time)."""

    def __init__(self, name: str, bus: LocalBus, delay: float) -> None:
        super().__init__(name, bus)
        self.delay = delay

    def run_in_worker(self, fn, on_done):
        def job():
            if self.is_shutdown:
                return
            try:
                result, err = fn(), None
            except Exception as exc:
                result, err = None, exc
            self.bus.schedule(self.delay, lambda: (not self.is_shutdown) and on_done(result, err))
        self.bus.schedule(0.0, job)
