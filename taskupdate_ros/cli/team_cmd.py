"""`taskupdate team SCENARIO --robots 'robot1..robot50'`: many robot nodes in one process.

Every node is the same :class:`~taskupdate_ros.nodes.robot.RobotNode` as `taskupdate robot` runs; they share
one transport (one DDS participant: one reader and one writer per topic, samples between nodes of the process
delivered locally), one decode per sample (:mod:`~taskupdate_ros.nodes.decode_cache`) and one pool of synthesis
worker processes (``--synthesis-workers``, default 2), so a
100-robot team fits on a 2-core machine as a few processes.  ``--robots`` takes ids and ranges
(``robot1..robot50,robot77``); every id must be a robot of the scenario.
"""

from __future__ import annotations

import argparse
import re
import signal

from taskupdate_ros import validation
from taskupdate_ros.cli._common import add_node_arguments, open_node, security_from_args, setup_logging
from taskupdate_ros.cli.budget_args import add_budget_arguments, budget_from_args
from taskupdate_ros.cli.robot_cmd import DURATION, TUNING_FLAGS, add_param_arguments, cli_values
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.transport.base import Transport

_RANGE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*?)(\d+)\.\.\1?(\d+)$")


def hosting_order(ids: list[str]) -> list[str]:
    """The robots of a team process in the order the token visits them (the coordinator's order is its sorted
    live robots, nodes/membership.py ``live``): the nodes are created, so submit their synthesis jobs to the
    process's shared pool, in that order.  In the order given, a process of robot1..robot25 computed robot10
    tenth while the token needed it second, and the token waited at each robot whose tables came late: 66-79
    of 100 hops were left when the last tables were ready (n = 100 in 4 processes, issue 23)."""
    return sorted(ids)


def parse_robots(spec: str, known: list[str]) -> list[str]:
    """``'robot1..robot3,robot7'`` -> ``['robot1', 'robot2', 'robot3', 'robot7']``, each checked against ``known``."""
    out: list[str] = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        m = _RANGE.match(item)
        if m:
            prefix, lo, hi = m.group(1), int(m.group(2)), int(m.group(3))
            if hi < lo or hi - lo > 10_000:
                raise TaskUpdateError(f"team: bad robot range {item!r} (from {lo} to {hi})")
            ids = [f"{prefix}{i}" for i in range(lo, hi + 1)]
        elif ".." in item:
            raise TaskUpdateError(f"team: bad robot range {item!r} (expected e.g. robot1..robot50)")
        else:
            ids = [item]
        for rid in ids:
            if rid not in known:
                raise TaskUpdateError(f"team: no robot {rid!r} in the scenario (it has {len(known)}: "
                                      f"{', '.join(known[:5])}{', ...' if len(known) > 5 else ''})")
            if rid not in out:
                out.append(rid)
    if not out:
        raise TaskUpdateError("team: --robots names no robot")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML")
    parser.add_argument("--robots", required=True, help="robot ids and ranges, e.g. 'robot1..robot50,robot60'")
    add_param_arguments(parser, TUNING_FLAGS, ros=False)  # every robot's; checked as `taskupdate robot` checks them
    parser.add_argument("--synthesis-workers", type=validation.integer(1, 64), default=2, metavar="N",
                        help="worker processes computing tables for all the robots of this process (default 2)")
    parser.add_argument("--duration", type=DURATION, default=None, metavar="S",
                        help="exit after this many seconds (default: run until stopped)")
    add_budget_arguments(parser)
    add_node_arguments(parser, need_key=False, log_level="WARNING")  # each robot signs with DIR/<robot id>.key


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes import decode_cache, ros_params
    from taskupdate_ros.nodes.robot import RobotNode
    from taskupdate_ros.nodes.scenario_planner import ScenarioPlanner, SynthesisPool

    if args.synthesis_workers < 1:
        raise TaskUpdateError(f"team: --synthesis-workers must be at least 1, got {args.synthesis_workers}")
    values = cli_values(args)  # the robot parameters, refused as `taskupdate robot` refuses them
    reason = ros_params.refusal(values, ros_params.defaults(), starting=True)
    if reason is not None:
        raise TaskUpdateError(f"team: {reason}")
    scenario = load_scenario(args.scenario)
    ids = hosting_order(parse_robots(args.robots, list(scenario.robot_ids)))
    setup_logging(args.log_level, "team ")
    budget = budget_from_args(args)
    early = _EarlyStop()  # SIGTERM before the transport is up: the pool's workers are stopped too
    pool: SynthesisPool | None = None
    transport: Transport | None = None
    try:
        pool = SynthesisPool(args.synthesis_workers)
        if len(ids) > 1:  # one schema validation per sample for all the nodes of this process; a process of one
            # robot leaves it off, as `taskupdate robot` does: with nothing to share, its bookkeeping (a heartbeat's
            # content key above all) cost 20-35 us a heartbeat more than the short path it opens saved
            # (docs/results/team_idle.md, eighth round)
            decode_cache.enable()
        securities = [security_from_args(args, rid, f"team robot {rid}") for rid in ids]
        planners = [ScenarioPlanner(scenario, rid, budget=budget, pool=pool) for rid in ids]  # current plans first
        transport, namespace = open_node(args.transport, f"taskupdate_team_{ids[0]}", args.namespace)
        early.disarm()  # from here SIGTERM is the transport's (it ends the spin: install_sigterm)
        nodes = [RobotNode(transport, p, namespace, float(values["step_period"]),
                           values["mode"], security=sec, admission=ros_params.admission(values),
                           voters=list(scenario.robot_ids),
                           **ros_params.node_options(values))
                 for p, sec in zip(planners, securities, strict=True)]
        transport.logger.warning("team of %d robots up (%s .. %s, %s transport)", len(nodes), ids[0], ids[-1],
                                 transport.name)
        transport.spin(timeout=args.duration)
    except (KeyboardInterrupt, EarlyStop):
        pass
    finally:
        early.disarm()
        if pool is not None:
            pool.close()
        if transport is not None:
            transport.shutdown()
        early.close()
    return 0


