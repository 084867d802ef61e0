"""The flood goal of issue 11 item 3 over real Cyclone DDS processes, at CI scale: three robot processes,
300 valid tasks within one second from one operator, then one more from another (test/helpers/flood_procs.py;
the full 2,000 are in bench/flood.py)."""

from __future__ import annotations

import re

import pytest

pytest.importorskip("cyclonedds")

from helpers.flood_procs import run_flood  # noqa: E402

from taskupdate_ros.nodes.admission import DEFAULT_PER_OPERATOR  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.timeout(150), pytest.mark.xdist_group("flood")]  # (never with another flood)


def test_flood_of_300_over_dds(tmp_path):
    r = run_flood(300, robots=3, delay=0.1, flood_seconds=1.0, last_after=1.0, timeout=90, log_dir=tmp_path)
    s = r.summary()
    assert r.publish_seconds < 2.0, s  # it was a flood
    assert not r.neither and not r.both, s  # every task admitted or rejected, and the rejection reported
    assert DEFAULT_PER_OPERATOR <= len(r.admitted) < 301 and len(r.rejected) == 301 - len(r.admitted), s
    # the deciding robot's task_rejected events, in its log (this process was busy flooding: its events reader
    # may lose some): the sequencer's, or the committed log's leader's (nodes/team_log.py)
    logged = [int(m.group(1)) for f in tmp_path.glob("*.log") for m in
              re.finditer(r"task_rejected: \S+ \((?:sequencer|leader of the team's log)\) rejected (\d+) task",
                          f.read_text())]
    assert sum(logged) == len(r.rejected), (logged, s)
    assert all(v == 1 for v in r.decisions.values()), s  # every admitted task allocated exactly once
    assert all(r.order_ok.values()), s  # every robot queued tasks in the sequencer's order
    assert "last" in r.admitted and r.last_head_to_allocation is not None and r.last_head_to_allocation < 10.0, s
