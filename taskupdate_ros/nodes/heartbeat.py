"""A robot's heartbeats: the ``robot_state`` it publishes (at a step when what the team acts on changed, else every
``quiet_beat``: nodes/beat_pacer.py) and what it reads in its peers' (moved out of nodes/robot.py, issue 21 item 9).

:meth:`Heartbeats.publish` builds this robot's heartbeat (status, plan view, task report, the tables it waits
for, its team digest, its body's and its log's status).  :meth:`Heartbeats.on_robot_state` reads a peer's: a
heartbeat of my own id from another process is a key compromise; a team file that differs (its digest:
:attr:`Heartbeats.team_digest`) makes the sender an outsider, reported once; otherwise liveness
(:mod:`~taskupdate_ros.nodes.membership`), the tables it lacks resent, its completed prefix noted in the ledger,
its clock offset, rejoin and restart reported, catch-up for a robot that appeared, and the allocation it missed
answered by the coordinator.

A robot restarted with its ``state_dir`` takes a peer's heartbeat of the boot its previous run knew as live only
once that heartbeat echoes its own new boot (security/envelope.py, ``unconfirmed``): it lists such peers in its
``confirm`` field, and a peer named there answers with ``hello`` (robot -> that robot's boot) while it is asked.
Both fields are empty, and left out, in the steady state.

**An unchanged heartbeat** (issue 23: in a ``taskupdate team`` process every heartbeat of 100 robots reaches each
of 25 nodes): the nodes of one process share its parse and a *content key*, the heartbeat less its stamp, seq,
signature and execution progress (:func:`~taskupdate_ros.nodes.decode_cache.beat_key`).  Once a node has fully
handled a heartbeat of a peer (a member of its team, not lost, asking for no tables), the next ones with the
same key skip what depends on the content only and would do the same again (the sender and role checks, the
team digest comparison, ``confirm``, the tables it wants, the restart and rejoin checks): they refresh the peer's
liveness, latest heartbeat and clock sample (:meth:`Membership.heard_again`) and run what depends on this node's
state (the prefix ledger, the missed allocation, a pending start).  Every heartbeat is still verified by each
node (signature, boot, replay by (sender, boot, seq)) before it gets here; a different key, a peer counted lost,
or a change of this node's team digest takes the full path.

**A heartbeat that needs no check yet** (issue 23, item 3: a robot process alone verifies every peer's heartbeat,
about 100 us of Ed25519 each, 25 a second at n = 100): a peer's heartbeat that says what the last one this node
verified and handled from it said (the same content key: all but stamp, seq, signature and execution progress;
the same boot, a higher seq) and arrives less than ``resample_after`` (0.45 of the liveness timeout) after that
one is put aside unchecked (:meth:`Heartbeats.unneeded`), the newest one per peer: nothing of it is taken, not
its seq, not its time, not its content.  The next heartbeat that is due (or changed) is checked at once and
supersedes it; so a quiet peer, a beat every quarter of the liveness timeout, is verified every other beat.  Only
if no checked heartbeat follows, because the peer stopped, is the one put aside checked, at the step at which
the peer's silence nears the timeout (:meth:`Heartbeats.check_late`), and, if genuine, it counts as heard when
it arrived: a dead peer is found lost ``liveness_timeout`` after its last genuine heartbeat, as before.  A forged
copy of an unchanged heartbeat costs a parse, or one check if it displaced the genuine one put aside (then the
peer is found lost up to one beat early).  A peer counted lost, one whose heartbeat changed, or that asks for
tables or a confirmation, or that is replanning, is verified at once.  In a `taskupdate team` process (the parse
and the signature checks shared: nodes/decode_cache.py) nothing is put aside: the shared parse already makes a
repeated heartbeat cheap there.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.nodes import cancellation, decode_cache, recovery
from taskupdate_ros.nodes.admission import AdmissionLimits
from taskupdate_ros.nodes.beat_pacer import BeatPacer
from taskupdate_ros.nodes.clocks import describe as describe_skew
from taskupdate_ros.nodes.events import jsonable
from taskupdate_ros.nodes.inbox import MAX_REPORTED_SENDERS
from taskupdate_ros.nodes.membership import Heard
from taskupdate_ros.nodes.task_state import RobotStatus
from taskupdate_ros.security.content import ContentError

if TYPE_CHECKING:
    from taskupdate_ros.nodes.robot import RobotNode


_AGAIN = Heard()  # a heartbeat on the short path: neither new, nor back, nor restarted


def _content(msg: dict[str, Any]) -> dict[str, Any]:
    """A heartbeat less what changes at every beat of a peer whose heartbeat the team acts on did not change (its
    boot is compared on its own)."""
    return {k: v for k, v in msg.items() if k not in decode_cache.VOLATILE}


class Heartbeats:
    """Publishing and reading ``robot_state`` for one robot node (its planner, runner, book, members, log...)."""

    def __init__(self, node: RobotNode) -> None:
        self.node = node
        self.mismatch_reported: OrderedDict[tuple[str, str], None] = OrderedDict()
        self.pacer = BeatPacer(node.t.monotonic)  # an unchanged heartbeat every quiet_beat, not every step
        self._digest: tuple[Any, str] | None = None
        self.asked: dict[str, str] = {}  # robot -> its boot: it asks me to echo it (its heartbeat's ``confirm``)
        # robot -> (content key, my digest state) of its last heartbeat, handled in full, that the next ones with
        # the same key may take the short path after (module docstring); popped by any other full pass
        self._unchanged: dict[str, tuple[str, Any]] = {}
        self.short = 0  # heartbeats taken on the short path (tests, benchmarks)
        # robot -> (boot, seq, content, arrival on my monotonic clock) of its last heartbeat I verified and handled
        # as a member's, quiet; robot -> (text, arrival) of the newest one put aside since (module docstring)
        self._checked: dict[str, tuple[str, int, dict[str, Any], float]] = {}
        self._aside: dict[str, tuple[str, float]] = {}
        self._late: float | None = None  # the arrival of the heartbeat check_late is checking now
        self.check: Callable[[Any], None] | None = None  # the checked receiver (nodes/inbox.py), set by the node
        self.unchecked = 0  # heartbeats put aside by unneeded (tests, benchmarks)
        self.checked_late = 0  # of those, checked by check_late

    @property
    def team_digest(self) -> str | None:
        """The digest of my team file (None: insecure), announced in every heartbeat: with the voters and the
        queue bounds when they are not the defaults, since the ledger applies both (robots that differ in them
        would decide differently on the same entries: they do not count each other)."""
        node = self.node
        team = node.codec.team
        if team is None:
            return None
        # computed once: it hashed 100 voters per heartbeat, 12 % of a team process's time at n = 100 (issue 23)
        key = (id(team), tuple(node.voters or ()), node.order.limits)
        if self._digest is not None and self._digest[0] == key:
            return self._digest[1]
        extra = []
        if node.voters is not None and sorted(node.voters) != sorted(team.robots()):
            extra.append(",".join(sorted(node.voters)))
        if node.order.limits != AdmissionLimits():
            extra.append(f"queue {node.order.limits.per_operator}/{node.order.limits.total}")
        digest = team.digest() if not extra else hashlib.sha256("|".join([team.digest(), *extra]).encode()).hexdigest()
        self._digest = (key, digest)
        return digest

    def publish(self, paced: bool = False) -> None:
        """This robot's heartbeat (after reporting a completed prefix); ``paced`` (the step's): only if what the
        team acts on changed or ``quiet_beat`` has passed (nodes/beat_pacer.py).  The other callers (a status
        change, the start, a cancel's answer) always send it."""
        node = self.node
        v = node.planner.view()
        run = node.runner
        if run.is_running() or run.status is RobotStatus.WAITING:
            if run.status is not RobotStatus.WAITING:
                run.set_status(RobotStatus.CYCLING if v.prefix_complete and v.cycle else RobotStatus.EXECUTING)
            if v.prefix_complete and not run.last_prefix_complete and run.current_task_of_behaviour:
                node.event("prefix_complete", f"{node.robot_id} completed the prefix of its behaviour for task "
                           f"{run.current_task_of_behaviour}; cycling", task_id=run.current_task_of_behaviour,
                           assigned=v.assigned, satisfied=v.satisfied)
            run.last_prefix_complete = v.prefix_complete
        fields = self.fields(v)
        if paced and not self.pacer.due(fields, node.config.quiet_beat):
            return
        self.pacer.sent(fields)
        node.members.note_beat()
        node._publish("robot_state", **fields)

    def fields(self, v: Any) -> dict[str, Any]:
        """The heartbeat's fields, from the planner's view ``v`` (robot_state.schema.json)."""
        node = self.node
        run = node.runner
        cur = node.book.current_record()
        digest = self.team_digest
        return dict(robot=node.robot_id, status=run.status.value,
                    task_id=node.book.current or run.current_task_of_behaviour, step=node.step, region=v.region,
                    actions=list(v.actions), buchi_state=jsonable(v.buchi_state),
                    plan={"prefix": list(v.prefix), "cycle": list(v.cycle)}, phase=v.phase,
                    progress={"index": v.index, "prefix_len": len(v.prefix), "cycle_len": len(v.cycle)},
                    prefix_complete=v.prefix_complete, assigned=list(v.assigned), satisfied=list(v.satisfied),
                    tables_ready=bool(cur is not None and cur.tables is not None),
                    token=cur.task_id if cur is not None and cur.token.held is not None else None,
                    queued=node.queued(), boot=node.boot, allocated=node.book.allocated_ids(),
                    tasks=cancellation.task_report(node),
                    **({"insecure": True} if node.insecure else {}), **node.held.wants_tables(),
                    **({"team_digest": digest} if digest else {}),
                    **(node.body.heartbeat() if node.body is not None else {}),
                    consensus=node.order.status(), **node.resume.heartbeat(), **self._echo_fields())

    def _echo_fields(self) -> dict[str, Any]:
        """``confirm``: the peers whose boot my previous run knew, heard without an echo of my boot; ``hello``: the
        boot of each robot that asks me (security/envelope.py)."""
        verifier = self.node.codec.verifier
        confirm = verifier.awaiting() if verifier is not None else []
        return {**({"confirm": confirm} if confirm else {}), **({"hello": dict(self.asked)} if self.asked else {})}

    def _note_ask(self, rid: str, msg: dict[str, Any]) -> None:
        auth = msg.get("auth")
        boot = auth.get("boot") if isinstance(auth, dict) else None
        if self.node.robot_id in (msg.get("confirm") or ()) and isinstance(boot, str):
            self.asked[rid] = boot
        else:
            self.asked.pop(rid, None)

    def unneeded(self, data: Any) -> bool:
        """``data`` is a heartbeat that needs no check yet (module docstring): it repeats, less than
        ``resample_after`` later, the last one this node verified and handled from its sender.  Reads nothing into
        this node: any doubt (not JSON, another boot, a seq not higher, another content, a lost peer, a shared
        parse) is False, and the sample takes the checked path."""
        if decode_cache.enabled() or not isinstance(data, str) or len(data) > KINDS["robot_state"].max_bytes:
            return False
        try:
            msg = json.loads(data)
        except (ValueError, RecursionError):
            return False
        if not isinstance(msg, dict) or not isinstance(msg.get("sender"), str):
            return False
        rid: str = msg["sender"]
        last = self._checked.get(rid)
        if last is None:
            return False
        boot, seq, content, heard = last
        node = self.node
        auth = msg.get("auth")
        now = node.t.monotonic()
        if (not isinstance(auth, dict) or auth.get("boot") != boot or type(auth.get("seq")) is not int
                or auth["seq"] <= seq or now - heard >= node.config.resample_after
                or rid in node.members.lost or _content(msg) != content):
            return False
        self.unchecked += 1
        self._aside[rid] = (data, now)
        return True

    def check_late(self) -> None:
        """Check the heartbeat put aside of every peer whose last checked one is nearly ``liveness_timeout`` old (two
        steps short of it; called every step before the silent are counted lost): genuine, it counts as heard
        when it arrived (module docstring)."""
        node = self.node
        now = node.t.monotonic()
        due = node.config.liveness_timeout - 2 * node.config.step_period
        # (a peer's entry here has one in _checked: both are dropped together)
        late = [rid for rid in self._aside if now - self._checked[rid][3] >= due]
        for rid in late:
            text, at = self._aside.pop(rid)
            if self.check is None:
                continue
            self.checked_late += 1
            self._late = at
            try:
                self.check(text)
            finally:
                self._late = None

    def _note_checked(self, rid: str, msg: dict[str, Any]) -> None:
        """``rid``'s heartbeat ``msg`` was verified and handled as a member's: the next ones that repeat it may need
        no check yet (:meth:`unneeded`), unless it asks for something or it is replanning."""
        self._aside.pop(rid, None)
        auth = msg.get("auth")
        if (isinstance(auth, dict) and isinstance(auth.get("boot"), str) and type(auth.get("seq")) is int
                and not msg.get("wants_tables") and not msg.get("confirm") and not msg.get("hello")
                and msg.get("status") != RobotStatus.REPLANNING.value):
            at = self._late if self._late is not None else self.node.t.monotonic()
            self._checked[rid] = (auth["boot"], auth["seq"], _content(msg), at)
        else:
            self._checked.pop(rid, None)

    def on_robot_state(self, msg: dict[str, Any], text: str | None) -> None:
        """A heartbeat (the codec lets only robots send robot_state; ``msg`` is read-only: nodes.decode_cache)."""
        node = self.node
        rid = msg["robot"]
        key = decode_cache.beat_key(text)
        last = self._unchanged.pop(rid, None)
        if (key is not None and last is not None and last[0] is key and last[1] is self._digest
                and rid not in node.members.lost):
            self._unchanged[rid] = last  # (the key is one object per content: nodes.decode_cache)
            self.short += 1
            skew = node.members.heard_again(rid, msg)
            self._node_part(rid, msg, _AGAIN if skew is None else Heard(skew=skew))
            return
        if self._full(rid, msg):
            if key is not None and not msg.get("wants_tables"):
                self._unchanged[rid] = (key, self._digest)
            if key is None:
                self._note_checked(rid, msg)
        else:
            self._checked.pop(rid, None)
            self._aside.pop(rid, None)

    def _full(self, rid: str, msg: dict[str, Any]) -> bool:
        """Every step of a heartbeat; True if it was heard as a member's (the short path may follow it)."""
        node = self.node
        if rid != msg["sender"]:
            raise MessageError(f"robot_state for {rid!r} sent by {msg['sender']!r}")
        team = node.codec.team
        if team is not None and team.role(rid) != "robot":
            raise ContentError(f"robot_state of {rid!r}, not a robot of the team file")
        if rid == node.robot_id:
            if msg.get("boot") not in (None, node.boot):
                node.inbox.compromised(rid, "a heartbeat of its own id from another process, signed with its key")
            return False
        self._note_ask(rid, msg)
        if not self._same_team(rid, msg):
            return False  # not a member for me: never live (but in the quorum's count: neither side decides alone)
        heard = node.members.heard(msg, at=self._late)
        # tables it lacks, sent again byte for byte: my own, and any robot's whose signed message I kept, since
        # their owner may have restarted since and lost it (the robots that kept it answer in turn: below)
        for task_id, owner in node.tokens.wants_to_answer(rid, msg.get("wants_tables") or []):
            resend = node.tokens.tables_to_resend(task_id, owner)
            if resend is not None:
                node.t.publish(node.topics["tables"], resend)
        self._node_part(rid, msg, heard)
        return True

    def _node_part(self, rid: str, msg: dict[str, Any], heard: Heard) -> None:
        """What a heartbeat does that depends on this node's state as well (every heartbeat, short path or not)."""
        node = self.node
        tid = msg.get("task_id")
        if tid and msg.get("prefix_complete") and msg["status"] in ("executing", "cycling"):
            known = node.book.get(tid)
            stamp = (node.members.local_stamp(known.allocation.get("sender"), known.allocation_stamp)
                     if known is not None and known.allocation is not None else None)  # (on my clock)
            node.ledger.completed(tid, rid, msg.get("satisfied", []), stamp)
        if heard.skew is not None:
            mine = f"{node.robot_id}'s"
            node.event("clock_skew", f"{describe_skew(rid, heard.skew, mine)}: nothing depends on "
                       "it (timeouts are monotonic, replay protection is by boot and seq), but check its time "
                       "service", "warning", robot=rid, offset_s=round(heard.skew, 3),
                       bound_s=node.members.clocks.bound)
        if heard.rejoined:
            node.event("robot_rejoined", f"{rid} is back after being lost", robot=rid)
        elif heard.restarted:
            node.event("robot_restarted", f"{rid} restarted: " + ("it resumes its earlier boot's share once the log "
                       "commits it" if msg.get("resume") else "its unfinished sub-tasks are re-allocated"), robot=rid)
        if heard.appeared:
            node._republish(recovery.catch_up(rid, node.book, node.members, KINDS["allocation"].qos.depth))
        if msg["status"] == "replanning" and isinstance(tid, str) and tid not in (msg.get("allocated") or []):
            # it is still working on a task I know as allocated (it missed the allocation: its publisher's
            # history moved on, or it was cut off): the coordinator for it sends the allocation again
            rec = node.book.get(tid)
            if (rec is not None and rec.allocation_text and rid not in rec.answered
                    and node.members.is_coordinator(excluding=rid)):
                rec.answer_later(rid, node.t.monotonic() + node.config.token_retry)
        node.runner.retry_pending()

    def _same_team(self, rid: str, msg: dict[str, Any]) -> bool:
        """``rid``'s heartbeat carries my team digest (or I have none); otherwise it is an outsider, reported once
        per digest."""
        node = self.node
        mine = self.team_digest  # (once per heartbeat: it hashes the voters and the bounds)
        if mine is None or msg.get("team_digest") == mine:
            node.inbox.let_in(rid)
            return True
        key = (rid, str(msg.get("team_digest")))
        if key not in self.mismatch_reported:
            self.mismatch_reported[key] = None
            while len(self.mismatch_reported) > MAX_REPORTED_SENDERS:
                self.mismatch_reported.popitem(last=False)
            theirs = str(msg.get("team_digest") or "none")[:12]
            node.event("team_mismatch", f"{rid}'s team file differs from {node.robot_id}'s (digest {theirs}, "
                       f"mine {mine[:12]}): it is not counted as a member until both use the "
                       "same team file", "error", robot=rid, theirs=msg.get("team_digest"), mine=mine)
        node.members.note_outsider(rid)
        node.inbox.shut_out(rid)
        return False
