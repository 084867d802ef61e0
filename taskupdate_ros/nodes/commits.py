"""Which allocation the team decided, as a watcher (``watch``, ``inject``, the dashboard) learns it.

An allocation message is a proposal of the token's last holder (nodes/team_log.py; robots mark it ``decided_by:
log``): it counts once a robot's signed ``allocation_committed`` event names it (its holder and stamp), whichever
comes first, or once a robot's heartbeat lists its task as allocated and it is the only proposal heard.  Nothing
counts as it arrives: an unmarked allocation (the sequencer protocol's, gone) counted so, and a thief with a
robot's key made `watch` and `inject --wait` show its forgery as the team's decision while every robot refused it
(test_agree_dds, the stolen robot3 key).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

MAX_TASKS = 4096  # task ids whose proposals or commits a watcher keeps
PER_TASK = 8  # proposals kept per task id


class Commits:
    def __init__(self) -> None:
        self.proposals: OrderedDict[str, list[dict[str, Any]]] = OrderedDict()
        self.decided: OrderedDict[str, tuple[str, float]] = OrderedDict()  # task id -> (holder, stamp)

    def on_allocation(self, msg: dict[str, Any]) -> dict[str, Any] | None:
        """An allocation message: the decided allocation of its task if it is (or already was) known as one."""
        tid = msg["task_id"]
        d = self.decided.get(tid)
        if d is not None and d == (msg["sender"], float(msg["stamp"])):
            return msg
        kept = self.proposals.setdefault(tid, [])
        if len(kept) < PER_TASK:
            kept.append(msg)
        _bound(self.proposals)
        return None

    def on_state(self, state: dict[str, Any]) -> list[dict[str, Any]]:
        """A robot's heartbeat (signed, of a robot of the team): the tasks it lists as ``allocated`` adopted a
        committed allocation; where this watcher heard exactly one proposal for such a task, that is the one (a
        watcher started after the commit's event: ``status``, a dashboard opened later)."""
        out = []
        for tid in state.get("allocated") or []:
            kept = self.proposals.get(tid) if isinstance(tid, str) else None
            if kept is not None and len(kept) == 1 and tid not in self.decided:
                msg = kept[0]
                del self.proposals[tid]
                self.decided[tid] = (msg["sender"], float(msg["stamp"]))
                out.append(msg)
        return out

    def on_event(self, event: dict[str, Any]) -> dict[str, Any] | None:
        """An event: for ``allocation_committed``, the proposal it names, if heard (else kept until it is)."""
        if event.get("kind") != "allocation_committed":
            return None
        det = event.get("details") or {}
        tid, holder, stamp = event.get("task_id"), det.get("holder"), det.get("stamp")
        if not isinstance(tid, str) or not isinstance(holder, str) or not isinstance(stamp, (int, float)):
            return None
        self.decided[tid] = (holder, float(stamp))
        _bound(self.decided)
        for msg in self.proposals.get(tid, []):
            if (msg["sender"], float(msg["stamp"])) == (holder, float(stamp)):
                del self.proposals[tid]
                return msg
        return None


def _bound(d: OrderedDict[str, Any]) -> None:
    while len(d) > MAX_TASKS:
        d.popitem(last=False)
