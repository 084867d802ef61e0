"""Input validation shared by every entry (scenario files, ``inject --file``, formula files, flags, environment).

Pure functions, no transport or middleware.  Every problem raises a :class:`~taskupdate_ros.errors.TaskUpdateError`
(or the subclass the caller passes, e.g. :class:`~taskupdate_ros.errors.ScenarioError`) whose message is one
line naming the file, key, flag or variable and the problem:

- :func:`read_text`: a file read as bytes (at most :data:`MAX_FILE_BYTES`) and decoded as UTF-8, with the
  line and column of a bad byte;
- :func:`load_yaml`: PyYAML's SafeLoader, bounded: nesting depth (:data:`MAX_YAML_DEPTH`), duplicate keys,
  recursive aliases and the size of the document with every alias expanded (:data:`MAX_YAML_NODES`), all
  checked on the composed node graph before anything is constructed or schema-checked, so an alias bomb fails
  in linear time and memory;
- :func:`check_tree`: mapping keys are strings, every number is finite;
- :func:`atom_problem`: a region or action name that cannot be written as an atomic proposition in a formula
  (an LTL operator or constant, or read as prefix operators under Spot's lexer);
- :func:`check_wire_subtasks`, :func:`check_id`: the limits of the wire (``new_task.schema.json``,
  ``common.schema.json``), checked before anything is published;
- :func:`domain_id_from_env`: ``ROS_DOMAIN_ID`` (defined in :mod:`taskupdate_ros.domain`, the one parser);
- :func:`number`, :func:`integer`: argparse ``type=`` functions (finite, in range).
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taskupdate_ros import resources
from taskupdate_ros.errors import LTLSyntaxError, TaskUpdateError

if TYPE_CHECKING:
    import yaml

# ROS_DOMAIN_ID has its own leaf module (the dds transport, which may not import this one, parses it too)
from taskupdate_ros.domain import MAX_DOMAIN_ID, domain_id_from_env  # noqa: E402, F401

MAX_FILE_BYTES = 1 << 20  # 1 MiB: a scenario is a few KB
MAX_YAML_DEPTH = 32  # a scenario nests 6 levels deep
MAX_YAML_NODES = 200_000  # scalars, sequences and mappings with every alias expanded

ErrorType = type[TaskUpdateError]


# --------------------------------------------------------------------------- files


def read_text(path: str | Path, error: ErrorType = TaskUpdateError, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of ``path`` (``-`` is not special); one-line errors ``<path>: <problem>``."""
    source = str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except IsADirectoryError:
        raise error(f"{source}: cannot read: is a directory") from None
    except OSError as exc:
        raise error(f"{source}: cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{source}: larger than {max_bytes} bytes; not a scenario or formula file")
    return decode_utf8(data, source, error)


def decode_utf8(data: bytes, source: str, error: ErrorType = TaskUpdateError) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise error(f"{source}: line {line}, column {column}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                    "save the file as UTF-8") from None
    return text.removeprefix("\ufeff")


# --------------------------------------------------------------------------- YAML


class _YamlLimit(Exception):
    pass


def load_yaml(text: str, source: str, error: ErrorType = TaskUpdateError) -> Any:
    """Parse one YAML (or JSON) document with the bounds of this module; None for an empty document."""
    import yaml

    try:
        loader = _bounded_loader()(text)
    except yaml.reader.ReaderError as exc:  # a control character: before any parsing
        line = text.count("\n", 0, exc.position) + 1
        column = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        raise error(f"{source}: line {line}, column {column}: not valid YAML: character #x{exc.character:04x} "
                    "is not allowed (a binary file?)") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_node_graph(node)
        return loader.construct_document(node)
    except _YamlLimit as exc:
        raise error(f"{source}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{source}: {where}not valid YAML: {problem}") from None
    except RecursionError:  # not reached with MAX_YAML_DEPTH; kept so that no input can give a traceback
        raise error(f"{source}: nested too deeply") from None
    finally:
        loader.dispose()


def _check_node_graph(root: yaml.Node) -> None:
    """Recursive aliases and the expanded size, on the composed graph (shared nodes counted once each time
    they are referenced, each node visited once: linear in the file)."""

    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            children = _children(node)
            total = 1 + sum(size[id(c)] for c in children)
            if total > MAX_YAML_NODES:
                raise _YamlLimit(f"line {node.start_mark.line + 1}: the document expands to more than "
                                 f"{MAX_YAML_NODES} values (aliases repeated too often)")
            size[key] = total
            continue
        if key in size:
            continue
        if key in on_path:
            raise _YamlLimit(f"line {node.start_mark.line + 1}: recursive alias (a value that contains itself)")
        on_path.add(key)
        stack.append((node, True))
        for child in _children(node):
            if id(child) in on_path:
                raise _YamlLimit(f"line {child.start_mark.line + 1}: recursive alias (a value that contains itself)")
            if id(child) not in size:
                stack.append((child, False))


def _children(node: yaml.Node) -> list[yaml.Node]:
    import yaml

    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for kv in node.value for n in kv]
    return []


