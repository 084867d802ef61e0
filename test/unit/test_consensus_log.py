"""RaftLog: matching, conflicts, the committed prefix, compaction and restore."""

from __future__ import annotations

import pytest

from taskupdate_ros.consensus import AdmitTask, Entry, Noop, Snapshot
from taskupdate_ros.consensus.log import CommittedConflict, RaftLog


def es(terms, start=1):
    return [Entry(start + k, t, AdmitTask.of(f"t{start + k}", "op", (f"F(a{t})",))) for k, t in enumerate(terms)]


def test_follower_append_matches_truncates_and_commits():
    log = RaftLog(entries=es([1, 1, 2]))
    assert (log.last_index(), log.last_term(), log.term(0), log.term(2), log.term(9)) == (3, 2, 0, 1, None)
    assert log.maybe_append(3, 1, es([3], 4), 0) is None  # lacks (3, term 1)
    assert log.maybe_append(2, 1, es([3, 3], 3), 2) == 4  # entry 3 (term 2) conflicts: replaced
    assert [e.term for e in log.entries] == [1, 1, 3, 3] and log.committed == 2
    assert log.unstable == 3  # the store must replace from index 3 on
    assert log.maybe_append(1, 1, es([1], 2), 9) == 2  # an old, shorter append changes nothing ...
    assert len(log.entries) == 4 and log.committed == 2  # ... and commits only up to what it carried


def test_a_committed_entry_is_never_replaced():
    log = RaftLog(entries=es([1, 1, 2]), commit=3)
    with pytest.raises(CommittedConflict):
        log.maybe_append(1, 1, es([5, 5], 2), 3)
    assert [e.term for e in log.entries] == [1, 1, 2]


def test_up_to_date_is_last_term_then_length():
    log = RaftLog(entries=es([1, 2]))
    assert log.up_to_date(2, 2) and log.up_to_date(1, 3) and not log.up_to_date(5, 1) and not log.up_to_date(1, 2)


def test_compaction_and_restore():
    log = RaftLog(entries=es([1, 1, 2, 2]), commit=4, applied=3)
    with pytest.raises(ValueError):
        log.compact(Snapshot(4, 2, {}))  # not applied yet
    log.compact(Snapshot(3, 2, {"x": 1}))
    assert (log.offset, log.term(3), log.term(2), log.last_index(), [e.index for e in log.entries]) == (3, 2, None,
                                                                                                       4, [4])
    assert log.slice(1, 4) == log.entries  # below the snapshot: not held
    log.restore(Snapshot(10, 5, {"y": 2}))
    assert (log.last_index(), log.last_term(), log.committed, log.applied, log.entries) == (10, 5, 10, 10, [])
    assert log.pending_snapshot is not None and log.unstable == 11


def test_leader_append_refuses_holes():
    log = RaftLog(entries=es([1]))
    with pytest.raises(ValueError):
        log.append([Entry(3, 1, Noop())])
