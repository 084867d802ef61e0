"""The dashboard's web server (aiohttp): one page, one websocket, two JSON endpoints.

Safe by default: the command binds loopback unless told otherwise; on a loopback bind the ``Host`` header
must name the loopback address (a DNS-rebinding page cannot talk to it); a POST or websocket whose
``Origin`` is not this server's is refused, and each must carry the per-process token that only the page
itself contains (``X-Taskupdate-Token``, ``?token=`` for the websocket), since the server signs injected
tasks with the operator's key.  Every response forbids inline script (Content-Security-Policy), so even a
markup bug in the page could not run remote text as code.  Inject bodies are bounded and checked
(``state.parse_inject_request``); errors are one line in ``{"error": ...}``.
"""

from __future__ import annotations

import asyncio
import html
import ipaddress
import logging
import secrets
from importlib import resources
from typing import Any

from aiohttp import WSMsgType, web

from taskupdate_ros.dashboard.hub import Hub, TooManyClients
from taskupdate_ros.dashboard.pump import Pump
from taskupdate_ros.dashboard.state import (
    MAX_INJECT_BODY,
    CancelRequest,
    InjectError,
    InjectRequest,
    MapModel,
    check_formula,
    parse_cancel_request,
    parse_check_request,
    parse_inject_request,
)

log = logging.getLogger("taskupdate.dashboard")
STATIC = {"app.js": "text/javascript", "style.css": "text/css", "favicon.svg": "image/svg+xml"}
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; img-src 'self'; "
       "base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
HUB_KEY = web.AppKey("hub", Hub)
PUMP_KEY = web.AppKey("pump", Pump)
CONF_KEY = web.AppKey("conf", dict)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def static_text(name: str) -> str:
    return resources.files("taskupdate_ros.dashboard").joinpath("static", name).read_text(encoding="utf-8")


def _error(status: int, message: str) -> web.Response:
    return web.json_response({"error": message}, status=status)


@web.middleware
async def guard(request: web.Request, handler: Any) -> web.StreamResponse:
    """Host check on loopback binds, same-origin and token for what is not a plain GET; security headers."""
    conf = request.app[CONF_KEY]
    allowed = conf["hosts"]
    if allowed is not None and request.host not in allowed:
        return _error(421, f"dashboard: unexpected Host {html.escape(request.host)!r}; open "
                           f"http://{allowed[0] if allowed else '127.0.0.1'}/")
    state_changing = request.method != "GET" or request.path == "/ws"
    if state_changing:
        origin = request.headers.get("Origin")
        if origin is not None and origin != f"http://{request.host}":
            return _error(403, "dashboard: cross-origin request refused")
        token = request.headers.get("X-Taskupdate-Token") or request.query.get("token", "")
        if not secrets.compare_digest(token, conf["token"]):
            return _error(403, "dashboard: missing or wrong page token (reload the page)")
    resp = await handler(request)
    resp.headers.setdefault("Content-Security-Policy", CSP)
    resp.headers.setdefault("X-Content-Type-Options", "nosniff")
    resp.headers.setdefault("Referrer-Policy", "no-referrer")
    resp.headers.setdefault("Cache-Control", "no-store")
    return resp


async def index(request: web.Request) -> web.Response:
    conf = request.app[CONF_KEY]
    page = static_text("index.html").replace("__TOKEN__", html.escape(conf["token"], quote=True))
    return web.Response(text=page, content_type="text/html", charset="utf-8")


async def static(request: web.Request) -> web.Response:
    name = request.match_info["name"]
    if name not in STATIC:
        raise web.HTTPNotFound()
    return web.Response(text=static_text(name), content_type=STATIC[name], charset="utf-8")