@cache
def _bounded_loader() -> type[yaml.SafeLoader]:
    """SafeLoader with a nesting bound while composing and duplicate keys rejected (yaml imported lazily)."""
    import yaml

    class BoundedLoader(yaml.SafeLoader):
        _depth = 0

        def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
            if self.check_event(yaml.AliasEvent):
                return super().compose_node(parent, index)
            self._depth += 1
            try:
                if self._depth > MAX_YAML_DEPTH:
                    mark = self.peek_event().start_mark
                    raise _YamlLimit(f"line {mark.line + 1}, column {mark.column + 1}: nested deeper than "
                                     f"{MAX_YAML_DEPTH} levels")
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

    def construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        loader.flatten_mapping(node)
        keys: set[Any] = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            try:
                dup = key in keys
            except TypeError:  # an unhashable key (a list or mapping)
                raise _YamlLimit(f"line {key_node.start_mark.line + 1}: a key must be a string") from None
            if dup:
                raise _YamlLimit(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
            keys.add(key)
        return yaml.SafeLoader.construct_mapping(loader, node, deep)

    BoundedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping)
    return BoundedLoader


# --------------------------------------------------------------------------- trees


def format_path(parts: list[str | int] | tuple[str | int, ...]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else ("." if out else "") + str(p)
    return out or "(top level)"


def check_tree(data: Any, source: str, error: ErrorType = TaskUpdateError) -> None:
    """Every mapping key is a string and every number finite (``.nan``/``.inf`` reach no computation)."""
    stack: list[tuple[Any, tuple[str | int, ...]]] = [(data, ())]
    while stack:
        x, path = stack.pop()
        if isinstance(x, float) and not math.isfinite(x):
            raise error(f"{source}: {format_path(path)}: must be a finite number (got {x!r})")
        if isinstance(x, Mapping):
            for k, v in x.items():
                if not isinstance(k, str):
                    raise error(f"{source}: {format_path(path)}: key {k!r} must be a string "
                                f"(write '{k}': in quotes)")
                stack.append((v, (*path, k)))
        elif isinstance(x, list):
            stack.extend((v, (*path, i)) for i, v in enumerate(x))


# --------------------------------------------------------------------------- names


OPERATOR_WORDS = ("X", "F", "G", "U", "R", "W", "M", "V", "xor")  # for the message only; the parser decides


def atom_problem(name: str) -> str | None:
    """Why ``name`` cannot be written as an atomic proposition in a formula, or None if it can.

    Asks the LTL parser (:func:`taskupdate_ros.ltl.parse`): the name alone must parse as the atom of that
    name.  Under Spot's lexer an identifier that starts with ``F``, ``G`` or ``X`` followed by more
    characters may be read as prefix operators (``GFa`` is ``G(F(a))``, ``Xa`` is ``X(a)``), so such names
    are rejected too, whatever the parser in use does with them."""
    from taskupdate_ros.ltl import parse
    from taskupdate_ros.ltl.formula import FALSE, TRUE, ap

    try:
        formula = parse(name)
    except LTLSyntaxError as exc:
        formula, why = None, exc.message
    else:
        why = f"it reads as {formula}"
    if formula is not None and formula in (TRUE, FALSE):
        return f"is the LTL constant {'true' if formula == TRUE else 'false'}"
    spot = re.match(r"[FGX]+", name)
    if spot and len(name) > spot.end():  # e.g. GFa, Xray
        ops = spot.group()
        reading = "".join(f"{o}(" for o in ops) + name[spot.end():] + ")" * len(ops)
        return (f"starts with the LTL operator {ops[0]!r}: Spot reads {name} as {reading}; "
                "rename it (e.g. lower case)")
    if formula is not None and formula == ap(name):
        return None
    if name in OPERATOR_WORDS:
        return f"is the LTL operator {name!r}"
    if spot:
        return f"is read as the LTL operators {' '.join(name)}, not as one name"
    return f"is not one atomic proposition for the LTL parser ({why})"


# --------------------------------------------------------------------------- wire limits


@cache
def wire_subtask_limits() -> tuple[int, int]:
    """(maximum number of sub-tasks, maximum formula length) of a new_task message (its schema)."""
    sub = resources.load_schema("new_task.schema.json")["properties"]["subtasks"]
    return int(sub["maxItems"]), int(sub["items"]["maxLength"])


@cache
def id_pattern() -> re.Pattern[str]:
    """The wire's id pattern (robot, node and task ids; ``common.schema.json#/$defs/id``)."""
    return re.compile(resources.load_schema("common.schema.json")["$defs"]["id"]["pattern"])


ID_RULE = "letters, digits and _ . : / -, not starting with . : / -, at most 80 characters"


def id_problem(value: str) -> str | None:
    if not isinstance(value, str) or not id_pattern().fullmatch(value):
        return f"{value!r} is not a valid id on the wire ({ID_RULE})"
    return None


def check_id(value: str, where: str, error: ErrorType = TaskUpdateError) -> None:
    problem = id_problem(value)
    if problem:
        raise error(f"{where}: {problem}")


def check_wire_subtasks(subtasks: list[str], where: str, error: ErrorType = TaskUpdateError) -> None:
    """The sub-tasks fit in one new_task message (count and formula length)."""
    max_items, max_len = wire_subtask_limits()
    if len(subtasks) > max_items:
        raise error(f"{where}: {len(subtasks)} sub-tasks; a new task has at most {max_items}")
    for j, f in enumerate(subtasks):
        if len(f) > max_len:
            raise error(f"{where}[{j}]: formula of {len(f)} characters; at most {max_len} fit in a new_task message")


def shorten(text: str, limit: int = 60) -> str:
    """``text`` cut to about ``limit`` characters for an error line."""
    return text if len(text) <= limit else text[:limit - 20] + f"... ({len(text)} characters)"


# --------------------------------------------------------------------------- environment




# --------------------------------------------------------------------------- argparse types


def number(minimum: float | None = None, maximum: float | None = None, *, exclusive_minimum: bool = False,
           allow_negative_one: bool = False) -> Callable[[str], float]:
    """An argparse ``type=``: a finite float in range (``allow_negative_one``: -1 means "off"/"computed")."""

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if allow_negative_one and x == -1:
            return x
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"must be a finite number (got {text!r})")
        if minimum is not None and (x <= minimum if exclusive_minimum else x < minimum):
            raise argparse.ArgumentTypeError(f"must be {'>' if exclusive_minimum else '>='} {minimum:g} (got {text})")
        if maximum is not None and x > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum:g} (got {text})")
        return x

    parse.__name__ = "number"
    return parse


