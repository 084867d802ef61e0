"""The Cyclone configuration the CLI gives robot processes on one host (cli/_common.localhost_uri, robot_env)."""

from __future__ import annotations

from taskupdate_ros.cli._common import LARGE_HOST, localhost_uri
from taskupdate_ros.cli.demo_cmd import robot_env


def test_up_to_large_host_processes_get_the_loopback_configuration_alone():
    small = localhost_uri(LARGE_HOST)
    assert small is not None and small.endswith("config/cyclonedds_localhost.xml") and "," not in small
    assert localhost_uri() == small


def test_more_processes_get_the_large_team_settings_after_it():
    large = localhost_uri(LARGE_HOST + 1)
    assert large == localhost_uri(0) + "," + large.split(",")[1]
    assert large.split(",")[1].endswith("config/cyclonedds_large_team.xml")


def test_robot_env_keeps_a_given_configuration(monkeypatch):
    monkeypatch.setenv("CYCLONEDDS_URI", "file:///somewhere/mine.xml")
    assert robot_env(7, participants=100)["CYCLONEDDS_URI"] == "file:///somewhere/mine.xml"
    monkeypatch.delenv("CYCLONEDDS_URI")
    assert robot_env(7, participants=100)["CYCLONEDDS_URI"] == localhost_uri(100)
    assert robot_env(7)["CYCLONEDDS_URI"] == localhost_uri(0)