class EarlyStop(BaseException):
    """A team stopped (SIGTERM or SIGINT) while it starts.  Not a KeyboardInterrupt: one raised while a string
    ``exec`` or ``eval`` runs (a dataclass being made as a module is imported, say) marks the interpreter as
    ended by Ctrl-C even when it is caught, and under ``python -m`` CPython then ends the process with SIGINT
    after a clean exit (``Py_RunMain``'s ``exit_sigint``: exit -2 with nothing printed; a CI run failed so)."""


class _EarlyStop:
    """Until :meth:`disarm`: SIGTERM or SIGINT raises :class:`EarlyStop` in the main thread, once, so that a team
    stopped while it starts (the pool's workers up, the planners or the transport not yet) runs its ``finally``
    and stops the workers; without it SIGTERM's default action ends the process at once and leaves the workers
    running.  Once the transport is up, SIGTERM is the transport's (``install_sigterm``; rclpy's own handler for
    rclpy): this handler, if still installed (rclpy chains to it), does nothing for SIGTERM and raises
    KeyboardInterrupt for SIGINT, as Python's default SIGINT handler does.

    Both signals share the one handler because Python runs the handlers of the signals pending at a check in
    the order of their numbers: with Python's default handler for SIGINT, a SIGTERM and a SIGINT that came
    while the main thread was in a long C call ran SIGINT's first, its KeyboardInterrupt unwound the start, and
    SIGTERM's, still armed, raised again inside the ``finally``: the cleanup stopped half way."""

    def __init__(self) -> None:
        self.armed = False
        self.fired = False
        try:
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, self._on_stop)
            self.armed = True
        except ValueError:  # not the main thread (run from a test): no handler of ours
            pass

    def _on_stop(self, signum: int, _frame: object) -> None:
        if self.armed:
            self.armed = False  # once: a second stop while the first unwinds does not interrupt the cleanup
            self.fired = True
            raise EarlyStop
        if signum == signal.SIGINT and not self.fired:  # disarmed: Ctrl-C as Python's default handler has it
            raise KeyboardInterrupt

    def disarm(self) -> None:
        self.armed = False

    def close(self) -> None:
        """After the cleanup of a team stopped early: SIGINT and SIGTERM ignored until the process ends.  Python's
        finalization puts SIG_DFL back for the handlers it installed, so a repeated stop (a supervisor's SIGINT
        and SIGTERM after the first, a second Ctrl-C) ended the exit half way (exit -2 or 130); SIG_IGN is kept
        through it (SIGKILL still ends the process).  Not at the stop itself: a signal pending then, its handler
        not yet run, would find SIG_IGN and CPython would print "Signal 15 ignored due to race condition"."""
        self.armed = False
        if self.fired:
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)