async def ws_handler(request: web.Request) -> web.StreamResponse:
    """The page's live feed: the hub sends, this reads (pings, the close); whichever ends first ends both, so a
    client the hub dropped for being slow is also disconnected."""
    hub = request.app[HUB_KEY]
    if len(hub.clients) >= hub.max_clients:
        return _error(503, f"dashboard: at most {hub.max_clients} pages at once")
    ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=4096, compress=False,  # loopback: CPU over bytes
                               timeout=5.0)
    await ws.prepare(request)

    async def read() -> None:
        async for msg in ws:  # the page sends nothing that matters
            if msg.type == WSMsgType.ERROR:
                break

    sender = asyncio.ensure_future(hub.serve(ws.send_str))
    reader = asyncio.ensure_future(read())
    try:
        await asyncio.wait({sender, reader}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (sender, reader):
            task.cancel()
        for task in (sender, reader):
            try:
                await task
            except (asyncio.CancelledError, asyncio.TimeoutError, TooManyClients, ConnectionError):
                pass  # closed, too slow (dropped), or full
            except Exception:  # noqa: BLE001 - a bug must show in the log, not as a silent page
                log.exception("dashboard: websocket task failed")
        await ws.close()
    return ws


async def _body(request: web.Request) -> bytes:
    if request.content_type != "application/json":
        raise InjectError("expected Content-Type: application/json")
    if request.content_length is not None and request.content_length > MAX_INJECT_BODY:
        raise InjectError(f"request of {request.content_length} bytes; at most {MAX_INJECT_BODY}")
    return await request.content.read(MAX_INJECT_BODY + 1)


async def check(request: web.Request) -> web.Response:
    conf = request.app[CONF_KEY]
    try:
        subtasks = parse_check_request(await _body(request))
    except InjectError as exc:
        return _error(400, str(exc))
    return web.json_response({"results": [check_formula(s, conf["atoms"]) for s in subtasks]})


async def inject(request: web.Request) -> web.Response:
    conf = request.app[CONF_KEY]
    if conf["operator"] is None:
        return _error(403, "inject: this dashboard is read-only (no operator key)")
    try:
        req = parse_inject_request(await _body(request), conf["atoms"])
    except InjectError as exc:
        return _error(400, str(exc))
    task_id, error, status = await _through_pump(request, req, "inject")
    if error:
        return _error(status, error)
    return web.json_response({"task_id": task_id, "subtasks": req.subtasks})


async def cancel(request: web.Request) -> web.Response:
    """Publish an operator's cancel of a task or sub-tasks (the same guard as inject: operator key, same origin,
    page token); the robots' acknowledgements and the task's new state reach the page over the websocket."""
    conf = request.app[CONF_KEY]
    if conf["operator"] is None:
        return _error(403, "cancel: this dashboard is read-only (no operator key)")
    try:
        req = parse_cancel_request(await _body(request))
    except InjectError as exc:
        return _error(400, str(exc))
    cancel_id, error, status = await _through_pump(request, req, "cancel")
    if error:
        return _error(status, error)
    return web.json_response({"cancel_id": cancel_id, "task_id": req.task_id, "subtasks": req.subtasks})


async def _through_pump(request: web.Request, req: InjectRequest | CancelRequest,
                        what: str) -> tuple[str | None, str | None, int]:
    """Hand ``req`` to the pump thread and wait (30 s at most) until it is published: (id, None, 200), else (None,
    error, HTTP status: 429 queue full, 504 not published in time, 502 the publish failed)."""
    pump = request.app[PUMP_KEY]
    loop = asyncio.get_running_loop()
    fut: asyncio.Future[tuple[str | None, str | None]] = loop.create_future()

    def settle(result: tuple[str | None, str | None]) -> None:
        if not fut.done():
            fut.set_result(result)

    def done(task_id: str | None, error: str | None) -> None:  # on the pump thread
        loop.call_soon_threadsafe(settle, (task_id, error))

    try:
        pump.submit(req, done)
    except InjectError as exc:
        return None, str(exc), 429
    try:
        got, error = await asyncio.wait_for(fut, 30.0)
    except asyncio.TimeoutError:
        return None, f"{what}: the transport did not publish it within 30 s", 504
    return got, error, 502 if error else 200


async def state(request: web.Request) -> web.Response:
    hub = request.app[HUB_KEY]
    return web.Response(text=hub.state_text or "null", content_type="application/json")


async def stats(request: web.Request) -> web.Response:
    """The hub's counters: pages connected, dropped for being slow, states coalesced (benchmarks, operators)."""
    hub = request.app[HUB_KEY]
    return web.json_response({"clients": len(hub.clients), "dropped": hub.dropped, "posts": hub.posts,
                              "frames": sum(c.frames for c in hub.clients),
                              "skipped": sum(c.skipped for c in hub.clients), "events_kept": len(hub.events)})


def make_app(hub: Hub, pump: Pump, token: str, operator: str | None, map_model: MapModel,
             hosts: list[str] | None) -> web.Application:
    """``hosts``: the Host values accepted (None: any, for a non-loopback bind)."""
    app = web.Application(middlewares=[guard], client_max_size=MAX_INJECT_BODY)
    app[HUB_KEY] = hub
    app[PUMP_KEY] = pump
    app[CONF_KEY] = {"token": token, "operator": operator, "atoms": map_model.atoms, "hosts": hosts}
    app.router.add_get("/", index)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/ws", ws_handler)
    app.router.add_get("/api/state", state)
    app.router.add_get("/api/stats", stats)
    app.router.add_post("/api/check", check)
    app.router.add_post("/api/inject", inject)
    app.router.add_post("/api/cancel", cancel)
    return app


def allowed_hosts(bind: str, port: int) -> list[str] | None:
    """The Host values a loopback bind accepts (the first is the one to suggest); None: any."""
    if not is_loopback(bind):
        return None
    return [f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"]


async def serve(pump: Pump, hub: Hub, bind: str, port: int, operator: str | None, map_model: MapModel,
                stop: asyncio.Event, on_ready: Any = None) -> None:
    """Run until ``stop`` is set or the pump dies; ``on_ready(url)`` once listening (the real port)."""
    token = secrets.token_urlsafe(24)
    conf_hosts: list[str] = []
    app = make_app(hub, pump, token, operator, map_model, conf_hosts)
    runner = web.AppRunner(app, access_log=None, handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, bind, port)
    await site.start()
    real = port
    server = site._server  # the real port when 0 was asked for
    sockets = getattr(server, "sockets", None)
    if sockets:
        real = int(sockets[0].getsockname()[1])
    hosts = allowed_hosts(bind, real)
    if hosts is None:
        app[CONF_KEY]["hosts"] = None
    else:
        conf_hosts.extend(hosts)
    host = f"[{bind}]" if ":" in bind else bind
    if on_ready is not None:
        on_ready(f"http://{'127.0.0.1' if bind in ('0.0.0.0', '::') else host}:{real}/")
    try:
        while not stop.is_set() and pump.alive:
            try:
                await asyncio.wait_for(stop.wait(), 0.5)
            except asyncio.TimeoutError:
                pass
    finally:
        await runner.cleanup()
