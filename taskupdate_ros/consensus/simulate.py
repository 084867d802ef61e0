"""A deterministic simulator of the quorum-committed log: N replicas, a seeded scheduler of faults (drop,
duplicate, reorder, delay, partitions that heal, crash and restart with or without the disk, clocks that tick
faster or slower, hostile bytes, replays), the invariants of docs/PROTOCOL.md after every step, and at the end
(faults stopped) that everything committed is applied everywhere and a new proposal commits within a bound.

``python -m taskupdate_ros.consensus.simulate --seed N`` runs one seed (exit 0: every invariant held; 1: the
violation and the trace that led to it).  The same seed gives the same run.
"""

from __future__ import annotations

import argparse
import random
import sys
from typing import Any

from taskupdate_ros.consensus.commands import AdmitTask, Command
from taskupdate_ros.consensus.invariants import Checker
from taskupdate_ros.consensus.messages import Message, VoteResponse, message_from_dict
from taskupdate_ros.consensus.raft import LEADER, RaftConfig
from taskupdate_ros.consensus.replica import Replica
from taskupdate_ros.consensus.simconfig import Faults, Result, SimConfig, workload

__all__ = ["Faults", "Result", "Sim", "SimConfig", "main", "run_seed"]
from taskupdate_ros.consensus.storage import MemoryStorage, Storage
from taskupdate_ros.consensus.validate import ConsensusError


