"""The ``events`` topic of a node: one line in the log and one message per event, floods rate-limited."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from taskupdate_ros.security import clean

RATE_LIMITED = ("invalid_message", "error", "auth_failed", "message_rejected", "message_held")  # what hostile
# input or a recurring bug can produce in bulk
MAX_EVENT_TEXT = 4000


class EventPublisher:
    """``publish(kind, message, level, task_id, **details)``; ``send`` puts the event message on the wire.

    Kinds in RATE_LIMITED share a token bucket of ``rate`` events per second: a flood of bad input must
    not become a flood of events; the number suppressed is reported with the next one that passes."""

    def __init__(self, send: Callable[..., Any], logger: logging.Logger, clock: Callable[[], float],
                 rate: float) -> None:
        self._send = send
        self._logger = logger
        self._clock = clock
        self._rate = rate
        self._budget = rate
        self._refilled_at = clock()
        self.suppressed = 0

    @property
    def rate(self) -> float:
        return self._rate

    @rate.setter
    def rate(self, value: float) -> None:
        self._rate = value
        self._budget = min(self._budget, value)

    def publish(self, kind: str, message: str, level: str = "info", task_id: str | None = None,
                **details: Any) -> None:
        if kind in RATE_LIMITED:
            now = self._clock()
            self._budget = min(self._rate, self._budget + (now - self._refilled_at) * self._rate)
            self._refilled_at = now
            if self._budget < 1:
                self.suppressed += 1
                return
            self._budget -= 1
            if self.suppressed:
                details["suppressed_before"] = self.suppressed
                self.suppressed = 0
        log = {"debug": self._logger.debug, "info": self._logger.info,
               "warning": self._logger.warning, "error": self._logger.error}[level]
        text = clean(message[:MAX_EVENT_TEXT])  # remote text in a log line or a terminal: no control characters
        log("%s: %s", kind, text)
        self._send("event", level=level, kind=kind, message=text, task_id=task_id, details=jsonable(details))


def printable(text: str) -> str:
    """``text`` made valid UTF-8 (hostile input echoed in an event may hold lone surrogates)."""
    return text.encode("utf-8", "replace").decode("utf-8")


def jsonable(x: Any) -> Any:
    """``x`` as JSON-native values: sets sorted into lists, non-finite floats as null, other objects as text."""
    if isinstance(x, str):
        return printable(x)
    if isinstance(x, dict):
        return {printable(str(k)): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, set, frozenset)):
        items = sorted(x) if isinstance(x, (set, frozenset)) else x
        return [jsonable(v) for v in items]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if x is None or isinstance(x, (int, float, bool)):
        return x
    return str(x)


def finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
