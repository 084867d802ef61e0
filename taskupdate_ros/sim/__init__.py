"""A deterministic simulator of the whole team (docs/SIMULATOR.md): real RobotNode, TeamLog and TokenProtocol
code on the local bus with simulated time, a seeded schedule of faults, and the protocol's invariants checked
after every simulated step.  ``python -m taskupdate_ros.sim --seed N`` runs one seed."""

from taskupdate_ros.sim.faults import KINDS, MIXES, Fault, parse_faults, schedule, workload
from taskupdate_ros.sim.runner import Result, render, run, shrink

__all__ = ["KINDS", "MIXES", "Fault", "Result", "parse_faults", "render", "run", "schedule", "shrink", "workload"]
