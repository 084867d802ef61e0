"""The robot node's parameters, as pure data and functions (no ROS import): the one table the CLI flags,
the ROS 2 parameter declarations (types, descriptions, ranges, read-only) and the live re-tuning share.

* :data:`ROBOT_PARAMS` - every parameter of ``taskupdate robot`` / ``ros2 run taskupdate_ros robot_node``, one
  :class:`ParamSpec` each: its ROS declaration, its flag (``cli/robot_cmd.add_param_arguments``: the argparse
  type is :meth:`ParamSpec.from_text`) and its one check, :meth:`ParamSpec.problem`, whose words a flag, a
  ``-p`` override and ``ros2 param set`` all refuse with.
* :func:`refusal` - the reason a set of new values is refused (``None``: accepted); :class:`LiveParams` - the
  running node's values: the rclpy transport's on-set callback answers ``ros2 param set`` with its
  ``refusal``, and its ``apply`` retunes the node and gives the planner a new budget.
* :func:`reliability_config` - the :class:`ReliabilityConfig` that a set of values means (``-1``: the
  default derived from ``step_period``).
* :func:`robot_id_from_ros_args` - the robot id from ``--ros-args -p robot_id:=...`` / ``--params-file``,
  known before the node exists, so that the node gets a unique name (``taskupdate_<robot_id>``).
* :func:`launch_robots` - the robots a launch file starts: the scenario's, or the ``robots:=`` subset.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from taskupdate_ros import validation
from taskupdate_ros.budget import DEFAULT_BUDGET as _B
from taskupdate_ros.budget import Budget
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.modes import DEFAULT_MODE, MODES
from taskupdate_ros.nodes.admission import DEFAULT_PER_OPERATOR, DEFAULT_TOTAL, AdmissionLimits
from taskupdate_ros.nodes.executor import DEFAULT_EXECUTOR, DEFAULT_STEP_TIMEOUT_FACTOR, EXECUTORS
from taskupdate_ros.nodes.handback import DEFAULT_RETURN_FACTOR
from taskupdate_ros.nodes.planner import Planner
from taskupdate_ros.nodes.reliability import ReliabilityConfig

DEFAULT = -1.0  # the value of a period parameter that means "the default computed from step_period"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ROS type (``str``, ``float``, ``int``, ``bool``), default, description, range, read-only.

    The one place its checks live: :meth:`problem` is what ``ros2 param set`` (the rclpy on-set callback, via
    :func:`refusal`), a ``-p`` override at start-up and the command-line flag (:meth:`from_text`) all refuse
    with, in the same words."""

    name: str
    type: type
    default: Any
    description: str
    read_only: bool = False
    low: float | None = None  # inclusive range
    high: float | None = None
    choices: tuple[str, ...] = ()
    default_sentinel: bool = False  # -1 means "derived default" (the description says which)
    non_negative: bool = False  # 0 is a valid value (else a period must be positive)
    path: bool = False  # a file or directory name: no control characters (empty: none)
    ros_name: bool = False  # a ROS 2 name (topic, action): letters, digits and _ separated by / (empty: default)

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def live(self) -> bool:
        """Settable on a running node (``ros2 param set``); read-only ones are fixed at start-up."""
        return not self.read_only

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not a valid value of this parameter (``None``: it is)."""
        reason = self._type_problem(value)
        if reason is not None:
            return reason
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}"
        if self.low is not None and self.high is not None and not self.low <= value <= self.high:
            return f"{self.name} must be in [{_num(self.low)}, {_num(self.high)}], got {value!r}"
        if self.default_sentinel and value != DEFAULT:
            if self.non_negative and value < 0:
                return f"{self.name} must not be negative (or -1 for the default), got {value!r}"
            if not self.non_negative and value <= 0:
                return f"{self.name} must be positive (or -1 for the default), got {value!r}"
        if self.name == "namespace" and value:
            return validation.namespace_reason(value)
        if self.ros_name and value and validation.namespace_problem(value.replace("{robot_id}", "robot")):
            return (f"{self.name} must be a ROS 2 name (names of letters, digits and _, not starting with a digit, "
                    f"separated by single /; {{robot_id}} is filled in), got {value!r}")
        if self.path and any(ord(c) < 32 or ord(c) == 127 for c in value):
            return f"{self.name} must be a path without control characters, got {value!r}"
        return None

    def _type_problem(self, value: Any) -> str | None:
        if self.type is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number (a double), got {value!r}"
            if not math.isfinite(value):
                return f"{self.name} must be finite, got {value!r}"
        elif self.type is bool:
            if not isinstance(value, bool):
                return f"{self.name} must be true or false, got {value!r}"
        elif self.type is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"{self.name} must be an integer, got {value!r}"
        elif not isinstance(value, str):
            return f"{self.name} must be a string, got {value!r}"
        return None

    def from_text(self, text: str) -> Any:
        """The value a command-line flag's ``text`` gives, checked as a ROS parameter set is (the same
        refusal, :class:`ParamError` with :meth:`problem`'s words).  Text that is not of the type is refused
        as that text."""
        value: Any = text
        try:
            if self.type is float:
                value = float(text)
            elif self.type is int:
                value = int(text)
            elif self.type is bool:
                value = {"true": True, "false": False}.get(text.strip().lower(), text)
        except ValueError:
            pass
        reason = self.problem(value)
        if reason is not None:
            raise ParamError(reason)
        return value

    def constraints(self) -> str:
        """The accepted values in words (the ROS descriptor's additional_constraints, the flag's help)."""
        parts: list[str] = []
        if self.choices:
            parts.append("one of: " + ", ".join(self.choices))
        if self.low is not None and self.high is not None:
            rng = f"in [{_num(self.low)}, {_num(self.high)}]"
            if self.default_sentinel:
                rng += ", " + ("not negative" if self.non_negative else "positive") + ", or -1 for the default"
            parts.append(rng)
        return "; ".join(parts)


class ParamError(TaskUpdateError):
    """A parameter value refused (the message is :meth:`ParamSpec.problem`'s)."""


ROBOT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("robot_id", str, "", "robot of the scenario this node runs (read-only)", read_only=True),
    ParamSpec("scenario", str, "", "path of the scenario YAML (read-only)", read_only=True),
    ParamSpec("namespace", str, "", "topic namespace; empty: the node's namespace (default /taskupdate, "
              "moved by -r __ns:=/team2 or PushRosNamespace) (read-only)", read_only=True),
    ParamSpec("keys", str, "", "keystore made by `taskupdate keys init` (team.yaml and <robot_id>.key); empty: "
              "$TASKUPDATE_KEYS (read-only)", read_only=True),
    ParamSpec("key", str, "", "this robot's private key file, with team (instead of keys; read-only)",
              read_only=True),
    ParamSpec("team", str, "", "the team file: members, roles, public keys (read-only)", read_only=True),
    ParamSpec("state_dir", str, "", "directory where this robot keeps its boot epoch and the newest boot of every "
              "sender between runs (boot.db, peers.db: a recording of an earlier run is refused), its share of the "
              "team's committed log (consensus.sqlite) and its behaviour state (behaviour.sqlite: after a restart it "
              "resumes its own sub-tasks); empty: nothing kept (read-only)", read_only=True, path=True),
    ParamSpec("insecure", bool, False, "no signatures: send unsigned, believe everything (interop experiments "
              "only; read-only)", read_only=True),
    ParamSpec("wait_at_step", int, -1, "execute N steps, then hold until a new task arrives; -1: never "
              "(read-only: it applies at start-up)", read_only=True, low=-1, high=1_000_000),
    ParamSpec("step_period", float, 0.2, "seconds per simulated execution step = heartbeat period (live)",
              low=0.001, high=60.0),
    ParamSpec("mode", str, DEFAULT_MODE, "allocation when this robot is the last holder: token+optimal (the team "
              "allocation, within 1% of the optimum) or token (Alg. 3 alone) "
              "(live; applies to tasks received afterwards)", choices=MODES),
    ParamSpec("liveness_timeout", float, DEFAULT, "seconds without a heartbeat before a robot counts as lost; "
              "-1: max(3 s, 10 steps), in a team of more than 50 robots at least 0.16 s x n (live)", low=-1.0,
              high=3600.0, default_sentinel=True),
    ParamSpec("token_retry", float, DEFAULT, "seconds before a token hand-over nobody passed on is sent again; "
              "-1: max(1 s, 5 steps) (live)", low=-1.0, high=600.0, default_sentinel=True),
    ParamSpec("stall_timeout", float, DEFAULT, "seconds without token progress before the coordinator recovers "
              "it; -1: liveness_timeout + 2 token_retry (live)", low=-1.0, high=3600.0, default_sentinel=True),
    ParamSpec("startup_grace", float, DEFAULT, "seconds a (re)started robot listens before it allocates; "
              "-1: min(2 s, liveness_timeout) (live)", low=-1.0, high=600.0, default_sentinel=True,
              non_negative=True),
    ParamSpec("forget_after", float, DEFAULT, "seconds a lost robot stays in the team the quorum is counted in; "
              "-1: max(30 s, 10 liveness_timeout) (live)", low=-1.0, high=86400.0, default_sentinel=True),
    ParamSpec("event_rate", float, 20.0, "invalid_message / error events per second at most (live)",
              low=0.1, high=10000.0),
    ParamSpec("max_clock_offset", float, 5.0, "seconds a peer's wall clock may be off this robot's before it is "
              "reported (clock_skew, once; nothing depends on wall clocks) (read-only)", read_only=True,
              low=0.001, high=86400.0),
    ParamSpec("max_queued_per_operator", int, DEFAULT_PER_OPERATOR, "the team's log admits at most this many "
              "unallocated tasks per operator (read-only: the ledger applies it, so every robot of a team must use "
              "the same; it is part of the team digest)", read_only=True, low=1, high=1_000_000),
    ParamSpec("max_queued", int, DEFAULT_TOTAL, "the team's log admits at most this many unallocated tasks in "
              "total (read-only, the same on every robot, as max_queued_per_operator)", read_only=True, low=1,
              high=1_000_000),
    # budgets (taskupdate_ros.budget; 0 lifts a limit): live, each job of the synthesis worker carries its own
    ParamSpec("max_automaton_states", int, int(_B.automaton_states or 0), "states of one sub-task's automaton; "
              "0: no limit (live: the next tables computed)", low=0, high=10**9),
    ParamSpec("max_automaton_edges", int, int(_B.automaton_edges or 0), "transitions of one sub-task's automaton; "
              "0: no limit (live: the next tables computed)", low=0, high=10**10),
    ParamSpec("max_joint_states", int, int(_B.joint_states or 0), "states of the joint synthesis search; "
              "0: no limit (live: the next tables computed)", low=0, high=10**11),
    ParamSpec("max_memory_mb", float, float(_B.memory_mb or 0.0), "resident memory of the synthesis process, MiB; "
              "0: no limit (live: the next tables computed)", low=0.0, high=10.0**7),
    ParamSpec("time_budget", float, float(_B.time_s or 0.0), "wall time of one translation / synthesis job, "
              "seconds; 0: no limit (live: the next tables computed)", low=0.0, high=86400.0),
    # executing the plan on a body (nodes/executor.py, docs/EXECUTION.md)
    ParamSpec("executor", str, DEFAULT_EXECUTOR, "who executes the plan's steps: sim (one step per step_period, "
              "no body), topic (the step_command / step_feedback topics) or nav2 (NavigateToPose; docs/EXECUTION.md) "
              "(read-only)", read_only=True, choices=EXECUTORS),
    ParamSpec("step_timeout_factor", float, DEFAULT_STEP_TIMEOUT_FACTOR, "a step's time bound with a body: its "
              "model cost times this many seconds (at least 2 s; read-only)", read_only=True, low=0.001,
              high=86400.0),
    ParamSpec("nav2_action", str, "", "executor nav2: the NavigateToPose action; empty: /<robot_id>/navigate_to_pose "
              "(read-only)", read_only=True, ros_name=True),
    ParamSpec("return_factor", float, DEFAULT_RETURN_FACTOR, "with a body: after a failed step, hand sub-tasks back to "
              "the team when the re-planned remaining cost exceeds this many times what was left of the plan "
              "(an infeasible one always; nodes/handback.py; read-only)", read_only=True, low=1.0, high=1e6),
)
BUDGET_PARAMS = {"max_automaton_states": "automaton_states", "max_automaton_edges": "automaton_edges",
                 "max_joint_states": "joint_states", "max_memory_mb": "memory_mb", "time_budget": "time_s"}
