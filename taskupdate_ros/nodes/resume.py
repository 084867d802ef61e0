"""A robot restarted with its disk resumes its earlier boot's share of the committed allocations (docs/PROTOCOL.md,
"Resume"): the behaviour state it keeps (:mod:`~taskupdate_ros.nodes.behaviour_store`), its claim, and the leader's
side of the decision.

* **Kept.**  Every step, the robot's share (each committed allocation it holds sub-tasks of, less those moved or
  cancelled), which of them are satisfied on its executed word, the task of the behaviour it executes, and up to
  which ``seq`` a completed prefix met every share: written when it changed (one transaction), with the boot whose
  share it is.
* **Claim.**  A new process that finds an earlier boot in its store claims it in every heartbeat (``resume``:
  ``{"boot", "decided": false}``) until its log decides.  It executes nothing of that share before then.
* **Decision.**  The log's leader proposes ``Resume(robot, boot, new_boot)`` for a claim it hears (its own
  included), and never ``DeclareLost`` for a restart of a robot that claims or whose current boot resumed; the
  ledger decides the race with a ``DeclareLost`` of that boot (the first in the log wins: a boot resumed is
  never declared lost, one declared lost is never resumed).
* **Resumed.**  Once ``Resume`` is committed for this process's boot, the share it resumes is read from the
  ledger (the authority: what the store had not written yet is not lost): every sub-task the committed allocation
  gives it, not moved, not cancelled, of a task with no ``DeclareLost`` of this robot after its allocation (that
  declaration entitles a re-allocation), of ``seq`` above ``done_upto``, less what the store records satisfied.
  Each such task is re-planned from the state the robot is in now (its tables computed from the planner's
  snapshot, then its behaviour switched, as a robot catching up with an allocation does: nodes/task_runner.py),
  and the heartbeat says so (``decided: true, resumed: true, tasks``).  Refused (the boot was declared lost
  first): the share is the team's; the robot holds none of it.
"""

from __future__ import annotations

import math
from typing import Any

from taskupdate_ros.consensus import Resume
from taskupdate_ros.consensus.ledger import ALLOCATED
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes.behaviour_store import BehaviourStore, Saved, Share
from taskupdate_ros.nodes.handback import return_id
from taskupdate_ros.nodes.tasks import TaskState

MAX_CLAIMS = 256  # resume claims the leader remembers proposing (each a retry timer)
RETRY_FACTOR = 2.0  # a Resume not committed after this many token_retry periods is proposed again


