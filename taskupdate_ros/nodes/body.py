"""The robot node's side of a real body: send each step to the executor, advance on its reports, re-plan from reality.

With ``executor: topic`` or ``nav2`` the robot node no longer advances its plan on the timer: every tick while the
robot executes, :class:`BodyDriver` sends the next step of the plan (when none is in flight) and checks the
step's time bound; the plan advances when the body reports the step ``done`` in the region the plan says.

Re-planning from reality (docs/EXECUTION.md): when a step fails (the body says so, or its time bound passes:
``step_failed`` with the reason) or the body reports a region other than the plan's, the robot records the
step as it really happened (:func:`taskupdate_ros.synthesis.reality.relocate`: the executed word is the true
one) and re-synthesizes its behaviour for the sub-tasks it holds from there, history-consistent as for a new
task (the planner's ``compute_tables(snapshot, [])``: Γ(∅) under the synthesis budget, in its worker), then
adopts it (``replanned``, with the reason and the new cost).  A move that failed or timed out with the robot still
in its region is avoided by the re-plan for a while (blocked).  If the re-planned behaviour costs more than
``return_factor`` times what was left of the old one, or none exists, the robot hands sub-tasks of team tasks back
to the team through the committed log (:mod:`taskupdate_ros.nodes.handback`, ``subtask_returned``); if nothing
can be handed back and no behaviour satisfies the task from there it holds with ``replan_failed``.

A step in flight while the node is not executing (a new task is being allocated: the snapshot is taken) is let
finish but does not advance the plan: once the new behaviour is adopted the region the body reported is
compared with the plan's and the robot re-plans if they differ.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes.executor import (
    DEFAULT_STEP_TIMEOUT_FACTOR,
    EXECUTORS,
    MIN_STEP_TIMEOUT,
    Executor,
    Pose,
    Report,
    Step,
    nav2_action_name,
    step_timeout,
)

MAX_BACKOFF = 10.0  # seconds: the longest a robot waits before it tries again after failed steps
RESEND_S = 1.0  # a step the body has not answered at all is sent again this often (a body dedupes by step index)


class BodyDriver:
    """One robot's stepping through an :class:`Executor`; every method runs on the node's callback thread."""

    def __init__(self, planner: Any, executor: Executor, *, clock: Callable[[], float],
                 worker: Callable[..., None], event: Callable[..., None], step_period: float,
                 timeout_factor: float = DEFAULT_STEP_TIMEOUT_FACTOR, active: Callable[[], bool],
                 stepped: Callable[[], None], behaviour_task: Callable[[], str | None],
                 on_error: Callable[[str, BaseException], None], handback: Any = None) -> None:
        for need in ("state", "model", "replace_state", "adopt_replanned"):
            if not hasattr(planner, need):
                raise TaskUpdateError(f"executor {executor.name} needs the scenario planner (a robot model)")
        self.planner = planner
        self.executor = executor
        self.robot_id: str = planner.robot_id
        self.clock = clock
        self.worker = worker
        self.event = event
        self.step_period = step_period
        self.timeout_factor = timeout_factor
        self.active = active  # the node executes (status executing / cycling)
        self.stepped = stepped  # one more step executed (the node's robot_state.step)
        self.behaviour_task = behaviour_task
        self.on_error = on_error
        self.handback = handback  # nodes/handback.HandBack (None: re-plan for the same sub-tasks, never hand back)
        self.blocked: dict[tuple[str, str], float] = {}  # (origin, target) -> avoided until (monotonic)
        self.last_cost = 0.0  # of the last step sent
        self.inflight: Step | None = None
        self.started_at = 0.0
        self.asked_at = 0.0  # when the step in flight was last sent (resent while the body says nothing)
        self.heard = False  # the body answered the step in flight (progress, reached, done)
        self.region: str | None = None  # where the body last said the robot is
        self.actions: tuple[str, ...] = ()
        self.pose: Pose | None = None
        self.progress = 0.0  # of the move in flight, as the body last reported it
        self.replanning = False
        self.stuck: Any = None  # the state a failed re-plan left the robot in (it holds until a new behaviour)
        self.hold_until = 0.0
        self.failures = 0
        self.replans = 0
        self.steps_done = 0

    # ------------------------------------------------------------------------------------------ every tick
    def tick(self) -> None:
        now = self.clock()
        step = self.inflight
        if step is not None and now - self.started_at > step.timeout:
            self.executor.cancel("timeout")
            self._failed(step, f"timeout: not done within {step.timeout:.1f} s ({step.cost:g} model cost x "
                         f"step_timeout_factor {self.timeout_factor:g})")
            return
        resend = getattr(self.executor, "resend", None)
        if step is not None and not self.heard and resend is not None and now - self.asked_at >= RESEND_S:
            self.asked_at = now  # a command sent before the body listened, or lost: ask again (same step)
            resend()
        if self.inflight is not None or self.replanning or now < self.hold_until or not self.active():
            return
        if self.stuck is not None:
            if self.planner.state is self.stuck:
                return
            self.stuck = None  # a new behaviour was adopted since
        planned = self.planner.view().region
        if self.region is not None and self.region != planned:
            self._replan(f"the body reports {self.robot_id} in {self.region}, its plan has it in {planned}")
            return
        try:
            nxt = self._next_step()
        except Exception as exc:
            self.on_error("preparing the next step", exc)
            self.hold_until = now + MAX_BACKOFF
            return
        self.inflight, self.started_at, self.progress, self.last_cost = nxt, now, 0.0, nxt.cost
        self.asked_at, self.heard = now, False
        try:
            self.executor.start(nxt, self._on_report)
        except Exception as exc:
            self.inflight = None
            self.on_error(f"sending step {nxt.index} to the {self.executor.name} executor", exc)
            self.hold_until = now + MAX_BACKOFF

    def heartbeat(self) -> dict[str, Any]:
        """robot_state's ``body``: the move under way and the last pose (the dashboard draws the robot there)."""
        step = self.inflight
        moving = step is not None and step.moves
        out: dict[str, Any] = {"executor": self.executor.name, "to": step.region if moving and step else None,
                               "progress": round(self.progress, 3) if moving else 0.0}
        if self.pose is not None:
            out["pose"] = self.pose.to_json()
        return {"body": out}

    def _next_step(self) -> Step:
        st = self.planner.state
        plan = st.plan
        model = self.planner.model
        nxt = plan.step_at(st.position + 1)
        cost = float(plan.cost_until(st.position + 1) - plan.cost_until(st.position))
        scenario = getattr(self.planner, "scenario", None)
        pose = scenario.pose(nxt.region) if scenario is not None else None
        return Step(self.robot_id, self.behaviour_task(), self.steps_done + 1, model.region(st.robot_state),
                    nxt.region, tuple(nxt.actions), cost,
                    step_timeout(cost, self.timeout_factor, max(2 * self.step_period, MIN_STEP_TIMEOUT)), pose)

    # ------------------------------------------------------------------------------------------ reports
    def _on_report(self, rep: Report) -> None:
        step = self.inflight
        if step is None or rep.index != step.index:
            return
        self.heard = True
        if rep.region is not None:
            self.region = rep.region
            self.actions = tuple(rep.actions)
        if rep.pose is not None:
            self.pose = rep.pose
        if rep.status == "progress" and isinstance(rep.progress, (int, float)):
            self.progress = max(0.0, min(1.0, float(rep.progress)))
        if rep.status == "done":
            self.inflight = None
            self.failures = 0
            where = rep.region if rep.region is not None else step.region
            self.region = where
            if where == step.region and self.active() and self._expects(step):
                try:
                    self.planner.advance()
                except Exception as exc:
                    self.on_error("executing a step", exc)
                    return
                self.steps_done += 1
                self.stepped()
            # else: done elsewhere, or while a new task was being allocated: the next tick compares regions
        elif rep.status == "failed":
            self._failed(step, rep.reason or "the body reports the step failed")

    def _expects(self, step: Step) -> bool:
        """The plan still has ``step`` next (no new behaviour was adopted while it was in flight)."""
        st = self.planner.state
        return bool(self.planner.model.region(st.robot_state) == step.origin
                    and st.plan.step_at(st.position + 1).region == step.region)

    def _failed(self, step: Step, reason: str) -> None:
        self.inflight = None
        self.failures += 1
        if step.moves and self.region in (None, step.origin):  # still where it was: that move is blocked for now
            from taskupdate_ros.nodes.handback import BLOCKED_FOR_S

            self.blocked[(step.origin, step.region)] = self.clock() + BLOCKED_FOR_S
        self.hold_until = self.clock() + min(MAX_BACKOFF, self.step_period * 2 ** min(self.failures - 1, 6))
        self.event("step_failed", f"{self.robot_id}: step {step.index} ({step.origin} -> {step.region}"
                   f"{' ' + ', '.join(step.actions) if step.actions else ''}) failed: {reason}", "warning",
                   task_id=step.task_id, step=step.index, origin=step.origin, target=step.region,
                   region=self.region, reason=reason)
        if self.active():
            self._replan(f"step {step.index} failed: {reason}")

    # ------------------------------------------------------------------------------------------ re-planning
    def _replan(self, reason: str) -> None:
        from taskupdate_ros.synthesis.reality import Infeasible, relocate, state_in

        planner = self.planner
        model = planner.model
        here = planner.view().region
        if self.region is not None and self.region != here:
            try:
                rs = state_in(model, self.region, self.actions)
            except KeyError:
                self.event("invalid_message", f"{self.robot_id}: the body reports region {self.region!r}, which "
                           "the scenario does not have; ignored", "warning")
                self.region = None
                return
            try:
                planner.replace_state(relocate(planner.state, model, rs))
            except Infeasible as exc:
                self._cannot(reason, str(exc))
                return
            self.steps_done += 1
            self.stepped()
        self.replanning = True
        snapshot = planner.snapshot()
        old_cost = _cost(snapshot)
        if self.handback is not None:
            self._replan_or_return(reason, snapshot, old_cost)
            return

        def done(tables: Any, err: BaseException | None) -> None:
            self.replanning = False
            if planner.state is not snapshot:
                return  # a new behaviour (an allocation) came meanwhile: it was computed from this state
            if err is not None and not self.active():
                return  # superseded by a new task's tables (one synthesis job at a time): its behaviour is
                # computed from this state, and the next tick compares the body's region with it again
            plan = getattr(tables, "behaviors", {}).get(frozenset()) if err is None else None
            if plan is None:
                self._cannot(reason, f"{err}" if err is not None else "no behaviour satisfies its task from "
                             f"{model.region(snapshot.robot_state)}")
                return
            try:
                planner.adopt_replanned(plan)
            except Exception as exc:
                self.on_error("adopting a re-planned behaviour", exc)
                return
            self.replans += 1
            self.event("replanned", f"{self.robot_id} re-planned from {model.region(snapshot.robot_state)} "
                       f"({reason}): new prefix {[s.region for s in plan.prefix]}, cost {plan.cost:g}",
                       task_id=self.behaviour_task(), reason=reason, region=model.region(snapshot.robot_state),
                       prefix=[s.region for s in plan.prefix], cycle=[s.region for s in plan.cycle],
                       cost=round(float(plan.cost), 6), remaining_before=old_cost)

        self.worker(lambda: planner.compute_tables(snapshot, []), done)

    def _replan_or_return(self, reason: str, snapshot: Any, old_cost: float | None) -> None:
        """Re-plan avoiding the blocked moves; hand back what became infeasible or much costlier (nodes/handback)."""
        from taskupdate_ros.nodes.handback import decide

        planner, hb = self.planner, self.handback
        now = self.clock()
        self.blocked = {m: t for m, t in self.blocked.items() if t > now}
        blocked = sorted(self.blocked)
        try:
            candidates = hb.candidates()
        except Exception as exc:
            self.on_error("listing the sub-tasks it could hand back", exc)
            candidates = {}
        factor, floor = hb.factor, self.last_cost

        def job() -> Any:
            return decide(planner, snapshot, blocked, candidates, factor, old_cost, floor)

        def done(d: Any, err: BaseException | None) -> None:
            self.replanning = False
            if planner.state is not snapshot:
                return  # a new behaviour (an allocation) came meanwhile: it was computed from this state
            if err is not None:
                if self.active():
                    self._cannot(reason, f"{err}")
                return
            region = planner.model.region(snapshot.robot_state)
            try:
                hb.adopt(snapshot, d, reason)
                if not d.returned and d.plan is not None:
                    planner.adopt_replanned(d.plan)
            except Exception as exc:
                self.on_error("adopting a re-planned behaviour", exc)
                return
            if d.plan is None:
                self._cannot(reason, f"no behaviour satisfies its task from {region}"
                             + (f" (avoiding the blocked moves {blocked})" if blocked else ""))
                return
            plan = d.plan
            self.replans += 1
            self.event("replanned", f"{self.robot_id} re-planned from {region} ({reason}): new prefix "
                       f"{[s.region for s in plan.prefix]}, cost {plan.cost:g}"
                       + (f", avoiding {blocked}" if blocked else "")
                       + (f", without the sub-tasks it hands back {d.returned}" if d.returned else ""),
                       task_id=self.behaviour_task(), reason=reason, region=region,
                       prefix=[s.region for s in plan.prefix], cycle=[s.region for s in plan.cycle],
                       cost=round(float(plan.cost), 6), remaining_before=old_cost,
                       blocked=[list(m) for m in blocked], returned=d.returned)

        self.worker(job, done)

    def _cannot(self, reason: str, why: str) -> None:
        self.stuck = self.planner.state
        self.event("replan_failed", f"{self.robot_id} cannot re-plan ({reason}): {why}; it holds", "error",
                   task_id=self.behaviour_task(), reason=reason, why=why)

    def close(self) -> None:
        try:
            self.executor.close()
        except Exception as exc:  # shutting down: report, never raise
            self.on_error("closing the executor", exc)


