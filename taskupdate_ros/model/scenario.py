"""Scenario files (YAML): workspace, capabilities, robots with current tasks, the new task.

``load_scenario(path)`` and ``scenario_from_dict(data, source)`` validate against
``taskupdate_ros/msg_schemas/scenario.schema.json`` (JSON Schema, via jsonschema) and then check the
meaning (unknown names, duplicates, region and action names that are LTL keywords, formulas that do not
parse or use propositions that nothing defines).  The file is read and parsed by
:mod:`taskupdate_ros.validation` (UTF-8, bounded size, depth and alias expansion; string keys and finite
numbers only); robot ids and the new task's limits are the wire's (``common.schema.json``,
``new_task.schema.json``).  Every problem raises :class:`ScenarioError` with one line:
``<file>: <key path>: <problem>``.  The format is documented in docs/SCENARIOS.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taskupdate_ros import resources, validation
from taskupdate_ros.errors import ScenarioError, TaskUpdateError
from taskupdate_ros.model.robot import RobotModel, build_robot_model
from taskupdate_ros.model.ts import WTS, motion_model

Fail = Callable[[str, str], None]  # fail(key path, problem): raises the file's ScenarioError

if TYPE_CHECKING:
    from jsonschema.protocols import Validator

SCHEMA_NAME = "scenario.schema.json"  # in taskupdate_ros/msg_schemas (see taskupdate_ros.resources)


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class Move:
    a: str
    b: str
    cost: float
    directed: bool = False


@dataclass
class Workspace:
    regions: tuple[str, ...]
    moves: tuple[Move, ...]
    stay_cost: float = 0.0
    positions: dict[str, tuple[float, float]] = field(default_factory=dict)

    def motion(self, initial: str | None = None) -> WTS:
        return motion_model(self.regions, [(m.a, m.b, m.cost, m.directed) for m in self.moves],
                            self.stay_cost, initial)


@dataclass
class RobotSpec:
    name: str
    capabilities: tuple[str, ...]
    start_region: str
    start_states: dict[str, str]
    task: tuple[str, ...]


@dataclass
class NewTask:
    subtasks: tuple[str, ...]
    after_steps: int = 0


@dataclass(frozen=True)
class Pose:
    """A planar pose (metres, radians) in ``frame_id``: where a region is for a robot's body, the goal pose of a
    move there (docs/EXECUTION.md); also the pose a body reports (nodes/executor.py)."""

    x: float
    y: float
    yaw: float = 0.0
    frame_id: str = "map"

    def to_json(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y, "yaw": self.yaw, "frame_id": self.frame_id}

    @staticmethod
    def from_json(d: Any) -> Pose | None:
        if not isinstance(d, dict):
            return None
        return Pose(float(d["x"]), float(d["y"]), float(d.get("yaw", 0.0)), str(d.get("frame_id", "map")))


@dataclass
class Execution:
    """The optional ``execution`` section: a pose per region (``workspace.positions`` as the fallback) and the
    action propositions that complete at once."""

    poses: dict[str, Pose] = field(default_factory=dict)
    instantaneous: frozenset[str] = frozenset()


@dataclass
class Scenario:
    """A validated scenario.  ``robot_model(id)`` builds (and caches) A_i."""

    name: str
    source: str
    suffix_weight: float
    workspace: Workspace
    capabilities: dict[str, WTS]
    robots: dict[str, RobotSpec]
    new_task: NewTask
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    execution: Execution = field(default_factory=Execution)
    _models: dict[str, RobotModel] = field(default_factory=dict, repr=False, compare=False)

    @property
    def robot_ids(self) -> list[str]:
        return list(self.robots)

    def robot_model(self, robot_id: str) -> RobotModel:
        if robot_id not in self.robots:
            raise ScenarioError(f"{self.source}: robots: no robot {robot_id!r} (have {', '.join(self.robots)})")
        hit = self._models.get(robot_id)
        if hit is None:
            spec = self.robots[robot_id]
            hit = build_robot_model(robot_id, self.workspace.motion(spec.start_region),
                                    [self.capabilities[c] for c in spec.capabilities],
                                    spec.start_region, spec.start_states)
            self._models[robot_id] = hit
        return hit

    def pose(self, region: str) -> Pose | None:
        """The pose of ``region``: ``execution.poses``, else ``workspace.positions`` (yaw 0, frame map)."""
        hit = self.execution.poses.get(region)
        if hit is None and region in self.workspace.positions:
            x, y = self.workspace.positions[region]
            hit = Pose(x, y)
        return hit

    def all_atoms(self) -> frozenset[str]:
        out = set(self.workspace.regions)
        for cap in self.capabilities.values():
            out |= cap.atoms
        return frozenset(out)


# --------------------------------------------------------------------------- loading


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario from a YAML (or JSON) file."""
    source = str(path)
    text = validation.read_text(Path(path), ScenarioError)
    data = validation.load_yaml(text, source, ScenarioError)
    return scenario_from_dict(data, source=source)


