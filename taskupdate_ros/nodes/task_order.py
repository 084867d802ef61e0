"""The team's agreed task sequence: admission control, one sequencer, a replicated log, fetch of what was missed.

Every robot hears every ``new_task``, but under a flood each hears a different subset and in a different
order, so the order in which the team runs tasks is decided by one robot, the **sequencer**, and
replicated to all (docs/RELIABILITY.md, "Task admission and order"):

* **Intake.**  A new_task goes into every robot's ``pending`` buffer (bounded); only the sequencer acts on
  it.  A task_id already in the log or rejected is a duplicate and is ignored.
* **Admission.**  The sequencer admits a task if its operator (the new_task's ``sender``) has fewer than
  ``per_operator`` tasks admitted and not yet allocated, and the team fewer than ``total``; otherwise it
  rejects it (``task_rejected`` event, one per batch and operator, and the ``rejected`` list of the
  task_order message, which ``taskupdate inject`` reads).  Re-allocations (``origin``) count against ``total`` only.
* **Log.**  An admitted task gets the next ``seq`` and becomes an *entry* (seq, term, task_id, operator,
  stamp, the sub-tasks' text, mode, origin) published in batches on ``task_order`` (reliable,
  transient-local).  Every robot delivers entries to its :class:`~taskupdate_ros.nodes.task_runner.TaskRunner`
  strictly in seq order (its ``cursor``); tasks then run one at a time in that order on every robot.
* **Fetch.**  A robot whose cursor is below the ``top`` it heard of and which lacks the entry asks with
  ``order_request``; the sequencer answers (the coordinator, when the sequencer is lost).  A robot
  starting from nothing begins at the first ``done_below`` it hears (earlier entries are allocated).
* **Terms.**  The sequencer is the coordinator (Membership.is_coordinator) that sees a settled quorum and
  finds no live holder of the current term.  Taking office it asks every robot for the entries it lacks
  (``takeover``; the old holder, if it hears this, *yields*: it admits nothing more and answers with all it
  decided), waits for the answers or ``token_retry``, then opens term [n + 1, itself] at base = the
  highest seq heard of; seqs up to the base that nobody holds become skips.  A higher term wins; an entry
  of a lower term is accepted only at a seq up to the current term's base (a deposed sequencer that has
  not heard of its successor cannot add tasks); a task that loses its seq goes back to ``pending`` and the
  current sequencer admits it again.  A sequencer runs its own entries only once they are published; it
  steps down when it sees a higher term; without a settled quorum it admits nothing.
"""

from __future__ import annotations

import json
import logging
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from taskupdate_ros.errors import MessageError, TaskUpdateError
from taskupdate_ros.nodes.context import Duty, NodeContext

Term = tuple[int, str]
Deliver = Callable[[dict[str, Any], "str | None", int], None]  # (new_task-like message, its text, seq)

DEFAULT_PER_OPERATOR = 32
DEFAULT_TOTAL = 128
BATCH_ENTRIES = 64  # entries per task_order message (at most 16 x 2000 characters each: under 1 MB ... )
BATCH_CHARS = 400_000  # ... and the batch is cut at this many characters of entry text
REJECTED_PER_MESSAGE = 1024
REMEMBERED_REJECTIONS = 20_000
FETCH_CHUNK = 256
MAX_AHEAD = 10_000  # a task_order naming a seq this far beyond what a robot knows is invalid (hostile or broken)
KEPT_BEHIND = 2_000  # entries kept below the cursor (for fetches and takeovers); older ones are forgotten
REPLAYED_BEHIND = 20  # a newcomer runs this many allocated entries before done_below (to learn their allocations)

_log = logging.getLogger(__name__)  # DEBUG: why a robot does or does not take office (soak diagnostics)


