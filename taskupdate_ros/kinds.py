"""The message kinds of the team, declared once: :data:`KINDS`.

Each :class:`MessageKind` is one line of the registry: its name (the message's ``type``), its topic (the last
segment of the topic name, under the namespace, or under ``<namespace>/<robot_id>`` for a robot's own topics),
its JSON Schema in ``msg_schemas/``, its QoS (reliability, durability, history depth), the roles whose members
may sign it, its size bound and the nodes that receive it.  Everything else is built from here:

- the codec's schema lookup and size limit (``nodes.messages``),
- the envelope's role rules and its durable kinds (``security.envelope.Verifier``: :meth:`KindRegistry.may_send`,
  :attr:`MessageKind.durable`),
- the QoS of every topic (``transport.base.qos_for``, which the dds, rclpy and local transports use) and the
  middleware's sample-size limit (``transport.dds.MAX_SAMPLE_BYTES``),
- how long a receiver may leave a topic's samples waiting (``receive_delay``: ``transport.base.receive_delay_for``;
  the dds transport takes such a topic in batches instead of waking for each sample),
- the subscriptions of the robot node, the monitor (``watch``, the dashboard), the injector, the consensus adapter,
  the executor topic and the body simulator (``nodes.messages.bind``: a node gives one callback per kind the
  registry names it a handler of, no more, no fewer),
- the topic table of docs/ARCHITECTURE.md (:meth:`KindRegistry.markdown`; a test keeps the two equal).

A new kind is one entry here plus its schema file; tests check that every kind has a schema, a QoS and a handler
and that no other module lists the kinds by hand.  Pure data: no transport, node or middleware import.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass

MAX_MESSAGE_BYTES = 1_000_000  # one robot's tables at m = 16 (the largest message) stay below this
ROLES = ("robot", "operator", "supervisor", "body")  # the team file's roles (security/keys.py checks a member's)
# roles whose members may cancel any operator's task (an operator: only the tasks it injected); the committed log's
# ledger holds the team file's members of these roles (security.keys.Team.cancellers, consensus.LedgerLimits)
CANCEL_ANY = frozenset({"supervisor"})
# the nodes that receive messages (each binds one callback per kind whose ``handlers`` name it)
HANDLERS = ("robot", "monitor", "injector", "consensus", "executor", "body")
RELIABILITY = ("reliable", "best_effort")
DURABILITY = ("volatile", "transient_local")
SCHEMA_SUFFIX = ".schema.json"
MAX_RECEIVE_DELAY_S = 1.0  # a kind's receive_delay (below): well under the default liveness timeout (at least 3 s)


@dataclass(frozen=True)
class QosProfile:
    """The part of a ROS 2 QoS profile the project uses (history is always KEEP_LAST ``depth``)."""

    reliability: str = "reliable"  # "reliable" | "best_effort"
    durability: str = "volatile"  # "volatile" | "transient_local"
    depth: int = 10

    def __post_init__(self) -> None:
        if self.reliability not in RELIABILITY:
            raise ValueError(f"bad reliability {self.reliability!r}")
        if self.durability not in DURABILITY:
            raise ValueError(f"bad durability {self.durability!r}")
        if self.depth < 1:
            raise ValueError("depth must be >= 1")


def topic_name(namespace: str, topic: str) -> str:
    """``("/taskupdate", "token") -> "/taskupdate/token"`` (namespace normalised to one leading slash)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{topic}"