def scenario_from_dict(data: Any, source: str = "<dict>") -> Scenario:
    """Validate ``data`` (the parsed YAML) and build the :class:`Scenario`."""
    if isinstance(data, Mapping):
        validation.check_tree(data, source, ScenarioError)
    _validate_schema(data, source)
    return _build(data, source)


# --------------------------------------------------------------------------- schema


def _validator() -> Validator:
    return resources.validator(SCHEMA_NAME)  # cached there


def _fmt_path(parts: Iterable[str | int]) -> str:
    return validation.format_path(list(parts))


def _validate_schema(data: Any, source: str) -> None:
    import jsonschema

    if not isinstance(data, Mapping):
        got = "an empty document" if data is None else _jsontype(data)
        raise ScenarioError(f"{source}: (top level): expected a mapping, got {got}")
    errors = list(_validator().iter_errors(data))
    if not errors:
        return
    # prefer missing/unknown keys, then the deepest error (best_match's relevance)
    err = jsonschema.exceptions.best_match(errors)
    # for anyOf, descend into the branches that match the instance's type, deepest error first
    while err.context:
        subs = [e for e in err.context if not (e.validator == "type" and not e.relative_path)] or list(err.context)
        err = max(subs, key=lambda e: (len(e.absolute_path), e.validator not in ("minItems", "maxItems")))
    raise ScenarioError(f"{source}: {_fmt_path(err.absolute_path)}: {_problem(err)}")


def _problem(err: Any) -> str:  # a jsonschema ValidationError
    v = err.validator
    if "propertyNames" in err.schema_path:  # a robot id: the instance is the key
        return validation.id_problem(str(err.instance)) or err.message
    if v == "maximum":
        return f"must be <= {err.validator_value} (got {err.instance!r})"
    if v == "maxLength":
        return f"{len(err.instance)} characters; at most {err.validator_value}"
    if v == "required":
        missing = [k for k in err.validator_value if isinstance(err.instance, Mapping) and k not in err.instance]
        return f"missing key {missing[0]!r}" if missing else err.message
    if v == "additionalProperties":
        extra = sorted(set(err.instance) - set(err.schema.get("properties", {}))) if isinstance(
            err.instance, Mapping) else []
        return f"unknown key {extra[0]!r}" if extra else err.message
    if v == "minimum":
        return f"must be >= {err.validator_value} (got {err.instance!r})"
    if v == "pattern":
        return f"{err.instance!r} is not a valid name (letters, digits, _; not starting with a digit)"
    if v == "maxItems" and err.absolute_path and err.absolute_path[-1] == "subtasks":
        return f"{len(err.instance)} sub-tasks; a new task has at most {err.validator_value}"
    if v in ("minItems", "maxItems"):
        n = err.validator_value
        return f"expected {'at least' if v == 'minItems' else 'at most'} {n} items, got {len(err.instance)}"
    if v == "type":
        return f"expected {err.validator_value}, got {_jsontype(err.instance)} {err.instance!r}"
    return err.message.replace("\n", " ")


def _jsontype(x: Any) -> str:
    if isinstance(x, bool):
        return "boolean"
    if isinstance(x, (int, float)):
        return "number"
    if isinstance(x, str):
        return "string"
    if isinstance(x, list):
        return "array"
    if isinstance(x, Mapping):
        return "object"
    return "null" if x is None else type(x).__name__


# --------------------------------------------------------------------------- semantics


