"""The DDS domain a test runs on.

``ROS_DOMAIN_ID`` when it is set: on a machine with live ROS 2 systems (or a CI runner shared by several
jobs) give the test run a domain of its own, e.g. ``ROS_DOMAIN_ID=$((100 + RANDOM % 100)) pytest``, and
every DDS test uses it (the tests run one after another, each stops its processes).  Unset (the default,
as in .ci/run), each test picks a random domain in 1..200, drawn without replacement for the session (a
shuffled deck, reshuffled when used up), so a leftover from one test cannot meet the next.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

MAX_DOMAIN = 232  # the highest domain id ROS 2 / Cyclone can map to ports with the default port mapping


def pick_domain() -> int:
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if raw:
        if not raw.isdigit() or int(raw) > MAX_DOMAIN:
            raise ValueError(f"ROS_DOMAIN_ID={raw!r}: expected an integer in 0..{MAX_DOMAIN}")
        return int(raw)
    if not _deck:
        _deck.extend(random.sample(range(1, 201), 200))
    return _deck.pop()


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
