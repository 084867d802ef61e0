"""This robot's tasks through their life: received, queued, tables computed, allocated, executed.

The :class:`TaskRunner` owns the robot's side of each task (the planner, the queue, the behaviour the
robot executes); the node feeds it the new_task and allocation messages and the token protocol its turns.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from taskupdate_ros.allocation import Allocation
from taskupdate_ros.allocation.result import AllocationError
from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.nodes.events import finite_or_none
from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.planner import Planner
from taskupdate_ros.nodes.recovery import Ledger
from taskupdate_ros.nodes.task_state import RobotStatus
from taskupdate_ros.nodes.tasks import TaskBook, TaskRecord, TaskState
from taskupdate_ros.nodes.token_protocol import TokenProtocol
from taskupdate_ros.tables import RobotTables

Worker = Callable[[Callable[[], Any], Callable[[Any, "BaseException | None"], None]], None]


class TaskRunner:
    def __init__(self, planner: Planner, mode: str, book: TaskBook, ledger: Ledger, members: Membership,
                 tokens: TokenProtocol, *, clock: Callable[[], float], worker: Worker, event: Callable[..., None],
                 on_error: Callable[[str, BaseException], None], publish_state: Callable[[], None],
                 wait_at_step: int | None = None) -> None:
        self.planner = planner
        self.robot_id = planner.robot_id
        self.mode = mode
        self.book = book
        self.ledger = ledger
        self.members = members
        self.boot = members.boot
        self.tokens = tokens
        self.clock = clock
        self.worker = worker
        self.event = event
        self.on_error = on_error
        self.publish_state = publish_state
        self.wait_at_step = wait_at_step  # hold (status "waiting") after that many steps until a task arrives
        self._status = RobotStatus.EXECUTING  # the heartbeat's status: written only through set_status
        self.may_start: Callable[[], bool] = lambda: True  # (the committed log: not while it replays the disk)
        # sub-tasks of an allocation it has no behaviour for: True if handled (a resumed share: nodes/resume.py)
        self.on_unexecutable: Callable[[TaskRecord, list[int]], bool] = lambda rec, mine: False
        # tables as computed -> as used and published (cancellation.mask_tables: cancelled sub-tasks infeasible)
        self.adjust_tables: Callable[[TaskRecord, RobotTables], RobotTables] = lambda rec, tables: tables
        self.current_task_of_behaviour: str | None = None
        self.last_prefix_complete = False

    @property
    def status(self) -> RobotStatus:
        """The robot's status as its heartbeat reports it (a str Enum: compares equal to its wire string)."""
        return self._status

    def set_status(self, status: RobotStatus) -> None:
        """The one writer of the robot's status (the runner's own turns, the node's tick, a cancellation)."""
        self._status = RobotStatus(status)

    def is_running(self) -> bool:
        """The robot executes its behaviour (executing or cycling): its plan advances."""
        return self._status in (RobotStatus.EXECUTING, RobotStatus.CYCLING)

    def is_done(self, task_id: str) -> bool:
        """Nothing is left to decide about ``task_id`` here: allocated, or unusable for this robot."""
        rec = self.book.get(task_id)
        return rec is not None and (rec.allocation is not None or rec.state in (TaskState.DONE, TaskState.REJECTED))

    def on_new_task(self, msg: dict[str, Any], text: str | None, seq: int | None = None,
                    quiet: bool = False) -> None:
        """A task delivered by the task order (``seq``: its place in the team's sequence); ``quiet``: one this
        robot knew before it started (its committed log on disk): no ``task_received`` report, and the queue is not
        started here (the entries of the log applied with it may hold its allocation)."""
        tid = msg["task_id"]
        early = self.book.get(tid)
        if early is not None and early.state != TaskState.UNKNOWN:
            early.keep_text(text)
            return  # a duplicate, or the transient-local replay of a task we know
        now = self.clock()
        rec = TaskRecord(tid, list(msg["subtasks"]), float(msg["stamp"]), msg["sender"], msg.get("mode", self.mode),
                         seq=seq, received_at=now, new_task_text=text)
        rec.token.progressed(now)
        if msg.get("origin") is not None:
            self._note_origin(rec, msg["origin"])
        if early is not None:  # a token for it came first
            rec.token.inherit(early.token)
        self.book.add(rec)
        try:
            self.planner.check_task(rec.subtasks)
        except TaskUpdateError as exc:
            rec.reject()
            self.event("task_rejected", f"task {tid} rejected: {exc}", "warning", task_id=tid)
            return
        except Exception as exc:  # a planner bug: reported; the task keeps its place in the order (synthesis
            self.on_error(f"checking task {tid}", exc)  # decides what this robot can take), so nothing blocks
        self.book.enqueue(tid)
        busy = self.book.current
        if not quiet:
            self.event("task_received", f"{self.robot_id} received task {tid} ({len(rec.subtasks)} sub-tasks)"
                       + (f", queued behind {busy}" if busy else ""), task_id=tid, queued=busy is not None)
            if busy is not None and getattr(self.planner, "price_ahead", None) is not None:
                self.planner.price_ahead(rec.subtasks)  # type: ignore[attr-defined]  # nodes/price_ahead.py
        if busy is not None and rec.token.held is not None:  # its token came first and is waiting for me
            self.maybe_preempt(rec)
        if not quiet:  # (a task known from before: its committed allocation, if any, comes next; the watchdog
            self.start_next()  # starts the queue at its next tick)

    def _note_origin(self, rec: TaskRecord, origin: dict[str, Any]) -> None:
        """``rec`` re-allocates sub-tasks of ``origin``'s robot: they are revoked from it.  Handed back by me
        (``returned``, nodes/handback.py): my behaviour dropped them already, from where I really am."""
        rec.note_origin(origin)
        self.ledger.revoke(origin)
        if origin["robot"] == self.robot_id and not origin.get("returned"):
            self._drop_revoked(origin["task_id"])

    def returned_by_me(self, rec: TaskRecord) -> bool:
        """``rec`` is made of sub-tasks I handed back: the team re-allocates them without me."""
        return bool(rec.origin and rec.origin.get("returned") and rec.origin.get("robot") == self.robot_id)

    def _decline(self, rec: TaskRecord) -> None:
        """My turn on a task of sub-tasks I handed back: taken without pricing them (I keep executing)."""
        self.book.price(rec.task_id)
        rec.decline(f"handed back by {self.robot_id}")
        self.event("return_declined", f"{self.robot_id} takes no sub-task of {rec.task_id}: it handed them back; "
                   "the others price them", task_id=rec.task_id)
        if rec.allocation is not None:
            self._apply_allocation(rec)
            return
        self.tokens.maybe_start(rec)
        self.tokens.take_turn(rec)

    def start_next(self) -> None:
        if not self.may_start():
            return
        while self.book.current is None and self.book.queue:
            head = self.book.records[self.book.queue[0]]
            if (self.members.local_stamp(head.sender, head.injected_at) < self.boot
                    and not self.members.up_for_grace()):
                return  # a replay of a task older than me: wait for its allocation's replay first (watchdog)
            rec = self.book.pop_head()
            if rec.allocation is not None and not self.mine(rec):
                rec.finish("allocated before its turn, nothing for me")  # nothing to do
                continue
            # (allocated with sub-tasks for us: a restarted robot catching up computes its behaviour for them)
            if self.returned_by_me(rec):
                self._decline(rec)
                continue
            self.book.price(rec.task_id)
            self.wait_at_step = None  # the awaited task is here
            rec.start_computing()
            self.set_status(RobotStatus.REPLANNING)
            self._compute(rec, self.planner.snapshot())

    def _compute(self, rec: TaskRecord, snapshot: Any) -> None:
        def job() -> RobotTables:
            t0 = time.perf_counter()
            try:
                return self.planner.compute_tables(snapshot, rec.subtasks)
            finally:
                rec.timed(time.perf_counter() - t0)

        def done(result: Any, err: BaseException | None, gen: int = rec.gen) -> None:
            try:
                self.on_tables(rec.task_id, result, err, gen)
            except Exception as exc:
                self.on_error(f"adopting the tables of {rec.task_id}", exc)

        self.worker(job, done)

    def on_tables(self, tid: str, tables: RobotTables | None, err: BaseException | None, gen: int) -> None:
        rec = self.book.get(tid)
        if rec is None or rec.state != TaskState.COMPUTING or gen != rec.gen:
            return
        m = len(rec.subtasks)
        if err is not None or tables is None or tables.m != m:
            rec.priced(None)
            self.event("synthesis_failed", f"{self.robot_id} could not compute tables for {tid}: {err!r}; "
                       "it passes the token without taking a sub-task and keeps its behaviour", "error", task_id=tid)
        else:
            tables = self.adjust_tables(rec, tables)
            rec.priced(tables)
            for j, why in sorted(getattr(tables, "failures", {}).items()):
                rec.infeasible(j, why)
                self.event("subtask_over_budget", f"{self.robot_id}: {why}: infeasible for it in {tid}", "warning",
                           task_id=tid, subtask=j, reason=why)
            feasible = [j for j in range(m) if tables.zeta[j]]
            if rec.resumed is not None:  # (an earlier life's share re-planned from here: never priced again)
                self.event("share_replanned", f"{self.robot_id} re-planned its resumed sub-tasks {rec.resumed} of "
                           f"{tid} from where it is, in {rec.compute_seconds:.2f} s", task_id=tid,
                           assigned=list(rec.resumed), compute_s=round(rec.compute_seconds, 4))
            else:
                self.event("tables_ready", f"{self.robot_id} tables ready for {tid} in {rec.compute_seconds:.2f} s: "
                           f"can do {feasible}", task_id=tid, zeta=list(tables.zeta), costs=tables.costs_json(),
                           compute_s=round(rec.compute_seconds, 4),
                           priced_ahead=bool(getattr(tables, "priced_ahead", False)))
        if rec.allocation is not None:
            self._apply_allocation(rec)
            return
        self.tokens.maybe_start(rec)
        self.tokens.take_turn(rec)

    def maybe_preempt(self, rec: TaskRecord) -> None:
        """A token for a queued task while my current task has no token yet: the team started that one first.

        Robots can receive two tasks in different orders; the order the tokens start in is the one that
        counts, so my current task goes back to the queue (its tables are recomputed after this one)."""
        cur = self.book.current_record()
        if cur is None or cur.token.in_flight() or cur.allocation is not None:
            return
        self.event("task_preempted", f"{self.robot_id} sets {cur.task_id} aside: the token of {rec.task_id} "
                   "is already travelling", task_id=cur.task_id, by=rec.task_id)
        cur.set_aside()
        self.book.release(cur.task_id)
        self.book.put_first(rec.task_id, cur.task_id)
        self.start_next()

    def retry_pending(self) -> None:
        """Progress that depends on liveness: a task whose first robot just became known, etc."""
        rec = self.book.current_record()
        if rec is not None and rec.state == TaskState.READY and not rec.token.turn_taken and rec.token.held is None:
            self.tokens.maybe_start(rec)
            self.tokens.take_turn(rec)

    # ------------------------------------------------------------------------------------------ allocation
    def on_allocation(self, msg: dict[str, Any], text: str | None) -> None:
        tid = msg["task_id"]
        try:
            Allocation.from_json(msg)  # consistency of alpha / assignments / unassigned
        except AllocationError as exc:
            raise MessageError(f"inconsistent allocation: {exc}") from None
        rec = self.book.get(tid)
        if rec is None or rec.state == TaskState.UNKNOWN:
            early = rec
            rec = TaskRecord(tid, list(msg.get("subtasks", [])), float(msg.get("injected_at", 0)), "?", msg["mode"],
                             TaskState.DONE)
            if early is not None:
                rec.token.inherit(early.token, held=False)
            self.book.add(rec)
            if msg.get("origin"):
                self._note_origin(rec, msg["origin"])
        if not rec.adopt_allocation(msg, text, self.clock()):
            return  # exactly one allocation per task_id: later copies are ignored
        if not rec.token.turn_taken and rec.state != TaskState.REJECTED and not rec.inherited:  # late, lost, cut off
            self.event("caught_up", f"{self.robot_id} learned the allocation of {tid} (made without its turn); "
                       f"its sub-tasks: {self.mine(rec)}", task_id=tid, assigned=self.mine(rec))
        if rec.state == TaskState.READY:
            self._apply_allocation(rec)
        elif self.book.dequeue(tid):
            rec.finish("allocated while queued")
        # state COMPUTING: applied when the tables arrive (_on_tables)

    def mine(self, rec: TaskRecord) -> list[int]:
        if rec.allocation is not None and rec.resumed is not None:  # an earlier life's share, resumed (nodes/resume.py)
            return sorted(set(rec.resumed) - self.ledger.revoked_from(rec.task_id, self.robot_id))
        if rec.allocation is None or rec.inherited:
            return []
        if rec.inherited is None and self.members.local_stamp(rec.allocation.get("sender"),
                                                              rec.allocation_stamp) < self.boot:
            # allocated before this process started: the sub-tasks were my previous life's; the coordinator
            # re-allocates those it had not finished (it saw my restart), among the live robots, me included
            return []
        gone = self.ledger.revoked_from(rec.task_id, self.robot_id)
        return sorted(set(rec.allocation["assignments"].get(self.robot_id, [])) - gone)

    def _apply_allocation(self, rec: TaskRecord) -> None:
        assert rec.allocation is not None
        mine = self.mine(rec)
        rec.finish("allocation applied")
        can = getattr(self.planner, "can_execute", None)
        if rec.tables is not None and mine and can is not None and not can(rec.tables, mine):
            # (adopted before my tables were ready; the robots that checked it had only my signed costs; or a
            # resumed share infeasible from where the robot is now: handed back, nodes/resume.py)
            if not self.on_unexecutable(rec, mine):
                self.event("allocation_unexecutable", f"{self.robot_id} has no behaviour for sub-tasks {mine} of "
                           f"{rec.task_id} that the allocation gives it: it keeps its current behaviour", "error",
                           task_id=rec.task_id, assigned=mine)
        elif rec.tables is not None and self.robot_id in rec.allocation["assignments"]:
            try:
                self.planner.switch_to(rec.tables, mine, rec.subtasks)
                self.current_task_of_behaviour = rec.task_id
                self.last_prefix_complete = False
                self.event("behaviour_switched", f"{self.robot_id} switched to its behaviour for {rec.task_id}: "
                           f"sub-tasks {mine}", task_id=rec.task_id, assigned=mine,
                           cost=finite_or_none(rec.tables.cost(mine)))
            except Exception as exc:
                self.on_error(f"switching behaviour for {rec.task_id}", exc)
        self.set_status(RobotStatus.EXECUTING)
        self.book.release(rec.task_id)
        self.publish_state()
        self.start_next()

    def _drop_revoked(self, task_id: str) -> None:
        """Sub-tasks of mine were re-allocated while I was lost: stop doing them if I still do."""
        rec = self.book.get(task_id)
        if rec is None or rec.allocation is None or rec.state != TaskState.DONE:
            return
        if self.current_task_of_behaviour != task_id or rec.tables is None:
            return
        mine = self.mine(rec)
        try:
            self.planner.switch_to(rec.tables, mine, rec.subtasks)
        except Exception as exc:
            self.on_error(f"dropping re-allocated sub-tasks of {task_id}", exc)
            return
        self.last_prefix_complete = False
        self.event("subtasks_revoked", f"{self.robot_id} drops sub-tasks of {task_id} re-allocated while it was "
                   f"lost; keeps {mine}", "warning", task_id=task_id, assigned=mine)