class Resumption:
    """One robot node's behaviour state on disk and its resume claim (``store`` None: no state_dir, nothing kept)."""

    def __init__(self, node: Any, store: BehaviourStore | None) -> None:
        self.node = node
        self.store = store
        self.boot = str(node.boot)
        self.claim: str | None = None  # the earlier boot whose share this process claims, until decided
        self.resumed: bool | None = None  # None: nothing claimed or not decided yet
        self.tasks: list[str] = []  # the tasks resumed
        self.saved = Saved()
        self.proposed: dict[tuple[str, str], float] = {}  # the leader: claim -> when proposed
        node.runner.on_unexecutable = self._hand_back
        if store is None:
            return
        self.saved = store.load()
        if self.saved.boot is not None and self.saved.boot != self.boot:
            self.claim = self.saved.boot
        else:
            self._write(Saved(self.boot))

    # ------------------------------------------------------------------------------------------ heartbeat
    def heartbeat(self) -> dict[str, Any]:
        """The heartbeat's ``resume`` field (none without a claim)."""
        if self.claim is None:
            return {}
        if self.resumed is None:
            return {"resume": {"boot": self.claim, "decided": False}}
        return {"resume": {"boot": self.claim, "decided": True, "resumed": self.resumed, "tasks": self.tasks[-64:]}}

    # ------------------------------------------------------------------------------------------ every step
    def tick(self) -> None:
        node = self.node
        if self.claim is not None and self.resumed is None:
            self._follow_decision()
        if node.order.leader:
            self._propose_claims()
        if self.store is not None and (self.claim is None or self.resumed is not None):
            self._write(self._current())

    def _follow_decision(self) -> None:
        led = self.node.order.ledger
        me = self.node.robot_id
        seen: set[str] = set()
        while self.claim is not None and (me, self.claim) in led.resumed and self.claim not in seen:
            seen.add(self.claim)
            at, new = led.resumed[(me, self.claim)]
            if new == self.boot:
                self._resume(at)
                return
            self.claim = new  # a life between (its claim committed, then it died before writing): its share now
        if self.claim is not None and (me, self.claim) in led.lost:
            self.resumed = False
            self.node.event("share_reallocated", f"{me}'s earlier boot {self.claim} was declared lost before it "
                            "could resume: its unfinished sub-tasks are the team's to re-allocate", "warning",
                            robot=me, boot=self.claim)

    def _resume(self, at: int) -> None:
        node = self.node
        led = node.order.ledger
        me = node.robot_id
        mine_lost = [i for (r, _b), i in led.lost.items() if r == me]
        out = []
        for tid, t in led.tasks.items():
            if t.status != ALLOCATED or t.alloc is None or t.index <= self.saved.done_upto:
                continue
            if any(i > t.alloc_index for i in mine_lost):
                continue  # a declaration after its allocation: the team may re-allocate it (not resumed)
            kept = self.saved.shares.get(tid)
            done = set(kept.satisfied) if kept is not None else set()
            held = [j for j, r in enumerate(t.alloc.alpha) if r == me and j not in t.moved and j not in t.cancelled
                    and j not in done]
            rec = node.book.get(tid)
            if not held or rec is None or rec.allocation is None:
                continue
            rec.resume_share(held)
            if rec.state == TaskState.DONE and tid != node.book.current and tid not in node.book.queue:
                rec.requeue_resumed()  # re-planned from where the robot is now (the runner's queue)
                node.book.enqueue(tid)
            out.append((tid, held))
        self.resumed = True
        self.tasks = [tid for tid, _ in out]
        node.event("share_resumed", f"{me} (boot {self.boot}) resumes its earlier boot {self.claim}'s share (the "
                   f"team's log, entry {at}): " + (", ".join(f"{tid} {held}" for tid, held in out) or "nothing left"),
                   robot=me, boot=self.claim, index=at, tasks={tid: held for tid, held in out})
        node.runner.start_next()

    def _hand_back(self, rec: Any, mine: list[int]) -> bool:
        """A resumed share the robot has no behaviour for from where it is now: handed back to the team (a
        ``subtask_return`` request, nodes/handback.py; the log re-allocates it among the others), never held."""
        if rec.resumed is None:
            return False
        node = self.node
        rid = return_id(rec.task_id, node.robot_id, mine)
        reason = "resumed after a restart, infeasible from where the robot is now"
        rec.give_back_share()
        node.event("subtask_returned", f"{node.robot_id} hands its resumed sub-tasks {mine} of {rec.task_id} back to "
                   f"the team ({reason}); re-allocated as {rid} once the team's log commits it", "warning",
                   task_id=rec.task_id, subtasks=mine, reason=reason, return_id=rid, infeasible=True,
                   status="requested")
        node.handback.requests[rid] = (rec.task_id, list(mine), reason, -math.inf)
        node.handback.tick()
        return True

    # ------------------------------------------------------------------------------------------ the leader
    def _propose_claims(self) -> None:
        node = self.node
        led = node.order.ledger
        now = node.t.monotonic()
        retry = RETRY_FACTOR * node.config.token_retry
        claims = [(node.robot_id, self.claim, self.boot)] if self.claim is not None and self.resumed is None else []
        for rid in sorted(node.members.peers):
            info = node.members.info(rid)
            r = info.get("resume")
            if rid != node.robot_id and isinstance(r, dict) and not r.get("decided") and r.get("boot"):
                claims.append((rid, str(r["boot"]), str(info.get("boot"))))
        for rid, boot, new in claims:
            key = (rid, boot)
            if key in led.lost or key in led.resumed or now - self.proposed.get(key, -1e18) < retry:
                continue
            if node.order.node.propose(Resume(rid, boot, new)).accepted:
                self.proposed[key] = now
                while len(self.proposed) > MAX_CLAIMS:
                    self.proposed.pop(next(iter(self.proposed)))

    def spares(self, robot: str) -> bool:
        """The leader must not declare ``robot``'s restart lost: it claims its earlier boot's share, or its current
        boot resumed one (its silence still counts: a lost robot is declared lost by its current boot)."""
        node = self.node
        if robot in node.members.lost:
            return False
        info = node.members.info(robot)
        if isinstance(info.get("resume"), dict) and not info["resume"].get("decided"):
            return True
        boot = str(info.get("boot"))
        return any(r == robot and new == boot for (r, _b), (_i, new) in node.order.ledger.resumed.items())

    # ------------------------------------------------------------------------------------------ the store
    def _current(self) -> Saved:
        """What this process holds now, as it is kept."""
        node = self.node
        run = node.runner
        done_upto = self.saved.done_upto
        cur = run.current_task_of_behaviour
        v = node.planner.view()
        cur_rec = node.book.get(cur) if cur is not None else None
        if v.prefix_complete and cur_rec is not None and cur_rec.seq is not None and v.assigned:
            done_upto = max(done_upto, cur_rec.seq)  # (that behaviour carries every earlier obligation)
        shares = {}
        for tid, rec in node.book.records.items():
            if rec.allocation is None or rec.seq is None or rec.seq <= done_upto:
                continue
            held = run.mine(rec)
            if not held:
                continue
            sat = set(node.cancels.completed.get(tid, set()))
            if tid == cur and v.prefix_complete:
                sat.update(j for j in v.satisfied if isinstance(j, int))
            shares[tid] = Share(tid, rec.seq, tuple(held), tuple(sorted(sat & set(held))))
        return Saved(self.boot, cur, done_upto, shares)

    def _write(self, state: Saved) -> None:
        state, dropped = state.bounded()
        if state == self.saved or self.store is None:
            return
        try:
            self.store.save(state)
        except TaskUpdateError as exc:
            self.node.event("error", f"{self.node.robot_id} cannot keep its behaviour state: {exc}", "error")
            return
        self.saved = state
        if dropped:
            self.node.event("share_forgotten", f"{self.node.robot_id} keeps at most {len(state.shares)} shares: the "
                            f"oldest {[s.task_id for s in dropped][:8]} are no longer resumed after a restart",
                            "warning", tasks=[s.task_id for s in dropped][:64])
