"""The invariants of docs/PROTOCOL.md, checked over a set of replicas after every step of the simulator."""

from __future__ import annotations

from collections.abc import Iterable

from taskupdate_ros.consensus.commands import Command, DeclareLost, Reallocate, Resume
from taskupdate_ros.consensus.ledger import Outcome
from taskupdate_ros.consensus.raft import LEADER
from taskupdate_ros.consensus.replica import Replica


class Checker:
    """What the team has done so far, as far as safety goes; :meth:`check` returns the violations found."""

    def __init__(self, team: tuple[str, ...] | None = None) -> None:
        self.team = team  # the voters (None: any robot named counts as one of the team)
        self.leaders: dict[int, str] = {}  # term -> its leader
        self.entries: dict[tuple[int, int], Command] = {}  # (index, term) -> the entry any log held there
        self.committed: dict[int, tuple[int, Command, int]] = {}  # index -> (term, command, max term then)
        self.outcomes: dict[int, Outcome] = {}  # index -> the outcome of applying it
        self.allocated: dict[str, int] = {}  # task id -> the index of its committed allocation
        self.applied_cmds: dict[int, Command] = {}  # index -> the command applied there (by the first robot)
        self.top = 0  # the highest committed index seen
        # (robot, boot) -> (index, kind) of the first Resume or DeclareLost of that boot in the log: it decides
        self.boot_decided: dict[tuple[str, str], tuple[int, str]] = {}

    def check(self, replicas: Iterable[Replica]) -> list[str]:
        out: list[str] = []
        reps = list(replicas)
        max_term = max((r.node.term for r in reps), default=0)
        for r in reps:
            n, log = r.node, r.node.log
            if n.role == LEADER:
                other = self.leaders.setdefault(n.term, n.id)
                if other != n.id:
                    out.append(f"election safety: {other} and {n.id} are both leaders of term {n.term}")
            for e in log.entries:
                seen = self.entries.setdefault((e.index, e.term), e.command)
                if seen is not e.command and seen != e.command:
                    out.append(f"log matching: {n.id} holds {e.command} at index {e.index} term {e.term}, "
                               f"another log {seen}")
            for i in range(log.offset + 1, log.committed + 1):
                if i in self.committed:
                    continue
                c = log.entry(i)
                if c is not None:
                    self.committed[i] = (c.term, c.command, max_term)
                    self.top = max(self.top, i)
        for r in reps:
            n = r.node
            if n.role != LEADER:
                continue
            for i in range(n.log.offset + 1, self.top + 1):
                known = self.committed.get(i)
                if known is None:
                    continue
                term, cmd, then = known
                if n.term > then:
                    held = n.log.entry(i)
                    if held is None or held.term != term or held.command != cmd:
                        out.append(f"leader completeness: leader {n.id} of term {n.term} lacks committed "
                                   f"entry {i} (term {term})")
        return out

    def applied(self, robot: str, outcomes: list[Outcome], commands: list[Command]) -> list[str]:
        """Outcomes a robot just applied: the same at each index on every robot, one allocation per task."""
        out: list[str] = []
        for o, c in zip(outcomes, commands, strict=True):
            first_cmd = self.applied_cmds.setdefault(o.index, c)
            if first_cmd is not c and first_cmd != c:
                out.append(f"state machine safety: {robot} applied {c} at {o.index}, another robot {first_cmd}")
            seen = self.outcomes.setdefault(o.index, o)
            if seen != o:
                out.append(f"state machine safety: {robot} got {o} at {o.index}, another robot {seen}")
            if o.status == "allocated" and o.task_id is not None:
                first = self.allocated.setdefault(o.task_id, o.index)
                if first != o.index:
                    out.append(f"one allocation per task: {o.task_id} allocated at {first} and {o.index}")
            out += self._resume_or_lost(robot, o, c)
        return out

    def _resume_or_lost(self, robot: str, o: Outcome, c: Command) -> list[str]:
        """docs/PROTOCOL.md, "Resume": of ``Resume(r, b)`` and ``DeclareLost(r, b)`` the first in the log wins: it
        takes effect (``resumed`` / ``lost``), any later one for that boot does not, and the sub-tasks of a resumed
        boot are never re-allocated.  (An index is first applied by some robot before any robot applies a later
        one, so the first entry of a boot is seen first.)"""
        if isinstance(c, Reallocate):
            first = self.boot_decided.get((c.robot, c.boot))
            if first is not None and first[1] == Resume.kind and o.status == "admitted":
                return [f"resume first wins: {robot} re-allocated {c.robot} (boot {c.boot})'s sub-tasks at {o.index} "
                        f"({c.task_id}), resumed at {first[0]}"]
            return []
        if not isinstance(c, Resume | DeclareLost) or (self.team is not None and c.robot not in self.team):
            return []
        effect = "resumed" if isinstance(c, Resume) else "lost"
        at, kind = self.boot_decided.setdefault((c.robot, c.boot), (o.index, c.kind))
        if at == o.index and o.status != effect:
            return [f"resume first wins: {robot} applied the first {c.kind} of {c.robot} (boot {c.boot}) at "
                    f"{o.index} as {o.status}, not {effect} ({o.reason})"]
        if at != o.index and o.status in ("resumed", "lost"):
            return [f"resume first wins: {robot} applied {c.kind} of {c.robot} (boot {c.boot}) at {o.index} as "
                    f"{o.status}, after the {kind} at {at}"]
        return []