SPECS: dict[str, ParamSpec] = {p.name: p for p in ROBOT_PARAMS}
LIVE = tuple(p.name for p in ROBOT_PARAMS if p.live)
PERIODS = ("liveness_timeout", "token_retry", "stall_timeout", "startup_grace", "forget_after")


def defaults() -> dict[str, Any]:
    return {p.name: p.default for p in ROBOT_PARAMS}


def check_value(name: str, value: Any) -> str | None:
    """Why ``value`` is not a valid value of parameter ``name`` (``None``: it is)."""
    spec = SPECS.get(name)
    if spec is None:
        return f"unknown parameter {name!r} (have {', '.join(SPECS)})"
    return spec.problem(value)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def reliability_config(values: Mapping[str, Any]) -> ReliabilityConfig:
    """The periods that ``values`` (parameter name -> value, missing: default) mean; -1 = derived default."""
    v = {**defaults(), **values}
    opts = {k: (None if v[k] == DEFAULT and SPECS[k].default_sentinel else float(v[k])) for k in PERIODS}
    return ReliabilityConfig.from_options(
        float(v["step_period"]), event_rate=float(v["event_rate"]), liveness_timeout=opts["liveness_timeout"],
        token_retry=opts["token_retry"], stall_timeout=opts["stall_timeout"], startup_grace=opts["startup_grace"],
        forget_after=opts["forget_after"])


