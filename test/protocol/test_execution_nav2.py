"""The Nav2 executor's logic against a stand-in of the rclpy ActionClient (no ROS needed), and, where rclpy and
nav2_msgs import, against a real NavigateToPose action server in the test.

The stand-in follows the documented Jazzy rclpy API: ``send_goal_async(goal, feedback_callback=...)`` returns a
future of a goal handle; ``goal_handle.accepted``; ``goal_handle.get_result_async()`` a future of the result
(``status``: action_msgs/GoalStatus, ``result.error_code``, ``result.error_msg``); ``cancel_goal_async()``;
futures have ``add_done_callback`` and ``result()``.  Its server moves the robot on the local bus's clock.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from taskupdate_ros.model import scenario_from_dict
from taskupdate_ros.nodes.executor import Pose, Report, Step
from taskupdate_ros.nodes.injector import Injector
from taskupdate_ros.nodes.monitor import Monitor
from taskupdate_ros.nodes.nav2_executor import STATUS_ABORTED, STATUS_SUCCEEDED, Nav2Executor
from taskupdate_ros.nodes.robot import RobotNode
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner
from taskupdate_ros.transport.local import LocalBus, LocalTransport

ROOT = Path(__file__).resolve().parents[2]
NS = "/taskupdate"


# ------------------------------------------------------------------------------------------ the stand-in
class Future:
    def __init__(self):
        self._done, self._result, self._cbs = False, None, []

    def done(self):
        return self._done

    def result(self):
        return self._result

    def set_result(self, value):
        self._done, self._result = True, value
        for cb in self._cbs:
            cb(self)

    def add_done_callback(self, cb):
        if self._done:
            cb(self)
        else:
            self._cbs.append(cb)


def pose_stamped(x, y, frame="map"):
    return SimpleNamespace(header=SimpleNamespace(frame_id=frame),
                           pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y, z=0.0),
                                                orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0)))


class GoalHandle:
    def __init__(self, client, accepted):
        self.client, self.accepted = client, accepted
        self.result_future = Future()
        self.cancelled = False

    def get_result_async(self):
        return self.result_future

    def cancel_goal_async(self):
        self.cancelled = True
        self.client.cancels += 1
        f = Future()
        self.client.bus.schedule(0.01, lambda: f.set_result(SimpleNamespace(return_code=0)))
        return f


class StandInClient:
    """An ActionClient whose server drives at ``speed`` (m/s) and does what ``script(n, goal)`` says for the
    n-th goal (1-based): "succeed", "reject" or "abort"."""

    def __init__(self, bus, speed=2.0, script=None, start=(0.0, 0.0)):
        self.bus, self.speed, self.script = bus, speed, script or (lambda n, goal: "succeed")
        self.x, self.y = start
        self.goals, self.cancels, self.destroyed = [], 0, False

    def wait_for_server(self, timeout_sec=None):
        return True

    def server_is_ready(self):
        return True

    def destroy(self):
        self.destroyed = True

    def send_goal_async(self, goal, feedback_callback=None):
        self.goals.append(goal)
        what = self.script(len(self.goals), goal)
        fut = Future()
        handle = GoalHandle(self, what != "reject")
        self.bus.schedule(0.01, lambda: fut.set_result(handle))
        if what == "reject":
            return fut
        tx, ty = goal.pose.pose.position.x, goal.pose.pose.position.y
        x0, y0 = self.x, self.y
        dist = math.hypot(tx - x0, ty - y0)
        n = max(1, int(dist / self.speed / 0.1))
        stop = n // 2 if what == "abort" else n

        def step(k):
            if handle.cancelled:
                handle.result_future.set_result(SimpleNamespace(status=5, result=SimpleNamespace(error_code=0)))
                return
            f = k / n
            self.x, self.y = x0 + (tx - x0) * f, y0 + (ty - y0) * f
            if feedback_callback is not None:
                feedback_callback(SimpleNamespace(feedback=SimpleNamespace(
                    current_pose=pose_stamped(self.x, self.y), distance_remaining=dist * (1 - f))))
            if k < stop:
                self.bus.schedule(0.1, lambda: step(k + 1))
            elif what == "abort":
                handle.result_future.set_result(SimpleNamespace(status=STATUS_ABORTED, result=SimpleNamespace(
                    error_code=104, error_msg="no valid path")))
            else:
                handle.result_future.set_result(SimpleNamespace(status=STATUS_SUCCEEDED,
                                                                result=SimpleNamespace(error_code=0)))

        self.bus.schedule(0.02, lambda: step(1))
        return fut


def make_goal(p: Pose):
    return SimpleNamespace(pose=pose_stamped(p.x, p.y, p.frame_id), behavior_tree="")


POSES = {"a": Pose(0.0, 0.0), "b": Pose(2.0, 0.0), "c": Pose(4.0, 0.0)}


class Actions:
    """A recording executor for the non-motion actions (the topic interface's place)."""

    name = "actions"

    def __init__(self):
        self.started, self.cancelled, self.closed = [], 0, False

    def start(self, step, report):
        self.started.append((step, report))

    def cancel(self, reason):
        self.cancelled += 1

    def close(self):
        self.closed = True


def run_step(step, script=None, actions=None, instantaneous=frozenset()):
    bus = LocalBus()
    t = LocalTransport("robot1", bus)
    client = StandInClient(bus, script=script)
    ex = Nav2Executor(client, make_goal, t.call_soon, POSES, actions, instantaneous, "/robot1/navigate_to_pose")
    reports: list[Report] = []
    ex.start(step, reports.append)
    bus.run(duration=5.0)
    return ex, client, reports


def step(origin="a", region="b", actions=()):
    return Step("robot1", "t", 1, origin, region, tuple(actions), 1.0, 30.0, POSES.get(region))


def test_a_goal_accepted_and_succeeded_is_progress_then_reached_then_done():
    ex, client, reports = run_step(step())
    assert len(client.goals) == 1 and client.goals[0].pose.pose.position.x == 2.0
    kinds = [r.status for r in reports]
    assert kinds[-2:] == ["reached", "done"] and set(kinds[:-2]) == {"progress"} and len(kinds) > 3
    assert reports[-1].region == "b" and reports[-1].pose == POSES["b"]
    prog = [r.progress for r in reports if r.status == "progress"]
    assert prog == sorted(prog) and prog[-1] == pytest.approx(1.0)


def test_a_rejected_goal_fails_with_the_reason():
    _, _, reports = run_step(step(), script=lambda n, g: "reject")
    assert [r.status for r in reports] == ["failed"]
    assert "rejected the goal to b" in reports[0].reason


def test_an_aborted_goal_fails_with_the_error_code_and_the_region_of_the_last_pose():
    _, _, reports = run_step(step("a", "c"), script=lambda n, g: "abort")
    last = reports[-1]
    assert last.status == "failed" and "aborted" in last.reason and "error_code 104: no valid path" in last.reason
    assert last.region == "b"  # half-way from a to c: b is the nearest region pose


def test_a_step_without_a_pose_fails_at_once():
    s = Step("robot1", "t", 1, "a", "zz", (), 1.0, 30.0, None)
    _, client, reports = run_step(s)
    assert not client.goals and reports[0].status == "failed" and "no pose for region zz" in reports[0].reason


def test_non_motion_actions_go_to_the_topic_interface_instantaneous_ones_complete_at_once():
    acts = Actions()
    _, _, reports = run_step(step("a", "b", ("scan", "pick_up")), actions=acts, instantaneous=frozenset({"scan"}))
    assert [r.status for r in reports][-1] == "reached"
    (sent, report), = acts.started
    assert sent.origin == sent.region == "b" and sent.actions == ("pick_up",)
    report(Report(sent.index, "done", "b", ("pick_up",)))
    assert reports[-1].status == "done" and reports[-1].actions == ("scan", "pick_up")
    # every action instantaneous: done right after reached, nothing sent to the topic interface
    acts2 = Actions()
    _, _, reports = run_step(step("a", "b", ("scan",)), actions=acts2, instantaneous=frozenset({"scan"}))
    assert [r.status for r in reports][-2:] == ["reached", "done"] and not acts2.started
    # a stay: done at once, no goal
    _, client, reports = run_step(step("b", "b"))
    assert not client.goals and [r.status for r in reports] == ["done"]


def test_shutdown_cancels_the_goal_in_flight_and_late_reports_are_ignored():
    bus = LocalBus()
    t = LocalTransport("robot1", bus)
    client = StandInClient(bus, speed=0.1)
    acts = Actions()
    ex = Nav2Executor(client, make_goal, t.call_soon, POSES, acts)
    reports: list[Report] = []
    ex.start(step(), reports.append)
    bus.run(duration=0.5)
    assert reports and reports[-1].status == "progress"
    n = len(reports)
    ex.close()
    bus.run(duration=2.0)
    assert client.cancels == 1 and client.destroyed and acts.closed
    assert len(reports) == n  # nothing reported for a cancelled step


def test_a_goal_waits_for_the_action_server_and_is_sent_once_it_is_discovered():
    # a goal request sent before the server is discovered is lost (the step would wait for its time bound)
    bus = LocalBus()
    t = LocalTransport("robot1", bus)
    client = StandInClient(bus)
    ready = [False]
    client.server_is_ready = lambda: ready[0]
    ex = Nav2Executor(client, make_goal, t.call_soon, POSES, None)
    reports: list[Report] = []
    ex.start(step(), reports.append)
    ex.resend()
    bus.run(duration=0.5)
    assert not client.goals and not reports and ex.waiting_for_server
    ready[0] = True
    ex.resend()
    ex.resend()  # the goal is out: a second resend sends nothing more
    bus.run(duration=5.0)
    assert len(client.goals) == 1 and reports[-1].status == "done" and not ex.waiting_for_server


def test_an_abort_without_an_error_code_still_gives_the_servers_message():
    bus = LocalBus()
    t = LocalTransport("robot1", bus)
    client = StandInClient(bus)
    ex = Nav2Executor(client, make_goal, t.call_soon, POSES, None, action_name="/robot1/navigate_to_pose")
    reports: list[Report] = []
    ex.step, ex.report, ex.gen = step(), reports.append, 1
    fut = Future()
    fut.set_result(SimpleNamespace(status=STATUS_ABORTED, result=SimpleNamespace(error_code=0,
                                                                                 error_msg="blocked by a wall")))
    ex._result(1, fut)
    assert reports[-1].status == "failed"
    assert reports[-1].reason == "/robot1/navigate_to_pose: navigation to b aborted (blocked by a wall)"


# ------------------------------------------------------------------------------------------ a team on nav2
def paper_with_instant_actions():
    data = yaml.safe_load((ROOT / "config" / "paper_example.yaml").read_text())
    data["execution"] = {"poses": {"room3": {"x": 1.0, "y": 2.0, "yaw": 1.57, "frame_id": "map"}},
                         "instantaneous": ["pick_up", "drop_off", "pull_lever", "scan", "use_camera"]}
    return scenario_from_dict(data, "paper+execution")


def test_the_paper_team_on_nav2_stand_ins_reaches_the_paper_allocation_and_replans_after_an_abort():
    sc = paper_with_instant_actions()
    assert sc.pose("room3") is not None and sc.pose("room3").yaw == 1.57 and sc.pose("room1").x == 2.0
    bus = LocalBus()
    nodes, clients = {}, {}
    for rid in sc.robots:
        t = LocalTransport(rid, bus)
        start = sc.pose(sc.robots[rid].start_region)
        script = (lambda n, g: "abort" if n == 2 else "succeed") if rid == "robot1" else None
        clients[rid] = StandInClient(bus, speed=2.0, script=script, start=(start.x, start.y))
        poses = {r: Pose(p.x, p.y, p.yaw, p.frame_id) for r in sc.workspace.regions if (p := sc.pose(r))}
        ex = Nav2Executor(clients[rid], make_goal, t.call_soon, poses, None, sc.execution.instantaneous)
        nodes[rid] = RobotNode(t, ScenarioPlanner(sc, rid), NS, 0.2, executor=ex, wait_at_step=1)
    mon = Monitor(LocalTransport("watch", bus), NS)
    inj = Injector(LocalTransport("inject", bus), NS)
    assert bus.run(until=lambda: all(n.step >= 1 for n in nodes.values()) and inj.sequencer is not None,
                   duration=30)
    tid, _ = inj.publish(list(sc.new_task.subtasks), task_id="paper")
    assert bus.run(until=lambda: mon.all_switched_and_complete(tid, list(nodes)), duration=120)
    assert mon.allocations[tid]["alpha"] == ["robot1", "robot1", "robot2"]
    failed = [e for e in mon.all_events if e["kind"] == "step_failed"]
    assert len(failed) == 1 and failed[0]["sender"] == "robot1" and "aborted" in failed[0]["details"]["reason"]
    assert any(e["kind"] == "replanned" and e["sender"] == "robot1" for e in mon.all_events)
    assert nodes["robot1"].planner.view().satisfied == [0, 1]
    assert all(len(c.goals) >= 1 for c in clients.values())
    # the goals carry the scenario's poses (room3 from execution.poses, the others from workspace.positions)
    goals = [(g.pose.pose.position.x, g.pose.pose.position.y) for c in clients.values() for g in c.goals]
    assert set(goals) <= {(p.x, p.y) for r in sc.workspace.regions if (p := sc.pose(r))}


def test_executor_nav2_without_rclpy_is_one_line():
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.model import load_scenario

    sc = load_scenario(ROOT / "config" / "paper_example.yaml")
    with pytest.raises(TaskUpdateError, match="executor nav2 needs the rclpy transport"):
        RobotNode(LocalTransport("robot1", LocalBus()), ScenarioPlanner(sc, "robot1"), NS, 0.2, executor="nav2")


# ------------------------------------------------------------------------------------------ real rclpy
def test_real_rclpy_action_server_accepts_aborts_and_succeeds():
    rclpy = pytest.importorskip("rclpy")
    pytest.importorskip("nav2_msgs.action")
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionServer, GoalResponse
    from rclpy.executors import MultiThreadedExecutor

    from taskupdate_ros.transport.rclpy_transport import RclpyTransport

    t = RclpyTransport("taskupdate_nav2_test")
    try:
        server_node = rclpy.create_node("nav2_stand_in_server")
        seen = []

        def goal_cb(goal):
            seen.append(goal.pose.pose.position.x)
            return GoalResponse.REJECT if goal.pose.pose.position.x > 3.5 else GoalResponse.ACCEPT

        def execute(goal_handle):
            fb = NavigateToPose.Feedback()
            fb.current_pose = goal_handle.request.pose
            fb.distance_remaining = 0.0
            goal_handle.publish_feedback(fb)
            res = NavigateToPose.Result()
            if goal_handle.request.pose.pose.position.x < 0.5:
                res.error_code = 104
                goal_handle.abort()
            else:
                goal_handle.succeed()
            return res

        server = ActionServer(server_node, NavigateToPose, "/robot1/navigate_to_pose", execute,
                              goal_callback=goal_cb)
        spinner = MultiThreadedExecutor()
        spinner.add_node(server_node)
        import threading

        th = threading.Thread(target=spinner.spin, daemon=True)
        th.start()
        from taskupdate_ros.transport.nav2_client import open_client

        client, goal = open_client(t, "/robot1/navigate_to_pose")
        assert client.wait_for_server(timeout_sec=10.0)
        ex = Nav2Executor(client, lambda p: goal(p.x, p.y, p.yaw, p.frame_id), t.call_soon, POSES, None)
        outcomes = {}
        for region, origin in (("b", "a"), ("a", "b"), ("c", "b")):  # succeed, abort (x=0), reject (x=4)
            reports: list[Report] = []
            ex.start(step(origin, region), reports.append)
            t.spin(until=lambda r=reports: bool(r) and r[-1].status in ("done", "failed"), timeout=20.0)
            outcomes[region] = (reports[-1].status, reports[-1].reason)
        assert outcomes["b"][0] == "done"
        assert outcomes["a"][0] == "failed" and "aborted" in outcomes["a"][1] and "104" in outcomes["a"][1]
        assert outcomes["c"][0] == "failed" and "rejected" in outcomes["c"][1]
        assert seen == [2.0, 0.0, 4.0]
        ex.close()
        spinner.shutdown()
        server.destroy()
        server_node.destroy_node()
    finally:
        t.shutdown()
