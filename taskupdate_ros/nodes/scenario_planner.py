"""The real planner of a robot node: its model from the scenario, execution and tables from the synthesis library.

Execution follows the robot's current plan one step at a time (``synthesis.advance``).  A snapshot is
the immutable :class:`~taskupdate_ros.synthesis.ExecutionState`; tables are computed from it with
``synthesis.compute_tables`` (Alg. 1 and 2) and the behaviour for the allocated subset is adopted with
``synthesis.adopt`` (the robot held position since the snapshot, so the plan starts where it stands).

``satisfied`` is checked, not assumed: once the new behaviour's prefix is complete, each assigned
sub-task is evaluated by direct LTL semantics (``ltl.holds``) on the word the robot actually executed
since the switch followed by the behaviour's cycle (which it now repeats forever).

Budgets (:mod:`taskupdate_ros.budget`): each sub-task is translated under the planner's budget; one that runs
over it (``sub-task 3: automaton over 100,000 states``) is infeasible for this robot (ζ_j = 0, the reason in
:attr:`BudgetedTables.failures`) and the others are priced as usual; the joint search and its fallback run under
the same budget's joint-state, memory and wall-time limits (over them, the whole computation fails with the reason).

``isolate=True`` (what ``taskupdate robot`` uses) computes the tables in a worker *process*
(:class:`SynthesisProcess`): the node's callback thread never competes with synthesis for the GIL, so its
heartbeats stay on time, and :meth:`ScenarioPlanner.close` (or a newer job) stops the computation at once.
The tables come back with their behaviours still lazy (``synthesis.joint.Behaviors`` pickles the compacted
joint search, not 2^m plans): the node builds the one plan it is allocated, in ``switch_to``, as the table
path does (robots-0-0:robot4, m = 16: 1.4 s in the worker and 5 MiB over the pipe, against 20 s and 69 MiB
when every plan was built and pickled; docs/results/team_path.md).

A task queued behind the one being decided is priced ahead (:meth:`ScenarioPlanner.price_ahead`,
:mod:`taskupdate_ros.nodes.price_ahead`): at its turn its tables are usually there already.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.budget import DEFAULT_BUDGET, Budget, BudgetExceeded
from taskupdate_ros.errors import ScenarioError, TaskUpdateError
from taskupdate_ros.nodes.planner import ExecView
from taskupdate_ros.nodes.price_ahead import PriceAhead
from taskupdate_ros.tables import INF, RobotTables, Subset


@dataclass
class BudgetedTables(RobotTables):
    """Tables whose sub-tasks listed in ``failures`` (index -> reason) ran over the budget: ζ_j = 0 for them."""

    failures: dict[int, str] = field(default_factory=dict)
    priced_ahead: bool = False  # served by nodes.price_ahead (computed while the robot waited for a turn)


def tables_under_budget(model: Any, snapshot: Any, subtasks: Sequence[str], suffix_weight: float, method: str,
                        budget: Budget) -> BudgetedTables:
    """ζ, Γ and behaviours of ``model`` from ``snapshot`` under ``budget`` (see the module docstring)."""
    from taskupdate_ros.synthesis import compute_tables, translate_cached

    meter = budget.start()
    m = len(subtasks)
    failures: dict[int, str] = {}
    autos = []
    for j, text in enumerate(subtasks):
        try:
            with meter.section(f"sub-task {j}"):
                auto = translate_cached(text)
                # (a cached automaton was checked under the budget of its first job: check it against this one)
                meter.check("automaton_states", auto.num_states)
                meter.check("automaton_edges", sum(len(e) for e in auto.edges))
                autos.append(auto)
        except BudgetExceeded as exc:
            failures[j] = str(exc)
    ok = [j for j in range(m) if j not in failures]
    with meter.section("synthesis"):
        part = compute_tables(model, snapshot, autos, suffix_weight, method=method,
                              state_budget=budget.joint_states or 2**62)
    if not failures:  # (the behaviours stay lazy: built when a subset is allocated, see synthesis.joint)
        return BudgetedTables(part.robot, m, list(part.zeta), dict(part.costs), part.behaviors)
    back = dict(enumerate(ok))  # local index -> index in the task

    def lift(s: Subset) -> Subset:
        return frozenset(back[i] for i in s)

    costs = {lift(s): c for s, c in part.costs.items()}
    costs.update({frozenset([j]): INF for j in failures})
    behaviors = _relabeled(part.behaviors, back)
    zeta = [0] * m
    for i, j in back.items():
        zeta[j] = part.zeta[i]
    return BudgetedTables(part.robot, m, zeta, costs, behaviors, failures)


def _relabeled(behaviors: Any, back: dict[int, int]) -> Any:
    """``behaviors`` with sub-task ``i`` renamed ``back[i]``, still lazy where they were."""
    from taskupdate_ros.synthesis.joint import Behaviors

    if isinstance(behaviors, Behaviors):
        return behaviors.relabeled(back)
    return {frozenset(back[i] for i in s): dataclasses.replace(p, roles=[r if r == "current" else back[r]
                                                                          for r in p.roles])
            for s, p in behaviors.items()}


SYNTHESIS_NICE = 10  # worker processes yield the CPU to the nodes' own loops (heartbeats, token hand-overs)
# imported once by the forkserver, so a worker forked from it starts without importing them again (measured,
# 30 robot processes with m = 6 on 2 cores: the workers started at the first task spent 8.7 s of CPU, the
# tables themselves 0.95 s)
WORKER_PRELOAD = ["taskupdate_ros.synthesis", "taskupdate_ros.nodes.scenario_planner"]


def _forkserver() -> Any:
    """The forkserver context of the synthesis workers, with :data:`WORKER_PRELOAD` (set before it starts)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(WORKER_PRELOAD)
    return ctx