def refusal(changes: Mapping[str, Any], current: Mapping[str, Any], *, starting: bool = False) -> str | None:
    """Why setting ``changes`` on a node whose parameters are ``current`` is refused (``None``: accepted).

    Read-only parameters are refused unless ``starting``; every value is checked on its own, then the
    periods together (the ReliabilityConfig they make)."""
    for name, value in changes.items():
        spec = SPECS.get(name)
        if spec is None:
            return check_value(name, value)
        if spec.read_only and not starting and value != current.get(name, spec.default):
            return f"{name} is read-only: it is fixed when the node starts (restart the node to change it)"
        reason = check_value(name, value)
        if reason is not None:
            return reason
    try:
        reliability_config({**current, **changes})
    except TaskUpdateError as exc:
        return str(exc)
    return None


def applied(changes: Mapping[str, Any], current: Mapping[str, Any]) -> tuple[ReliabilityConfig | None, str | None]:
    """What a node does with accepted live ``changes``: the new config (``None``: the periods are unchanged)
    and the new mode (``None``: unchanged)."""
    merged = {**current, **changes}
    new = reliability_config(merged)
    config = new if new != reliability_config(current) else None
    mode = changes.get("mode") if changes.get("mode", current.get("mode")) != current.get("mode") else None
    return config, mode