@dataclass(frozen=True)
class MessageKind:
    """One message kind: see the module's docstring."""

    name: str  # the message's "type"
    topic: str  # the topic's last segment
    qos: QosProfile
    senders: frozenset[str]  # roles whose members may sign it
    handlers: tuple[str, ...]  # nodes that subscribe to it (HANDLERS)
    content: str  # what it carries (the docs' topic table)
    per_robot: bool = False  # on <namespace>/<robot_id>/<topic> (a robot and its body), else team-wide
    max_bytes: int = MAX_MESSAGE_BYTES
    schema: str = ""  # file in msg_schemas/ (default: <name>.schema.json)
    # named by its digest in what decides (a token, an allocation), deciding nothing itself: any boot's copy is valid
    # history, that of a boot the receiver's previous run knew included (security.envelope.Verifier)
    addressed: bool = False
    # a message for one robot alone may go on <namespace>/<robot_id>/<topic>, its inbox, which only that robot reads
    # (transport.base.Transport.publish_to): the n - 1 followers' answers to the log's leader reach the leader only,
    # not every robot (issue 23, item 3)
    inbox: bool = False
    # a receiver may leave this kind's samples waiting up to this many seconds (monotonic) and take them together
    # (transport.dds: its reader does not wake the loop; issue 23 item 3); 0: at once.  Only for what nothing
    # latency-critical depends on, and the reader's history must hold what arrives in that time
    receive_delay: float = 0.0

    def __post_init__(self) -> None:
        if not self.schema:
            object.__setattr__(self, "schema", self.name + SCHEMA_SUFFIX)
        bad_roles = sorted(set(self.senders) - set(ROLES))
        bad_handlers = sorted(set(self.handlers) - set(HANDLERS))
        if not self.senders or bad_roles:
            raise ValueError(f"message kind {self.name}: senders must be roles among {', '.join(ROLES)}, "
                             f"got {sorted(self.senders)}")
        if not self.handlers or bad_handlers:
            raise ValueError(f"message kind {self.name}: handlers must be nodes among {', '.join(HANDLERS)}, "
                             f"got {list(self.handlers)}")
        if not 0 < self.max_bytes <= MAX_MESSAGE_BYTES:
            raise ValueError(f"message kind {self.name}: max_bytes must be in [1, {MAX_MESSAGE_BYTES}]")
        if not 0.0 <= self.receive_delay <= MAX_RECEIVE_DELAY_S:
            raise ValueError(f"message kind {self.name}: receive_delay must be in [0, {MAX_RECEIVE_DELAY_S:g}] s, "
                             f"got {self.receive_delay!r}")

    @property
    def durable(self) -> bool:
        """Transient-local: replayed to late joiners (the envelope keeps older boots' copies valid history)."""
        return self.qos.durability == "transient_local"

    def topic_in(self, namespace: str, robot: str | None = None) -> str:
        """The full topic name under ``namespace`` (and ``robot``, which a per-robot kind needs)."""
        if self.per_robot != (robot is not None):
            raise ValueError(f"message kind {self.name}: " +
                             ("a per-robot topic needs the robot" if self.per_robot else "a team topic has no robot"))
        return topic_name(namespace, f"{robot}/{self.topic}" if robot is not None else self.topic)

    def inbox_in(self, namespace: str, robot: str) -> str:
        """The inbox topic of ``robot`` for a team-wide kind with ``inbox``: <namespace>/<robot>/<topic>."""
        if not self.inbox or self.per_robot:
            raise ValueError(f"message kind {self.name} has no inbox topics")
        return topic_name(namespace, f"{robot}/{self.topic}")


