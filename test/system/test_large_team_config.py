"""config/cyclonedds_large_team.xml: the settings `taskupdate demo` (and the benchmarks) add above LARGE_HOST
processes on one host are a configuration Cyclone accepts, and a team's messages still flow under it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from helpers.dds_domain import pick_domain

pytest.importorskip("cyclonedds")

from taskupdate_ros.cli._common import LARGE_HOST, localhost_uri  # noqa: E402

PROBE = """
import time
from taskupdate_ros.transport.dds import DdsTransport
a, b = DdsTransport("large_a"), DdsTransport("large_b")
got = []
b.subscribe("/large/robot_state", got.append)
a.advertise("/large/robot_state")
end = time.monotonic() + 20
while not got and time.monotonic() < end:
    a.publish("/large/robot_state", "hello")
    b.spin(timeout=0.2)
print("got", got[:1])
"""


def probe(uri: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, CYCLONEDDS_URI=uri, ROS_DOMAIN_ID=str(pick_domain()))
    return subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=60)


def test_the_large_team_settings_are_a_configuration_cyclone_takes():
    uri = localhost_uri(LARGE_HOST + 1)
    assert uri is not None and uri.endswith("cyclonedds_large_team.xml") and "," in uri
    run = probe(uri)
    assert run.returncode == 0 and "got ['hello']" in run.stdout, run.stdout + run.stderr


def test_a_bad_setting_in_that_file_would_be_refused():
    """(what the test above relies on: Cyclone refuses a configuration it cannot read, it does not ignore it)"""
    bad = str(localhost_uri(0)) + ",<CycloneDDS><Domain><Internal><HeartbeatIntervall>1s</HeartbeatIntervall>" \
        "</Internal></Domain></CycloneDDS>"
    run = probe(bad)
    assert run.returncode != 0 or "got ['hello']" not in run.stdout
