"""The paper's allocation experiments (its Sec. VI-B, Figs. 3-4) and the seeded random scenarios they run on.

Kept apart from :mod:`taskupdate_ros.allocation`, which is a pure library over tables: an experiment
synthesizes tables (model, synthesis), runs worker processes and writes CSV files and plots.

- :mod:`.generator`: :func:`generate_scenario`, seeded random scenario dicts (docs/EXPERIMENTS.md);
- :mod:`.protocol`: :class:`Protocol` and :func:`protocol`, the sweeps (``robots``, ``tasks``);
- :mod:`.runner`: :func:`run_experiment`, synthesis with a disk cache and allocation in worker processes;
- :mod:`.report`: summary, CSV, Markdown and the cost / time plots.
"""

from __future__ import annotations

from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
from taskupdate_ros.experiments.protocol import Protocol, protocol
from taskupdate_ros.experiments.runner import run_experiment

__all__ = ["Protocol", "generate_scenario", "protocol", "run_experiment", "single_robot_scenario"]
