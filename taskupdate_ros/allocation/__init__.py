"""Allocation layer: token-based allocation (Alg. 3), exact optimum and exhaustive baseline over cost tables.

A pure library over :class:`~taskupdate_ros.tables.RobotTables`: no transport, no ROS.

- :func:`token_allocate`, :class:`Token`, :func:`new_token`, :func:`token_turn`: the paper's Alg. 3,
  one robot's turn at a time on a JSON-serializable token (what the distributed nodes pass).
- :func:`optimal_allocate`: the exact optimum, a dynamic program over subsets, O(n·3^m).
- :func:`exhaustive_allocate`: the paper's baseline, enumeration with a time limit.
- :func:`team_allocate`: the team's default, the exact optimum when it fits a time budget, else the
  token's result improved by local search (never worse than the token's).
- :func:`allocate`: any of them by name.
"""

from __future__ import annotations

from collections.abc import Sequence

from taskupdate_ros.allocation.exhaustive import DEFAULT_TIME_LIMIT, exhaustive_allocate
from taskupdate_ros.allocation.optimal import optimal_allocate
from taskupdate_ros.allocation.result import ALGORITHMS, Allocation, AllocationError, allocation_from_alpha
from taskupdate_ros.allocation.team import team_allocate
from taskupdate_ros.allocation.token import (
    TablesMissing,
    Token,
    TokenError,
    new_token,
    self_assign,
    token_allocate,
    token_turn,
    update_assignment,
)
from taskupdate_ros.tables import RobotTables


def allocate(tables_list: Sequence[RobotTables], algorithm: str = "token",
             time_limit: float | None = DEFAULT_TIME_LIMIT) -> Allocation:
    """Run ``algorithm`` (token, optimal, exhaustive or team) over the team's tables, in the given robot order."""
    if algorithm == "token":
        return token_allocate(tables_list)
    if algorithm == "optimal":
        return optimal_allocate(tables_list)
    if algorithm == "exhaustive":
        return exhaustive_allocate(tables_list, time_limit)
    if algorithm == "team":
        return team_allocate(tables_list)
    raise AllocationError(f"unknown allocation algorithm {algorithm!r} (choose from {', '.join(ALGORITHMS)})")


__all__ = [
    "ALGORITHMS", "Allocation", "AllocationError", "DEFAULT_TIME_LIMIT", "TablesMissing", "Token", "TokenError",
    "allocate",
    "allocation_from_alpha", "exhaustive_allocate", "new_token", "optimal_allocate", "self_assign",
    "team_allocate", "token_allocate", "token_turn", "update_assignment",
]
