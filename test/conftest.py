"""Shared test fixtures."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import pytest
from local_team import LocalTeam

from taskupdate_ros.security.keys import write_keystore

# members of the session keystore: every robot id the DDS tests start processes for (never robot0: the
# hostile-traffic test uses it as a phantom), and the operators of the injectors they use
SESSION_ROBOTS = [f"robot{i}" for i in range(1, 41)]
SESSION_OPERATORS = ["operator", "injector", "demo", "flooder", "operator2"]


@pytest.fixture(scope="session", autouse=True)
def session_keystore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A throw-away keystore in ``$TASKUPDATE_KEYS`` for the robot, inject and watch processes the tests start
    (they inherit the environment) and for the in-process helpers of reliability_procs.py."""
    d = str(tmp_path_factory.mktemp("keys"))
    write_keystore(d, SESSION_ROBOTS, SESSION_OPERATORS)
    old = os.environ.get("TASKUPDATE_KEYS")
    os.environ["TASKUPDATE_KEYS"] = d
    yield d
    if old is None:
        os.environ.pop("TASKUPDATE_KEYS", None)
    else:
        os.environ["TASKUPDATE_KEYS"] = old


@pytest.fixture
def local_team() -> Callable[..., LocalTeam]:
    """``local_team(costs, **node_kwargs)`` -> a settled :class:`LocalTeam` (see local_team.py)."""
    return LocalTeam
