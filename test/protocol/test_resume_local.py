"""A robot restarted with its disk resumes its own sub-tasks (docs/PROTOCOL.md, "Resume"), on the local bus with
the paper's robots and real synthesis: its share of the committed allocation is re-planned from where it is now,
nobody re-allocates it, and its executed word satisfies those sub-tasks (``ltl.holds``).  Without its disk, the
team re-allocates them as before."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from taskupdate_ros.consensus.ledger import ALLOCATED
from taskupdate_ros.ltl import holds
from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.recovery import reallocation_id
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
from taskupdate_ros.security import Security, generate_team
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
NS = "/taskupdate"
STEP = 0.5


class PaperTeam:
    def __init__(self, root: Path) -> None:
        self.sc = load_scenario(ROOT / "config" / "paper_example.yaml")
        self.ids = list(self.sc.robots)
        self.team, self.keys = generate_team(self.ids, ["injector"])
        self.bus = LocalBus()
        self.root = root
        self.nodes: dict[str, RobotNode] = {}
        for r in self.ids:
            self.start(r)
        self.mon = Monitor(LocalTransport("watch", self.bus), NS, security=Security.in_memory(self.team, {}, None))
        self.inj = Injector(LocalTransport("inject", self.bus), NS,
                            security=Security.in_memory(self.team, self.keys, "injector"))

    def start(self, rid: str, disk: bool = True, **kw) -> RobotNode:
        self.nodes[rid] = RobotNode(LocalTransport(rid, self.bus), ScenarioPlanner(self.sc, rid), NS, STEP,
                                    security=Security.in_memory(self.team, self.keys, rid), wait_at_step=1,
                                    state_dir=str(self.root / rid) if disk else None, **kw)
        return self.nodes[rid]

    def kill(self, rid: str) -> None:
        self.nodes[rid].t.shutdown()  # (no close: a SIGKILL, nothing written on the way out)

    def events(self, kind: str, robot: str | None = None) -> list[dict]:
        return [e for e in self.mon.all_events if e["kind"] == kind and robot in (None, e["sender"])]

    def diag(self) -> str:
        return json.dumps([(e["sender"], e["kind"], e["message"][:160]) for e in self.mon.all_events
                           if e["kind"] != "token_passed"][-40:], indent=1)

    def satisfied_on_its_word(self, rid: str, tid: str, subs: list[int]) -> bool:
        """The word ``rid`` executed since its last switch satisfies each of ``subs`` by LTL semantics."""
        p = self.nodes[rid].planner
        st = p.state
        if p.switch_step is None or not p.view().prefix_complete:
            return False
        executed = st.history[p.switch_step:]
        cycle = [s.label for s in st.plan.cycle]
        r = (st.position - len(st.plan.prefix)) % len(cycle)
        cycle = cycle[r:] + cycle[:r]
        return all(holds(self.sc.new_task.subtasks[j], executed, cycle) for j in subs)

    def paper_allocated_and_switched(self) -> dict:
        assert self.bus.run(until=lambda: all(n.step >= 1 for n in self.nodes.values())
                            and self.inj.sequencer is not None, duration=30)
        self.inj.publish(list(self.sc.new_task.subtasks), task_id="paper")
        assert self.bus.run(until=lambda: len({e["sender"] for e in self.events("behaviour_switched")}) == 3,
                            duration=60), self.diag()
        return self.mon.allocations["paper"]


@pytest.mark.parametrize("disk", [True, False], ids=["with_disk", "without_disk"])
def test_a_robot_restarted_mid_task_resumes_its_own_subtasks_with_its_disk(tmp_path, disk):
    team = PaperTeam(tmp_path)
    a = team.paper_allocated_and_switched()
    assert a["alpha"] == ["robot1", "robot1", "robot2"]
    victim, held = "robot1", [0, 1]
    assert not team.nodes[victim].planner.view().prefix_complete  # mid-task: its prefix is several steps long
    old_boot = str(team.nodes[victim].boot)
    team.kill(victim)
    team.bus.run(duration=STEP)
    node = team.start(victim, disk=disk)  # back well within the liveness timeout
    rid = reallocation_id("paper", victim)
    if not disk:  # the old rule: its memory is gone, the team re-allocates its sub-tasks
        assert team.bus.run(until=lambda: rid in team.mon.allocations, duration=60), team.diag()
        assert node.assigned("paper") == [] and not team.events("share_resumed")
        return
    assert team.bus.run(until=lambda: team.satisfied_on_its_word(victim, "paper", held), duration=90), team.diag()
    team.bus.run(duration=5.0)  # time for a wrong re-allocation to show
    resumed = team.events("share_resumed", victim)
    assert len(resumed) == 1 and resumed[0]["details"]["tasks"] == {"paper": held}
    assert node.assigned("paper") == held and node.planner.view().satisfied == held
    for r, n in team.nodes.items():  # the same decision in every robot's log: resumed, never declared lost
        led = n.order.ledger
        assert (victim, old_boot) in led.resumed and (victim, old_boot) not in led.lost, r
        assert led.task(rid) is None and led.task("paper").status == ALLOCATED and not led.task("paper").moved, r
    assert rid not in team.mon.allocations and not team.events("subtasks_reallocated")
    assert team.mon.robots[victim]["resume"] == {"boot": old_boot, "decided": True, "resumed": True,
                                                 "tasks": ["paper"]}
    for r in ("robot2", "robot3"):  # the others keep their own
        assert team.nodes[r].assigned("paper") == ([2] if r == "robot2" else [])
    assert all(n.internal_errors == 0 for n in team.nodes.values())


def test_a_resumed_share_infeasible_from_where_the_robot_is_now_is_handed_back_not_held(tmp_path):
    """robot1 restarts with its disk, but from where it is now its planner has no behaviour for its share (its
    tables say infeasible): it resumes (the log commits Resume, nobody re-allocates it as lost) and hands the
    share back (ReturnSubtasks); the team re-allocates it once, without robot1, and nobody holds it twice."""
    from test_reliability_faults import EVERYONE, Team

    from taskupdate_ros.nodes.handback import return_id
    from taskupdate_ros.nodes.planner import TablePlanner

    three = {r: EVERYONE[r] for r in ("robot1", "robot2", "robot3")}
    team = Team(three, step=0.5, state_root=tmp_path)
    team.inj.publish(["F a", "F b", "F c"], task_id="t1")
    assert team.run(lambda: all(n.allocation_of("t1") for n in team.nodes.values()), duration=30)
    a = team.nodes["robot1"].allocation_of("t1")
    victim = max(a["assignments"], key=lambda r: len(a["assignments"][r]))
    held = a["assignments"][victim]
    assert held and not team.nodes[victim].planner.view().prefix_complete
    team.kill(victim)
    team.bus.run(duration=0.5)
    nowhere = {k: None for k in EVERYONE[victim]} | {"": 1}  # nothing feasible from where it is now

    class Planner(TablePlanner):
        def can_execute(self, tables, subset):  # (as ScenarioPlanner: a behaviour for the set, or nothing to do)
            return not subset or tables.cost(subset) < float("inf")

    team.planner = lambda rid: Planner(rid, nowhere if rid == victim else three[rid])
    node = team.start(victim)
    back = return_id("t1", victim, held)
    assert team.run(lambda: all(n.allocation_of(back) for n in team.nodes.values()), duration=60), "\n".join(
        f"{e['sender']} {e['kind']} {e['message'][:150]}" for e in list(team.mon.all_events)[-40:])
    team.bus.run(duration=3.0)
    assert [e["details"]["tasks"] for e in team.events("share_resumed") if e["sender"] == victim] == [{"t1": held}]
    returned = [e for e in team.events("subtask_returned") if e["sender"] == victim]
    assert len(returned) == 1 and returned[0]["details"]["subtasks"] == held
    ra = node.allocation_of(back)
    assert not ra["assignments"].get(victim) and ra["unassigned"] == []
    assert node.assigned("t1") == [] and not team.events("allocation_unexecutable")
    assert all(n.order.ledger.task("t1/re-" + victim) is None for n in team.nodes.values())
    holders = {}
    for r, n in team.nodes.items():
        for j in n.assigned(back):
            holders.setdefault(held[j], []).append(r)
        for j in n.assigned("t1"):
            holders.setdefault(j, []).append(r)
    assert all(len(v) == 1 for v in holders.values()) and set(holders) == {0, 1, 2}, holders