class KindRegistry(Mapping[str, MessageKind]):
    """The kinds by name, in declaration order (the order a node subscribes in: the robot takes allocations
    before new tasks, so a restarting robot that gets both replayed learns which tasks are done first)."""

    def __init__(self, kinds: Iterable[MessageKind]) -> None:
        self._kinds: dict[str, MessageKind] = {}
        self._topics: dict[str, MessageKind] = {}
        for k in kinds:
            self._add(k)

    def _add(self, k: MessageKind) -> None:
        if k.name in self._kinds or k.topic in self._topics:
            raise ValueError(f"message kind {k.name}: name or topic {k.topic!r} declared twice")
        self._kinds[k.name] = k
        self._topics[k.topic] = k

    @contextmanager
    def scratch(self, kind: MessageKind) -> Iterator[MessageKind]:
        """For tests: ``kind`` is one more entry of this registry while the block runs (then removed), to show
        that a kind declared here alone works everywhere (codec, envelope, QoS, subscriptions, docs)."""
        self._add(kind)
        try:
            yield kind
        finally:
            del self._kinds[kind.name], self._topics[kind.topic]

    @property
    def max_bytes(self) -> int:
        """The largest kind's size bound (the middleware's sample limit is set above it)."""
        return max((k.max_bytes for k in self._kinds.values()), default=MAX_MESSAGE_BYTES)

    def __getitem__(self, name: str) -> MessageKind:
        return self._kinds[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._kinds)

    def __len__(self) -> int:
        return len(self._kinds)

    def by_topic(self, topic: str) -> MessageKind | None:
        """The kind of a topic: its last segment (``/team2/robot1/step_command`` -> step_command), else None."""
        return self._topics.get(topic.rstrip("/").rsplit("/", 1)[-1])

    def qos_for(self, topic: str) -> QosProfile:
        """QoS profile of a full topic name: its kind's, the ROS default for a topic that is no kind's."""
        kind = self.by_topic(topic)
        return kind.qos if kind is not None else QosProfile()

    def receive_delay_for(self, topic: str) -> float:
        """How long a receiver may leave a full topic name's samples waiting: its kind's ``receive_delay``, 0 for a
        topic that is no kind's."""
        kind = self.by_topic(topic)
        return kind.receive_delay if kind is not None else 0.0

    def team(self) -> tuple[MessageKind, ...]:
        """The team-wide kinds (every robot node advertises them), in declaration order."""
        return tuple(k for k in self._kinds.values() if not k.per_robot)

    def handled_by(self, handler: str) -> tuple[MessageKind, ...]:
        """The kinds ``handler`` (one of :data:`HANDLERS`) subscribes to, in declaration order."""
        if handler not in HANDLERS:
            raise ValueError(f"unknown handler {handler!r} (choose from {', '.join(HANDLERS)})")
        return tuple(k for k in self._kinds.values() if handler in k.handlers)

    def may_send(self, role: str, name: str) -> bool:
        """A member of ``role`` may sign a message of kind ``name`` (an unknown kind: nobody)."""
        kind = self._kinds.get(name)
        return kind is not None and role in kind.senders

    def markdown(self) -> str:
        """The topic table of docs/ARCHITECTURE.md ("Messages and topics")."""
        rows = ["| topic (under the namespace, default `/taskupdate`) | content | signed by | received by "
                "| reliability | durability | history |",
                "|---|---|---|---|---|---|---|"]
        for k in self._kinds.values():
            topic = f"`<robot_id>/{k.topic}`" if k.per_robot else f"`{k.topic}`"
            signers = ", ".join(r for r in ROLES if r in k.senders)
            rows.append(f"| {topic} | {k.content} | {signers} | {', '.join(k.handlers)} | {k.qos.reliability} "
                        f"| {k.qos.durability} | keep last {k.qos.depth}"
                        + (f", may wait {k.receive_delay:g} s" if k.receive_delay else "") + " |")
        return "\n".join(rows) + "\n"


_ROBOT = frozenset({"robot"})
_OPERATORS = frozenset({"operator", "supervisor"})  # (a supervisor is an operator with the cancel right)

