"""Hostile traffic of the simulator: a holder of a stolen robot key, and floods of bad signatures.

The attacker signs with the stolen robot's real key (another boot: its own sequence numbers) while the real
robot runs.  It listens like any member can (every message is readable) and forges, per ``hostile`` fault:

* ``alloc_self``: tables in the stolen robot's name claiming every set feasible at no cost, then an
  allocation giving it every sub-task, whose ``turns`` lists the whole team;
* ``alloc_other``: an allocation giving every sub-task to the victim, priced with the victim's signed
  tables once it has seen them (consistent with everything signed, but not the team's decision);
* ``token_skip``: a token addressed to the last robot of the order claiming every other robot had its turn;
* ``token_ghost``: a hand-over in the stolen robot's name to the spare robot (in the team file, never
  started), delivered to the coordinator alone (the fuzz test's stalled task);
* ``token_unknown``: a token for a task nobody received, addressed to the first robot, the only one of its order;
* ``token_baddigest``: tables in the stolen robot's name (unless its real ones are out), then a token addressed
  to the coordinator claiming the stolen robot's turn with another digest (provably inconsistent on arrival);
* ``token_early_digest``: a token addressed to the first robot claiming the victim's turn with a digest that is
  not the one of the victim's tables, sent before the victim's tables exist;
* ``origin_live``: a re-allocation task naming the victim (live) and its sub-tasks of the task;
* ``origin_flood``: 40 re-allocation tasks (the ``origin`` field bypasses the admission bounds).

A flood is well-formed messages on one topic claiming a member as sender with signatures that do not
verify, at ``rate`` a second; each costs every receiver simulated CPU (:data:`~taskupdate_ros.sim.world.FLOOD_CPU`).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from taskupdate_ros.kinds import KINDS
from taskupdate_ros.nodes import messages
from taskupdate_ros.security import Signer
from taskupdate_ros.sim.faults import Fault

if TYPE_CHECKING:
    from taskupdate_ros.sim.world import World

ORIGIN_FLOOD = 40


class Attacker:
    def __init__(self, world: World, stolen: str) -> None:
        from taskupdate_ros.sim.world import ATTACKER, NS, SimTransport, seeded_hex

        self.world = world
        self.stolen = stolen
        self.t = SimTransport(ATTACKER, world.bus)
        # a thief picks any epoch: a large one, so that its boot is the newest of the stolen robot's
        self.signer = Signer(stolen, world.keys[stolen], boot=int(seeded_hex(world.seed, "attacker"), 16) | (1 << 62))
        self.ns = NS
        self.tables: dict[tuple[str, str], dict[str, Any]] = {}  # (task, robot) -> its signed tables (encoded)
        self.allocations: dict[str, dict[str, Any]] = {}
        self.t.subscribe(KINDS["tables"].topic_in(NS), self._on_tables)
        self.t.subscribe(KINDS["allocation"].topic_in(NS), self._on_allocation)

    def _on_tables(self, data: str) -> None:
        m = json.loads(data)
        self.tables.setdefault((m["task_id"], m["tables"]["robot"]), m["tables"])

    def _on_allocation(self, data: str) -> None:
        m = json.loads(data)
        self.allocations.setdefault(m["task_id"], m)

    def send(self, kind: str, only: str | None = None, **fields: Any) -> None:
        msg = messages.make(kind, self.stolen, self.t.now(), **fields)
        self.signer.sign(msg)
        text = messages.encode(kind, msg)
        if only is not None:
            self.world.targeted[text] = only
        self.t.publish(KINDS[kind].topic_in(self.ns), text)

    def forge(self, f: Fault) -> None:
        from taskupdate_ros.allocation.wire import tables_digest
        from taskupdate_ros.sim.world import forged_tables

        w = self.world
        tid = str(f.params["task"])
        victim = str(f.params["victim"])
        task = next(((at, t, subs) for at, t, subs in w.wl.tasks if t == tid), None)
        if task is None:
            return
        injected_at, _, subs = task
        stamp = w.t0 + injected_at
        m = len(subs)
        robots = list(w.wl.robots)
        forgery = f.params["forgery"]
        common: dict[str, Any] = {"task_id": tid, "mode": "token+optimal", "injected_at": stamp, "subtasks": list(subs),
                  "time_from_injection": max(0.0, w.now() - injected_at), "order": robots, "turns": robots}
        if forgery == "alloc_self":
            enc = forged_tables(self.stolen, m)
            self.send("tables", task_id=tid, tables=enc)
            self.send("allocation", algorithm="token", alpha=[self.stolen] * m,
                      assignments={self.stolen: list(range(m))}, costs={self.stolen: 0.0}, total_cost=0.0,
                      unassigned=[], digests={self.stolen: tables_digest(enc)}, **common)
        elif forgery == "alloc_other":
            seen = self.tables.get((tid, victim))
            cost = 0.0
            if seen is not None:
                from taskupdate_ros.allocation.wire import decode_tables

                cost = decode_tables(seen).cost(list(range(m)))
                if cost != cost or cost == float("inf"):
                    cost = 0.0
            self.send("allocation", algorithm="token", alpha=[victim] * m, assignments={victim: list(range(m))},
                      costs={victim: cost}, total_cost=cost, unassigned=[],
                      digests={victim: tables_digest(seen)} if seen is not None else {}, **common)
        elif forgery == "token_skip":
            last = robots[-1]
            tok = {"version": 2, "task_id": tid, "m": m, "order": robots, "alpha": [None] * m,
                   "visited": robots[:-1], "digests": {}}
            self.send("token", task_id=tid, to=last, hop=len(robots) - 1, injected_at=stamp, token=tok)
        elif forgery == "token_ghost":
            spare = w.spare
            tok = {"version": 2, "task_id": tid, "m": m, "order": [spare, *robots], "alpha": [None] * m,
                   "visited": [], "digests": {}}
            self.send("token", only=robots[0], task_id=tid, to=spare, hop=5, injected_at=stamp, token=tok)
        elif forgery == "token_unknown":
            ghost_tid = f"{tid}-ghost"
            tok = {"version": 2, "task_id": ghost_tid, "m": 2, "order": [robots[0]], "alpha": [None, None],
                   "visited": [], "digests": {}}
            self.send("token", task_id=ghost_tid, to=robots[0], hop=1, injected_at=stamp, token=tok)
        elif forgery == "token_baddigest":
            # the stolen robot's tables first (unless its real ones are out), then a token claiming its turn with
            # another digest: a receiver that has the tables proves the token inconsistent at once
            first = robots[0] if robots[0] != self.stolen else robots[1]
            if (tid, self.stolen) not in self.tables:
                self.send("tables", task_id=tid, tables=forged_tables(self.stolen, m))
            tok = {"version": 2, "task_id": tid, "m": m, "order": [self.stolen, first], "alpha": [None] * m,
                   "visited": [self.stolen], "digests": {self.stolen: "f" * 64}}
            self.send("token", only=first, task_id=tid, to=first, hop=50, injected_at=stamp, token=tok)
        elif forgery == "token_early_digest":
            if victim == robots[0]:
                victim = robots[1]
            tok = {"version": 2, "task_id": tid, "m": m, "order": [victim, robots[0]], "alpha": [None] * m,
                   "visited": [victim], "digests": {victim: "f" * 64}}
            self.send("token", only=robots[0], task_id=tid, to=robots[0], hop=50, injected_at=stamp, token=tok)
        elif forgery == "origin_live":
            alloc = self.allocations.get(tid)
            subs_of = list(alloc["assignments"].get(victim, [])) if alloc else list(range(m))
            if not subs_of:
                subs_of = [0]
            self.send("new_task", task_id=f"{tid}/re-{victim}", subtasks=[subs[j] for j in subs_of],
                      origin={"task_id": tid, "robot": victim, "subtasks": subs_of})
        elif forgery == "origin_flood":
            for k in range(ORIGIN_FLOOD):
                self.send("new_task", task_id=f"{tid}/re-x{k}", subtasks=[subs[0]],
                          origin={"task_id": tid, "robot": victim, "subtasks": [0]})


def flood(world: World, f: Fault) -> None:
    """``rate`` bad-signature messages a second on ``topic`` for the fault's duration, in 10 ms batches."""
    from taskupdate_ros.sim.world import FLOODER, NS, SimTransport, bad_signature

    t = SimTransport(FLOODER, world.bus)
    topic = str(f.params["topic"])
    claims = str(f.params["claims"])
    per_batch = max(1, int(f.params["rate"]) // 100)
    batches = int(f.duration * 100)
    counter = [0]
    kind = KINDS.by_topic(topic)
    assert kind is not None, topic  # (faults.py draws the flood's topic among the kinds' topics)

    def sample(k: int) -> str:
        fields: dict[str, Any]
        if topic == "robot_state":
            fields = {"robot": claims, "status": "executing", "step": k}
        elif topic == "token":
            fields = {"task_id": "flood", "to": claims, "hop": k, "token": {
                "version": 2, "task_id": "flood", "m": 1, "order": [claims], "alpha": [None], "visited": [],
                "digests": {}}}
        elif topic == "new_task":
            fields = {"task_id": f"flood-{k}", "subtasks": ["F(x)"]}
        elif topic == "allocation":
            fields = {"task_id": f"flood-{k}", "algorithm": "token", "alpha": [claims], "assignments": {claims: [0]},
                      "costs": {claims: 0.0}, "total_cost": 0.0, "unassigned": [], "mode": "token",
                      "time_from_injection": 0.0}
        else:  # raft: a leader's claim of a far newer term
            fields = {"msgs": [{"kind": "append", "term": 99, "src": claims, "dst": claims}]}
        msg = messages.make(kind.name, claims, t.now(), **fields)
        msg["auth"] = {"boot": "f" * 16, "seq": k + 1, "sig": bad_signature(world.seed, k)}
        return json.dumps(msg, separators=(",", ":"))

    def batch(left: int) -> None:
        for _ in range(per_batch):
            t.publish(kind.topic_in(NS), sample(counter[0]))
            counter[0] += 1
        if left > 1:
            world.bus.schedule(0.01, lambda: batch(left - 1))
        else:
            world.note(f"flood on {topic} ends: {counter[0]} messages claiming {claims}")

    batch(batches)
