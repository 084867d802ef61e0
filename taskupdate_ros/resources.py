"""Files shipped with taskupdate_ros: the JSON Schemas (package data) and ``config/`` (share/).

- **Schemas** (``taskupdate_ros/msg_schemas/*.schema.json``: one per message kind of kinds.py, the scenario file
  and ``common.schema.json``, the definitions the message schemas share) are package data, read with
  :mod:`importlib.resources`, so they are found the same way in a source checkout, a pip (editable)
  install, a wheel and a colcon install.  ``$TASKUPDATE_SCHEMA_DIR`` (a directory holding
  ``token.schema.json`` and the others) overrides them.  setup.py also copies them to
  ``share/taskupdate_ros/msg_schemas`` for ROS users.
- **Config** (``config/``: the paper example, its formulas, the loopback Cyclone DDS profile) is not
  package data: :func:`config_path` finds it in the source checkout, under ``<sys.prefix>/share`` (pip)
  or in the package's ament share directory (colcon).

:func:`validator` builds a checked JSON Schema validator for a schema file or a definition inside one
(``token.schema.json#/$defs/token``); ``$ref`` between the files is resolved locally, never fetched.
"""

from __future__ import annotations

import json
import os
import sys
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taskupdate_ros.errors import TaskUpdateError

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

    from jsonschema.protocols import Validator

PACKAGE = "taskupdate_ros"
SCHEMA_DIR = "msg_schemas"
SCHEMA_SUFFIX = ".schema.json"
DIALECT = "https://json-schema.org/draft/2020-12/schema"


def schema_dir() -> Traversable:
    """The directory of the ``*.schema.json`` files: ``$TASKUPDATE_SCHEMA_DIR`` if it holds them, else the
    package's own ``msg_schemas``."""
    override = os.environ.get("TASKUPDATE_SCHEMA_DIR")
    if override and (Path(override) / "token.schema.json").is_file():
        return Path(override)
    return files(PACKAGE) / SCHEMA_DIR


def load_schema(name: str) -> dict[str, Any]:
    """The parsed schema file ``name`` (e.g. ``"token.schema.json"``)."""
    path = schema_dir() / name
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise TaskUpdateError(f"schema {name} cannot be read from {path}: {exc}") from None
    if not isinstance(data, dict):
        raise TaskUpdateError(f"schema {name} is not a JSON object")
    return data


