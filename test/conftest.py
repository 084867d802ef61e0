"""Shared test fixtures, and the tier markers applied by folder.

test/unit      pure core: no bus, no processes                            (marker ``unit``)
test/protocol  in-process nodes on the local bus (and the fake rclpy)      (marker ``protocol``)
test/slow      pure core, but long: randomised, exhaustive, corpus checks (marker ``slow``)
test/system    DDS processes, rclpy, netns, browser, CLI subprocesses      (marker ``system``)

The inner loop is ``pytest -n 2 test/unit test/protocol``; ``python -m pytest -q -n 2 --dist loadgroup`` runs
every tier (the README's test command, .ci/run): each pytest-xdist worker has DDS domains of its own
(helpers/dds_domain.py: with ROS_DOMAIN_ID=B set, worker gwI runs on B + I, set here when it starts; a worker
started in place of a crashed one, gwK with K >= N, on a domain no earlier worker had).
Shared helpers live in the package test/helpers/ (``from helpers.local_team import LocalTeam``).
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Callable, Generator, Iterator
from pathlib import Path
from typing import IO

import pytest
from helpers.dds_domain import MAX_DOMAIN, worker_domain_id
from helpers.local_team import LocalTeam

from taskupdate_ros.security.keys import write_keystore

# members of the session keystore: every robot id the DDS tests start processes for (never robot0: the
# hostile-traffic test uses it as a phantom), and the operators of the injectors they use
SESSION_ROBOTS = [f"robot{i}" for i in range(1, 41)]
SESSION_OPERATORS = ["operator", "injector", "demo", "flooder", "operator2"]
SESSION_SUPERVISORS = ["supervisor"]  # may cancel any operator's task (test/system/test_cancel_dds.py)

HERE = Path(__file__).resolve().parent

# folder -> the markers every test in it gets (registered in pyproject.toml)
TIER_MARKERS = {"unit": ("unit",), "protocol": ("protocol",), "slow": ("slow",), "system": ("system",)}


def pytest_configure(config: pytest.Config) -> None:
    """In a pytest-xdist worker, ``ROS_DOMAIN_ID=B`` becomes ``B + I`` for worker ``gwI`` (for every test, helper
    and process of that worker): two workers' DDS tests never share a domain.  Unset, it stays unset (each test
    draws a domain from its worker's share: helpers/dds_domain.py)."""
    try:
        mine = worker_domain_id(os.environ.get("ROS_DOMAIN_ID"))
        n = getattr(config.option, "numprocesses", None)  # (the controller: refuse the run before any worker starts)
        if mine is not None and isinstance(n, int) and n > 1 and int(mine) + n - 1 > MAX_DOMAIN:
            raise ValueError(f"ROS_DOMAIN_ID={mine} with -n {n}: the pytest-xdist workers would run on "
                             f"{mine}..{int(mine) + n - 1}, past {MAX_DOMAIN}")
    except ValueError as exc:
        raise pytest.UsageError(str(exc)) from None
    if mine is not None:
        os.environ["ROS_DOMAIN_ID"] = mine


class _Exclusive:
    """``@pytest.mark.exclusive``: under pytest-xdist the test runs alone (the other workers wait before their next
    test until it is over); every other test runs alongside the other workers' tests.  A readers-writer lock of two
    files shared by the workers of one run (named by ``PYTEST_XDIST_TESTRUNUID``): a test takes ``run`` shared, an
    exclusive test takes it exclusively, after ``turn`` exclusively, which stops new tests from starting meanwhile
    (the writer is not starved).  Held outside the test's timeout (the hook runs first).  Serially: nothing."""

    def __init__(self) -> None:
        uid = os.environ.get("PYTEST_XDIST_TESTRUNUID", "")
        self.files: tuple[IO[bytes], IO[bytes]] | None = None
        if uid and "PYTEST_XDIST_WORKER" in os.environ:
            base = Path(tempfile.gettempdir()) / f"taskupdate-pytest-{uid}"
            self.files = (open(f"{base}.turn", "ab"), open(f"{base}.run", "ab"))  # noqa: SIM115 (kept open)

    def enter(self, exclusive: bool) -> None:
        if self.files is None:
            return
        turn, run = self.files
        if exclusive:
            fcntl.flock(turn, fcntl.LOCK_EX)
            fcntl.flock(run, fcntl.LOCK_EX)
        else:
            fcntl.flock(turn, fcntl.LOCK_SH)
            fcntl.flock(run, fcntl.LOCK_SH)
            fcntl.flock(turn, fcntl.LOCK_UN)

    def leave(self) -> None:
        if self.files is not None:
            fcntl.flock(self.files[1], fcntl.LOCK_UN)
            fcntl.flock(self.files[0], fcntl.LOCK_UN)

    def close(self) -> None:
        """At the worker's end: the files go (a worker still running keeps its open ones: its locks hold)."""
        for f in self.files or ():
            f.close()
            Path(f.name).unlink(missing_ok=True)


_EXCLUSIVE: _Exclusive | None = None


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item: pytest.Item) -> Generator[None, None, None]:
    global _EXCLUSIVE
    if _EXCLUSIVE is None:
        _EXCLUSIVE = _Exclusive()
    _EXCLUSIVE.enter(item.get_closest_marker("exclusive") is not None)
    try:
        yield
    finally:
        _EXCLUSIVE.leave()


def pytest_sessionfinish(session: pytest.Session) -> None:
    if _EXCLUSIVE is not None:
        _EXCLUSIVE.close()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark each test with its tier, from the folder it is in under test/.  A test file directly in test/
    (not moved into a tier yet) counts as system, outside the inner loop, with a warning naming it."""
    flat: set[str] = set()
    for item in items:
        try:
            parts = item.path.resolve().relative_to(HERE).parts
        except ValueError:  # a test outside test/ (a path given on the command line)
            continue
        tier = parts[0] if len(parts) > 1 and parts[0] in TIER_MARKERS else "system"
        if len(parts) == 1 or parts[0] not in TIER_MARKERS:
            flat.add(str(item.path.relative_to(HERE.parent)))
        for name in TIER_MARKERS[tier]:
            item.add_marker(name)
    for path in sorted(flat):
        config.issue_config_time_warning(pytest.PytestWarning(
            f"{path}: not in a tier folder (test/{{{','.join(TIER_MARKERS)}}}/): counted as system"), stacklevel=2)


@pytest.fixture(scope="session", autouse=True)
def loopback_dds() -> Iterator[None]:
    """Every DDS participant a test makes in this process uses the loopback profile the robot processes get
    (config/cyclonedds_localhost.xml), unless CYCLONEDDS_URI says otherwise: a monitor or a plain cyclonedds tap
    made with Cyclone's default (multicast) configuration never discovers robots that run the loopback one."""
    old = os.environ.get("CYCLONEDDS_URI")
    if not old:
        os.environ["CYCLONEDDS_URI"] = (HERE.parent / "config" / "cyclonedds_localhost.xml").as_uri()
    yield
    if old is None:
        os.environ.pop("CYCLONEDDS_URI", None)
    else:
        os.environ["CYCLONEDDS_URI"] = old


@pytest.fixture(scope="session", autouse=True)
def session_keystore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A throw-away keystore in ``$TASKUPDATE_KEYS`` for the robot, inject and watch processes the tests start
    (they inherit the environment) and for the in-process helpers of reliability_procs.py."""
    d = str(tmp_path_factory.mktemp("keys"))
    write_keystore(d, SESSION_ROBOTS, SESSION_OPERATORS, supervisors=SESSION_SUPERVISORS)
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
