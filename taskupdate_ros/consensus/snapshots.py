"""Snapshots in chunks: the leader sends the canonical JSON text of its snapshot's data a chunk at a time
(each acknowledged with how much the follower holds), the follower assembles it (one at a time, bounded) and
restores its log from it once whole."""

from __future__ import annotations

import json

from taskupdate_ros.consensus.messages import InstallSnapshot, Snapshot
from taskupdate_ros.consensus.validate import ConsensusError


def snapshot_text(s: Snapshot) -> str:
    return json.dumps(s.data, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


class Outgoing:
    """The leader's text of its current snapshot (computed once per snapshot)."""

    def __init__(self) -> None:
        self._of: tuple[int, str] | None = None

    def text(self, s: Snapshot) -> str:
        if self._of is None or self._of[0] != s.index:
            self._of = (s.index, snapshot_text(s))
        return self._of[1]


class Assembly:
    """A follower's snapshot in the making: the chunks of one (index, term) received so far, in order."""

    def __init__(self) -> None:
        self.key: tuple[int, int, int] | None = None  # (index, snap_term, total)
        self.parts: list[str] = []
        self.held = 0

    def add(self, m: InstallSnapshot) -> tuple[int, Snapshot | None]:
        """How many characters of snapshot ``m.index`` are held now, and the snapshot once it is whole.
        Raises ConsensusError for a whole text that is not a JSON object (the assembly is dropped)."""
        key = (m.index, m.snap_term, m.total)
        if key != self.key:
            if m.offset != 0:
                return 0, None  # a chunk of a snapshot not started here: from its beginning, please
            self.key, self.parts, self.held = key, [], 0
        if m.offset == self.held and m.chunk:
            self.parts.append(m.chunk)
            self.held += len(m.chunk)
        if self.held < m.total:
            return self.held, None
        text = "".join(self.parts)
        self.key, self.parts, self.held = None, [], 0
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ConsensusError(f"snapshot {m.index}: not JSON ({str(exc)[:80]})") from None
        if not isinstance(data, dict):
            raise ConsensusError(f"snapshot {m.index}: its data is not an object")
        return m.total, Snapshot(m.index, m.snap_term, data)
