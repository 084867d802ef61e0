"""The DDS tests' domain: $ROS_DOMAIN_ID when set, else a random one per test (dds_domain.py); under
pytest-xdist, domains of each worker's own."""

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
    monkeypatch.delenv("PYTEST_XDIST_WORKER", raising=False)  # (this test may run in a worker: not as one here)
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


def as_worker(monkeypatch, index, count):
    from helpers import dds_domain

    monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{index}")
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", str(count))
    monkeypatch.setattr(dds_domain, "_deck", [])


@pytest.mark.parametrize("count", [2, 3])
def test_unset_each_xdist_worker_draws_from_its_own_share(monkeypatch, count):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    shares = []
    for index in range(count):
        as_worker(monkeypatch, index, count)
        shares.append({pick_domain() for _ in range(200 // count)})
    assert all(len(s) == 200 // count for s in shares)  # a worker's draws: no domain twice
    assert not set.intersection(*shares)  # and no domain of another worker's
    assert set.union(*shares) <= set(range(1, 201))


def test_set_each_xdist_worker_runs_on_base_plus_its_index(monkeypatch):
    from helpers.dds_domain import other_domain, worker_domain_id

    as_worker(monkeypatch, 1, 2)
    assert worker_domain_id("62") == "63" and worker_domain_id(" 62 ") == "63"
    assert worker_domain_id(None) is None and worker_domain_id("") is None  # unset: each test draws its own
    assert other_domain(63) == 65  # past the workers' 62..63: nobody else's
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID='232' with 2 pytest-xdist workers: the workers run on "
                                         "232..233, past 232"):
        worker_domain_id("232")
    monkeypatch.delenv("PYTEST_XDIST_WORKER")  # serial: the domain as given
    assert worker_domain_id("232") == "232"



@pytest.mark.parametrize("count", [2, 3])
def test_a_worker_started_in_place_of_a_crashed_one_shares_no_domain(monkeypatch, count):
    """xdist names the worker it starts after a crash gwK, K >= N (gw2 for gw1 of two): it used to be index
    K mod N, the domains of a live worker (gw0's B, or gw0's share).  Now each replacement has one domain no
    earlier worker had, nor any worker's isolation domain (``other_domain``), ROS_DOMAIN_ID set or unset."""
    from helpers.dds_domain import other_domain, worker_domain_id

    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    for base in ("62", None):
        used: dict[int, str] = {}
        for index in range(5 * count):  # the workers, then xdist's default of 4 N restarts
            as_worker(monkeypatch, index, count)
            if base is not None:
                mine = {int(worker_domain_id(base))}
            else:
                mine = {pick_domain() for _ in range(200)}
            for d in mine | {other_domain(d) for d in mine}:
                assert d not in used, f"gw{index} and {used.get(d)} share domain {d} (ROS_DOMAIN_ID={base})"
                used[d] = f"gw{index}"
            if index >= count:
                assert len(mine) == 1 and all(d <= 232 for d in mine)
