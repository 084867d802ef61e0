"""What the duties of one robot node share (the token protocol, the task order): one object, built once by
:class:`~taskupdate_ros.nodes.robot.RobotNode`, instead of the same six constructor arguments each."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from taskupdate_ros.nodes.membership import Membership
from taskupdate_ros.nodes.reliability import ReliabilityConfig

Publish = Callable[..., "tuple[dict[str, Any], str] | None"]  # (kind, **fields) -> (message, text) or None


@dataclass(frozen=True)
class NodeContext:
    robot_id: str
    config: ReliabilityConfig
    clock: Callable[[], float]
    members: Membership
    publish: Publish  # sign, check and send one message (None: not sent, and why was reported)
    event: Callable[..., None]  # publish an event (rate-limited, logged)
    wall: Callable[[], float] | None = None  # the wall clock (stamps, display); ``clock`` is monotonic


    def retune(self, config: ReliabilityConfig) -> None:
        """The node's new periods: every duty reads them from here from now on (``Duty.config`` is this field)."""
        object.__setattr__(self, "config", config)


class Duty:
    """Base of a node's duties: the context's fields as attributes (``self.clock()``, ``self.members``...).

    ``config`` is the context's, read at each use (one reference: a retune reaches every duty and the context
    itself; setting it on one duty sets the context's)."""

    def __init__(self, ctx: NodeContext) -> None:
        self.ctx = ctx
        self.robot_id = ctx.robot_id
        self.clock = ctx.clock
        self.wall = ctx.wall or ctx.clock
        self.members = ctx.members
        self.publish = ctx.publish
        self.event = ctx.event

    @property
    def config(self) -> ReliabilityConfig:
        return self.ctx.config

    @config.setter
    def config(self, config: ReliabilityConfig) -> None:
        self.ctx.retune(config)