def _noop() -> None:
    """A pool worker's first job (:meth:`SynthesisPool.warm`)."""


def _worker_init() -> None:
    """In every synthesis worker: Ctrl-C is the parent's to handle (it terminates us), and a lower CPU
    priority, so that on a loaded machine the robots' heartbeats are never starved by tables being computed
    (measured at n = 100 on 2 cores: 10-21 s stalls of the nodes' loops at equal priority)."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(SYNTHESIS_NICE)
    except OSError:  # not permitted here: same priority as the node
        pass


def _serve(conn: Any, model: Any, suffix_weight: float, method: str) -> None:
    """The worker process: one job at a time from ``conn`` until the parent closes it (each job carries its
    budget: a ``ros2 param set`` of one applies to the next tables computed)."""
    _worker_init()
    while True:
        try:
            snapshot, subtasks, budget = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply: tuple[str, Any] = ("ok", tables_under_budget(model, snapshot, subtasks, suffix_weight, method,
                                                                budget))
        except TaskUpdateError as exc:
            reply = ("error", str(exc))
        except BaseException as exc:  # noqa: BLE001 - reported to the parent as the job's failure
            reply = ("error", f"synthesis failed: {exc!r}")
        try:
            conn.send(reply)
        except (OSError, ValueError):
            return


class SynthesisProcess:
    """One worker process per planner (forkserver: no threads of the parent are copied); one job at a time.

    :meth:`run` blocks the calling worker *thread* (not the GIL) until the result is back; a new job while
    one runs, or :meth:`close`, terminates the process (a stale computation is not worth waiting for)."""

    POLL_S = 0.05

    def __init__(self, model: Any, suffix_weight: float, method: str, budget: Budget = DEFAULT_BUDGET) -> None:
        self._args = (model, suffix_weight, method)
        self.budget = budget  # of the jobs that name none
        self._lock = threading.Lock()
        self._proc: Any = None
        self._conn: Any = None
        self._job = 0
        self._closed = False
        self._busy = False

    def _start(self) -> None:
        ctx = _forkserver()
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_serve, args=(child, *self._args), daemon=True, name="taskupdate-synthesis")
        proc.start()
        child.close()
        self._proc, self._conn = proc, parent

    def _stop(self) -> None:
        proc, conn, self._proc, self._conn = self._proc, self._conn, None, None
        if conn is not None:
            conn.close()
        if proc is not None:
            proc.kill()
            proc.join(1.0)

    def warm(self) -> None:
        """Start the worker process now, in the background (not at the first task, on its critical path)."""
        def start() -> None:
            with self._lock:
                if not self._closed and self._proc is None:
                    try:
                        self._start()
                    except (OSError, EOFError):  # the first job starts it (and reports why not); EOFError: the
                        self._proc = self._conn = None  # forkserver was killed meanwhile (a signal to the group)

        threading.Thread(target=start, name="taskupdate-synthesis-warm", daemon=True).start()

    def run(self, snapshot: Any, subtasks: Sequence[str], budget: Budget | None = None) -> RobotTables:
        with self._lock:
            if self._closed:
                raise TaskUpdateError("synthesis worker stopped")
            self._job += 1
            job = self._job
            if self._proc is not None and self._busy:
                self._stop()  # a newer job supersedes the running one
            if self._proc is None or not self._proc.is_alive():
                self._stop()
                self._start()
            conn = self._conn
            self._busy = True
            conn.send((snapshot, list(subtasks), budget or self.budget))
        try:
            while True:
                if self._closed or job != self._job:
                    raise TaskUpdateError("synthesis cancelled")
                try:
                    if conn.poll(self.POLL_S):
                        status, value = conn.recv()
                        break
                except (EOFError, OSError):
                    raise TaskUpdateError("synthesis worker process died") from None
        finally:
            with self._lock:
                if job == self._job:
                    self._busy = False
        if status != "ok":
            raise TaskUpdateError(value)
        assert isinstance(value, RobotTables)
        return value

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._stop()


class SynthesisPool:
    """Worker processes shared by many planners in one process (``taskupdate team``): a job carries the robot's
    model, snapshot and sub-tasks; :meth:`close` kills the workers (and what they compute) at once."""

    def __init__(self, workers: int = 2) -> None:
        self.workers = workers
        self._lock = threading.Lock()
        self._pool = self._new_pool()
        self._closed = False
        self.restarts = 0
        self.warm()

    def _new_pool(self) -> Any:
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(max_workers=self.workers, mp_context=_forkserver(),
                                   initializer=_worker_init)

    def warm(self) -> None:
        """Start the worker processes now (a trivial job each), not at the first task."""
        with self._lock:
            if not self._closed:
                for _ in range(self.workers):
                    self._pool.submit(_noop)

    def run(self, model: Any, snapshot: Any, subtasks: Sequence[str], suffix_weight: float, method: str,
            budget: Budget) -> RobotTables:
        from concurrent.futures.process import BrokenProcessPool

        with self._lock:
            if self._closed:
                raise TaskUpdateError("synthesis pool stopped")
            pool = self._pool
            try:
                fut = pool.submit(tables_under_budget, model, snapshot, list(subtasks), suffix_weight, method,
                                  budget)
            except BrokenProcessPool:  # broken by an earlier job: a fresh pool for this one
                pool = self._pool = self._new_pool()
                self.restarts += 1
                fut = pool.submit(tables_under_budget, model, snapshot, list(subtasks), suffix_weight, method,
                                  budget)
        try:
            return fut.result()
        except TaskUpdateError:
            raise
        except BrokenProcessPool as exc:  # a worker died (killed, out of memory): later jobs get a new pool
            with self._lock:
                if self._pool is pool and not self._closed:
                    self._pool = self._new_pool()
                    self.restarts += 1
            raise TaskUpdateError(f"synthesis worker died: {exc}") from None
        except Exception as exc:  # a pickling problem...
            raise TaskUpdateError(f"synthesis worker failed: {exc!r}") from None

    def close(self) -> None:
        if self._closed:
            return
        with self._lock:
            self._closed = True
        procs = list((getattr(self._pool, "_processes", None) or {}).values())  # no public way to stop a job
        for p in procs:
            p.kill()
        # then the executor's manager thread, which sees the killed workers and ends: joined here, so that
        # the interpreter's exit does not write to its closed wake-up pipe (CPython's "OSError: [Errno 9] Bad
        # file descriptor" in concurrent.futures' _python_exit, seen when a team was stopped while starting)
        self._pool.shutdown(wait=True, cancel_futures=True)


class ScenarioPlanner:
    def __init__(self, scenario: Any, robot_id: str, method: str = "shared", budget: Budget = DEFAULT_BUDGET,
                 isolate: bool = False, pool: SynthesisPool | None = None, price_ahead: bool = True) -> None:
        from taskupdate_ros.synthesis import current_plan, start_execution, translate_cached

        if robot_id not in scenario.robots:
            raise ScenarioError(f"{scenario.source}: no robot {robot_id!r} (have {', '.join(scenario.robots)})")
        self.scenario = scenario
        self.robot_id = robot_id
        self.team = list(scenario.robot_ids)  # the robots that vote without a team file (nodes/robot.py)
        self.method = method
        self.model = scenario.robot_model(robot_id)
        self.suffix_weight = scenario.suffix_weight
        autos = [translate_cached(f) for f in scenario.robots[robot_id].task]
        plan = current_plan(self.model, autos, self.suffix_weight)
        if plan is None:
            raise TaskUpdateError(f"robot {robot_id}: its current task has no behaviour in {scenario.source}")
        self.state = start_execution(self.model, plan)
        # per component of state.automata: None (the robot's own task) or [task_id, sub-task, step it started on];
        # the task id is filled in by nodes/cancellation.py (claim) right after the switch that added it
        self.tags: list[list[Any] | None] = [None] * len(self.state.automata)
        self.assigned: list[int] = []
        self.subtasks: list[str] = []
        self.switch_step: int | None = None
        self._satisfied: list[int] | None = None
        self.budget = budget
        self._worker = (SynthesisProcess(self.model, self.suffix_weight, method, budget)
                        if isolate and pool is None else None)
        if self._worker is not None:
            self._worker.warm()
        self._pool = pool
        self._ahead = (PriceAhead(robot_id, self._compute, self._first, budget=lambda: self.budget)
                       if price_ahead else None)

    def _first(self, auto: Any, s: int) -> tuple[int, ...]:
        """States of ``auto`` after reading robot state ``s`` from its start (a sub-task adopted at ``s``)."""
        return tuple(sorted(auto.successors(auto.initial, self.model.labels[s])))

    def set_budget(self, budget: Budget) -> None:
        """The budget of the next tables computed (each job carries its own: one under way keeps its budget)."""
        self.budget = budget

    def close(self) -> None:
        """Stop the worker process (if any) and any computation in it."""
        if self._ahead is not None:
            self._ahead.close()
        if self._worker is not None:
            self._worker.close()

    # -- execution -----------------------------------------------------------------------------------
    def view(self) -> ExecView:
        st = self.state
        plan = st.plan
        assert plan is not None
        step = plan.step_at(st.position)
        if step.state != st.robot_state:  # the body ended a step elsewhere; re-planning (nodes/body.py)
            step = dataclasses.replace(step, region=self.model.region(st.robot_state),
                                       actions=self.model.actions(st.robot_state))
        v = ExecView(step.region, list(step.actions), list(st.buchi_states), [s.region for s in plan.prefix],
                     [s.region for s in plan.cycle], st.position, list(self.assigned), [])
        if self.switch_step is not None and v.prefix_complete:
            v.satisfied = self._check_satisfied()
        return v

    def _check_satisfied(self) -> list[int]:
        if self._satisfied is None:
            from taskupdate_ros.ltl import holds

            st = self.state
            assert st.plan is not None and self.switch_step is not None
            executed = st.history[self.switch_step:]  # labels from the switch up to (not incl.) the current step
            cycle = [s.label for s in st.plan.cycle]
            r = (st.position - len(st.plan.prefix)) % len(cycle)  # the word goes on from the current step
            cycle = cycle[r:] + cycle[:r]
            self._satisfied = [j for j in self.assigned if holds(self.subtasks[j], executed, cycle)]
        return list(self._satisfied)

    def advance(self) -> None:
        from taskupdate_ros.synthesis import advance

        self.state = advance(self.state, self.model, 1)

    # -- a real body (nodes/body.py) ---------------------------------------------------------------------
    def replace_state(self, state: Any) -> None:
        """The execution state as it really is (a step that ended elsewhere: synthesis.reality.relocate)."""
        self.state = state
        self._satisfied = None

    def adopt_replanned(self, plan: Any) -> None:
        """Follow ``plan``, re-planned from the current state for the same sub-tasks (synthesis.reality)."""
        from taskupdate_ros.synthesis import adopt

        self.state = adopt(self.state, plan)
        self._satisfied = None

    # -- tasks ---------------------------------------------------------------------------------------
    def snapshot(self) -> Any:
        return self.state

    def check_task(self, subtasks: Sequence[str]) -> None:
        from taskupdate_ros.ltl import parse

        known = self.scenario.all_atoms()
        for j, text in enumerate(subtasks):
            f = parse(text)  # LTLSyntaxError (a TaskUpdateError) names the column
            unknown = sorted(f.atoms() - known)
            if unknown:
                raise TaskUpdateError(f"sub-task {j} {text!r} uses unknown propositions {', '.join(unknown)}")

    def price_ahead(self, subtasks: Sequence[str]) -> None:
        """A task queued behind the one being decided: price it now, in the background (nodes/price_ahead.py)."""
        if self._ahead is not None:
            self._ahead.ahead(subtasks)

    def compute_tables(self, snapshot: Any, subtasks: Sequence[str]) -> RobotTables:
        ahead = self._ahead
        if ahead is None:
            return self._compute(snapshot, subtasks)
        hit = ahead.take(snapshot, subtasks)
        if hit is not None:
            return hit
        ahead.started()
        try:
            return self._compute(snapshot, subtasks)
        finally:
            ahead.finished()

    def _compute(self, snapshot: Any, subtasks: Sequence[str]) -> RobotTables:
        if self._worker is not None:
            return self._worker.run(snapshot, subtasks, self.budget)
        if self._pool is not None:
            return self._pool.run(self.model, snapshot, subtasks, self.suffix_weight, self.method, self.budget)
        return tables_under_budget(self.model, snapshot, subtasks, self.suffix_weight, self.method, self.budget)

    def can_execute(self, tables: RobotTables, subset: Sequence[int]) -> bool:
        """These tables hold a behaviour for ``subset`` (what :meth:`switch_to` needs)."""
        return not subset or frozenset(subset) in tables.behaviors

    def switch_to(self, tables: RobotTables, subset: Sequence[int], subtasks: Sequence[str]) -> None:
        from taskupdate_ros.synthesis import adopt

        plan = tables.behaviors.get(frozenset(subset))
        if plan is None:
            if subset:
                raise TaskUpdateError(f"no behaviour for sub-tasks {sorted(subset)}")
            return  # nothing new and no re-planned behaviour: keep the current one
        n_old = len(self.state.automata)
        self.state = adopt(self.state, plan)
        self.tags = ([*self.tags, *[None] * n_old][:n_old]
                     + [[None, r, self.state.step] for r in plan.roles[n_old:]])
        self.assigned = sorted(subset)
        self.subtasks = list(subtasks)
        self.switch_step = self.state.step
        self._satisfied = None