def _build(data: Mapping[str, Any], source: str) -> Scenario:
    def fail(path: str, problem: str) -> None:
        raise ScenarioError(f"{source}: {path}: {problem}")

    ws = data["workspace"]
    regions = list(ws["regions"])
    seen: set[str] = set()
    for i, r in enumerate(regions):
        if r in seen:
            fail(f"workspace.regions[{i}]", f"duplicate region {r!r}")
        _check_atom_name(r, f"workspace.regions[{i}]", "region", fail)
        seen.add(r)
    region_set = set(regions)
    moves: list[Move] = []
    for i, mv in enumerate(ws.get("moves") or []):
        keys: tuple[str, str] | tuple[int, int]
        if isinstance(mv, Mapping):
            a, b, c, directed = mv["from"], mv["to"], mv["cost"], bool(mv.get("directed", False))
            keys = ("from", "to")
        else:
            a, b, c = mv[0], mv[1], mv[2]
            directed = bool(mv[3].get("directed", False)) if len(mv) > 3 else False
            keys = (0, 1)
        for key, r in zip(keys, (a, b), strict=False):
            if r not in region_set:
                kp = f"workspace.moves[{i}]" + (f"[{key}]" if isinstance(key, int) else f".{key}")
                fail(kp, f"unknown region {r!r}")
        if not math.isfinite(float(c)):
            fail(f"workspace.moves[{i}]", f"cost must be finite (got {c!r})")
        moves.append(Move(a, b, float(c), directed))
    stay = float(ws.get("stay_cost", 0.0))
    positions: dict[str, tuple[float, float]] = {}
    for r, xy in (ws.get("positions") or {}).items():
        if r not in region_set:
            fail(f"workspace.positions.{r}", f"unknown region {r!r}")
        positions[r] = (float(xy[0]), float(xy[1]))
    workspace = Workspace(tuple(regions), tuple(moves), stay, positions)

    caps: dict[str, WTS] = {}
    defined_by: dict[str, str] = {r: "workspace.regions" for r in regions}
    for cname, cdef in (data.get("capabilities") or {}).items():
        base = f"capabilities.{cname}"
        if cname in ("region", "motion"):
            fail(base, f"{cname!r} is reserved (the motion capability)")
        states = dict(cdef["states"])
        if cdef["initial"] not in states:
            fail(f"{base}.initial", f"unknown state {cdef['initial']!r} (states: {', '.join(states)})")
        for sname, props in states.items():
            if sname in region_set:
                pass  # state names are not propositions; allowed
            for j, p in enumerate(props):
                _check_atom_name(p, f"{base}.states.{sname}[{j}]", "proposition", fail)
                if p in region_set:
                    fail(f"{base}.states.{sname}[{j}]", f"proposition {p!r} is also a region name")
                owner = defined_by.get(p)
                if owner is not None and owner != base:
                    fail(f"{base}.states.{sname}[{j}]", f"proposition {p!r} is already defined by {owner}")
                defined_by[p] = base
        trans = []
        for j, t in enumerate(cdef.get("transitions") or []):
            for k in (0, 1):
                if t[k] not in states:
                    fail(f"{base}.transitions[{j}][{k}]", f"unknown state {t[k]!r}")
            if not math.isfinite(float(t[2])):
                fail(f"{base}.transitions[{j}][2]", f"cost must be finite (got {t[2]!r})")
            trans.append((t[0], t[1], float(t[2])))
        caps[cname] = WTS.build(cname, states, cdef["initial"], trans, 0.0)

    all_atoms = set(defined_by)
    robots: dict[str, RobotSpec] = {}
    for rid, rdef in data["robots"].items():
        base = f"robots.{rid}"
        rcaps = list(rdef["capabilities"])
        for j, c in enumerate(rcaps):
            if c not in caps:
                known = ", ".join(caps) or "none"
                fail(f"{base}.capabilities[{j}]", f"unknown capability {c!r} (defined: {known})")
            if c in rcaps[:j]:
                fail(f"{base}.capabilities[{j}]", f"duplicate capability {c!r}")
        start = dict(rdef["start"])
        region = start.pop("region")
        if region not in region_set:
            fail(f"{base}.start.region", f"unknown region {region!r}")
        for c, s in start.items():
            if c not in rcaps:
                fail(f"{base}.start.{c}", f"robot {rid!r} has no capability {c!r}")
            if s not in caps[c].index:
                fail(f"{base}.start.{c}", f"unknown state {s!r} of capability {c!r}")
        task = rdef["task"]
        task_list = [task] if isinstance(task, str) else list(task)
        for j, f in enumerate(task_list):
            _check_formula(f, f"{base}.task[{j}]" if not isinstance(task, str) else f"{base}.task", all_atoms, fail)
        robots[rid] = RobotSpec(rid, tuple(rcaps), region, start, tuple(task_list))

    nt = data["new_task"]
    subtasks = list(nt["subtasks"])
    for j, f in enumerate(subtasks):
        _check_formula(f, f"new_task.subtasks[{j}]", all_atoms, fail)
    new_task = NewTask(tuple(subtasks), int(nt.get("after_steps", 0)))
    w = float((data.get("cost") or {}).get("suffix_weight", 0.0))
    ex = data.get("execution") or {}
    poses: dict[str, Pose] = {}
    for r, pd in (ex.get("poses") or {}).items():
        if r not in region_set:
            fail(f"execution.poses.{r}", f"unknown region {r!r}")
        poses[r] = Pose(float(pd["x"]), float(pd["y"]), float(pd.get("yaw", 0.0)), str(pd.get("frame_id", "map")))
    instant = list(ex.get("instantaneous") or [])
    for j, a in enumerate(instant):
        if a not in all_atoms or a in region_set:
            fail(f"execution.instantaneous[{j}]", f"{a!r} is not an action proposition of a capability")
    return Scenario(str(data["name"]), source, w, workspace, caps, robots, new_task, dict(data),
                    Execution(poses, frozenset(instant)))


def _check_atom_name(name: str, path: str, what: str, fail: Fail) -> None:
    problem = validation.atom_problem(name)
    if problem:
        fail(path, f"{what} name {name!r} {problem}; formulas could not name it")


def _check_formula(text: str, path: str, atoms: set[str], fail: Fail) -> None:
    from taskupdate_ros.ltl import parse

    try:
        formula = parse(text)
    except TaskUpdateError as exc:
        fail(path, str(exc))
        return
    unknown = sorted(set(formula.atoms()) - atoms)
    if unknown:
        fail(path, f"proposition {unknown[0]!r} is defined by no region or capability")
