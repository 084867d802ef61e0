"""Plans executed on bodies (issue 24): the topic executor and `taskupdate simulate` on the local bus.

The paper's example with every robot's body played by the simulator over the topic interface: the allocation
is the paper's, every robot completes its new prefix, and the word each robot executed (the regions the
simulated body really visited) satisfies its assigned sub-tasks by direct LTL semantics (``ltl.holds``).  A move
failed by the simulator, a robot that ends up in another region, a step over its time bound: the robot re-plans
from where it really is and still satisfies its sub-tasks.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from taskupdate_ros.ltl import holds
from taskupdate_ros.model import load_scenario
from taskupdate_ros.nodes.body_sim import BodySimulator, Faults
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.messages import Codec, make
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
from taskupdate_ros.nodes.topic_executor import body_member, body_topics
from taskupdate_ros.security import Security, generate_team
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
NS = "/taskupdate"
PAPER_ALPHA = ["robot1", "robot1", "robot2"]


class Team:
    """The paper's robots with executor topic, signed; the simulator signs as each robot's body."""

    def __init__(self, faults: Faults | None = None, speed: float = 2.0, secure: bool = True, **node_kw):
        self.sc = load_scenario(ROOT / "config" / "paper_example.yaml")
        ids = list(self.sc.robots)
        self.team, self.keys = generate_team(ids, ["injector"], [body_member(r) for r in ids])
        self.bus = LocalBus()

        def sec(member):
            return Security.in_memory(self.team, self.keys, member) if secure else None

        st = LocalTransport("sim", self.bus)
        codecs = {r: Codec(sec(body_member(r)), st.now) for r in ids}
        self.sim = BodySimulator(st, self.sc, NS, speed=speed, faults=faults, codecs=codecs)
        node_kw.setdefault("wait_at_step", 1)
        self.nodes = {r: RobotNode(LocalTransport(r, self.bus), ScenarioPlanner(self.sc, r), NS, 0.2,
                                   executor="topic", security=sec(r), **node_kw) for r in ids}
        self.mon = Monitor(LocalTransport("watch", self.bus), NS,
                           security=Security.in_memory(self.team, {}, None) if secure else None)
        self.inj = Injector(LocalTransport("inject", self.bus), NS, security=sec("injector"))

    def run_paper(self, duration: float = 120.0) -> str:
        assert self.bus.run(until=lambda: all(n.step >= 1 for n in self.nodes.values())
                            and self.inj.sequencer is not None, duration=30)
        tid, _ = self.inj.publish(list(self.sc.new_task.subtasks), task_id="paper")
        assert self.bus.run(until=lambda: self.mon.all_switched_and_complete(tid, list(self.nodes)),
                            duration=duration), self.diag()
        return tid

    def events(self, kind: str, robot: str | None = None) -> list[dict]:
        return [e for e in self.mon.all_events if e["kind"] == kind and robot in (None, e["sender"])]

    def diag(self) -> str:
        return json.dumps({"events": [(e["sender"], e["kind"], e["message"][:160]) for e in self.mon.all_events
                                      if e["kind"] not in ("token_passed",)][-40:],
                           "status": {r: n.status for r, n in self.nodes.items()}}, indent=1)

    def check_executed_word(self, rid: str) -> None:
        """The regions the body visited are the executed word's, and it satisfies the robot's sub-tasks."""
        p = self.nodes[rid].planner
        st = p.state
        regions = set(self.sc.workspace.regions)
        visited = [next(iter(lab & regions)) for lab in st.history] + [p.model.region(st.robot_state)]
        body = self.sim.bodies[rid].visited  # (its report of a step just done may still be on its way)
        assert body[:len(visited)] == visited and len(body) - len(visited) <= 1, (visited, body)
        executed = st.history[p.switch_step:]
        cycle = [s.label for s in st.plan.cycle]
        r = (st.position - len(st.plan.prefix)) % len(cycle)
        cycle = cycle[r:] + cycle[:r]
        for j in self.nodes[rid].assigned("paper"):
            assert holds(self.sc.new_task.subtasks[j], executed, cycle), (rid, j)
        for f in self.sc.robots[rid].task:  # its own task too
            assert holds(f, st.history, cycle) or holds(f, executed, cycle), (rid, f)


def test_topic_executor_with_the_simulator_gives_the_paper_allocation_and_every_prefix():
    team = Team()
    tid = team.run_paper()
    assert team.mon.allocations[tid]["alpha"] == PAPER_ALPHA
    for rid, node in team.nodes.items():
        assert node.body is not None and node.body.steps_done == node.step > 1
        assert node.status == "cycling" and node.internal_errors == 0
        team.check_executed_word(rid)
    assert not team.events("step_failed") and not team.events("replanned")
    assert not team.events("invalid_message") and not team.events("auth_failed")
    # the steps really went over the topics: one command per step, answered by the body
    for rid in team.nodes:
        cmd, fb = body_topics(NS, rid)
        cmds = [json.loads(d) for d in team.bus.messages(cmd)]
        assert cmds and all(c["sender"] == rid and "auth" in c for c in cmds)
        assert {json.loads(d)["sender"] for d in team.bus.messages(fb)} == {body_member(rid)}


def test_a_move_failed_by_the_simulator_makes_the_robot_replan_from_where_it_is():
    team = Team(Faults.parse(fail_moves=["robot1:2"]))  # robot1's first move after the allocation
    tid = team.run_paper()
    assert team.mon.allocations[tid]["alpha"] == PAPER_ALPHA
    failed = team.events("step_failed", "robot1")
    assert len(failed) == 1 and "simulated failure" in failed[0]["details"]["reason"]
    re = team.events("replanned", "robot1")
    assert len(re) == 1 and "failed" in re[0]["details"]["reason"]
    here = failed[0]["details"]["origin"]
    assert re[0]["details"]["region"] == here and re[0]["details"]["prefix"][0] == here  # from where it stands
    assert team.nodes["robot1"].planner.view().satisfied == [0, 1]
    team.check_executed_word("robot1")
    assert not team.events("step_failed", "robot2") and not team.events("step_failed", "robot3")


def test_a_robot_that_ends_up_in_another_region_replans_from_there():
    team = Team(Faults.parse(misroute=["robot1:2:room1"]))
    team.run_paper()
    re = team.events("replanned", "robot1")
    assert len(re) == 1 and re[0]["details"]["region"] == "room1" and "room1" in re[0]["details"]["reason"]
    assert "room1" in team.sim.bodies["robot1"].visited[2:3]
    team.check_executed_word("robot1")  # the word with room1 in it, as the body really went
    assert team.nodes["robot1"].planner.view().satisfied == [0, 1]


def test_a_step_over_its_time_bound_fails_with_the_reason_and_the_robot_carries_on():
    # robot2 is blocked from the start for 5 s: its first step (bound: 2 s) times out, then it goes on
    team = Team(Faults.parse(block=["robot2:0:5"]), step_timeout_factor=0.5)
    tid = team.run_paper()
    failed = team.events("step_failed", "robot2")
    assert failed and all("timeout" in e["details"]["reason"] for e in failed)
    assert "step_timeout_factor 0.5" in failed[0]["details"]["reason"]
    assert team.mon.allocations[tid]["alpha"] == PAPER_ALPHA
    team.check_executed_word("robot2")


def test_feedback_from_anyone_but_the_robots_body_is_dropped():
    team = Team(speed=0.01)  # robot1's first move is still under way
    assert team.bus.run(until=lambda: team.inj.sequencer is not None, duration=30)
    node = team.nodes["robot1"]
    step = node.body.inflight
    assert step is not None
    _, fb = body_topics(NS, "robot1")
    tr = LocalTransport("forger", team.bus)
    for member in ("robot2", body_member("robot2")):  # a robot's key; another robot's body
        c = Codec(Security.in_memory(team.team, team.keys, member), tr.now)
        tr.publish(fb, c.encode("step_feedback", make("step_feedback", member, tr.now(), robot="robot1",
                                                        step=step.index, status="failed", region="room5",
                                                        reason="forged")))
    team.bus.run(duration=0.05)
    bad = team.events("invalid_message", "robot1")
    assert len(bad) == 2, team.diag()
    assert any("may not send step_feedback" in e["message"] for e in bad)
    assert any("only robot1.body answers for robot1" in e["message"] for e in bad)
    assert not team.events("step_failed")


def test_sim_executor_is_the_timer_stepping():
    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    bus = LocalBus()
    node = RobotNode(LocalTransport("robot1", bus), ScenarioPlanner(sc, "robot1"), NS, 0.2)
    assert node.body is None
    bus.run(duration=1.01)
    assert node.step == 5  # one step per step period, no body involved
    assert not bus.messages("/robot1/step_command")


@pytest.mark.parametrize("flag, text, problem", [
    ("fail_moves", "robot1", "expected --fail-move ROBOT:N"),
    ("fail_moves", "robot1:x", "'robot1:x': not an integer: 'x'; expected --fail-move ROBOT:N"),
    ("fail_moves", "robot1:0", r"must be >= 1 \(got 0\); expected --fail-move ROBOT:N \(N counted from 1\)"),
    ("misroute", "robot1:0:room1", "must be >= 1"),
    ("block", "robot1:5:-1", r"must be >= 0 \(got -1\); expected --block"),
    ("block", "robot1:nan:1", "must be a finite number"),
])
def test_bad_fault_flags_are_one_line(flag, text, problem):
    from taskupdate_ros.errors import TaskUpdateError

    with pytest.raises(TaskUpdateError, match=problem) as err:
        Faults.parse(**{flag: [text]})
    assert "\n" not in str(err.value)


def test_fault_flags_parse():
    f = Faults.parse(["robot1:2"], ["robot2:1:room3"], ["robot1:5:10.5"])
    assert f.fail_moves == {("robot1", 2)} and f.misroute == {("robot2", 1): "room3"}
    assert f.block == [("robot1", 5.0, 10.5)]


def test_a_task_that_arrives_while_steps_are_in_flight_is_executed_from_where_the_robots_really_are():
    """No wait_at_step: robots keep moving (slowly), so a move is under way when the task's snapshot is taken;
    each robot records where its body really ended and re-plans from there if that is not its plan's start."""
    team = Team(speed=0.5, wait_at_step=None)
    assert team.bus.run(until=lambda: team.inj.sequencer is not None
                        and all(n.body.inflight is not None for n in team.nodes.values()), duration=30)
    in_flight = {r: n.body.inflight.region for r, n in team.nodes.items()}
    tid, _ = team.inj.publish(list(team.sc.new_task.subtasks), task_id="paper")
    assert team.bus.run(until=lambda: team.mon.all_switched_and_complete(tid, list(team.nodes)), duration=120), \
        team.diag()
    # (the local bus is deterministic: here robot3's move ends while the task is allocated)
    assert any("the body reports" in e["details"]["reason"] for e in team.events("replanned")), team.diag()
    for rid, node in team.nodes.items():
        assert node.internal_errors == 0 and in_flight[rid] in team.sim.bodies[rid].visited
        team.check_executed_word(rid)