def _cost(state: Any) -> float | None:
    plan = getattr(state, "plan", None)
    if plan is None:
        return None
    try:
        return round(float(plan.cost - plan.cost_until(state.position)), 6)
    except (TypeError, ValueError, AttributeError):
        return None


def make_executor(name: str, node: Any, nav2_action: str = "") -> Executor:
    """The executor ``name`` (topic | nav2) for a robot node (its transport, namespace, codec, planner)."""
    from taskupdate_ros.nodes.topic_executor import TopicExecutor

    def invalid(line: str) -> None:
        node.event("invalid_message", line, "warning")

    if name == "topic":
        return TopicExecutor(node.t, node.ns, node.robot_id, node.codec, invalid)
    if name == "nav2":
        from taskupdate_ros.nodes.nav2_executor import Nav2Executor
        from taskupdate_ros.transport import nav2_client

        action = nav2_action_name(nav2_action, node.robot_id)
        client, goal = nav2_client.open_client(node.t, action)
        scenario = getattr(node.planner, "scenario", None)
        poses: dict[str, Pose] = {}
        instantaneous: frozenset[str] = frozenset()
        if scenario is not None:
            for r in scenario.workspace.regions:
                rp = scenario.pose(r)
                if rp is not None:
                    poses[r] = rp
            instantaneous = scenario.execution.instantaneous
        return Nav2Executor(client, lambda p: goal(p.x, p.y, p.yaw, p.frame_id), node.t.call_soon, poses,
                            TopicExecutor(node.t, node.ns, node.robot_id, node.codec, invalid), instantaneous,
                            action)
    raise TaskUpdateError(f"unknown executor {name!r} (choose from {', '.join(EXECUTORS)})")


def driver_for(node: Any, executor: Any, timeout_factor: float, nav2_action: str = "",
               handback: Any = None) -> BodyDriver | None:
    """The body driver of a robot node: None for ``executor: sim`` (the timer stepping of RobotNode, unchanged);
    ``executor``: a name of :data:`EXECUTORS` or an :class:`Executor` (tests)."""
    if executor is None or executor == "sim":
        return None
    ex = make_executor(executor, node, nav2_action) if isinstance(executor, str) else executor
    run = node.runner

    def stepped() -> None:
        node.step += 1

    return BodyDriver(node.planner, ex, clock=node.t.now, worker=node.t.run_in_worker, event=node.event,
                      step_period=node.step_period, timeout_factor=timeout_factor,
                      active=run.is_running, stepped=stepped,
                      behaviour_task=lambda: run.current_task_of_behaviour, on_error=node._internal_error,
                      handback=handback)
