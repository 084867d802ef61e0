"""Shared test fixtures."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from local_team import LocalTeam


@pytest.fixture
def local_team() -> Callable[..., LocalTeam]:
    """``local_team(costs, **node_kwargs)`` -> a settled :class:`LocalTeam` (see local_team.py)."""
    return LocalTeam
