"""Multi-host: robots in separate network namespaces joined by veth links and a bridge; one robot's link is cut
mid-allocation.  The others finish; the cut robot, once its link is back, catches up without a second
allocation of the same task.

Needs root and iproute2 (skipped with the reason otherwise).  THE WORKPLACE RULE: only loopback
127.0.0.0/8 is a network target, so the hosts' veths carry 127.77.x.y/24 addresses with route_localnet=1
(see netns_util.py); Cyclone runs on those veths with unicast peers, no multicast.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.dds_domain import pick_domain

pytest.importorskip("cyclonedds")

from helpers.netns_util import NetnsLab, NetnsUnavailable, why_unavailable  # noqa: E402
from helpers.reliability_procs import Fleet, Observer, dds_env  # noqa: E402

from taskupdate_ros.nodes.monitor import final_owners  # noqa: E402

pytestmark = [pytest.mark.netns, pytest.mark.dds, pytest.mark.timeout(150)]
COSTS = {
    "robot1": {"": 1, "0": 3, "1": 4, "2": 6, "0,1": 6, "0,2": 8, "1,2": 9, "0,1,2": 12},
    "robot2": {"": 1, "0": 5, "1": 3, "2": 3, "0,1": 7, "0,2": 7, "1,2": 5, "0,1,2": 11},
    "robot3": {"": 1, "0": 4, "1": 5, "2": 2, "0,1": 8, "0,2": 5, "1,2": 6, "0,1,2": 10},
}
TASK = ["F a", "F b", "F c"]
PROCS = Path(__file__).resolve().parents[1] / "helpers" / "reliability_procs.py"


@pytest.fixture
def lab(tmp_path):
    reason = why_unavailable()
    if reason:
        pytest.skip(f"multi-host test needs network namespaces: {reason}")
    try:
        with NetnsLab(len(COSTS) + 1) as lab:  # one host per robot, one for the observer (injector + monitor)
            yield lab
    except NetnsUnavailable as exc:
        pytest.skip(f"multi-host test needs network namespaces: {exc}")


def owners(obs, tid):
    """Final owner of each sub-task: the allocation, then its re-allocations (recursively)."""
    return {j: owner for j, (owner, _, _) in final_owners(obs.allocations, tid).items()}


@pytest.mark.parametrize("cut_robot", ["robot3", "robot1"])
def test_link_cut_mid_allocation_then_catch_up(lab, tmp_path, cut_robot):
    """robot3: last in the order, cut while it computes its tables (slowly); robot1: the robot that starts
    the token (and the coordinator), cut while the allocation starts."""
    robots = sorted(COSTS)
    domain = pick_domain()
    configs = []
    for i in range(len(lab.hosts)):
        p = tmp_path / f"cyclone{i}.xml"
        p.write_text(lab.cyclone_config(i))
        configs.append(p)
    delays = {"robot1": 0.3, "robot2": 0.3, "robot3": 3.0} if cut_robot == "robot3" else \
        {"robot1": 0.4, "robot2": 0.4, "robot3": 0.4}
    fleet = Fleet(COSTS, delays, step=0.3, liveness=1.5, retry=0.5, grace=1.0, log_dir=tmp_path)
    procs: list[subprocess.Popen] = []
    try:
        for i, rid in enumerate(robots):
            env = dds_env(domain, configs[i])
            log = open(tmp_path / f"{rid}.log", "w")  # noqa: SIM115
            procs.append(lab.popen(i, fleet.argv(rid), env=env, stdout=log, stderr=subprocess.STDOUT))
        obs_i = len(robots)
        obs = Observer(lab.popen(obs_i, [sys.executable, str(PROCS), "--observe"], env=dds_env(domain, configs[obs_i]),
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True))
        procs.append(obs.proc)
        assert obs.wait(lambda: all(obs.fresh(r) for r in robots), 40), f"discovery across namespaces: {obs.robots}"
        obs.wait(lambda: False, 2.0)  # every robot hears every other one
        obs.inject("n1", TASK)
        assert obs.wait(lambda: len({e["sender"] for e in obs.events if e["kind"] == "task_received"}) == 3, 15)
        cut = robots.index(cut_robot)
        lab.link(cut, up=False)  # mid-allocation: the tables are being computed, the token starts or travels
        t_cut = time.monotonic()
        others = [r for r in robots if r != cut_robot]
        assert obs.wait(lambda: "n1" in obs.allocations, 20), "the others did not finish"
        took = time.monotonic() - t_cut
        # the others finish: every sub-task ends with one of them (through a re-allocation if the cut robot had
        # had its turn and got sub-tasks before the cut)
        assert obs.wait(lambda: all(r in others for r in owners(obs, "n1").values()), 20), owners(obs, "n1")
        obs.wait(lambda: False, 3.0)  # the cut robot, alone, must not allocate n1 itself
        lab.link(cut, up=True)
        t_back = time.monotonic()
        tasks = sorted(obs.allocations)
        assert obs.wait(lambda: obs.fresh(cut_robot) and set(tasks) <= set(obs.robots[cut_robot].get("allocated", []))
                        and not obs.robots[cut_robot].get("queued")
                        and obs.robots[cut_robot]["status"] in ("executing", "cycling"), 30), obs.robots.get(cut_robot)
        caught = time.monotonic() - t_back
        obs.wait(lambda: False, 3.0)
        for tid in sorted(obs.allocations):
            assert len(obs.decisions(tid)) == 1, (tid, obs.decisions(tid))
            assert all(json.loads(t)["sender"] in others for t in obs.alloc_texts[tid]), tid
        assert sorted(obs.allocations) == tasks  # nothing allocated again after the link came back
        assert all(r in others for r in owners(obs, "n1").values())
        assert obs.robots[cut_robot].get("assigned", []) == [] or \
            obs.robots[cut_robot].get("task_id") not in obs.allocations
        held = [e["kind"] for e in obs.events if e["sender"] == cut_robot
                and e["kind"] in ("quorum_lost", "allocation_held", "quorum_regained", "caught_up")]
        assert "quorum_lost" in held or "caught_up" in held
        print(f"netns ({cut_robot} cut): allocation {took:.2f} s after the cut; caught up {caught:.2f} s after its "
              f"link came back; its events: {held}; tasks {tasks}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