@pytest.mark.parametrize("argv, needle", [
    (["simulate", str(ROOT / "config" / "paper_example.yaml"), "--fail-move", "robot1"], "ROBOT:N"),
    (["simulate", str(ROOT / "config" / "paper_example.yaml"), "--robots", "robot9"], "robot9 not in"),
    (["simulate", str(ROOT / "config" / "paper_example.yaml"), "--speed", "0"], "--speed"),
    (["robot", "--scenario", str(ROOT / "config" / "paper_example.yaml"), "--robot-id", "robot1",
      "--executor", "nav2", "--synthesis-in-thread"], "executor nav2 needs the rclpy transport"),
    (["robot", "--scenario", str(ROOT / "config" / "paper_example.yaml"), "--robot-id", "robot1",
      "--executor", "warp"], "--executor"),
])
def test_cli_bad_executor_input_is_one_line(argv, needle, capsys):
    from taskupdate_ros.cli.main import main

    try:
        code = main([*argv, "--transport", "local", "--insecure"])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


def test_simulate_runs_on_the_local_transport(capsys):
    from taskupdate_ros.cli.main import main

    assert main(["simulate", str(ROOT / "config" / "paper_example.yaml"), "--transport", "local", "--insecure",
                 "--duration", "0.2", "--failure-rate", "0.5", "--seed", "7"]) == 0


