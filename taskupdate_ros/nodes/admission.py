"""The bounds of the team's queue (docs/PROTOCOL.md, "Admission"): the log's leader admits an operator's task
only while that operator has fewer than ``per_operator`` tasks admitted and not yet allocated, and the team fewer
than ``total`` (the ledger, consensus/ledger.py, applies them to every ``AdmitTask`` entry)."""

from __future__ import annotations

from dataclasses import dataclass

from taskupdate_ros.errors import TaskUpdateError

DEFAULT_PER_OPERATOR = 32
DEFAULT_TOTAL = 128


@dataclass(frozen=True)
class AdmissionLimits:
    """Bounds on the team's queue: tasks admitted and not yet allocated, per operator and in total."""

    per_operator: int = DEFAULT_PER_OPERATOR
    total: int = DEFAULT_TOTAL

    def __post_init__(self) -> None:
        for name, v in (("per_operator (max_queued_per_operator)", self.per_operator),
                        ("total (max_queued)", self.total)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TaskUpdateError(f"admission limit {name} must be a positive integer, got {v!r}")
