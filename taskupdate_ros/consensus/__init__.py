"""The team's quorum-committed log (docs/PROTOCOL.md): a pure Raft core, the ledger it drives, its storage
and a deterministic simulator.  No transport, ROS or clock import: the node drives it with ticks and
messages."""

from taskupdate_ros.consensus.commands import (
    AdmitTask,
    Allocate,
    Cancel,
    Command,
    DeclareLost,
    Noop,
    Reallocate,
    Resume,
    ReturnSubtasks,
    command_from_dict,
    task_digest,
)
from taskupdate_ros.consensus.ledger import LedgerLimits, Outcome, TeamLedger
from taskupdate_ros.consensus.messages import Entry, HardState, Message, Snapshot, message_from_dict
from taskupdate_ros.consensus.raft import Proposal, RaftConfig, RaftNode, Ready
from taskupdate_ros.consensus.replica import Replica
from taskupdate_ros.consensus.storage import MemoryStorage, SQLiteStorage, Storage
from taskupdate_ros.consensus.validate import ConsensusError

__all__ = ["AdmitTask", "Allocate", "Cancel", "Command", "ConsensusError", "DeclareLost", "Entry", "HardState",
           "LedgerLimits", "MemoryStorage", "Message", "Noop", "Outcome", "Proposal", "RaftConfig", "RaftNode",
           "Ready", "Reallocate", "Replica", "Resume", "ReturnSubtasks", "SQLiteStorage", "Snapshot", "Storage",
           "TeamLedger", "command_from_dict", "message_from_dict", "task_digest"]
