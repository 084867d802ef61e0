"""Alg. 3 on the wire, for one robot: start the token, take a turn, hand it over, keep it moving through
lost messages and lost robots, and publish the allocation when the last turn is done.

One :class:`TokenProtocol` per node; it decides and sends token messages, and gives the allocation it
publishes to ``adopt`` (the node applies its own message directly, without decoding it again).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from taskupdate_ros.allocation import Allocation, Token, new_token, optimal_allocate, token_turn
from taskupdate_ros.errors import MessageError
from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.reliability import ReliabilityConfig
from taskupdate_ros.nodes.tasks import TaskRecord, TaskState

Publish = Callable[..., "tuple[dict[str, Any], str] | None"]  # (kind, **fields) -> (message, text) or None
Adopt = Callable[[dict[str, Any], str], None]


class TokenProtocol:
    def __init__(self, robot_id: str, config: ReliabilityConfig, clock: Callable[[], float], members: Membership,
                 publish: Publish, event: Callable[..., None], adopt: Adopt) -> None:
        self.robot_id = robot_id
        self.config = config
        self.clock = clock
        self.members = members
        self.publish = publish
        self.event = event
        self.adopt = adopt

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
        tr.held, tr.hop = new_token(rec.task_id, len(rec.subtasks), live), 0
        self.event("token_started", f"{self.robot_id} starts the token for {rec.task_id}, order {live}",
                   task_id=rec.task_id, order=live)

    def observe(self, rec: TaskRecord, msg: dict[str, Any]) -> None:
        """Every robot watches the hand-overs: progress, and the copy to recover from."""
        if rec.token.seen is None or msg["hop"] > rec.token.seen["hop"]:
            rec.token.seen, rec.token.progress_at = msg, self.clock()

    def accept(self, rec: TaskRecord, tok: Token, msg: dict[str, Any]) -> bool:
        """A token addressed to me: keep it until I can take my turn (False: stale, duplicate or too late)."""
        tr = rec.token
        if rec.allocation is not None or msg["hop"] <= tr.hop:
            return False  # already allocated, or a stale / duplicated copy
        if tr.turn_taken:
            if self.robot_id in tok.visited:
                return False  # already had my turn on this chain
            # my turn went into a copy the team did not continue (I was counted as lost and my hand-over lost the
            # race with the take-over): the chain that survived never saw me, so I take my turn on it
            self.event("token_returned", f"{self.robot_id} takes its turn on {rec.task_id} again (hop {msg['hop']}): "
                       "its earlier hand-over was superseded by a take-over", "warning", task_id=rec.task_id,
                       hop=msg["hop"])
            tr.turn_taken = False
        elif self.robot_id in tok.visited:
            raise MessageError(f"token for {rec.task_id} says {self.robot_id} already had its turn")
        if rec.state in (TaskState.REJECTED, TaskState.DONE):
            return False
        tr.held, tr.hop = tok, int(msg["hop"])
        return True

    def take_turn(self, rec: TaskRecord) -> None:
        tr = rec.token
        if tr.held is None or rec.state != TaskState.READY or tr.turn_taken or rec.allocation is not None:
            return
        if self.members.self_silent():
            return  # possibly counted as lost: heartbeat and read the hand-overs first (the watchdog retries)
        seen = tr.seen
        if seen is not None and seen["hop"] > tr.hop and seen["to"] != self.robot_id:
            # the token was passed on past me (I was counted as lost): exactly one robot took it over, and it
            # was not me; I never continue that copy (a later hand-over addressed to me is accepted as usual)
            self.event("token_superseded", f"{self.robot_id} drops its copy of the token of {rec.task_id} (hop "
                       f"{tr.hop}): {seen['sender']} passed it on to {seen['to']} (hop {seen['hop']})", "warning",
                       task_id=rec.task_id, hop=tr.hop, by=seen["sender"])
            tr.held = None
            return
        if self.robot_id not in tr.held.order:  # joined after the token started: nothing to do on it
            tr.held = None
            return
        if rec.tables is None:  # synthesis failed: a turn that takes nothing and adds no tables
            tok = tr.held.copy()
            tok.visited.append(self.robot_id)
        else:
            tok = token_turn(tr.held, rec.tables)
        tr.turn_taken, tr.held, tr.progress_at = True, None, self.clock()
        nxt = self.pass_on(rec, tok, tr.hop + 1)
        if nxt is not None:
            self.event("token_passed", f"{self.robot_id} took its turn on {rec.task_id} and passed the token to "
                       f"{nxt}", task_id=rec.task_id, to=nxt, alpha=list(tok.alpha))

    def pass_on(self, rec: TaskRecord, tok: Token, hop: int) -> str | None:
        """Send ``tok`` (whose last turn is done) to the next live robot of its order, or finalize it;
        returns the robot it was sent to."""
        nxt = tok.next_robot(self.members.live())
        if nxt is None:
            self.finalize(rec, tok)
            return None
        if nxt == self.robot_id:  # recovered a token whose next turn is mine
            rec.token.held, rec.token.hop = tok, hop - 1
            self.take_turn(rec)
            return None
        rec.token.sent = {"to": nxt, "hop": hop, "injected_at": rec.injected_at, "token": tok.to_json()}
        rec.token.sent_at = self.clock()
        self.publish("token", task_id=rec.task_id, **rec.token.sent)
        return nxt

    # ------------------------------------------------------------------------------------------ failures
    def keep_moving(self, rec: TaskRecord) -> None:
        """Once per step for the current task: resend or re-route my last hand-over, or (coordinator)
        recover a token whose sender is lost too."""
        if rec.allocation is not None or rec.state not in (TaskState.COMPUTING, TaskState.READY):
            return
        now = self.clock()
        live = self.members.live()
        sent, seen = rec.token.sent, rec.token.seen
        if sent is not None and (seen is None or seen["hop"] <= sent["hop"]):
            # I passed the token last: I answer for it until someone visibly moves it on
            if sent["to"] not in live:
                self.event("token_rerouted", f"{sent['to']} is lost while the token of {rec.task_id} is addressed "
                           f"to it: {self.robot_id} passes it on", "warning", task_id=rec.task_id, lost=sent["to"])
                self.pass_on(rec, Token.from_json(sent["token"], schema_checked=True), sent["hop"] + 1)
            elif now - rec.token.sent_at >= self.config.token_retry:
                rec.token.sent_at = now
                self.publish("token", task_id=rec.task_id, **sent)
            return
        if seen is None or now - rec.token.progress_at < self.config.stall_timeout or not self.members.is_coordinator():
            return
        if seen["sender"] in live and seen["sender"] != self.robot_id:
            return  # its sender answers for it
        # the token's sender is lost too: the coordinator recovers from the last hand-over it saw
        rec.token.progress_at = now
        tok = Token.from_json(seen["token"], schema_checked=True)
        if seen["to"] == self.robot_id:
            if rec.token.held is None and not rec.token.turn_taken:
                rec.token.held, rec.token.hop = tok, int(seen["hop"])
                self.take_turn(rec)
            return
        self.event("token_recovered", f"{self.robot_id} recovers the token of {rec.task_id} (hop {seen['hop']}, "
                   f"sender {seen['sender']} lost)", "warning", task_id=rec.task_id)
        if seen["to"] in live:
            self.publish("token", task_id=rec.task_id, **{k: seen[k] for k in ("to", "hop", "injected_at", "token")
                                                          if k in seen})
        else:
            self.pass_on(rec, tok, int(seen["hop"]) + 1)

    def forward_unknown(self, rec: TaskRecord) -> None:
        """A token held for a task whose new_task never arrived: pass it on without a turn after stall_timeout."""
        tr = rec.token
        if rec.state != TaskState.UNKNOWN or tr.held is None:
            return
        if self.clock() - tr.progress_at <= self.config.stall_timeout:
            return
        self.event("token_forwarded", f"{self.robot_id} never received task {rec.task_id}: passes its token on "
                   "without a turn", "warning", task_id=rec.task_id)
        tok = tr.held.copy()
        tok.visited.append(self.robot_id)
        tr.held, tr.turn_taken = None, True
        self.pass_on(rec, tok, tr.hop + 1)

    # ------------------------------------------------------------------------------------------ the end
    def finish_pending(self, rec: TaskRecord) -> None:
        """Publish a finished token held back for want of a quorum, once there is one."""
        if rec.token.pending_final is not None and rec.allocation is None and self.members.settled():
            tok, rec.token.pending_final = rec.token.pending_final, None
            self.finalize(rec, tok)

    def finalize(self, rec: TaskRecord, tok: Token) -> None:
        """The last turn is done: publish the allocation (mode ``token+optimal``: the cheaper of the token's
        and the exact optimum over the tables it carries, both attached)."""
        if rec.allocation is not None:
            return
        if not self.members.settled():  # cut off from the team (or just back): publish only with a quorum
            if rec.token.pending_final is None:
                self.event("allocation_held", f"{self.robot_id} holds the finished token of {rec.task_id}: no "
                           f"quorum (live {self.members.live()} of {self.members.team()})", "warning",
                           task_id=rec.task_id)
            rec.token.pending_final = tok
            return
        order = [r for r in tok.order if r in tok.tables]
        token_alloc = tok.allocation()
        chosen: Allocation = token_alloc
        extra: dict[str, Any] = {}
        if rec.mode == "token+optimal":
            opt = optimal_allocate([tok.tables[r] for r in order])
            extra = {"token_result": token_alloc.to_json(), "optimal_result": opt.to_json()}
            if (len(opt.unassigned), opt.total_cost) < (len(token_alloc.unassigned), token_alloc.total_cost):
                chosen = opt
        body = chosen.to_json()
        body["timings"] = dict(body.get("timings") or {})
        if rec.origin is not None:
            extra["origin"] = dict(rec.origin)
        sent = self.publish("allocation", task_id=rec.task_id, mode=rec.mode, subtasks=list(rec.subtasks),
                            injected_at=rec.injected_at, time_from_injection=max(0.0, self.clock() - rec.injected_at),
                            order=order, **body, **extra)
        self.event("allocation_published", f"{self.robot_id} published the allocation of {rec.task_id}: "
                   f"alpha={chosen.alpha}", task_id=rec.task_id)
        if chosen.unassigned:
            why = {str(j): rec.reasons[j] for j in chosen.unassigned if j in rec.reasons}
            self.event("task_unassignable", f"no robot can take sub-tasks {list(chosen.unassigned)} of "
                       f"{rec.task_id}" + "".join(f"; {r}" for r in why.values()), "warning", task_id=rec.task_id,
                       unassigned=list(chosen.unassigned), reasons=why)
        if sent is not None:  # applied now; our own copy arriving later is ignored as a duplicate
            self.adopt(*sent)