def test_the_heartbeat_shows_the_move_under_way_and_the_dashboard_draws_it_there():
    from taskupdate_ros.dashboard.state import _moving

    team = Team(speed=0.05)  # robot1's first move (room2 -> room4, 1 m) takes 20 s
    team.bus.run(duration=6.0)
    step = team.nodes["robot1"].body.inflight
    assert step is not None and step.moves
    st = team.mon.robots["robot1"]
    assert st["region"] == step.origin and st["body"]["executor"] == "topic" and st["body"]["to"] == step.region
    assert 0.1 < st["body"]["progress"] < 0.5 and {"x", "y", "frame_id"} <= set(st["body"]["pose"])
    assert _moving(st["body"]) == {"moving_to": step.region, "move_progress": st["body"]["progress"]}
    assert _moving(None) == {} and _moving({"to": None}) == {}
    sim = LocalBus()  # executor sim: no body field at all
    node = RobotNode(LocalTransport("robot1", sim), ScenarioPlanner(team.sc, "robot1"), NS, 0.2)
    sim.run(duration=0.5)
    assert node.body is None and all('"body"' not in d for d in sim.messages("/robot_state"))


def test_a_step_command_the_body_never_got_is_sent_again():
    """Each robot's first step command is lost (sent before its body listened, as in a CI run where robots came
    up before `taskupdate simulate`): the robot asks again once a second while the body says nothing, so the
    first step is done in seconds, not failed at its 51 s time bound; the simulator runs a repeat only once."""
    team = Team()
    lost: set[str] = set()

    def fault(topic, data, src, dst):
        if topic.endswith("/step_command") and src not in lost:
            lost.add(src)
            return []
        return None

    team.bus.fault = fault
    assert team.bus.run(until=lambda: all(n.step >= 1 for n in team.nodes.values()), duration=10.0), team.diag()
    assert lost == set(team.nodes)
    assert not team.events("step_failed")
    for rid, node in team.nodes.items():
        assert team.sim.bodies[rid].moves <= node.step + 1, rid  # a repeated command did not start a second move


