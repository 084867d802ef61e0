"""Alg. 3 on the wire, for one robot: start the token, take a turn, hand it over, keep it moving through
lost messages and lost robots, and publish the allocation when the last turn is done.

One :class:`TokenProtocol` per node; it decides and sends token messages, and gives the allocation it
publishes to ``adopt`` (the node applies its own message directly, without decoding it again).

Tables travel once per robot per task on the ``tables`` topic (compact encoding,
:mod:`taskupdate_ros.allocation.wire`), published when the robot takes its turn, before the token; the
token names them by digest (:meth:`Token.to_wire`) and :class:`TablesStore` resolves the digests against
the tables each robot signed.  A hand-over that cannot be sent (too big, a bug) is an ``error`` event and
treated as a lost hand-over: the robot publishes the allocation from the turns taken so far, never a false
``token_passed``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from taskupdate_ros.allocation import (
    Allocation,
    TablesMissing,
    Token,
    TokenError,
    new_token,
    team_allocate,
    token_turn,
)
from taskupdate_ros.allocation.wire import encode_tables, tables_digest
from taskupdate_ros.errors import MessageError
from taskupdate_ros.modes import AllocationMode
from taskupdate_ros.nodes.context import Duty, NodeContext
from taskupdate_ros.nodes.task_state import Handover
from taskupdate_ros.nodes.tasks import TaskRecord, TaskState, TokenTrack
from taskupdate_ros.security.content import ContentError
from taskupdate_ros.tables import RobotTables

Adopt = Callable[[dict[str, Any], str], None]
MAX_TASKS_STORED = 64  # tasks whose tables a node keeps
TEXT_TASKS = 16  # tasks whose tables messages (signed texts) a robot keeps to answer wants_tables
WANTS_ASKERS = 256  # robots whose standing wants_tables a robot tracks (wants_to_answer)


class TablesStore:
    """The tables each robot signed for each task (the first per robot and task), for the latest tasks."""

    def __init__(self, max_tasks: int = MAX_TASKS_STORED) -> None:
        self.max_tasks = max_tasks
        self._by_task: OrderedDict[str, dict[str, tuple[str, RobotTables]]] = OrderedDict()

    def get(self, task_id: str, robot: str) -> tuple[str, RobotTables] | None:
        return self._by_task.get(task_id, {}).get(robot)

    def put(self, task_id: str, robot: str, digest: str, tables: RobotTables) -> None:
        self._by_task.setdefault(task_id, {})[robot] = (digest, tables)
        self._by_task.move_to_end(task_id)
        while len(self._by_task) > self.max_tasks:
            self._by_task.popitem(last=False)

    def lookup(self, task_id: str) -> Callable[[str], tuple[str, RobotTables] | None]:
        return lambda robot: self.get(task_id, robot)


class TokenProtocol(Duty):
    def __init__(self, ctx: NodeContext, adopt: Adopt,
                 cancelled: Callable[[str, int], Iterable[int]] = lambda task_id, m: ()) -> None:
        """``adopt``: my allocation as the last holder; ``cancelled(task_id, m)``: the sub-tasks of a task of ``m``
        its operator cancelled (assigned to nobody on purpose: not reported ``task_unassignable``)."""
        super().__init__(ctx)
        self.adopt = adopt
        self.cancelled = cancelled
        self.store = TablesStore()
        # task_id -> robot -> its signed tables message as received (mine as sent), for the latest TEXT_TASKS
        # tasks: what a robot that missed them asks for in its heartbeat (robot_state.wants_tables)
        self.tables_texts: OrderedDict[str, dict[str, str]] = OrderedDict()
        self.resent_at: dict[Any, float] = {}  # (task_id, robot) -> when I last resent its tables
        self.answered_stale: dict[Any, float] = {}  # task_id -> when I last answered a stale token for it
        # asker -> (task_id, robot) -> since when its heartbeats have asked for those tables (wants_to_answer)
        self.wanted_since: OrderedDict[str, dict[tuple[str, str], float]] = OrderedDict()

    # ------------------------------------------------------------------------------------------ turns
    def maybe_start(self, rec: TaskRecord) -> None:
        """The coordinator starts the token once its tables are ready, with the live robots as the order."""
        tr = rec.token
        if rec.state != TaskState.READY or tr.turn_taken or tr.held is not None or not self.members.is_coordinator():
            return
        if tr.seen is not None or tr.sent is not None:
            return  # a token for this task is already on its way
        if not self.members.settled():
            return  # just started or reconnected, no quorum, or silent myself: listen first (the task may be
            # allocated already; the others may count me as lost)
        live = self.members.live()
        tr.hold(new_token(rec.task_id, len(rec.subtasks), live), 0)
        self.event("token_started", f"{self.robot_id} starts the token for {rec.task_id}, order {live}",
                   task_id=rec.task_id, order=live)

    def observe(self, rec: TaskRecord, msg: dict[str, Any]) -> None:
        """Every robot watches the hand-overs: progress, and the copy to recover from."""
        if rec.token.seen is None or msg["hop"] > rec.token.seen.hop:
            rec.token.observe(Handover.from_message(msg), self.clock())

    def accept(self, rec: TaskRecord, tok: Token, msg: dict[str, Any]) -> bool:
        """A token addressed to me: keep it until I can take my turn (False: stale, duplicate or too late)."""
        tr = rec.token
        if rec.allocation is not None:
            return False
        if rec.state != TaskState.UNKNOWN and tok.m != len(rec.subtasks):
            raise ContentError(f"token for {rec.task_id} has {tok.m} sub-task(s), the task has {len(rec.subtasks)}")
        if msg["hop"] <= tr.hop and not self._longer_chain(tr, tok):  # a stale or duplicated copy
            self._answer_stale(rec, msg)
            return False
        if tr.turn_taken:
            if self.robot_id in tok.visited:
                return False  # already had my turn on this chain
            # my turn went into a copy the team did not continue (I was counted as lost and my hand-over lost the
            # race with the take-over): the chain that survived never saw me, so I take my turn on it
            self.event("token_returned", f"{self.robot_id} takes its turn on {rec.task_id} again (hop {msg['hop']}): "
                       "its earlier hand-over was superseded by a take-over", "warning", task_id=rec.task_id,
                       hop=msg["hop"])
            tr.turn_superseded()
        elif self.robot_id in tok.visited:
            raise MessageError(f"token for {rec.task_id} says {self.robot_id} already had its turn")
        if rec.state in (TaskState.REJECTED, TaskState.DONE):
            return False
        tr.hold(tok, int(msg["hop"]))
        return True

    def _longer_chain(self, tr: TokenTrack, tok: Token) -> bool:
        """``tok`` comes from a chain that has every turn mine had before me and more, but not mine: a chain
        started again (its coordinator restarted) after the one I took my turn on was refused (it skipped a robot
        the others hear live; seed 268 of the simulator).  Its hops restart at 0, so the hop alone would call it
        stale, and the robots before me would resend it to me for ever."""
        return tr.turn_taken and self.robot_id not in tok.visited and tr.turn_visited < frozenset(tok.visited)

    def _answer_stale(self, rec: TaskRecord, msg: dict[str, Any]) -> None:
        """A token older than the chain I took my turn on (a restarted coordinator that forgot the travelling
        token starts another): I answer with the latest hand-over I saw, at most once per token_retry, so the
        chain that has every turn so far goes on (its holder, if it restarted, takes its turn on it) and the
        restarted robot sees that a token is under way."""
        seen = rec.token.seen
        if seen is None or seen.hop <= msg["hop"] or not self._due(self.answered_stale, rec.task_id):
            return
        self.event("token_answered", f"{self.robot_id} answers a stale token of {rec.task_id} (hop {msg['hop']} from "
                   f"{msg['sender']}) with the latest hand-over it saw (hop {seen.hop} to {seen.to})", "warning",
                   task_id=rec.task_id, hop=seen.hop)
        self.publish("token", task_id=rec.task_id, **seen.fields())

    def take_turn(self, rec: TaskRecord) -> None:
        tr = rec.token
        if tr.held is None or rec.state != TaskState.READY or tr.turn_taken or rec.allocation is not None:
            return
        if self.members.self_silent():
            return  # possibly counted as lost: heartbeat and read the hand-overs first (the watchdog retries)
        seen = tr.seen
        if seen is not None and seen.hop > tr.hop and seen.to != self.robot_id:
            # the token was passed on past me (I was counted as lost): exactly one robot took it over, and it
            # was not me; I never continue that copy (a later hand-over addressed to me is accepted as usual)
            self.event("token_superseded", f"{self.robot_id} drops its copy of the token of {rec.task_id} (hop "
                       f"{tr.hop}): {seen.sender} passed it on to {seen.to} (hop {seen.hop})", "warning",
                       task_id=rec.task_id, hop=tr.hop, by=seen.sender)
            tr.drop_held()
            return
        if self.robot_id not in tr.held.order:  # joined after the token started: nothing to do on it
            tr.drop_held()
            return
        if tr.held.m != len(rec.subtasks):  # (held before the task arrived: checked now, never taken)
            self.event("message_rejected", f"{self.robot_id} drops the token of {rec.task_id}: it has {tr.held.m} "
                       f"sub-task(s), the task has {len(rec.subtasks)}", "warning", task_id=rec.task_id)
            tr.drop_held()
            return
        digest = self.publish_tables(rec) if rec.tables is not None else None
        if rec.tables is None or digest is None:  # synthesis failed (or its tables unsendable): a turn that
            tok = tr.held.copy()                  # takes nothing and adds no tables
            tok.visited.append(self.robot_id)
        else:
            tok = token_turn(tr.held, rec.tables)
            tok.digests[self.robot_id] = digest
        tr.take_turn(self.clock())
        nxt = self.pass_on(rec, tok, tr.hop + 1)
        if nxt is not None:
            self.event("token_passed", f"{self.robot_id} took its turn on {rec.task_id} and passed the token to "
                       f"{nxt}", task_id=rec.task_id, to=nxt, alpha=list(tok.alpha))

    def publish_tables(self, rec: TaskRecord) -> str | None:
        """My tables for ``rec`` on the tables topic (once per task); their digest, None if not sendable."""
        assert rec.tables is not None
        mine = self.store.get(rec.task_id, self.robot_id)
        if mine is not None:
            return mine[0]
        encoded = encode_tables(rec.tables)
        sent = self.publish("tables", task_id=rec.task_id, tables=encoded)
        if sent is None:
            self.event("error", f"{self.robot_id} could not send its tables for {rec.task_id}: it takes its turn "
                       "without taking a sub-task", "error", task_id=rec.task_id)
            return None
        digest = tables_digest(encoded)
        self.store.put(rec.task_id, self.robot_id, digest, rec.tables)
        self.keep_text(rec.task_id, self.robot_id, sent[1])
        return digest

    def keep_text(self, task_id: str, robot: str, text: str) -> None:
        """Keep ``robot``'s signed tables message for ``task_id`` (bounded: the latest TEXT_TASKS tasks)."""
        self.tables_texts.setdefault(task_id, {})[robot] = text
        self.tables_texts.move_to_end(task_id)
        while len(self.tables_texts) > TEXT_TASKS:
            self.tables_texts.popitem(last=False)

    def wants_to_answer(self, asker: str, wants: list[dict[str, Any]]) -> list[tuple[str, str]]:
        """The (task_id, robot) of ``asker``'s heartbeat ``wants_tables`` that I should send again now: my own at
        once; another robot's (if I kept its signed message) in turn: the k-th live robot but the asker (k = 0:
        the coordinator for it) once the want has lasted k * token_retry.  Usually the owner or the coordinator
        has it and the want is gone before anyone else sends; when both restarted (the soak's holder, owner and
        coordinator all killed and back), the robots that received it live are next, one at a time, not all."""
        if not wants:  # (every heartbeat comes here: nothing to do for the usual one)
            self.wanted_since.pop(asker, None)
            return []
        now = self.clock()
        before = self.wanted_since.pop(asker, {})
        since = {(str(w["task_id"]), str(r)): before.get((str(w["task_id"]), str(r)), now)
                 for w in wants for r in w["robots"]}
        if since:
            self.wanted_since[asker] = since
            while len(self.wanted_since) > WANTS_ASKERS:
                self.wanted_since.popitem(last=False)
        others = [r for r in self.members.live() if r != asker]
        rank = others.index(self.robot_id) if self.robot_id in others else len(others)
        return [(tid, r) for (tid, r), t0 in since.items()
                if r == self.robot_id or now - t0 >= rank * self.config.token_retry]

    def tables_to_resend(self, task_id: str, robot: str) -> str | None:
        """``robot``'s signed tables message for ``task_id``, to be sent again byte for byte (a robot asked for it
        in its heartbeat; the others drop the copy as a duplicate); at most once per token_retry each."""
        text = self.tables_texts.get(task_id, {}).get(robot)
        if text is None or not self._due(self.resent_at, (task_id, robot)):
            return None
        return text

    def _due(self, last: dict[Any, float], key: Any) -> bool:
        """At most once per token_retry per ``key`` (``last``: when each key was last due; the oldest keys are
        forgotten past 4 * TEXT_TASKS)."""
        now = self.clock()
        if now - last.get(key, -1e18) < self.config.token_retry:
            return False
        last.pop(key, None)
        last[key] = now
        while len(last) > 4 * TEXT_TASKS:
            last.pop(next(iter(last)))
        return True

    def wire_token(self, data: Mapping[str, Any]) -> Token | None:
        """A token I sent or saw, with its tables resolved (None while some have not arrived, or when they
        prove it inconsistent)."""
        try:
            return Token.from_wire(data, self.store.lookup(str(data["task_id"])), schema_checked=True)
        except (TablesMissing, TokenError):
            return None

    def pass_on(self, rec: TaskRecord, tok: Token, hop: int) -> str | None:
        """Send ``tok`` (whose last turn is done) to the next live robot of its order, or finalize it;
        returns the robot it was sent to."""
        nxt = tok.next_robot(self.members.live())
        if nxt is None:
            self.finalize(rec, tok)
            return None
        if nxt == self.robot_id:  # recovered a token whose next turn is mine
            rec.token.hold(tok, hop - 1)
            self.take_turn(rec)
            return None
        sent = Handover(rec.task_id, nxt, hop, rec.injected_at, tok.to_wire())
        if self.publish("token", task_id=rec.task_id, **sent.fields()) is None:
            # cannot be sent (the node reported why): a lost hand-over nobody can resend; finish with the
            # turns taken so far instead of pretending the token moved on
            self.event("token_unsendable", f"{self.robot_id} cannot hand the token of {rec.task_id} to {nxt}: "
                       "publishing the allocation from the turns taken", "error", task_id=rec.task_id, to=nxt)
            self.finalize(rec, tok)
            return None
        rec.token.handed_over(sent, self.clock())
        return nxt

    # ------------------------------------------------------------------------------------------ failures
    def _skipped_live(self, sent: Handover, live: list[str]) -> str | None:
        """The first robot my hand-over ``sent`` passes over (before its addressee in the order, no turn yet)
        that is live now."""
        order, visited = sent.token.get("order") or [], set(sent.token.get("visited") or [])
        upto = order.index(sent.to) if sent.to in order else 0
        return next((r for r in order[:upto] if r not in visited and r != self.robot_id and r in live
                     and r not in self.members.lost), None)

    def keep_moving(self, rec: TaskRecord) -> None:
        """Once per step for the current task: resend or re-route my last hand-over, or (coordinator)
        recover a token whose sender is lost too."""
        if rec.allocation is not None or rec.state not in (TaskState.COMPUTING, TaskState.READY):
            return
        now = self.clock()
        live = self.members.live()
        sent, seen = rec.token.sent, rec.token.seen
        if sent is not None and (seen is None or seen.hop <= sent.hop):
            # I passed the token last: I answer for it until someone visibly moves it on
            if sent.to not in live:
                self.event("token_rerouted", f"{sent.to} is lost while the token of {rec.task_id} is addressed "
                           f"to it: {self.robot_id} passes it on", "warning", task_id=rec.task_id, lost=sent.to)
                tok = self.wire_token(sent.token)
                if tok is not None:
                    self.pass_on(rec, tok, sent.hop + 1)
            elif now - rec.token.sent_at >= self.config.token_retry:
                stuck = now - rec.token.progress_at >= self.config.forget_after
                skipped = self._skipped_live(sent, live) if stuck else None
                tok = self.wire_token(sent.token) if skipped else None
                if tok is not None:  # (a robot I passed over as lost is back, and for forget_after nothing came of
                    # my hand-over: the robots that hear it live refuse one that skips it, and resending it would
                    # stall the task for good, seed 376 of bench/sim.py; the token goes to it now)
                    self.event("token_rerouted", f"{skipped} is back while the token of {rec.task_id} skips it: "
                               f"{self.robot_id} passes it on to it", "warning", task_id=rec.task_id, back=skipped)
                    self.pass_on(rec, tok, sent.hop + 1)
                    return
                rec.token.resent(now)
                self.publish("token", task_id=rec.task_id, **sent.fields())
            return
        if seen is None or now - rec.token.progress_at < self.config.stall_timeout or not self.members.is_coordinator():
            return
        if (seen.sender is not None and seen.sender in live and seen.sender != self.robot_id
                and not self.members.restarted_since(seen.sender,
                                                     self.members.local_stamp(seen.sender, float(seen.stamp or 0.0)))
                and now - rec.token.progress_at < self.config.forget_after):
            return  # its sender answers for it (unless it restarted since, and forgot the hand-over), for up to
            # forget_after: an honest sender re-routes at once when the addressee is lost; one silent that long
            # never made the hand-over (a hostile one in its name, seen by me alone) and the task must go on
        # the token's sender is lost or restarted too: the coordinator recovers from the last hand-over it saw
        try:
            tok = Token.from_wire(seen.token, self.store.lookup(rec.task_id), schema_checked=True)
        except TablesMissing:
            return  # its tables have not all arrived here: try again at the next step
        except TokenError as exc:  # the tables that arrived since prove it inconsistent: no token is on its way
            self.event("message_rejected", f"{self.robot_id} forgets the hand-over of {rec.task_id} it saw from "
                       f"{seen.sender}: {exc}", "warning", task_id=rec.task_id)
            rec.token.forget_seen()
            return
        rec.token.progressed(now)
        if seen.to == self.robot_id:
            if rec.token.held is None and not rec.token.turn_taken:
                rec.token.hold(tok, seen.hop)
                self.take_turn(rec)
            return
        why = "restarted" if seen.sender in live else "lost"
        self.event("token_recovered", f"{self.robot_id} recovers the token of {rec.task_id} (hop {seen.hop}, "
                   f"sender {seen.sender} {why})", "warning", task_id=rec.task_id)
        if seen.to in live:
            self.publish("token", task_id=rec.task_id, **seen.fields())
        else:
            self.pass_on(rec, tok, seen.hop + 1)

    def forward_unknown(self, rec: TaskRecord) -> None:
        """A token held for a task whose new_task never arrived: pass it on without a turn after stall_timeout."""
        tr = rec.token
        if rec.state != TaskState.UNKNOWN or tr.held is None:
            return
        if self.clock() - tr.progress_at <= self.config.stall_timeout:
            return
        self.event("token_forwarded", f"{self.robot_id} never received task {rec.task_id}: passes its token on "
                   "without a turn", "warning", task_id=rec.task_id)
        tok = tr.pass_turn().copy()
        tok.visited.append(self.robot_id)
        self.pass_on(rec, tok, tr.hop + 1)

    # ------------------------------------------------------------------------------------------ the end
    def finish_pending(self, rec: TaskRecord) -> None:
        """Publish a finished token held back for want of a quorum, once there is one."""
        if rec.token.pending_final is not None and rec.allocation is None and self.members.settled():
            tok = rec.token.take_final()
            if tok is not None:
                self.finalize(rec, tok)

    def finalize(self, rec: TaskRecord, tok: Token) -> None:
        """The last turn is done: publish the allocation (mode ``token+optimal``: the cheaper of the token's
        and the team allocation over the tables it carries, the exact optimum when it fits its time budget,
        both attached)."""
        if rec.allocation is not None:
            return
        if not self.members.settled():  # cut off from the team (or just back): publish only with a quorum
            if rec.token.pending_final is None:
                self.event("allocation_held", f"{self.robot_id} holds the finished token of {rec.task_id}: no "
                           f"quorum (live {self.members.live()} of {self.members.team()})", "warning",
                           task_id=rec.task_id)
            rec.token.defer_final(tok)
            return
        order = [r for r in tok.order if r in tok.tables]
        if not order and rec.state == TaskState.UNKNOWN:
            # nobody priced the task and I never received it: nothing to allocate, and nothing I could check
            # an allocation against (a token for a task no robot knows: forged, or its new_task lost by all)
            self.event("token_dropped", f"{self.robot_id} drops the finished token of {rec.task_id}: no robot of "
                       "its order priced the task, and this robot never received it", "warning", task_id=rec.task_id)
            return
        token_alloc = tok.allocation()
        chosen: Allocation = token_alloc
        extra: dict[str, Any] = {}
        if rec.mode == AllocationMode.TOKEN_OPTIMAL and order:  # (no tables at all, all synthesis failed: the token)
            opt = team_allocate([tok.tables[r] for r in order], token_alloc)
            extra = {"token_result": token_alloc.to_json(), "optimal_result": opt.to_json()}
            if (len(opt.unassigned), opt.total_cost) < (len(token_alloc.unassigned), token_alloc.total_cost):
                chosen = opt
        body = chosen.to_json()
        body["timings"] = dict(body.get("timings") or {})
        if rec.origin is not None:
            extra["origin"] = dict(rec.origin)
        if rec.state != TaskState.UNKNOWN:  # (a robot that never received the task does not know them)
            extra["subtasks"] = list(rec.subtasks)
        # time since this robot received the task, on its own monotonic clock (a stamp difference across
        # two hosts' wall clocks is garbage when they disagree)
        since = max(0.0, self.clock() - rec.received_at) if rec.received_at is not None else 0.0
        sent = self.publish("allocation", task_id=rec.task_id, mode=rec.mode,
                            injected_at=rec.injected_at, time_from_injection=since,
                            order=order, turns=list(tok.visited), digests={r: tok.digest(r) for r in order},
                            **({"handover": rec.token.handover_text} if rec.token.handover_text else {}),
                            **body, **extra)
        self.event("allocation_published", f"{self.robot_id} published the allocation of {rec.task_id}: "
                   f"alpha={chosen.alpha}", task_id=rec.task_id)
        withdrawn = set(self.cancelled(rec.task_id, len(rec.subtasks)))
        unassignable = [j for j in chosen.unassigned if j not in withdrawn]  # (cancelled: nobody was to take them)
        if unassignable:
            why = {str(j): rec.reasons[j] for j in unassignable if j in rec.reasons}
            self.event("task_unassignable", f"no robot can take sub-tasks {unassignable} of "
                       f"{rec.task_id}" + "".join(f"; {r}" for r in why.values()), "warning", task_id=rec.task_id,
                       unassigned=unassignable, reasons=why)
        if sent is not None:  # applied now; our own copy arriving later is ignored as a duplicate
            self.adopt(*sent)
        else:
            self.event("allocation_unsendable", f"{self.robot_id} could not publish the allocation of "
                       f"{rec.task_id}", "error", task_id=rec.task_id)
