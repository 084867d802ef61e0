"""Synthesis worker processes (nodes/scenario_planner.py): started before the first task, and the tables they
hand back equal the table path's with the behaviours still lazy (issue 23)."""

from __future__ import annotations

import time

from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
from taskupdate_ros.model import scenario_from_dict
from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner, SynthesisPool
from taskupdate_ros.synthesis import compute_tables
from taskupdate_ros.synthesis.joint import Behaviors

SPEC = "robots-0-23:robot16:10"  # 1,024 feasible subsets, ~0.5 s


def _scenario():
    seed, robot, m = SPEC.split(":")
    data = single_robot_scenario(generate_scenario(seed, 16, int(m)), robot)
    return scenario_from_dict(data, source=SPEC), robot


def _wait(pred, timeout=30.0):
    t0 = time.monotonic()
    while not pred():
        assert time.monotonic() - t0 < timeout, "timed out"
        time.sleep(0.05)


def test_the_worker_process_starts_with_the_planner_and_hands_back_lazy_tables():
    sc, robot = _scenario()
    p = ScenarioPlanner(sc, robot, isolate=True)
    try:
        w = p._worker
        assert w is not None
        _wait(lambda: w._proc is not None and w._proc.is_alive())  # no job yet: started by the planner
        pid = w._proc.pid
        for _ in range(sc.new_task.after_steps):
            p.advance()
        snap = p.snapshot()
        subs = list(sc.new_task.subtasks)
        t = p.compute_tables(snap, subs)
        assert w._proc.pid == pid  # the warm worker did the job
        assert isinstance(t.behaviors, Behaviors) and len(t.behaviors._lazy) == 1024 - 11
        direct = compute_tables(p.model, snap, subs, sc.suffix_weight)
        assert t.zeta == direct.zeta and t.costs == direct.costs
        full = frozenset(range(len(subs)))
        a, b = t.behaviors[full], direct.behaviors[full]
        assert (a.prefix, a.cycle, a.cost, a.roles) == (b.prefix, b.cycle, b.cost, b.roles)
        p.switch_to(t, sorted(full), subs)
        assert p.state.plan is a
    finally:
        p.close()


def test_the_pool_starts_its_workers_at_once():
    pool = SynthesisPool(2)
    try:
        _wait(lambda: len(getattr(pool._pool, "_processes", None) or {}) >= 1)
    finally:
        pool.close()


def test_a_forkserver_killed_while_the_worker_warms_is_no_traceback(monkeypatch):
    """A signal to the robot's process group (``kill -TERM -PGID`` right after start) kills the forkserver while
    the warm thread starts the worker: multiprocessing raises EOFError ("unexpected EOF", seen under ROS 2 Jazzy).
    The warm start gives up quietly; the first job starts the worker."""
    import threading

    from taskupdate_ros.nodes.scenario_planner import SynthesisProcess

    sc, robot = _scenario()
    p = ScenarioPlanner(sc, robot, isolate=False)  # no worker of its own: the one below is the test's
    unhandled = []
    monkeypatch.setattr(threading, "excepthook", unhandled.append)
    real_start = SynthesisProcess._start

    def killed(self):
        raise EOFError("unexpected EOF")

    monkeypatch.setattr(SynthesisProcess, "_start", killed)
    w = SynthesisProcess(p.model, sc.suffix_weight, "shared")
    try:
        w.warm()
        _wait(lambda: not any(t.name == "taskupdate-synthesis-warm" for t in threading.enumerate()))
        assert unhandled == [] and w._proc is None
        monkeypatch.setattr(SynthesisProcess, "_start", real_start)
        for _ in range(sc.new_task.after_steps):
            p.advance()
        t = w.run(p.snapshot(), list(sc.new_task.subtasks))
        assert w._proc is not None and t.zeta
    finally:
        w.close()
        p.close()