# ------------------------------------------------------------------------------------------ hand-back (item 4)
BACK0 = "paper/back-robot1-0"


def _inject_paper(team: Team) -> str:
    assert team.bus.run(until=lambda: all(n.step >= 1 for n in team.nodes.values())
                        and team.inj.sequencer is not None, duration=30)
    tid, _ = team.inj.publish(list(team.sc.new_task.subtasks), task_id="paper")
    return tid


def _one_return_everywhere(team: Team, back: str, robot: str, subtasks: list[int], alpha: list[str]) -> None:
    """Every robot's committed log holds the hand-back once, re-allocated once, and the ledgers agree."""
    prints = set()
    for rid, node in team.nodes.items():
        led = node.order.ledger
        t = led.task(back)
        assert t is not None and t.status == "allocated" and list(t.alloc.alpha) == alpha, rid
        assert t.origin.kind == "return" and t.origin.robot == robot and list(t.origin.subtasks) == subtasks
        assert led.task("paper").moved == set(subtasks)
        assert node.book.get(back).allocation["alpha"] == alpha  # adopted, as committed
        prints.add(led.fingerprint())
    assert len(prints) == 1  # the same outcomes, in the same order, on every robot
    committed = [e for e in team.events("allocation_committed") if e["task_id"] == back]
    assert len(committed) == 1, committed  # allocated exactly once
    assert len(team.events("return_committed")) == len(team.nodes)  # each robot applied it once


def test_a_robot_blocked_so_that_a_sub_task_is_no_longer_worth_it_hands_it_back_and_the_team_reallocates_it_once():
    # robot1's first move after the allocation (room4 -> room2) makes no progress: it times out (2 s bound), the
    # re-plan avoids that move and costs more than return_factor 1.1 times what was left: it hands sub-task 0 back
    team = Team(Faults.parse(block_moves=["robot1:2:60"]), step_timeout_factor=0.5, return_factor=1.1)
    _inject_paper(team)
    assert team.bus.run(until=lambda: team.mon.all_switched_and_complete(BACK0, ["robot3"])
                        and team.mon.robots["robot1"].get("status") == "cycling", duration=120), team.diag()
    assert team.mon.allocations["paper"]["alpha"] == PAPER_ALPHA
    failed = team.events("step_failed", "robot1")
    assert len(failed) == 1 and "timeout" in failed[0]["details"]["reason"]
    (ret,) = team.events("subtask_returned")
    d = ret["details"]
    assert ret["sender"] == "robot1" and ret["task_id"] == "paper" and d["subtasks"] == [0] and d["return_id"] == BACK0
    assert "timeout" in d["reason"] and d["cost_with"] > d["limit"] == round(1.1 * d["cost_before"], 6)
    assert d["cost_after"] < d["cost_with"]
    (re,) = team.events("replanned", "robot1")
    assert re["details"]["returned"] == {"paper": [0]} and re["details"]["blocked"] == [["room4", "room2"]]
    _one_return_everywhere(team, BACK0, "robot1", [0], ["robot3"])
    # re-allocated without the robot that handed it back: it took its turn pricing nothing
    assert [e["sender"] for e in team.events("return_declined")] == ["robot1"]
    assert "robot1" not in team.mon.allocations[BACK0].get("digests", {})
    # the returning robot dropped it: no automaton of it left, it does sub-task 1 only, and still satisfies it
    r1 = team.nodes["robot1"]
    from taskupdate_ros.nodes.cancellation import components_of

    assert components_of(r1.planner, "paper", {0}) == [] and 0 not in r1.cancels.completed.get("paper", set())
    assert components_of(r1.planner, "paper", {1}) or 1 in r1.cancels.completed["paper"]  # (done: dropped)
    assert r1.assigned("paper") == [1] and r1.planner.view().satisfied == [1]
    team.check_executed_word("robot1")
    r3 = team.nodes["robot3"]
    assert r3.assigned(BACK0) == [0] and r3.planner.view().satisfied == [0]
    assert all(n.internal_errors == 0 for n in team.nodes.values())
    assert not team.events("error") and not team.events("return_refused")
    # the request again (a replay of its bytes, a fresh copy): decided already, nothing moves a second time
    before = {r: n.order.ledger.fingerprint() for r, n in team.nodes.items()}
    topic = r1.topics["subtask_return"]
    replayer = LocalTransport("replayer", team.bus)
    for data in team.bus.messages(topic)[:1]:
        replayer.publish(topic, data)
    sent = r1._publish("subtask_return", robot="robot1", task_id="paper", subtasks=[0], reason="again")
    r1.inbox.handle("subtask_return", r1.handback.on_request, *sent)
    team.bus.run(duration=3.0)
    assert {r: n.order.ledger.fingerprint() for r, n in team.nodes.items()} == before
    assert len([e for e in team.events("allocation_committed") if e["task_id"] == BACK0]) == 1