@dataclass(frozen=True)
class AdmissionLimits:
    """Bounds on the team's queue: tasks admitted and not yet allocated, per operator and in total."""

    per_operator: int = DEFAULT_PER_OPERATOR
    total: int = DEFAULT_TOTAL

    def __post_init__(self) -> None:
        for name, v in (("per_operator (max_queued_per_operator)", self.per_operator),
                        ("total (max_queued)", self.total)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TaskUpdateError(f"admission limit {name} must be a positive integer, got {v!r}")


def beats(a: Term, b: Term | None) -> bool:
    """Term ``a`` is newer than ``b``: a higher number, or the same number and a smaller sequencer id."""
    return b is None or a[0] > b[0] or (a[0] == b[0] and a[1] < b[1])


@dataclass
class Entry:
    seq: int
    term: Term
    task_id: str | None  # None: a skipped seq
    fields: dict[str, Any]  # operator, injected_at, subtasks, mode, names, origin

    def to_json(self) -> dict[str, Any]:
        return {"seq": self.seq, "term": list(self.term), "task_id": self.task_id, **self.fields}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Entry:
        keys = ("operator", "injected_at", "subtasks", "mode", "names", "origin")
        fields: dict[str, Any] = {k: d[k] for k in keys if k in d}
        if d["task_id"] is not None and not {"operator", "injected_at", "subtasks"} <= set(fields):
            raise MessageError(f"task_order entry {d['seq']} ({d['task_id']}) lacks operator, injected_at or subtasks")
        return cls(int(d["seq"]), (int(d["term"][0]), str(d["term"][1])), d["task_id"], fields)

    def as_new_task(self) -> dict[str, Any]:
        """The new_task message this entry admitted (what the task runner receives)."""
        f = self.fields
        msg: dict[str, Any] = {"type": "new_task", "task_id": self.task_id, "sender": f["operator"],
                               "stamp": float(f["injected_at"]), "subtasks": list(f["subtasks"])}
        for k in ("mode", "names", "origin"):
            if k in f:
                msg[k] = f[k]
        return msg


def entry_fields(msg: dict[str, Any]) -> dict[str, Any]:
    f: dict[str, Any] = {"operator": msg["sender"], "injected_at": float(msg["stamp"]),
                         "subtasks": list(msg["subtasks"])}
    for k in ("mode", "names", "origin"):
        if msg.get(k) is not None:
            f[k] = msg[k]
    return f


class TaskOrder(Duty):
    """One robot's copy of the task order, and the sequencer's duties when it holds the term."""

    def __init__(self, ctx: NodeContext, deliver: Deliver, is_done: Callable[[str], bool],
                 limits: AdmissionLimits | None = None,
                 soon: Callable[[Callable[[], None]], None] | None = None) -> None:
        """``soon``: the transport's call_soon; admitted entries are published once the burst of messages
        being handled is done (one batch), and before any token for them can start."""
        super().__init__(ctx)
        self.deliver = deliver
        self.is_done = is_done
        self.limits = limits or AdmissionLimits()
        self.soon = soon
        self.flush_scheduled = False
        self.log: dict[int, Entry] = {}
        self.index: dict[str, int] = {}  # task_id -> its (lowest) seq
        self.cursor: int | None = None  # next seq to deliver (None: not yet heard where the log stands)
        self.top = 0  # highest seq heard of
        self.done_below_heard = 1
        self.term: Term | None = None  # the newest term heard of
        self.term_at: float | None = None  # when I first heard of it
        self.base = 0  # the base of ``term``
        self.my_term: Term | None = None  # the term this process sequences in
        self.next_seq = 1
        self.pending: OrderedDict[str, tuple[dict[str, Any], str | None]] = OrderedDict()
        self.texts: dict[str, str] = {}  # task_id -> new_task text as received (for catch-up republishing)
        self.rejected: OrderedDict[str, str] = OrderedDict()  # task_id -> reason
        self.open: dict[str, str] = {}  # sequencer: admitted, not yet allocated: task_id -> operator
        self.batch: list[Entry] = []
        self.batch_chars = 0
        self.batch_rejected: list[dict[str, str]] = []
        self.takeover_since: float | None = None
        self.fetch_at = -1e18
        self.gap_since: float | None = None  # when the cursor started waiting for a missing entry
        self.unpublished: set[int] = set()  # my admitted seqs not yet published: not delivered before they are
        self.yield_until: float | None = None  # a robot is taking over: admit nothing until then
        self.status_at = -1e18
        self.conflicts = 0
        self.heard = False  # a task_order message was received
        self.answers: set[str] = set()  # robots that answered my takeover query
        self._lead_state = ""  # the last reason _lead gave (logged at DEBUG when it changes)

    # ------------------------------------------------------------------------------------------ views
    @property
    def sequencing(self) -> bool:
        return self.my_term is not None and self.my_term == self.term

    def admitting(self) -> bool:
        """Sequencing, with a settled quorum, and not yielding to a robot that is taking over."""
        return (self.sequencing and self.members.settled()
                and (self.yield_until is None or self.clock() >= self.yield_until))

    def holder(self) -> str | None:
        return self.term[1] if self.term is not None else None

    def done_below(self) -> int:
        s = max(1, self.done_below_heard)
        while s <= self.top:
            e = self.log.get(s)
            if e is None or (e.task_id is not None and not self.is_done(e.task_id)):
                break
            s += 1
        return s

    def passed(self, task_id: str) -> bool:
        """The order will not deliver ``task_id`` to this robot any more: its cursor is past the task's seq (a
        restarted robot starts near done_below), or the task is in no entry it knows and none is pending.  Its
        allocation is then all this robot learns of it (catch-up)."""
        if self.cursor is None or task_id in self.pending:
            return False
        seq = self.index.get(task_id)
        return seq is None or seq < self.cursor

    def summary(self) -> dict[str, Any]:
        return {"term": list(self.term) if self.term else None, "sequencer": self.sequencing, "cursor": self.cursor,
                "top": self.top, "pending": len(self.pending), "open": len(self.open)}

    # ------------------------------------------------------------------------------------------ intake
    def on_new_task(self, msg: dict[str, Any], text: str | None) -> None:
        tid = msg["task_id"]
        if text is not None and tid not in self.texts and len(self.texts) < 4 * REMEMBERED_REJECTIONS:
            self.texts[tid] = text
        if tid in self.index or tid in self.rejected or tid in self.pending:
            return  # a duplicate, or the transient-local replay of a task already decided
        if self.admitting():
            self._admit(msg)
            return
        self.pending[tid] = (msg, text)
        if len(self.pending) > 4 * self.limits.total + self.limits.per_operator:
            self.pending.popitem(last=False)  # (a follower only: the sequencer decides, and reports, every task)

    def _admit(self, msg: dict[str, Any]) -> None:
        tid, operator = msg["task_id"], msg["sender"]
        # re-allocations (origin) are bounded by the total only (a lost robot's backlog is not one operator's)
        reason = self._over_limit(operator, total_only=msg.get("origin") is not None)
        if reason is not None:
            self._remember_rejection(tid, reason)
            self.batch_rejected.append({"task_id": tid, "operator": operator, "reason": reason})
            if len(self.batch_rejected) >= REJECTED_PER_MESSAGE:
                self.flush()
            return  # rejections go out with the next entries or at the next step: few messages in a flood
        assert self.my_term is not None
        entry = Entry(self.next_seq, self.my_term, tid, entry_fields(msg))
        self.next_seq += 1
        self.open[tid] = operator
        self.unpublished.add(entry.seq)
        self.batch.append(entry)
        self.batch_chars += sum(len(s) for s in entry.fields["subtasks"]) + 200
        self._add(entry)
        if len(self.batch) >= BATCH_ENTRIES or self.batch_chars >= BATCH_CHARS:
            self.flush()
        self._schedule_flush()

    def _schedule_flush(self) -> None:
        if self.soon is not None and not self.flush_scheduled:
            self.flush_scheduled = True
            self.soon(self._scheduled_flush)

    def _scheduled_flush(self) -> None:
        self.flush_scheduled = False
        if self.sequencing:
            self.flush()

    def _over_limit(self, operator: str, total_only: bool = False) -> str | None:
        for attempt in range(2):
            mine = sum(1 for op in self.open.values() if op == operator)
            if (total_only or mine < self.limits.per_operator) and len(self.open) < self.limits.total:
                return None
            if attempt == 0:
                self._purge_open()
        if mine >= self.limits.per_operator and not total_only:
            return (f"operator {operator} has {mine} tasks queued (limit {self.limits.per_operator} per operator); "
                    "try again once some are allocated")
        return f"the team's queue is full ({len(self.open)} tasks, limit {self.limits.total})"

    def _purge_open(self) -> None:
        for tid in [t for t in self.open if self.is_done(t)]:
            del self.open[tid]

    def _remember_rejection(self, tid: str, reason: str) -> None:
        self.rejected[tid] = reason
        self.pending.pop(tid, None)
        self.texts.pop(tid, None)
        while len(self.rejected) > REMEMBERED_REJECTIONS:
            self.rejected.popitem(last=False)

    # ------------------------------------------------------------------------------------------ the log
    def _add(self, e: Entry) -> None:
        if e.seq > self.top:
            self.top = e.seq
        old = self.log.get(e.seq)
        if self.term is not None and beats(self.term, e.term) and e.seq > self.base and old is None:
            # a deposed sequencer's entry beyond its successor's base: not part of the order; the task
            # goes back to intake, where the current sequencer admits it
            self._readmit(e)
            return
        if old is not None:
            if old.task_id == e.task_id:
                return
            if not beats(e.term, old.term):
                self._readmit(e)  # an older term's decision for this seq: the task gets another seq
                return
            if self.cursor is not None and e.seq < self.cursor:  # already ran the older decision: keep it
                self.conflicts += 1
                self.event("order_conflict", f"{self.robot_id}: seq {e.seq} is {e.task_id} in term {list(e.term)} "
                           f"but it already ran {old.task_id}", "error", task_id=e.task_id, seq=e.seq)
                self._readmit(e)
                return
            if old.task_id is not None and self.index.get(old.task_id) == e.seq:
                del self.index[old.task_id]
            self._readmit(old)  # the newer term decided this seq otherwise: the task gets another seq
        self.log[e.seq] = e
        if e.task_id is not None:
            if e.task_id not in self.index or self.index[e.task_id] > e.seq:
                self.index[e.task_id] = e.seq
            self.pending.pop(e.task_id, None)
        self._deliver()

    def _drop_unpublished(self) -> None:
        """Deposed with admissions not yet sent: they were never part of the order; back to intake."""
        batch, self.batch, self.batch_chars = self.batch, [], 0
        for e in batch:
            if self.log.get(e.seq) is e:
                del self.log[e.seq]
                if e.task_id is not None and self.index.get(e.task_id) == e.seq:
                    del self.index[e.task_id]
            self._readmit(e)
        self.unpublished.clear()

    def _readmit(self, e: Entry) -> None:
        """``e``'s task lost its seq to another decision: back to intake (the sequencer admits it again)."""
        if e.task_id is None or e.task_id in self.index or e.task_id in self.rejected:
            return
        self.pending.setdefault(e.task_id, (e.as_new_task(), self.texts.get(e.task_id)))
        if self.admitting():
            self._admit_pending()

    def _deliver(self) -> None:
        while self.cursor is not None and self.cursor in self.log and self.cursor not in self.unpublished:
            e = self.log[self.cursor]
            self.cursor += 1
            if e.task_id is not None and self.index.get(e.task_id) == e.seq:
                self.deliver(e.as_new_task(), self.texts.get(e.task_id), e.seq)

    def on_task_order(self, msg: dict[str, Any], text: str | None = None) -> None:
        if self.takeover_since is not None and msg.get("answers") == self.robot_id:
            self.answers.add(msg["sender"])
        if self.cursor is not None:
            far = max([int(msg["top"]), int(msg["done_below"])] + [int(d["seq"]) for d in msg["entries"]])
            if far > max(self.top, self.cursor) + MAX_AHEAD:
                raise MessageError(f"task_order names seq {far}, over {MAX_AHEAD} beyond this robot's order "
                                   f"(at {max(self.top, self.cursor)})")
        if msg["term"] is None:  # the answer to a takeover query from a robot that knows no term yet
            self.top = max(self.top, int(msg["top"]))
            return
        term: Term = (int(msg["term"][0]), str(msg["term"][1]))
        if beats(term, self.term):
            stepped_down = self.sequencing
            self.term, self.base = term, int(msg["base"])
            self.term_at = self.clock()
            if stepped_down:
                self.event("sequencer_changed", f"{self.robot_id} stops sequencing: {term[1]} holds a newer term "
                           f"{list(term)}", "warning", term=list(term))
                self._drop_unpublished()
        elif term == self.term:
            self.base = max(self.base, int(msg["base"]))
        self.top = max(self.top, int(msg["top"]))
        self.done_below_heard = max(self.done_below_heard, int(msg["done_below"]))
        self.heard = True
        for r in msg.get("rejected") or []:
            self._remember_rejection(r["task_id"], r["reason"])
        for d in msg["entries"]:
            self._add(Entry.from_json(d))
        self._deliver()

    # ------------------------------------------------------------------------------------------ fetch
    def on_order_request(self, msg: dict[str, Any], text: str | None = None) -> None:
        if msg["sender"] == self.robot_id:
            return
        lo, hi = int(msg["from_seq"]), min(int(msg["to_seq"]), self.top)
        if msg.get("takeover"):  # every robot answers, with what it holds above lo (maybe nothing)
            if self.sequencing:
                # someone is taking over (I am lost to it): decide nothing more until its term appears (or
                # stall_timeout passes), so what I answer is all I decided
                self.flush()
                if self.yield_until is None:
                    self.event("sequencer_yielding", f"{self.robot_id} admits nothing while {msg['sender']} takes "
                               "over the task order", "warning", to=msg["sender"])
                self.yield_until = self.clock() + self.config.stall_timeout
                hi = min(int(msg["to_seq"]), self.top)
            entries = [self.log[s] for s in range(lo, min(hi, lo + 8 * FETCH_CHUNK - 1) + 1) if s in self.log]
            self._send(entries, [], allow_no_term=True, answers=msg["sender"])
            return
        if hi < lo:
            return
        if not msg.get("takeover"):
            holder = self.holder()
            holder_gone = holder != self.robot_id and (holder is None or not self.members.is_live(holder))
            answerer = self.sequencing or (holder_gone and self.members.is_coordinator(excluding=msg["sender"]))
            if not answerer:
                return
        entries = [self.log[s] for s in range(lo, min(hi, lo + FETCH_CHUNK - 1) + 1) if s in self.log]
        if entries:
            self._send(entries, [])

    def _send(self, entries: list[Entry], rejected: list[dict[str, str]], allow_no_term: bool = False,
              answers: str | None = None) -> None:
        term = self.term or (None if allow_no_term else (1, self.robot_id))
        done_below = self.done_below()
        for k, chunk in enumerate(chunks(entries)):
            rej = rejected if k == 0 else []
            for r0 in range(0, max(1, len(rej)), REJECTED_PER_MESSAGE):
                self.publish("task_order", term=list(term) if term else None, base=self.base, top=self.top,
                             done_below=done_below, entries=[e.to_json() for e in chunk] if r0 == 0 else [],
                             **({"rejected": rej[r0:r0 + REJECTED_PER_MESSAGE]} if rej else {}),
                             **({"answers": answers} if answers else {}))

    def flush(self) -> None:
        """Publish the admitted entries and rejections not yet sent (the sequencer)."""
        if not self.batch and not self.batch_rejected:
            return
        batch, rejected = self.batch, self.batch_rejected
        self.batch, self.batch_chars, self.batch_rejected = [], 0, []
        self._send(batch, rejected)
        self.unpublished.difference_update(e.seq for e in batch)
        self._deliver()  # my own entries run once they are on the wire
        self.status_at = self.clock()
        by_op: dict[str, list[dict[str, str]]] = {}
        for r in rejected:
            by_op.setdefault(r["operator"], []).append(r)
        for op, rs in by_op.items():
            ids = [r["task_id"] for r in rs]
            self.event("task_rejected", f"{self.robot_id} (sequencer) rejected {len(ids)} task(s) from {op}: "
                       f"{rs[-1]['reason']}", "warning", task_id=ids[0] if len(ids) == 1 else None,
                       task_ids=ids, operator=op, reason=rs[-1]["reason"], admission=True)

    # ------------------------------------------------------------------------------------------ every step
    def _prune(self) -> None:
        if self.cursor is None or len(self.log) <= 2 * KEPT_BEHIND:
            return
        for seq in [q for q in self.log if q < self.cursor - KEPT_BEHIND]:
            e = self.log.pop(seq)
            if e.task_id is not None and self.index.get(e.task_id) == seq:
                del self.index[e.task_id]
                self.rejected.setdefault(e.task_id, "decided long ago")  # still a duplicate if it comes again
                self.texts.pop(e.task_id, None)

    def tick(self) -> None:
        self._prune()
        if self.cursor is None and self.heard and self.members.up_for_grace():
            # a (re)started robot: the replayed batches are in; everything below done_below is allocated.  It
            # still runs the last REPLAYED_BEHIND of those it has (as it would replayed new_tasks): their
            # allocations are replayed, or sent to it when it reports working on one (recovery.due_answers)
            start = self.done_below_heard
            if self.log:
                start = min(start, max(min(self.log), start - REPLAYED_BEHIND))
            self.cursor = max(1, start)
            self._deliver()
        self._lead()
        if self.sequencing:
            if self.yield_until is not None and self.clock() >= self.yield_until:
                self.yield_until = None  # nobody took over: carry on
            if self.admitting():
                self._admit_pending()
            self.flush()
            now = self.clock()
            if now - self.status_at >= self.config.token_retry and (self.open or now - self.status_at >= 10.0):
                self._purge_open()
                self.status_at = now
                self._send([], [])  # status: top, done_below (gaps, newcomers)
        self._fetch()

    def _admit_pending(self) -> None:
        items = sorted(self.pending.values(), key=lambda mt: (float(mt[0]["stamp"]), mt[0]["task_id"]))
        self.pending.clear()
        for msg, text in items:
            if msg["task_id"] not in self.index and msg["task_id"] not in self.rejected:
                if text is not None:
                    self.texts.setdefault(msg["task_id"], text)
                self._admit(msg)

    def _fetch(self) -> None:
        if self.cursor is None or self.cursor > self.top or self.cursor in self.log:
            self.gap_since = None
            return
        now = self.clock()
        if self.gap_since is None:
            self.gap_since = now
        elif now - self.gap_since > self.config.stall_timeout and self.cursor < self.done_below_heard:
            # nobody answers for these (forgotten, or their holders gone) and they are all allocated: go on
            # from done_below; their allocations reach this robot as allocations do
            self.event("order_skipped", f"{self.robot_id} skips seqs {self.cursor}..{self.done_below_heard - 1} "
                       "(allocated; no robot sent them)", "warning", first=self.cursor, last=self.done_below_heard - 1)
            self.cursor, self.gap_since = self.done_below_heard, None
            self._deliver()
            return
        if now - self.fetch_at < self.config.token_retry:
            return
        self.fetch_at = now
        hi = self.cursor
        while hi < self.top and hi + 1 not in self.log and hi - self.cursor < FETCH_CHUNK - 1:
            hi += 1
        self.publish("order_request", from_seq=self.cursor, to_seq=hi)

    def _first_gap(self) -> int:
        """The lowest seq from the cursor on that this robot lacks (top + 1 when it lacks none)."""
        s = self.cursor if self.cursor is not None else max(1, self.done_below_heard)
        while s in self.log:
            s += 1
        return s

    def _holder_in_office(self, holder: str) -> bool:
        """The term's holder is live, has not restarted since I heard of its term, and its heartbeat says it
        sequences that term (or a newer one); a term heard of less than liveness_timeout ago is given that long
        for the heartbeat to say so.

        Each a soak stall: a sequencer killed and back before anyone counted it lost forgot its term; and a
        restarted sequencer may hear only an older term (the history live writers still hold: another robot's
        answer to an old takeover), whose holder is live but a follower of the newer term: both wait."""
        if not self.members.is_live(holder):
            return False
        if self.term_at is not None and self.members.restarted_since(holder, self.term_at):
            return False
        claims = self.members.info(holder).get("sequencing")
        if isinstance(claims, list) and self.term is not None and not beats(self.term, (int(claims[0]), claims[1])):
            return True
        return self.term_at is None or self.clock() - self.term_at <= self.config.liveness_timeout

    def _trace(self, state: str) -> None:
        if state != self._lead_state:
            self._lead_state = state
            _log.debug("%s task order: %s (term %s, term_at %s, live %s, settled %s)", self.robot_id, state,
                       self.term, self.term_at, self.members.live(), self.members.settled())

    def _lead(self) -> None:
        """Take office as the sequencer when the coordinator rule and a settled quorum say so."""
        if self.sequencing:
            self._trace("sequencing")
            return
        holder = self.holder()
        settled = self.members.settled()
        if not (self.members.is_coordinator() and settled):
            self._trace("follower" if settled else "not settled")
            self.takeover_since = None
            return
        if holder is not None and holder != self.robot_id and self._holder_in_office(holder):
            self._trace(f"coordinator, {holder} in office")
            self.takeover_since = None
            return  # a live sequencer holds the term
        now = self.clock()
        peers = set(self.members.live()) - {self.robot_id}
        if self.takeover_since is None:
            self._trace(f"taking over from {holder}, asking {sorted(peers)}")
            self.takeover_since, self.answers = now, set()
            if peers:
                self.publish("order_request", from_seq=self._first_gap(), to_seq=10**9, takeover=True)
                return
        expected = peers | ({holder} if holder is not None and holder != self.robot_id else set())
        if expected - self.answers and now - self.takeover_since < self.config.token_retry:
            return  # collecting what the others hold from my first gap on (every robot answers, the old
            # sequencer too if it is only silent to me: it may hold entries nobody else got)
        self.takeover_since = None
        holder = self.holder()
        if holder is not None and holder != self.robot_id and self._holder_in_office(holder):
            self._trace(f"answers told of {holder} in office (unanswered {sorted(expected - self.answers)})")
            return  # an answer told me of a live sequencer
        n = self.term[0] + 1 if self.term is not None else 1
        self.my_term = self.term = (n, self.robot_id)
        self.base = self.top
        self.next_seq = self.top + 1
        if self.cursor is None:
            self.cursor = min(max(1, self.done_below_heard), self.next_seq)
        skips = [Entry(s, self.my_term, None, {}) for s in range(self.cursor, self.base + 1) if s not in self.log]
        # queued: what is not allocated as far as I know, above the done_below the old sequencer announced (all
        # allocated: a restarted robot knows few of those allocations, and would count them against the bounds)
        self.open = {e.task_id: str(e.fields.get("operator")) for s, e in self.log.items()
                     if s >= self.done_below_heard and e.task_id is not None and not e.fields.get("origin")
                     and not self.is_done(e.task_id)}
        self.event("sequencer_started", f"{self.robot_id} sequences the team's tasks from seq {self.next_seq} "
                   f"(term {list(self.my_term)}" + (f", {len(skips)} unknown seq(s) skipped" if skips else "") + ")",
                   term=list(self.my_term), base=self.base)
        for e in skips:
            self.batch.append(e)
            self._add(e)
        if self.members.settled():
            self._admit_pending()
        self.flush()
        self.status_at = -1e18  # announce the term now


def chunks(entries: list[Entry]) -> list[list[Entry]]:
    """Entries cut into task_order messages of at most BATCH_ENTRIES entries and about BATCH_CHARS characters."""
    out: list[list[Entry]] = [[]]
    size = 0
    for e in entries:
        n = len(json.dumps(e.to_json(), ensure_ascii=False))
        if out[-1] and (len(out[-1]) >= BATCH_ENTRIES or size + n > BATCH_CHARS):
            out.append([])
            size = 0
        out[-1].append(e)
        size += n
    return out
