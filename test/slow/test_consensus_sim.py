"""The deterministic simulator of the quorum-committed log: a few hundred seeds hold every invariant, a seed
replays exactly, SQLite disks work the same, and the checker finds each classic bug when it is put back
(the old rule "a majority of the robots heard from" among them)."""

from __future__ import annotations

import pytest

from taskupdate_ros.consensus import raft, replica
from taskupdate_ros.consensus.ledger import TeamLedger
from taskupdate_ros.consensus.messages import HardState
from taskupdate_ros.consensus.simulate import Sim, SimConfig, main, run_seed

CI_SEEDS = range(250)


def test_every_invariant_holds_for_a_few_hundred_seeds():
    failed = [r for r in (run_seed(s) for s in CI_SEEDS) if not r.ok]
    assert not failed, "\n".join(failed[0].trace[-40:] + failed[0].violations) + f"\n{len(failed)} seeds failed"


def test_a_seed_replays_exactly():
    a, b = run_seed(11), run_seed(11)
    assert a.trace == b.trace and a.committed == b.committed and a.steps == b.steps
    assert run_seed(12).trace != a.trace


def test_robots_on_sqlite_disks(tmp_path):
    for seed in range(3):
        res = run_seed(seed, SimConfig(sqlite_dir=str(tmp_path), steps=150))
        assert res.ok, res.violations
        assert res.committed > 0


def test_cli_exit_status(capsys):
    assert main(["--seed", "3"]) == 0
    assert "seed 3: ok" in capsys.readouterr().out


class HeardMajority(raft.RaftNode):
    """The old TaskOrder rule: a majority of the robots heard from."""

    @property  # type: ignore[override]
    def majority(self) -> int:
        return self.reachable() // 2 + 1

    @majority.setter
    def majority(self, value: int) -> None:
        pass


class VotesForAnyLog(raft.RaftNode):
    """Grants votes without the up-to-date check of Raft section 5.4.1."""

    def _on_vote(self, m):
        self.log.up_to_date = lambda a, b: True  # type: ignore[method-assign]
        super()._on_vote(m)


class ForgetsItsVote(raft.RaftNode):
    """Does not persist its vote (a restarted robot may vote twice in one term)."""

    def ready(self):
        rd = super().ready()
        if rd.hard_state is None:
            return rd
        return raft.Ready(HardState(rd.hard_state.term, None, rd.hard_state.commit), rd.entries, rd.snapshot,
                          rd.committed, rd.messages)


def put_back(bug, monkeypatch):
    node = {"heard-majority": HeardMajority, "any-log-vote": VotesForAnyLog,
            "forgets-vote": ForgetsItsVote}.get(bug, raft.RaftNode)
    monkeypatch.setattr(replica, "RaftNode", node)
    if bug == "disk-loss-voter":  # a robot back without its disk votes again (no learner rule)
        monkeypatch.setattr(raft.RaftNode, "_check_fresh", lambda self, m: None)


SAFETY = ("election safety", "leader completeness", "state machine safety", "log matching", "one allocation per task")


@pytest.mark.parametrize("bug", ["heard-majority", "any-log-vote", "disk-loss-voter"])
def test_the_checker_finds_each_bug_put_back(bug, monkeypatch):
    """Each is a rule the protocol needs for safety: without it the simulator finds a violation within a few
    seeds (the first is in the output; docs/results/consensus_sim.md lists them)."""
    put_back(bug, monkeypatch)
    for seed in range(150):
        res = run_seed(seed)
        if not res.ok:
            assert any(v.split(":")[0] in SAFETY for v in res.violations), res.violations
            print(f"{bug}: seed {seed}: {res.violations[0]}")
            return
    pytest.fail(f"{bug}: no seed of 150 found a violation")


@pytest.mark.parametrize("seed", [499, 511])
def test_a_vote_not_persisted_is_found(seed, monkeypatch):
    """A rarer bug (two candidates in one term, the voter restarted between their requests): the 4,000-seed
    search found it at these seeds (re-run that search when the scheduler changes: it draws differently)."""
    assert run_seed(seed).ok
    put_back("forgets-vote", monkeypatch)
    res = run_seed(seed)
    assert not res.ok and res.violations[0].startswith("election safety"), res.violations


def test_a_learner_is_promoted_only_once_caught_up_with_the_leaders_commit_index():
    """Seed 5229 (found by the 10,000-seed benchmark): r1 back without its disk was made a voter by a snapshot of
    the leader's term that lacked three later entries its earlier life had acknowledged (committed by those
    acks), then voted for a leader without them (leader completeness)."""
    res = run_seed(5229)
    assert res.ok, res.violations
    assert any("WITHOUT its disk" in line for line in res.trace)


# more proposals among 3 robots: a boot's Resume and DeclareLost both in the log, in either order, within 40 seeds
BOOTS = SimConfig(robots=3, propose=0.6)


def boot_decisions(sim):
    """(robot, boot) -> [(index, kind, status)] of the Resume and DeclareLost entries the robots applied."""
    from taskupdate_ros.consensus.commands import DeclareLost, Resume

    out = {}
    for i in sorted(sim.check.applied_cmds):
        c = sim.check.applied_cmds[i]
        if isinstance(c, Resume | DeclareLost):
            out.setdefault((c.robot, c.boot), []).append((i, c.kind, sim.check.outcomes[i].status))
    return out


def test_the_simulator_proposes_resumes_and_the_first_of_resume_and_loss_wins():
    """PROTOCOL.md, "Resume": of Resume and DeclareLost for one boot the first in the log wins; the workload
    proposes both for the same boots, so both orders are in the logs (and every invariant holds)."""
    orders = {"resume": 0, "lost": 0}
    for seed in range(40):
        sim = Sim(seed, BOOTS)
        res = sim.run()
        assert res.ok, res.violations
        for entries in boot_decisions(sim).values():
            first_kind = entries[0][1]
            assert entries[0][2] == ("resumed" if first_kind == "resume" else "lost"), entries
            assert all(status not in ("resumed", "lost") for _, _, status in entries[1:]), entries
            if any(kind != first_kind for _, kind, _ in entries[1:]):
                orders[first_kind] += 1
    assert orders["resume"] and orders["lost"], orders


def resume_after_loss(self, i, c):
    """The ledger without the rule: a boot declared lost is resumed all the same."""
    self.lost.pop((c.robot, c.boot), None)
    return real_resume(self, i, c)


def loss_after_resume(self, i, c):
    """The ledger without the rule: a resumed boot is declared lost all the same."""
    self.resumed.pop((c.robot, c.boot), None)
    return real_lost(self, i, c)


real_resume, real_lost = TeamLedger._resume, TeamLedger._lost


@pytest.mark.parametrize("name, bug", [("_resume", resume_after_loss), ("_lost", loss_after_resume)])
def test_the_checker_finds_a_second_decision_on_one_boot(name, bug, monkeypatch):
    monkeypatch.setattr(TeamLedger, name, bug)
    for seed in range(40):
        res = Sim(seed, BOOTS).run()
        if not res.ok:
            assert res.violations[0].startswith("resume first wins"), res.violations
            return
    pytest.fail(f"{bug.__name__}: no seed of 40 found a violation")
