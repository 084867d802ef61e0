"""The DDS tests' domain: $ROS_DOMAIN_ID when set, else a random one per test (dds_domain.py)."""

import pytest
from helpers.dds_domain import pick_domain


def test_ros_domain_id_is_honoured(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert {pick_domain() for _ in range(5)} == {42}
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    assert pick_domain() == 0


def test_unset_picks_random_domains(monkeypatch):
    from helpers import dds_domain

    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    monkeypatch.setattr(dds_domain, "_deck", [])  # a fresh deck: earlier DDS tests of the session drew from it
    got = [pick_domain() for _ in range(200)]
    assert len(set(got)) == 200 and all(1 <= d <= 200 for d in got)  # no domain twice before all are used
    monkeypatch.setenv("ROS_DOMAIN_ID", "  ")
    assert 1 <= pick_domain() <= 200


@pytest.mark.parametrize("bad", ["abc", "-1", "300"])
def test_bad_domain_is_one_line(monkeypatch, bad):
    monkeypatch.setenv("ROS_DOMAIN_ID", bad)
    with pytest.raises(ValueError, match=f"ROS_DOMAIN_ID='{bad}': expected an integer in 0..232"):
        pick_domain()
