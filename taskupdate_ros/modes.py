"""The allocation modes of the robot nodes: the one definition the CLI flags, the ROS parameter, the nodes,
the new_task message and the dashboard share (imports nothing, so a command that only needs the names stays
light)."""

from __future__ import annotations

from enum import Enum


class AllocationMode(str, Enum):
    """How the last holder of a task's token decides the allocation (docs/ARCHITECTURE.md, "Protocol").

    A ``str``: it compares equal to, and is sent on the wire as, its value (``"token+optimal"``)."""

    TOKEN = "token"  # Alg. 3 alone: the token's greedy allocation
    TOKEN_OPTIMAL = "token+optimal"  # the cheaper of the token's and the team allocation (within 1% of the optimum)

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


MODES: tuple[str, ...] = tuple(m.value for m in AllocationMode)
DEFAULT_MODE = AllocationMode.TOKEN_OPTIMAL.value
