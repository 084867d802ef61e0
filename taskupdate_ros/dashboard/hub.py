"""Fan-out of the team's state to the page's websocket clients, in bounded memory whatever the clients do.

A client has no queue: it has the version of the state and the number of the last event it was sent.  Each
wake-up sends one frame with the latest state (if newer) and the events it has not seen, from the shared
bounded history; a client that is slower than the updates skips intermediate states (coalesced), one that
falls behind the history gets ``gap``, and one whose send does not complete within ``send_timeout`` is
dropped.  So server memory is O(history + clients), never O(updates).  asyncio only (no aiohttp): the
server hands :meth:`Hub.serve` its websocket's ``send_str``.
"""

from __future__ import annotations

import asyncio
import json
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from taskupdate_ros.dashboard.state import EVENT_HISTORY


class TooManyClients(Exception):
    """The hub already serves ``max_clients`` pages."""


@dataclass(eq=False)  # hashed by identity: the hub's set of clients
class Client:
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    version: int = 0  # of the last state sent
    seq: int = 0  # of the last event sent
    frames: int = 0
    skipped: int = 0  # states never sent to it because a newer one was ready (coalesced)


class Hub:
    def __init__(self, hello: dict[str, Any], max_clients: int = 32, send_timeout: float = 5.0,
                 history: int = EVENT_HISTORY) -> None:
        self.hello_text = json.dumps({"type": "hello", **hello}, separators=(",", ":"))
        self.max_clients = max_clients
        self.send_timeout = send_timeout
        self.state_text: str | None = None
        self.version = 0
        self.events: deque[dict[str, Any]] = deque(maxlen=history)
        self.clients: set[Client] = set()
        self.dropped = 0  # clients dropped for being too slow
        self.posts = 0

    def post(self, version: int, state_text: str, events: list[dict[str, Any]]) -> None:
        """A new state (already JSON) and the events since the last post; on the event loop's thread."""
        self.posts += 1
        self.version, self.state_text = version, state_text
        self.events.extend(events)
        for c in self.clients:
            c.wake.set()

    def frame_for(self, c: Client) -> str | None:
        """The one frame that brings ``c`` up to date, or None if it is."""
        state = self.state_text if self.version > c.version and self.state_text is not None else None
        new = [e for e in self.events if e["seq"] > c.seq]
        if state is None and not new:
            return None
        oldest = self.events[0]["seq"] if self.events else 0
        gap = bool(new) and c.seq + 1 < oldest and c.seq > 0
        if state is not None:
            c.skipped += max(0, self.version - c.version - 1) if c.version else 0
            c.version = self.version
        if new:
            c.seq = new[-1]["seq"]
        c.frames += 1
        return ('{"type":"update","state":' + (state or "null") + ',"events":'
                + json.dumps(new, separators=(",", ":")) + ',"gap":' + ("true" if gap else "false") + "}")

    async def serve(self, send: Callable[[str], Awaitable[None]]) -> Client:
        """Send the hello, then frames as the state changes, until ``send`` fails or times out (the client is
        dropped: TimeoutError) or the task is cancelled.  Raises TooManyClients before sending anything."""
        if len(self.clients) >= self.max_clients:
            raise TooManyClients(f"already {len(self.clients)} dashboard clients (at most {self.max_clients})")
        c = Client()
        self.clients.add(c)
        try:
            await asyncio.wait_for(send(self.hello_text), self.send_timeout)
            while True:
                frame = self.frame_for(c)
                if frame is not None:
                    try:
                        await asyncio.wait_for(send(frame), self.send_timeout)
                    except asyncio.TimeoutError:
                        self.dropped += 1
                        raise
                await c.wake.wait()
                c.wake.clear()
        finally:
            self.clients.discard(c)
