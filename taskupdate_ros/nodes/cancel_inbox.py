"""An operator's cancel on one robot node (issue 25; moved out of nodes/robot.py, issue 21 item 9).

The cancel message is a proposal to the committed log (:meth:`CancelInbox.on_cancel`); every robot applies what
the log decided, in log order with the allocations (:meth:`CancelInbox.committed` -> :meth:`CancelInbox.acknowledge`
-> nodes/cancellation.py ``apply_cancel``), and acknowledges it with ``task_cancelled`` or ``cancel_refused``
(quietly when it was decided before this process could take part).  :meth:`CancelInbox.complete_finished` runs
once per step: cancelled sub-tasks deferred while a task was priced are dropped, finite sub-tasks the executed
word satisfies for good are reported complete.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from taskupdate_ros.consensus import Cancel, Outcome
from taskupdate_ros.nodes import cancellation

if TYPE_CHECKING:
    from taskupdate_ros.nodes.robot import RobotNode


class CancelInbox:
    """Cancels of one robot node: offered to its log, applied and acknowledged once the log decides them."""

    def __init__(self, node: RobotNode) -> None:
        self.node = node

    def on_cancel(self, msg: dict[str, Any], text: str | None) -> None:
        """An operator's cancel (the codec admits only operators): a proposal to the committed log, applied by
        every robot once the log decides it (:meth:`committed`) and acknowledged with task_cancelled or
        cancel_refused."""
        node = self.node
        node.order.offer_cancel(Cancel(msg["task_id"], msg["sender"], tuple(sorted(msg.get("subtasks") or ())),
                                       msg["cancel_id"]))

    def committed(self, c: Cancel, out: Outcome, inherited: bool) -> None:
        """The log decided an operator's cancel: applied here (quietly when it was decided before this process
        could take part), or refused with the log's reason (the task is not that operator's, finished...)."""
        node = self.node
        if out.status != "cancelled":
            if not inherited:
                node.event("cancel_refused", f"{node.robot_id} refused to cancel {c.task_id}: {out.reason}", "warning",
                           task_id=c.task_id, cancel_id=c.cancel_id, operator=c.operator,
                           reason=cancellation.refusal_code(out.reason), detail=out.reason, decided_by="log")
            return
        subs = cancellation.committed_subtasks(out.reason)
        if inherited:
            try:
                self.apply(c.task_id, subs)
            except Exception as exc:
                node._internal_error(f"re-applying the cancel of {c.task_id}", exc)
            return
        self.acknowledge(c.task_id, subs, c.cancel_id, c.operator)

    def acknowledge(self, task_id: str, subtasks: list[int] | None, cancel_id: str, operator: str) -> None:
        node = self.node
        out = cancellation.apply_cancel(node, task_id, subtasks)
        msg = {"cancel_id": cancel_id, "sender": operator}
        if out.status == "cancelled":
            node.event("task_cancelled", f"{node.robot_id} cancelled {out.task_id} sub-tasks {out.subtasks} "
                       f"({out.state}): dropped {out.dropped}, cost {out.cost_before} -> {out.cost_after}",
                       task_id=out.task_id, cancel_id=msg["cancel_id"], operator=msg["sender"], **out.details())
        else:
            node.event("cancel_refused", f"{node.robot_id} refused to cancel {out.task_id}: {out.detail}", "warning",
                       task_id=out.task_id, cancel_id=msg["cancel_id"], operator=msg["sender"], **out.details())
        node.heartbeats.publish()  # (after the acknowledgement: a watcher sees the answer no later than the state)

    def apply(self, task_id: str, subtasks: list[int] | None) -> cancellation.CancelOutcome:
        """Withdraw ``task_id`` (``subtasks``: only those; None: all) on this robot (nodes/cancellation.py)."""
        node = self.node
        out = cancellation.apply_cancel(node, task_id, subtasks)
        node.heartbeats.publish()
        return out

    def complete_finished(self) -> None:
        """Cancelled sub-tasks deferred while a task was priced are dropped; finite sub-tasks the executed word
        satisfies for good are complete: reported, no longer planned for."""
        node = self.node
        try:
            for tid, subs, before, after in cancellation.apply_deferred(node):
                node.event("cancel_applied", f"{node.robot_id} dropped the cancelled sub-tasks {subs} of {tid} from "
                           f"its behaviour (deferred while a task was priced): cost {before} -> {after}", task_id=tid,
                           subtasks=subs, cost_before=before, cost_after=after)
            for tid, j, before, after in cancellation.complete_finished(node):
                node.event("subtask_complete", f"{node.robot_id} completed sub-task {j} of {tid}: satisfied by the "
                           f"executed word whatever follows; remaining cost {before} -> {after}", task_id=tid,
                           subtask=j, cost_before=before, cost_after=after)
        except Exception as exc:
            node._internal_error("checking completed sub-tasks", exc)