def budget_applied(changes: Mapping[str, Any], current: Mapping[str, Any]) -> Budget | None:
    """The synthesis budget after accepted live ``changes`` (``None``: unchanged)."""
    new = budget({**current, **changes})
    return new if new != budget(current) else None


class Tunable(Protocol):
    """What :class:`LiveParams` changes on a running robot (:class:`~taskupdate_ros.nodes.robot.RobotNode`)."""

    planner: Planner

    def retune(self, config: ReliabilityConfig | None = None, mode: str | None = None) -> None: ...


class LiveParams:
    """The parameters of a running robot: the one object that refuses a change (``ros2 param set``: the rclpy
    transport's on-set callback asks :meth:`refusal`) or applies an accepted one (:meth:`apply`: the node's
    periods and mode through ``retune``, the synthesis budget through its planner)."""

    def __init__(self, values: Mapping[str, Any]) -> None:
        self.values: dict[str, Any] = {**defaults(), **values}

    def refusal(self, changes: Mapping[str, Any]) -> str | None:
        return refusal(changes, self.values)

    def apply(self, changes: Mapping[str, Any], node: Tunable | None) -> None:
        """Apply accepted ``changes``: they become the current values; ``node`` (``None``: not started yet)
        gets what they change."""
        config, mode = applied(changes, self.values)
        new_budget = budget_applied(changes, self.values)
        self.values.update(changes)
        if node is not None:
            node.retune(config, mode)
            if new_budget is not None:
                node.planner.set_budget(new_budget)


def node_options(values: Mapping[str, Any]) -> dict[str, Any]:
    """RobotNode keyword arguments from parameter values (-1 periods: None, the derived default)."""
    v = {**defaults(), **values}
    out: dict[str, Any] = {k: (None if v[k] == DEFAULT and SPECS[k].default_sentinel else float(v[k]))
                           for k in PERIODS}
    out["event_rate"] = float(v["event_rate"])
    out["max_clock_offset"] = float(v["max_clock_offset"])
    out["wait_at_step"] = None if int(v["wait_at_step"]) < 0 else int(v["wait_at_step"])
    return out


