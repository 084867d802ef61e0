"""One-line validation of wire dictionaries for the consensus messages and commands (bounded, never raising
anything but :class:`ConsensusError`)."""

from __future__ import annotations

from typing import Any

from taskupdate_ros.errors import MessageError

MAX_ID = 128  # characters of a robot, operator or task id
MAX_TEXT = 2_000  # characters of one sub-task's formula
MAX_SUBTASKS = 64
MAX_INDEX = 2**62  # indices and terms: far beyond any real log, small enough for SQLite's integers


class ConsensusError(MessageError):
    """A consensus message, entry or snapshot that is malformed or out of bounds (one line)."""


def obj(d: Any, where: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise ConsensusError(f"{where}: expected an object, got {type(d).__name__}")
    return d


def field(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise ConsensusError(f"{where}: missing field {key!r}")
    return d[key]


def integer(d: dict[str, Any], key: str, where: str, lo: int = 0, hi: int = MAX_INDEX) -> int:
    v = field(d, key, where)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConsensusError(f"{where}: {key} must be an integer in [{lo}, {hi}], got {str(v)[:40]!r}")
    return v


def boolean(d: dict[str, Any], key: str, where: str) -> bool:
    v = field(d, key, where)
    if not isinstance(v, bool):
        raise ConsensusError(f"{where}: {key} must be true or false, got {str(v)[:40]!r}")
    return v


def text(v: Any, what: str, where: str, max_len: int = MAX_ID, empty: bool = False) -> str:
    if not isinstance(v, str) or len(v) > max_len or (not v and not empty):
        raise ConsensusError(f"{where}: {what} must be a {'' if empty else 'non-empty '}string of at most "
                             f"{max_len} characters, got {str(v)[:40]!r}")
    return v


def string(d: dict[str, Any], key: str, where: str, max_len: int = MAX_ID, empty: bool = False) -> str:
    return text(field(d, key, where), key, where, max_len, empty)


def opt_string(d: dict[str, Any], key: str, where: str, max_len: int = MAX_ID) -> str | None:
    v = d.get(key)
    return None if v is None else text(v, key, where, max_len)


def array(d: dict[str, Any], key: str, where: str, max_len: int) -> list[Any]:
    v = field(d, key, where)
    if not isinstance(v, list) or len(v) > max_len:
        raise ConsensusError(f"{where}: {key} must be a list of at most {max_len} items, got "
                             f"{'a list of ' + str(len(v)) if isinstance(v, list) else type(v).__name__}")
    return v


def strings(d: dict[str, Any], key: str, where: str, max_items: int, max_len: int = MAX_ID) -> tuple[str, ...]:
    return tuple(text(s, f"{key}[{i}]", where, max_len) for i, s in enumerate(array(d, key, where, max_items)))
