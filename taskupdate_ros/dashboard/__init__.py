"""`taskupdate dashboard`: a live web view of a team for operators (docs/ARCHITECTURE.md, "Dashboard").

``state`` (view model and inject checks, no web library), ``pump`` (the thread that spins the transport),
``hub`` (fan-out to websocket clients with coalescing, asyncio only) and ``server`` (aiohttp, imported only
by the command).  ``static/`` holds the page: hand-written HTML, JS and CSS, no build step, nothing fetched.
"""