def test_a_sub_task_infeasible_from_where_the_robot_is_is_handed_back_at_the_default_factor():
    # robot1 in room4 with both its moves out blocked (room4 -> room2, then room4 -> room5): nothing is reachable;
    # at the default return_factor (2) the first detour is kept, the second makes the task infeasible: both of
    # robot1's sub-tasks of the paper's task go back, once, to robot3 (the other robot with an arm)
    team = Team(Faults.parse(block_moves=["robot1:2:60", "robot1:3:60"]), step_timeout_factor=0.5)
    _inject_paper(team)
    back = "paper/back-robot1-0.1"
    assert team.bus.run(until=lambda: team.mon.all_switched_and_complete(back, ["robot3"]), duration=150), team.diag()
    assert len(team.events("step_failed", "robot1")) == 2 and len(team.events("replanned", "robot1")) == 1
    (ret,) = team.events("subtask_returned")
    assert ret["details"]["subtasks"] == [0, 1] and ret["details"]["infeasible"] is True
    assert team.events("replan_failed", "robot1")  # its own task is infeasible too: it holds
    _one_return_everywhere(team, back, "robot1", [0, 1], ["robot3", "robot3"])
    assert team.nodes["robot1"].assigned("paper") == []
    assert team.nodes["robot3"].planner.view().satisfied == [0, 1]


def test_a_forged_or_wrong_hand_back_changes_nothing():
    """Only the robot the committed allocation gave a sub-task hands it back: robot2 asking (signed, as itself) for
    robot1's sub-task 0 is refused by the ledger (what the request says it holds is not believed), robot2 asking in
    robot1's name is dropped; the allocation stands."""
    team = Team()
    tid = team.run_paper()
    r2 = team.nodes["robot2"]
    for robot in ("robot2", "robot1"):
        sent = r2._publish("subtask_return", robot=robot, task_id=tid, subtasks=[0], reason=f"as {robot}")
        assert sent is not None
        r2.inbox.handle("subtask_return", r2.handback.on_request, *sent)  # (its own request: it may be the leader)
    team.bus.run(duration=3.0)
    (refused,) = team.events("return_refused")  # (robot2's own request: the ledger's refusal, to robot2)
    assert refused["sender"] == "robot2" and "not robot2's to hand back" in refused["details"]["reason"]
    assert team.events("invalid_message") and not team.events("return_committed")
    for node in team.nodes.values():
        assert node.order.ledger.task(tid).moved == set() and node.order.ledger.task(f"{tid}/back-robot2-0") is None
        assert node.assigned(tid) == [j for j, r in enumerate(PAPER_ALPHA) if r == node.robot_id]


def test_without_a_team_file_the_sub_task_is_handed_back_through_the_unsigned_log_too():
    team = Team(Faults.parse(block_moves=["robot1:2:60"]), secure=False, step_timeout_factor=0.5, return_factor=1.1)
    _inject_paper(team)
    assert team.bus.run(until=lambda: team.mon.all_switched_and_complete(BACK0, ["robot3"])
                        and team.mon.robots["robot1"].get("status") == "cycling", duration=120), team.diag()
    (returned,) = team.events("subtask_returned", "robot1")
    assert returned["details"]["subtasks"] == [0]
    _one_return_everywhere(team, BACK0, "robot1", [0], ["robot3"])
    assert team.nodes["robot1"].assigned("paper") == [1] and team.nodes["robot3"].assigned(BACK0) == [0]