class Sim:
    def __init__(self, seed: int, cfg: SimConfig | None = None) -> None:
        self.seed, self.cfg = seed, cfg or SimConfig()
        self.rng = random.Random(seed)
        n = self.cfg.robots or self.rng.choice((3, 5))
        self.team = tuple(f"r{i}" for i in range(1, n + 1))
        self.raft = RaftConfig(election_ticks=self.rng.choice((8, 10, 16)),
                               heartbeat_ticks=self.rng.choice((1, 2, 3)),
                               # (its own draw: the scheduler's draws stay those of the seed)
                               snapshot_chunk=random.Random(f"{seed}/chunk").choice((300, 3000, 200_000)))
        self.rate = {r: self.rng.uniform(*self.cfg.faults.drift) for r in self.team}
        self.acc = dict.fromkeys(self.team, 0.0)
        self.disk: dict[str, Storage] = {r: self._new_storage(r, 0) for r in self.team}
        self.lives = dict.fromkeys(self.team, 0)
        self.up: dict[str, Replica] = {r: self._start(r) for r in self.team}
        self.down: dict[str, int] = {}  # robot -> step it restarts at
        self.side: dict[str, int] | None = None  # partition: robot -> its side
        self.heal_at = 0
        self.cuts: dict[tuple[str, str], int] = {}  # one-way links cut: (src, dst) -> the step they heal at
        self.net: list[tuple[int, int, Message]] = []  # (due step, order, message)
        self.history: list[Message] = []
        self.order = 0
        self.now = 0
        self.tasks: list[str] = []
        self.check = Checker(self.team)
        self.trace: list[str] = [f"seed {seed}: {n} robots, election_ticks {self.raft.election_ticks}, ticks per "
                                 "step " + ", ".join(f"{r} {v:.2f}" for r, v in self.rate.items())]
        self.violations: list[str] = []
        self.refused = self.replayed = 0  # hostile messages refused by from_dict; old messages replayed
        self.settled_in: int | None = None

    # ------------------------------------------------------------------------------------------ robots
    def _new_storage(self, robot: str, life: int) -> Storage:
        if self.cfg.sqlite_dir is None:
            return MemoryStorage()
        from taskupdate_ros.consensus.storage import SQLiteStorage
        return SQLiteStorage(f"{self.cfg.sqlite_dir}/{self.seed}-{robot}-{life}.db", self.team)

    def _start(self, r: str) -> Replica:
        return Replica(r, self.team, self.disk[r], random.Random(f"{self.seed}/{r}/{self.lives[r]}"), self.raft,
                       compact_after=self.cfg.compact_after, boot=self.lives[r] + 1)

    def learners(self) -> set[str]:
        """Robots that hold no vote of theirs yet: learners (back without their disk, not caught up) and fresh
        replicas (nothing stored yet)."""
        out = set()
        for r in self.team:
            rep = self.up.get(r)
            if rep is not None:
                if not rep.node.voter or rep.node.fresh:
                    out.add(r)
            else:
                p = self.disk[r].load()
                if not p.voter or (not p.entries and p.snapshot is None):
                    out.add(r)
        return out

    def may_lose_disk(self, r: str) -> bool:
        """The fault the protocol tolerates (docs/PROTOCOL.md, "Learners"): a robot loses its disk while the
        decisions its disk knew committed are on the disks of a majority of the others (so a new team cannot be
        mistaken for it), and no other robot is a learner or fresh (one loss at a time: at most N - majority)."""
        commit = self.disk[r].load().hard_state.commit
        majority = len(self.team) // 2 + 1
        learners = self.learners() - {r}
        if commit < 1 or len(learners) >= len(self.team) - majority:
            return False
        held = sum(1 for o in self.team if o != r and o not in learners
                   and max(self.disk[o].load().hard_state.commit, 0) >= commit)
        return held >= majority

    def _crash(self, r: str, why: str, down: int | None = None) -> None:
        del self.up[r]
        self.down[r] = self.now + (down if down is not None else self.rng.randint(*self.cfg.faults.down_steps))
        self.trace.append(f"{self.now}: crash {r} ({why})")

    def _restart(self, r: str, keep_disk: bool) -> None:
        self.lives[r] += 1
        if not keep_disk:
            self.disk[r] = self._new_storage(r, self.lives[r])  # (empty: it becomes a learner by the protocol)
        del self.down[r]
        self.up[r] = self._start(r)
        how = "with its disk" if keep_disk else "WITHOUT its disk"
        self.trace.append(f"{self.now}: restart {r} {how}")

    def _process(self, rep: Replica, faulty: bool) -> None:
        msgs, outcomes = rep.process()
        applied = rep.last_applied
        if outcomes:
            self.violations += self.check.applied(rep.id, outcomes, [e.command for e in applied])
        if faulty and self.rng.random() < self.cfg.faults.crash_after_save:
            self._crash(rep.id, "after its save, before sending")
            return
        for m in msgs:
            self._send(m, faulty)
        if faulty and self.rng.random() < self.cfg.faults.crash_after_vote \
                and any(isinstance(m, VoteResponse) and m.granted and not m.pre for m in msgs):
            self._crash(rep.id, "right after it voted", down=self.rng.randint(1, 3))

    def _send(self, m: Message, faulty: bool) -> None:
        f = self.cfg.faults
        copies = 1
        if faulty:
            if self.rng.random() < f.drop:
                return
            if self.rng.random() < f.duplicate:
                copies = 2
        for _ in range(copies):
            delay = 1 + (self.rng.randint(1, f.max_delay) if faulty and self.rng.random() < f.delay else 0)
            self.order += 1
            self.net.append((self.now + delay, self.order, m))
        if len(self.history) < 400:
            self.history.append(m)
        else:
            self.history[self.rng.randrange(400)] = m

    def _deliver(self, m: Message) -> None:
        rep = self.up.get(m.dst)
        if rep is None or (self.side is not None and self.side[m.src] != self.side[m.dst]) \
                or (m.src, m.dst) in self.cuts:
            return
        if self.rng.random() < self.cfg.wire:
            m = message_from_dict(m.to_dict(), self.team)  # through the wire form, as the node will
        rep.step(m)
        self._process(rep, self.faulty)

    # ------------------------------------------------------------------------------------------ faults
    def _faults(self) -> None:
        f = self.cfg.faults
        if self.side is None and self.rng.random() < f.partition:
            cut = set(self.rng.sample(self.team, self.rng.randint(1, len(self.team) - 1)))
            self.side = {r: int(r in cut) for r in self.team}
            self.heal_at = self.now + self.rng.randint(*f.partition_steps)
            self.trace.append(f"{self.now}: partition {sorted(cut)} | {sorted(set(self.team) - cut)}")
        elif self.side is not None and self.now >= self.heal_at:
            self.side = None
            self.trace.append(f"{self.now}: partition healed")
        for link, at in list(self.cuts.items()):
            if self.now >= at:
                del self.cuts[link]
                self.trace.append(f"{self.now}: link {link[0]} -> {link[1]} healed")
        if self.rng.random() < f.link_cut:
            src, dst = self.rng.sample(self.team, 2)
            self.cuts[(src, dst)] = self.now + self.rng.randint(*f.partition_steps)
            self.trace.append(f"{self.now}: link {src} -> {dst} cut (one way)")
        for r in list(self.up):
            if self.rng.random() < f.crash:
                self._crash(r, "at a step")
        for r, at in list(self.down.items()):
            if self.now >= at:
                lose = self.rng.random() < f.lose_disk and self.may_lose_disk(r)
                self._restart(r, keep_disk=not lose)
        if self.rng.random() < f.hostile:
            self._hostile()

    def _hostile(self) -> None:
        """Mangled bytes must be refused with ConsensusError; an old genuine message is replayed as it was."""
        if not self.history:
            return
        m = self.rng.choice(self.history)
        if self.rng.random() < 0.5:
            self.order += 1
            self.net.append((self.now + 1, self.order, m))
            self.replayed += 1
            return
        d: dict[str, Any] = m.to_dict()
        key = self.rng.choice(sorted(d))
        d[key] = self.rng.choice([None, -1, 2**70, "x" * 300, [], [{}] * 100, {"kind": "noop"}, 1.5, True])
        try:
            message_from_dict(d, self.team)
        except ConsensusError:
            self.refused += 1
            return
        except Exception as exc:  # anything else is a bug: a node would crash on it
            self.violations.append(f"hostile message: {type(exc).__name__}: {exc} for {str(d)[:200]}")

    # ------------------------------------------------------------------------------------------ workload
    def _propose(self, cmd: Command) -> bool:
        if not self.up:
            return False
        rep = self.up[self.rng.choice(sorted(self.up))]
        res = rep.propose(cmd)
        if not res.accepted and res.reason.startswith("not leader, leader is "):
            other = self.up.get(res.reason.rsplit(" ", 1)[1])
            if other is not None:
                rep, res = other, other.propose(cmd)
        if res.accepted:
            self.trace.append(f"{self.now}: {rep.id} (term {res.term}) accepted {cmd.kind} at {res.index}")
            self._process(rep, self.faulty)
        return res.accepted

    # ------------------------------------------------------------------------------------------ run
    def step(self) -> None:
        self.now += 1
        if self.faulty:
            self._faults()
        for r in sorted(self.up):
            self.acc[r] += self.rate[r]
            while self.acc[r] >= 1.0 and r in self.up:
                self.acc[r] -= 1.0
                rep = self.up[r]
                was = rep.node.role
                rep.tick()
                self._process(rep, self.faulty)
                if r in self.up and rep.node.role == LEADER and was != LEADER:
                    self.trace.append(f"{self.now}: {r} leader of term {rep.node.term}")
        due = [x for x in self.net if x[0] <= self.now]
        self.net = [x for x in self.net if x[0] > self.now]
        if self.faulty:
            self.rng.shuffle(due)  # reorder
        else:
            due.sort(key=lambda x: x[1])
        for _, _, m in due:
            self._deliver(m)
        if self.faulty and self.rng.random() < self.cfg.propose:
            self._propose(workload(self.rng, self.tasks, self.team))
        self.violations += self.check.check(self.up.values())

    def run(self) -> Result:
        self.faulty = True
        for _ in range(self.cfg.steps):
            self.step()
            if self.violations:
                return self._result()
        self.faulty = False
        self.side = None
        self.cuts.clear()
        for r in list(self.down):
            self._restart(r, keep_disk=True)
        self.trace.append(f"{self.now}: faults stop")
        start, marker, done = self.now, AdmitTask.of("liveness", "liveness", ("F(done)",)), False
        proposed_at = None
        while self.now - start < self.cfg.settle and not self.violations:
            self.step()
            if proposed_at is None or self.now - proposed_at >= 4 * self.raft.election_ticks:
                if self._propose(marker):  # (again if it was lost with a leader: the copy is a duplicate)
                    proposed_at = self.now
            tops = {rep.ledger.applied for rep in self.up.values()}
            if len(tops) == 1 and all(rep.ledger.task("liveness") is not None for rep in self.up.values()):
                done = True
                self.settled_in = self.now - start
                break
        if not self.violations:
            fps = {rep.ledger.fingerprint() for rep in self.up.values()}
            if not done:
                self.violations.append(f"liveness: the marker proposal did not commit and apply everywhere within "
                                       f"{self.cfg.settle} steps after the faults stopped (applied: "
                                       + ", ".join(f"{r.id} {r.ledger.applied}" for r in self.up.values()) + ")")
            elif len(fps) != 1:
                self.violations.append("state machine safety: ledgers differ after settling")
        return self._result()

    def _result(self) -> Result:
        return Result(self.seed, self.violations, self.trace, self.check.top, self.now, self.settled_in)


def run_seed(seed: int, cfg: SimConfig | None = None) -> Result:
    return Sim(seed, cfg).run()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m taskupdate_ros.consensus.simulate", description=__doc__)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trace", action="store_true", help="print the trace even when every invariant held")
    a = p.parse_args(argv)
    res = run_seed(a.seed)
    if not res.ok or a.trace:
        print("\n".join(res.trace))
    for v in res.violations:
        print(f"VIOLATION (seed {a.seed}, step {res.steps}): {v}")
    print(f"seed {a.seed}: {'ok' if res.ok else 'FAILED'}, {res.committed} entries committed in {res.steps} steps")
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