def body_options(values: Mapping[str, Any]) -> dict[str, Any]:
    """RobotNode keyword arguments of the executor (nodes/executor.py) from parameter values."""
    v = {**defaults(), **values}
    return {"executor": str(v["executor"]), "step_timeout_factor": float(v["step_timeout_factor"]),
            "nav2_action": str(v["nav2_action"]), "return_factor": float(v["return_factor"])}


def budget(values: Mapping[str, Any]) -> Budget:
    """The synthesis budget that parameter ``values`` mean (0: that limit lifted)."""
    v = {**defaults(), **values}
    return _B.with_(**{field: v[name] for name, field in BUDGET_PARAMS.items()})


def admission(values: Mapping[str, Any]) -> AdmissionLimits:
    """The sequencer's queue bounds that parameter ``values`` mean."""
    v = {**defaults(), **values}
    return AdmissionLimits(int(v["max_queued_per_operator"]), int(v["max_queued"]))


def node_name(robot_id: str) -> str:
    """The node name of a robot: ``taskupdate_<robot_id>`` (launch and ``ros2 run`` agree)."""
    return f"taskupdate_{robot_id or 'robot'}"


def robot_id_from_ros_args(argv: Sequence[str] | None) -> str | None:
    """``robot_id`` as the ROS arguments set it: the last ``-p/--param robot_id:=X``, else a
    ``--params-file`` that gives it (under ``/**`` or any node name), else ``None``."""
    if not argv or "--ros-args" not in argv:
        return None
    found: str | None = None
    files: list[str] = []
    toks = list(argv)
    for i, tok in enumerate(toks[:-1]):
        nxt = toks[i + 1]
        if tok in ("-p", "--param") and nxt.startswith("robot_id:="):
            found = nxt.split(":=", 1)[1].strip().strip("'\"")
        elif tok == "--params-file":
            files.append(nxt)
    if found is not None:
        return found
    for f in reversed(files):
        rid = _robot_id_in_params_file(f)
        if rid is not None:
            return rid
    return None


def _robot_id_in_params_file(path: str) -> str | None:
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return None  # rclpy reports the file itself
    if not isinstance(data, dict):
        return None
    for section in data.values():
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if isinstance(params, dict) and isinstance(params.get("robot_id"), str):
            return str(params["robot_id"])
    return None


def launch_robots(scenario_path: str, robots: str = "") -> list[str]:
    """The robots a launch file starts: every robot of the scenario, in file order, or the comma/space
    separated ``robots`` subset (for a team spread over machines).  A name the scenario lacks is one line."""
    from taskupdate_ros.model import load_scenario

    scenario = load_scenario(scenario_path)
    have = list(scenario.robots)
    wanted = [r for r in re.split(r"[,\s]+", robots.strip()) if r]
    if not wanted:
        return have
    unknown = [r for r in wanted if r not in scenario.robots]
    if unknown:
        raise TaskUpdateError(f"robots:={robots}: {', '.join(unknown)} not in {scenario_path} "
                              f"(have {', '.join(have)})")
    return list(dict.fromkeys(wanted))


def launch_keystore(scenario_path: str, keys: str = "", environ: Mapping[str, str] | None = None,
                    root: str | None = None) -> tuple[str, bool]:
    """The keystore a launch file gives its robots: ``keys:=``, else ``$TASKUPDATE_KEYS``, else a throw-away
    one for the scenario's robots and an ``operator`` in the temporary directory (one per scenario file,
    reused by the next launch; made with mode 0700/0600).  Returns (directory, made now)."""
    import hashlib
    import os
    import tempfile

    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.security.keys import TEAM_FILE, write_keystore

    env = os.environ if environ is None else environ
    if keys:
        return keys, False
    if env.get("TASKUPDATE_KEYS"):
        return env["TASKUPDATE_KEYS"], False
    path = Path(scenario_path).resolve()
    tag = hashlib.sha256(str(path).encode("utf-8")).hexdigest()[:10]
    where = Path(root or tempfile.gettempdir()) / f"taskupdate-keys-{path.stem}-{tag}"
    if (where / TEAM_FILE).is_file():
        return str(where), False
    write_keystore(where, list(load_scenario(str(path)).robots))
    return str(where), True


VIZ_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", str, "", "path of the scenario YAML whose regions and robots are drawn (read-only)",
              read_only=True),
    ParamSpec("namespace", str, "", "topic namespace of the team; empty: the node's namespace (read-only)",
              read_only=True),
    ParamSpec("period", float, 0.5, "seconds between two MarkerArray messages", read_only=True,
              low=0.02, high=60.0),
)
