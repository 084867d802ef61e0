"""Consensus replicas as robot processes over Cyclone DDS (test_consensus_dds.py).

``python test/helpers/consensus_procs.py --id robot1 --dir D`` runs one ConsensusNode (nodes/consensus_node.py) over
the dds transport with its SQLiteStorage at ``D/<id>.db`` until killed.  Its leader admits the task ids listed
in ``D/tasks.txt`` (one per line, appended by the test); every robot appends each committed outcome it
applies to ``D/applied-<id>.log`` ("<boot> <index> <status> <task_id>"), so the test sees what each boot
applied and whether anything was applied twice.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from taskupdate_ros.consensus import AdmitTask, LedgerLimits, RaftConfig, SQLiteStorage
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.consensus_node import ConsensusNode
from taskupdate_ros.transport.base import make_transport

TEAM = ("robot1", "robot2", "robot3")
LIMITS = LedgerLimits(per_operator=10_000, total=10_000)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--id", required=True)
    p.add_argument("--dir", type=Path, required=True)
    a = p.parse_args()
    boot = os.getpid()
    t = make_transport("dds", a.id)
    out = open(a.dir / f"applied-{a.id}.log", "a", buffering=1, encoding="utf-8")  # noqa: SIM115
    node = ConsensusNode(t, messages.Codec(None, t.now), a.id, TEAM, SQLiteStorage(a.dir / f"{a.id}.db", TEAM),
                         tick_period=0.05, config=RaftConfig(election_ticks=10), limits=LIMITS,
                         on_commit=lambda o, e: out.write(f"{boot} {o.index} {o.status} {o.task_id}\n"))
    tasks_file, seen = a.dir / "tasks.txt", 0
    pending: set[str] = set()

    def lead() -> None:
        nonlocal seen
        if node.status()["role"] != "leader":
            pending.clear()
            return
        led = node.replica.ledger
        ids = tasks_file.read_text(encoding="utf-8").split() if tasks_file.exists() else []
        todo = [i for i in ids if led.task(i) is None and i not in pending][:64]
        for tid in todo:
            if node.propose(AdmitTask.of(tid, "operator", (f"F({tid.replace('-', '_')})",))).accepted:
                pending.add(tid)
        pending.intersection_update(i for i in pending if led.task(i) is None)

    t.create_timer(0.1, lead)
    print(f"{a.id} up", flush=True)
    t.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
