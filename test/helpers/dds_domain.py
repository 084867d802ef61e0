"""The DDS domain a test runs on.

``ROS_DOMAIN_ID`` when it is set: on a machine with live ROS 2 systems (or a CI runner shared by several
jobs) give the test run a domain of its own, e.g. ``ROS_DOMAIN_ID=$((100 + RANDOM % 100)) pytest``, and
every DDS test uses it (the tests of one process run one after another, each stops its processes).  Unset
(the default, as in .ci/run), each test picks a random domain in 1..200, drawn without replacement for the
session (a shuffled deck, reshuffled when used up), so a leftover from one test cannot meet the next.

Under pytest-xdist (``-n N``, the README's test command) the workers run DDS tests at the same time, so each
has domains of its own: with ``ROS_DOMAIN_ID=B`` set, worker ``gwI`` runs on ``B + I`` (test/conftest.py sets
it in the worker's environment when the worker starts: ``B`` .. ``B + N - 1`` must be at most 232); unset,
worker ``gwI`` draws from the domains ``d`` of 1..200 with ``(d - 1) % N == I``, so two workers never share one.

A worker xdist starts in place of a crashed one is ``gwK`` with K >= N (xdist numbers every new worker on).  It
must share no domain with a live worker (``K mod N`` made ``gw2`` draw from gw0's share, or run on gw0's ``B``),
nor with the crashed worker's leftovers (robot processes orphaned by the crash keep running on their domain): it
runs on one domain no earlier worker had, as a worker does with ROS_DOMAIN_ID set (:func:`replacement_domain`):
set, ``B + (K mod N) + 2N (K div N)`` (``gw2`` of two workers: ``B + 4``); unset, one of 201 + N..232 (``gw2``
of two: 203).  Each keeps ``+ N`` free for its isolation test (:func:`other_domain`).
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

MAX_DOMAIN = 232  # the highest domain id ROS 2 / Cyclone can map to ports with the default port mapping


def worker() -> tuple[int, int]:
    """(index, count) of this pytest-xdist worker (``PYTEST_XDIST_WORKER=gwI``, ``PYTEST_XDIST_WORKER_COUNT=N``,
    set by xdist in each worker); (0, 1) outside xdist.  A worker xdist starts in place of a crashed one is
    ``gwK`` with K >= N: its index is K (it gets a domain of its own: :func:`replacement_domain`)."""
    name = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = os.environ.get("PYTEST_XDIST_WORKER_COUNT", "")
    if name.startswith("gw") and name[2:].isdigit() and count.isdigit() and int(count) > 0:
        return int(name[2:]), int(count)
    return 0, 1


def replacement_domain(base: int | None) -> int | None:
    """The one domain of a worker started in place of a crashed one (None for the others): with ROS_DOMAIN_ID=B,
    ``B + (K mod N) + 2N (K div N)``, past every earlier worker's domain and isolation domain; unset, the same
    pattern from 201 + N (above every worker's share of 1..200 and its isolation domains; round again past 232)."""
    index, count = worker()
    if index < count:
        return None
    if base is not None:
        mine = base + index % count + 2 * count * (index // count)
        if mine > MAX_DOMAIN:
            raise ValueError(f"ROS_DOMAIN_ID={base}: pytest-xdist worker gw{index}, started in place of a crashed "
                             f"one, would run on {mine}, past {MAX_DOMAIN}")
        return mine
    first = 201 + count  # (200 + N: the last original worker's isolation domain)
    blocks = (MAX_DOMAIN + 1 - first) // (2 * count)  # (7 of two workers: the first 14 replacements all apart)
    if blocks < 1:
        raise ValueError(f"{count} pytest-xdist workers: no domain above 200 for gw{index}, started in place of a "
                         "crashed one (set ROS_DOMAIN_ID)")
    return first + index % count + 2 * count * ((index // count - 1) % blocks)


def _parse(raw: str) -> int:
    if not raw.isdigit() or int(raw) > MAX_DOMAIN:
        raise ValueError(f"ROS_DOMAIN_ID={raw!r}: expected an integer in 0..{MAX_DOMAIN}")
    return int(raw)


def worker_domain_id(raw: str | None) -> str | None:
    """The ``ROS_DOMAIN_ID`` of this xdist worker given the run's (``raw``): ``B + I`` for worker ``gwI``; None
    when unset (each test draws its own: :func:`pick_domain`).  Raises ValueError (one line) past 232."""
    raw = (raw or "").strip()
    if not raw:
        return None
    index, count = worker()
    base = _parse(raw)
    if base + count - 1 > MAX_DOMAIN:
        raise ValueError(f"ROS_DOMAIN_ID={raw!r} with {count} pytest-xdist workers: the workers run on "
                         f"{base}..{base + count - 1}, past {MAX_DOMAIN}")
    again = replacement_domain(base)
    return str(base + index if again is None else again)


def pick_domain() -> int:
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if raw:
        return _parse(raw)
    again = replacement_domain(None)
    if again is not None:
        return again  # (a worker started in place of a crashed one: one domain no earlier worker had)
    if not _deck:
        index, count = worker()
        mine = [d for d in range(1, 201) if (d - 1) % count == index]  # this worker's share of 1..200
        _deck.extend(random.sample(mine, len(mine)))
    return _deck.pop()


def other_domain(domain: int) -> int:
    """For a test of isolation between domains: ``domain`` + the number of workers, a domain no other worker
    uses now (ROS_DOMAIN_ID=B set: past B + N - 1; unset: in this worker's share of 1..200, or above 200; a
    replacement's: the other half of its block, :func:`replacement_domain`)."""
    other = domain + worker()[1]
    if other > MAX_DOMAIN:
        raise ValueError(f"no domain {other} for an isolation test next to {domain} (at most {MAX_DOMAIN})")
    return other


_deck: list[int] = []


LOOPBACK_CONFIG = Path(__file__).resolve().parents[2] / "config" / "cyclonedds_localhost.xml"


def use_dds_domain(monkeypatch: Any) -> dict[str, str]:
    """For a test that starts robot processes: a domain of its own (:func:`pick_domain`) and the loopback
    Cyclone profile, set in this process's environment too; returns the robots' environment."""
    from taskupdate_ros.cli.demo_cmd import robot_env

    env = robot_env(pick_domain())
    env["CYCLONEDDS_URI"] = LOOPBACK_CONFIG.as_uri()
    for k in ("ROS_DOMAIN_ID", "CYCLONEDDS_URI", "TASKUPDATE_TRANSPORT"):
        monkeypatch.setenv(k, env[k])
    return env
