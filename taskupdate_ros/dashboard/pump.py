"""The thread that spins the transport for the dashboard.

Transport callbacks run only inside ``spin``, on the thread that called it (docs/ARCHITECTURE.md,
"Transports"), so the monitor, the injector and every snapshot live on this one thread and need no locks;
the web server's thread only receives finished JSON (``on_frame``) and hands inject requests over through a
bounded queue.  Frames are batched: at most one per ``batch`` seconds, and only when something changed
(or every ``keepalive`` seconds, so silences show up as lost robots).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from taskupdate_ros.dashboard.state import (
    CancelRequest,
    DashboardMonitor,
    DashboardState,
    InjectError,
    InjectRequest,
    MapModel,
    dumps,
)
from taskupdate_ros.security import Security
from taskupdate_ros.transport.base import Transport

log = logging.getLogger("taskupdate.dashboard")
FrameSink = Callable[[int, str, list[dict[str, Any]]], None]
Done = Callable[[str | None, str | None], None]  # (task_id, error)


class Pump:
    def __init__(self, transport: Transport, namespace: str, map_model: MapModel, security: Security | None,
                 operator: Security | None, on_frame: FrameSink, batch: float = 0.1, keepalive: float = 1.0,
                 lost_after: float = 3.0, max_pending: int = 8) -> None:
        """``security``: verifies what is shown; ``operator``: signs injected tasks (None: read-only)."""
        from taskupdate_ros.nodes.injector import Injector

        self.t = transport
        self.mon = DashboardMonitor(transport, namespace, security=security)
        self.injector = (Injector(transport, namespace, security=operator, track_robots=False)
                         if operator is not None else None)
        self.state = DashboardState(map_model, lost_after=lost_after)
        self.on_frame = on_frame
        self.batch, self.keepalive = batch, keepalive
        self.requests: queue.Queue[tuple[InjectRequest | CancelRequest, Done]] = queue.Queue(maxsize=max_pending)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._sent_seq = 0
        self._last_frame = 0.0
        self.thread = threading.Thread(target=self._run, name="taskupdate-dashboard-pump", daemon=True)
        self.error: BaseException | None = None

    # -- called from the server's thread -----------------------------------------------------------------
    def start(self) -> None:
        self.thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._poke()
        self.thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self.thread.is_alive()

    def submit(self, req: InjectRequest | CancelRequest, done: Done) -> None:
        """Queue an injection or a cancel; ``done(task_id or cancel_id, error)`` is called on the pump thread once
        it is published."""
        if self.injector is None:
            raise InjectError("inject: this dashboard is read-only (no operator key)")
        try:
            self.requests.put_nowait((req, done))
        except queue.Full:
            raise InjectError("inject: too many injections in flight; try again") from None
        self._poke()

    def _poke(self) -> None:
        self._wake.set()
        if self.t.name == "local":  # its bus is single-threaded, and its spin returns at once anyway
            return
        try:
            self.t.call_soon(lambda: None)  # ends the current spin early (thread-safe on dds and rclpy)
        except Exception:  # noqa: BLE001 - a transport already shut down: the loop ends anyway
            pass

    # -- the pump thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set() and not self.t.is_shutdown:
                t0 = time.monotonic()
                self.t.spin(until=self._wake.is_set, timeout=self.batch)
                self._wake.clear()
                self._handle_requests()
                now = time.monotonic()
                if self.mon.dirty or now - self._last_frame >= self.keepalive:
                    self.frame()
                    self._last_frame = now
                left = self.batch - (time.monotonic() - t0)
                if left > 0 and not self._wake.is_set():
                    self._wake.wait(left)  # the local transport returns at once: pace it in real time
        except BaseException as exc:  # noqa: BLE001 - reported by the server, which stops
            self.error = exc
            log.exception("dashboard: the transport loop failed")

    def frame(self) -> None:
        """Build one snapshot and the new events and hand them to ``on_frame`` (pump thread only)."""
        self.mon.dirty = False
        rejection = None
        if self.injector is not None:
            self.injector.robots = dict(self.mon.seen_at)  # "rejected by every robot" means the monitor's robots
            rejection = self.injector.rejection
        snap = self.state.snapshot(self.mon, self.t.monotonic(), rejection)
        events, _ = self.mon.events_after(self._sent_seq)
        if events:
            self._sent_seq = events[-1]["seq"]
        self.on_frame(snap["version"], dumps(snap), events)

    def _handle_requests(self) -> None:
        while True:
            try:
                req, done = self.requests.get_nowait()
            except queue.Empty:
                return
            try:
                assert self.injector is not None
                if isinstance(req, CancelRequest):  # acknowledged by the robots' events; the task list shows it
                    done(self.injector.cancel(req.task_id, req.subtasks), None)
                    self.mon.dirty = True
                    continue
                tid, stamp = self.injector.publish(req.subtasks, req.task_id, req.mode)
                self.state.injected(tid, req.subtasks, stamp)
                self.mon.dirty = True
                done(tid, None)
            except Exception as exc:  # noqa: BLE001 - the page gets the one line
                done(None, f"inject: {exc}")