@cache
def _schemas() -> dict[str, dict[str, Any]]:
    """Every schema file by its ``$id`` (what a ``$ref`` may point to), each checked against its dialect."""
    import jsonschema

    out = {}
    for entry in sorted(schema_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(SCHEMA_SUFFIX):
            schema = load_schema(entry.name)
            jsonschema.validators.validator_for(schema).check_schema(schema)
            out[str(schema.get("$id", entry.name))] = schema
    return out


@cache
def validator(ref: str) -> Validator:
    """A validator for ``"<file>"`` or ``"<file>#<JSON pointer>"``, the schema checked against its dialect.

    References to the other schema files (``common.schema.json#/$defs/id``) resolve from the package's
    own files.  Cached: build it once, use it for every message."""
    import jsonschema

    name, _, pointer = ref.partition("#")
    schemas = _schemas()
    root = load_schema(name)
    schema = root
    if pointer:  # a definition inside the file: a schema that only refers to it, by absolute URI
        schema = {"$schema": root.get("$schema", DIALECT), "$ref": f"{root['$id']}#{pointer}"}
    cls = jsonschema.validators.validator_for(schema)
    try:
        from referencing import Registry, Resource
    except ImportError:  # jsonschema < 4.18 (e.g. Ubuntu 24.04's python3-jsonschema 4.10): RefResolver
        resolver = jsonschema.RefResolver.from_schema(schema, store=schemas)
        return cls(schema, resolver=resolver)
    registry: Registry[Any] = Registry().with_resources(
        (uri, Resource.from_contents(s)) for uri, s in schemas.items())
    return cls(schema, registry=registry)


@cache
def fast_validator(ref: str) -> Any | None:
    """The same schema compiled by jsonschema-rs (a Rust validator, about 500 times faster than jsonschema
    on a heartbeat), or None where that package is not installed (a ROS install from rosdep)."""
    try:
        import jsonschema_rs
    except ImportError:
        return None
    name, _, pointer = ref.partition("#")
    root = load_schema(name)
    schema = root
    if pointer:
        schema = {"$schema": root.get("$schema", DIALECT), "$ref": f"{root['$id']}#{pointer}"}
    try:
        registry = jsonschema_rs.Registry(resources=list(_schemas().items()))
        return jsonschema_rs.validator_for(schema, registry=registry)
    except Exception:  # noqa: BLE001 - an unsupported construct: jsonschema alone judges this schema
        return None


def fast_verdict(ref: str, instance: Any) -> bool | None:
    """jsonschema-rs's answer, or None without it or for an instance it cannot read (a lone surrogate in a
    string, an integer past 64 bits): jsonschema decides those."""
    fast = fast_validator(ref)
    if fast is None:
        return None
    try:
        return bool(fast.is_valid(instance))
    except (ValueError, TypeError, OverflowError, RecursionError):
        return None


def first_violation(ref: str, instance: Any) -> str | None:
    """None if ``instance`` is valid against ``ref``, else one line: ``at <path>: <problem> (+N more)``.

    jsonschema-rs decides first, where installed (it is stricter: a pattern's ``$`` does not match before a
    trailing newline, as Python's ``re`` does); jsonschema words the problem, as it did before, and where
    it finds none, jsonschema-rs's own first error is given."""
    fast = fast_validator(ref)
    verdict = fast_verdict(ref, instance)
    if verdict:
        return None
    if verdict is None:
        fast = None
    errors = sorted(validator(ref).iter_errors(instance), key=lambda e: list(e.absolute_path))
    if not errors:
        if fast is None:
            return None
        first = next(iter(fast.iter_errors(instance)), None)
        if first is None:
            return None
        where = "/".join(str(p) for p in first.instance_path) or "(top level)"
        return f"at {where}: {first.message}"
    e = errors[0]
    where = "/".join(str(p) for p in e.absolute_path) or "(top level)"
    more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"at {where}: {_worded(e)}{more}"


def _worded(e: Any) -> str:
    """jsonschema's message, unless it quotes a long instance (a list of 1,025 ids: the caller's line, cut at 500
    characters, lost the problem itself): then what the instance is and the keyword it fails."""
    shown = repr(e.instance)
    if len(shown) <= 120 or shown not in e.message:
        return str(e.message)
    if isinstance(e.instance, list):
        what = f"a list of {len(e.instance)} items"
    elif isinstance(e.instance, dict):
        what = f"an object of {len(e.instance)} properties"
    elif isinstance(e.instance, str):
        what = f"a string of {len(e.instance)} characters"
    else:
        what = f"a {type(e.instance).__name__}"
    return f"{what} fails {e.validator} {e.validator_value!r}"[:300]


def config_path(name: str) -> Path | None:
    """``config/<name>`` from the source checkout, ``<sys.prefix>/share/taskupdate_ros/config`` (pip) or the
    ament share directory (colcon); None if none has it."""
    for base in _share_dirs():
        p = base / "config" / name
        if p.is_file():
            return p
    return None


def _share_dirs() -> list[Path]:
    here = Path(__file__).resolve().parents[1]
    dirs = [here] if (here / "package.xml").is_file() else []  # a source checkout (or an editable install)
    dirs.append(Path(sys.prefix) / "share" / PACKAGE)
    try:  # a sourced ROS 2 install
        from ament_index_python.packages import get_package_share_directory  # type: ignore[import-not-found]

        dirs.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # noqa: BLE001 - not a ROS environment, or the package is not in the ament index
        pass
    return dirs