_NAMESPACE = re.compile(r"/?([A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*)?/?")


def namespace_problem(text: str) -> bool:
    """True unless ``text`` is a ROS 2 topic namespace (``/taskupdate``, ``team1/taskupdate``; ``/`` = the
    root): names of letters, digits and ``_`` (not starting with a digit) separated by single ``/``."""
    return len(text) > 200 or not _NAMESPACE.fullmatch(text)


def namespace_reason(text: str) -> str | None:
    """Why ``text`` is not a ROS 2 topic namespace (``None``: it is); the words of the ``--namespace`` flags
    and of the robot's ``namespace`` parameter."""
    if not namespace_problem(text):
        return None
    return (f"namespace must be a ROS 2 namespace (names of letters, digits and _, not starting with a digit, "
            f"separated by single /), got {text!r}")


def namespace(text: str) -> str:
    """An argparse ``type=``: a ROS 2 topic namespace (:func:`namespace_problem`)."""
    reason = namespace_reason(text)
    if reason is not None:
        raise argparse.ArgumentTypeError(reason)
    return text


def integer(minimum: int | None = None, maximum: int | None = None, *,
            allow_negative_one: bool = False) -> Callable[[str], int]:
    """An argparse ``type=``: an int in range."""

    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if allow_negative_one and x == -1:
            return x
        if minimum is not None and x < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum} (got {text})")
        if maximum is not None and x > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum} (got {text})")
        return x

    parse.__name__ = "integer"
    return parse