# In the order a robot subscribes (see KindRegistry).  QoS: late joiners (a restarted robot, `taskupdate watch`,
# `ros2 topic echo`) catch up on the durable kinds; a volatile kind is never replayed.
KINDS = KindRegistry((
    MessageKind(
        "allocation", "allocation", QosProfile("reliable", "transient_local", 20), _ROBOT,
        ("robot", "monitor", "injector"),
        "`Allocation.to_json()` fields (`algorithm`, `alpha`, `assignments`, `costs`, `total_cost`, `unassigned`, "
        "`timings`) + `mode`, `subtasks`, `order`, `turns` (visited; informative, never believed), `digests` (of "
        "the tables priced), `handover` (the signed token message that gave the publisher its turn: receivers "
        "check from it that the publisher held the token), `injected_at`, `time_from_injection` (the publisher's "
        "monotonic time since it received the task); in `token+optimal` also `token_result`, `optimal_result`"),
    MessageKind(
        # deep enough that a flood (2,000 tasks in a second) reaches the sequencer whole, so every task it does
        # not admit is rejected visibly rather than lost in a reader's history
        "new_task", "new_task", QosProfile("reliable", "transient_local", 4096), _ROBOT | _OPERATORS,
        ("robot", "monitor"),
        "task_id, LTL `subtasks`, optional `mode` (an id stands for one content for the life of the team: another "
        "content under a known id is refused, `task_rejected` with `conflict`); `origin` (a re-allocation) is "
        "refused from anyone: re-allocations are entries of the committed log"),
    MessageKind(
        # each robot's tables, once per task (the token names them by digest): late joiners and recovery need them
        "tables", "tables", QosProfile("reliable", "transient_local", 20), _ROBOT, ("robot",),
        "`task_id`, `tables` (one robot's ζ and Γ, `allocation.wire.encode_tables`), published once per robot per "
        "task when it takes its turn, before the token; sent again, the same text, when a robot's heartbeat names "
        "it in `wants_tables`", addressed=True),
    MessageKind(
        # a point-to-point hand-over: never replayed to late joiners
        "token", "token", QosProfile("reliable", "volatile", 50), _ROBOT, ("robot", "monitor"),
        "`to`, `hop`, `injected_at`, `token` (= `allocation.Token.to_wire()`: α, order, visited, digests of the "
        "visited robots' tables)"),
    MessageKind(
        # heartbeats (nodes/heartbeat.py); a reader keeps the last 1,024 of the whole team (with 50, a process that
        # fell half a second behind at n = 100 lost some robots' heartbeats: they were counted lost).  Taken in
        # batches, 0.25 s apart at most (receive_delay): at n = 100 a robot hears about 40 a second, each alone,
        # and a wake of the receive loop per heartbeat cost more than the heartbeat's own handling (issue 23
        # item 3); liveness is judged over seconds (the default liveness timeout is at least 3 s), and 0.25 s of
        # the team's heartbeats (n = 100 at a 0.2 s step: 125) is an eighth of the history
        "robot_state", "robot_state", QosProfile("reliable", "volatile", 1024), _ROBOT,
        ("robot", "monitor", "injector"),
        "heartbeat at a step when what the team acts on changed, else every `quiet_beat` (a quarter of the "
        "liveness timeout, at most 2 s, 2 s x n / 50 in a team of n > 50 robots): `robot`, `status` "
        "(`executing`, `cycling`, `waiting`, `replanning`, `error`), `step`, "
        "`region`, `actions`, `buchi_state`, `plan` (prefix/cycle regions), `phase`, `progress`, "
        "`prefix_complete`, `task_id`, `assigned`, `satisfied`, `tables_ready`, `token`, `queued`, `boot` (process "
        "start: a new value is a restart), `allocated` (task_ids whose allocation it adopted), `insecure` (true "
        "when it runs `--insecure`), `team_digest` (SHA-256 of its team file: a robot with another one is "
        "reported, `team_mismatch`, and not counted as a member), `wants_tables` (tables it waits for: their "
        "robots resend them), `consensus` (its view of the committed log: role, term, leader, commit, quorum), "
        "`resume` (restarted with its disk: the earlier boot whose share it claims, decided, resumed, tasks), "
        "`confirm` (restarted with its disk: the robots whose known boot it awaits an echo from) and `hello` "
        "(robot -> the boot of each robot that asks it: the echo; both absent in the steady state)",
        receive_delay=0.25),
    MessageKind(
        "event", "events", QosProfile("reliable", "volatile", 100), _ROBOT, ("monitor", "injector"),
        "`level`, `kind`, `message`, `details` (task_received, task_rejected, tables_ready, token_started, "
        "token_passed, allocation_published, behaviour_switched, prefix_complete, synthesis_failed, "
        "invalid_message, error; for failures: robot_lost, robot_rejoined, robot_restarted, token_rerouted, "
        "token_recovered, token_forwarded, quorum_lost, quorum_regained, allocation_held, subtasks_reallocated, "
        "subtasks_revoked, caught_up, task_preempted, task_unassignable; budgets and take-overs: "
        "subtask_over_budget, token_superseded, token_returned, token_answered, token_dropped; trust: auth_failed, "
        "message_rejected, message_held, message_dropped, key_compromise, team_mismatch, allocation_unexecutable; "
        "clocks: clock_skew; a restart with the disk: share_resumed, share_replanned, share_reallocated, "
        "share_forgotten)"),
    MessageKind(
        # the quorum-committed log (docs/PROTOCOL.md): resent by the protocol itself, never replayed; 256 kept by
        # a reader: a heartbeat round's answers of 99 followers arrive at once
        "raft", "raft", QosProfile("reliable", "volatile", 256), _ROBOT, ("robot", "consensus"),
        "`msgs`: one Ready's messages of the quorum-committed log (docs/PROTOCOL.md; `nodes/team_log.py` in every "
        "robot), at most 64 and about 400,000 characters, each `{kind, term, src, dst, ...}` (vote, vote_resp, append, "
        "append_resp, snapshot, snapshot_resp) checked in full by `consensus.message_from_dict`; `src` must be the "
        "signed sender; one robot's answers to one other go to that robot's inbox, <namespace>/<robot_id>/raft, "
        "once DDS has matched it", inbox=True),
    MessageKind(
        # a robot and its body (docs/EXECUTION.md): never replayed (a stale step must not move a robot)
        "step_command", "step_command", QosProfile("reliable", "volatile", 10), _ROBOT, ("body",),
        "executor topic / nav2 (docs/EXECUTION.md): the next step (`command` step \\| cancel, `step`, `origin`, "
        "`region`, `actions`, `cost`, `timeout`, `pose`)", per_robot=True),
    MessageKind(
        # the body answers as the member <robot_id>.body (nodes/topic_executor.py checks the name)
        "step_feedback", "step_feedback", QosProfile("reliable", "volatile", 50), frozenset({"body"}),
        ("executor",),
        "the body's answer (`step`, `status` progress \\| reached \\| done \\| failed, `region`, `pose`, "
        "`progress`, `reason`), signed by the member `<robot_id>.body`", per_robot=True),
    MessageKind(
        # an operator's request; durable so a robot that starts while `taskupdate cancel` runs still gets it
        "cancel", "cancel", QosProfile("reliable", "transient_local", 64), _OPERATORS, ("robot",),
        "`task_id`, `cancel_id`, optional `subtasks` (absent: the whole task): an operator withdraws a task or some "
        "of its sub-tasks (`taskupdate cancel`, the dashboard): its own task, any task for a `supervisor`; the "
        "team decides it in its committed log (nodes/team_log.py), every robot applies it once "
        "(nodes/cancellation.py) and answers `task_cancelled` or `cancel_refused`"),
    MessageKind(
        # a robot hands sub-tasks back (issue 24): resent by the robot until its log decides, never replayed
        "subtask_return", "subtask_return", QosProfile("reliable", "volatile", 50), _ROBOT, ("robot",),
        "`robot`, `task_id`, `subtasks`, `reason`: a robot hands sub-tasks it holds back to the team (infeasible or "
        "over `return_factor` from where it really is, nodes/handback.py); the log's leader proposes "
        "`ReturnSubtasks`, the ledger checks the committed allocation gave them to that robot, the team "
        "re-allocates them once, without it"),
))


if __name__ == "__main__":  # `python -m taskupdate_ros.kinds`: the docs' topic table (test/unit/test_kinds.py)
    print(KINDS.markdown(), end="")
