"""Helpers for the dashboard tests: start `taskupdate dashboard` as a process, a headless Chromium and the steps
every browser test shares (the paper's robots, the live page, the inject form), and the server's test client
with a stand-in pump (the protocol tests).

The browser tests need Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them) and selenium
from PyPI (the ``test`` extras); :func:`chrome` skips the test with the reason when one is missing, and
:func:`require_browser_team` skips a whole module.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper_example.yaml"
CHROMIUM = ("/usr/bin/chromium", "/usr/bin/chromium-browser")
DRIVER = ("/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver")


def _first(paths: Sequence[str], name: str) -> str | None:
    for p in paths:
        if os.path.exists(p):
            return p
    return shutil.which(name)


def chrome_paths() -> tuple[str, str] | str:
    """(browser, driver) or why they cannot be used."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    browser = _first(CHROMIUM, "chromium")
    driver = _first(DRIVER, "chromedriver")
    if browser is None or driver is None:
        return "chromium / chromedriver not installed (apt-get install chromium chromium-driver)"
    return browser, driver


def chrome(width: int = 1500, height: int = 1050) -> Any:
    """A headless Chromium WebDriver, or pytest.skip with the reason."""
    found = chrome_paths()
    if isinstance(found, str):
        pytest.skip(found)
    browser, driver = found
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = browser
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
              f"--window-size={width},{height}", "--no-first-run", "--disable-extensions"):
        opts.add_argument(a)
    try:
        return webdriver.Chrome(service=Service(executable_path=driver), options=opts)
    except Exception as exc:  # noqa: BLE001 - a broken browser install skips like a missing one
        pytest.skip(f"headless chromium does not start: {str(exc).splitlines()[0][:200]}")


@contextmanager
def dashboard(args: Sequence[str], env: dict[str, str] | None = None, timeout: float = 60.0) -> Iterator[str]:
    """Run ``taskupdate dashboard ARGS --port 0`` and yield its URL (the line it prints); stop it after."""
    cmd = [sys.executable, "-m", "taskupdate_ros.cli.main", "dashboard", *args, "--port", "0"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    lines: queue.Queue[str] = queue.Queue()
    err: list[str] = []

    def read(stream: Any, sink: Any) -> None:
        for line in stream:
            sink(line)

    threading.Thread(target=read, args=(proc.stdout, lines.put), daemon=True).start()
    threading.Thread(target=read, args=(proc.stderr, err.append), daemon=True).start()
    try:
        deadline = time.monotonic() + timeout
        url = None
        while url is None:
            if proc.poll() is not None:
                time.sleep(0.2)
                raise AssertionError(f"dashboard exited with {proc.returncode}: {''.join(err)}")
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                if time.monotonic() > deadline:
                    raise AssertionError("dashboard did not print its URL: " + "".join(err)) from None
                continue
            m = re.search(r"http://\S+/", line)
            url = m.group(0) if m else None
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def wait_for(driver: Any, predicate: Any, timeout: float, what: str) -> Any:
    """Poll ``predicate(driver)`` until truthy (generous timeouts: the machine is shared)."""
    deadline = time.monotonic() + timeout
    last_exc: Exception | None = None
    while time.monotonic() < deadline:
        try:
            got = predicate(driver)
            if got:
                return got
        except Exception as exc:  # noqa: BLE001 - stale elements while the page redraws
            last_exc = exc
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}" + (f" ({last_exc})" if last_exc else ""))


# -- the browser tests (test/system/test_dashboard*_browser.py) -------------------------------------------------

def require_browser_team() -> None:
    """Skip the calling module unless robots over DDS, the dashboard's server and headless Chromium can run."""
    pytest.importorskip("cyclonedds")
    pytest.importorskip("aiohttp")
    found = chrome_paths()
    if isinstance(found, str):
        pytest.skip(found, allow_module_level=True)


def browser_module() -> tuple[list[Any], Any, Any]:
    """What a browser test module starts with: skipped unless a browser team can run (:func:`require_browser_team`),
    then its marks, its ``env`` and its ``driver`` fixtures: ``pytestmark, env, driver = browser_module()``."""
    require_browser_team()
    # xdist_group: the browser modules on one pytest-xdist worker (one Chromium at a time, each started once)
    return ([pytest.mark.dds, pytest.mark.slow, pytest.mark.timeout(420), pytest.mark.xdist_group("browser")],
            env_fixture(), driver_fixture())


def driver_fixture() -> Any:
    """A module-wide headless Chromium fixture: ``driver = driver_fixture()`` in the test module."""

    @pytest.fixture(scope="module")
    def driver() -> Iterator[Any]:
        d = chrome()
        yield d
        d.quit()

    return driver


def env_fixture() -> Any:
    """The test's own ``ROS_DOMAIN_ID`` (dds_domain.py): ``env = env_fixture()`` in the test module."""
    from helpers.dds_domain import use_dds_domain

    @pytest.fixture
    def env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
        return use_dds_domain(monkeypatch)

    return env


@contextmanager
def paper_robots(env: dict[str, str], tmp_path: Path, step_period: float) -> Iterator[Any]:
    """The paper's three `taskupdate robot` processes with the paper's timing (each holds after the scenario's
    after_steps steps); yields the scenario and stops them after."""
    from taskupdate_ros.cli.demo_cmd import start_robots, stop_processes
    from taskupdate_ros.model import load_scenario

    sc = load_scenario(PAPER)
    procs = start_robots(str(PAPER), sc.robot_ids, env, tmp_path, step_period, "token+optimal",
                         wait_at_step=sc.new_task.after_steps)
    try:
        yield sc
    finally:
        stop_processes(procs)


def open_live(driver: Any, url: str) -> None:
    """Load the page and wait for its websocket."""
    from selenium.webdriver.common.by import By

    driver.get(url)
    wait_for(driver, lambda d: d.find_element(By.ID, "connection").text == "live", 60, "the websocket")


def wait_robots_waiting(driver: Any, n: int, timeout: float = 120.0) -> None:
    """Until the robots table shows n robots holding (the paper's timing: the new task comes now)."""
    wait_for(driver, lambda d: d.execute_script(
        "return [...document.querySelectorAll('#robots .status')].filter(s => s.textContent === 'waiting')"
        ".length") == n, timeout, f"{n} waiting robots")


def type_formulas(driver: Any, formulas: Sequence[str]) -> Any:
    """Type the formulas into the inject form; return its submit button once the live check enabled it."""
    from selenium.webdriver.common.by import By

    driver.find_element(By.ID, "inject-formulas").send_keys("\n".join(formulas))
    return wait_for(driver, lambda d: (b := d.find_element(By.ID, "inject-submit")).is_enabled() and b, 60,
                    "the syntax check to pass")


# -- the server's endpoints without a browser (test/protocol/test_dashboard*.py) ---------------------------------

class FakePump:
    """Stands in for the dashboard's pump: records each request and answers ``answer`` at once."""

    def __init__(self, answer: str) -> None:
        self.answer = answer
        self.got: list[Any] = []
        self.alive = True

    def submit(self, req: Any, done: Any) -> None:
        self.got.append(req)
        done(self.answer, None)


def run_client(fn: Any, operator: str | None = None, scenario: Any = None, hosts: Any = None,
               answer: str = "task-x") -> Any:
    """Run ``await fn(client, hub, pump)`` against the dashboard's app (token ``tok``) in aiohttp's test client."""
    import asyncio

    from aiohttp.test_utils import TestClient, TestServer

    from taskupdate_ros.dashboard.hub import Hub
    from taskupdate_ros.dashboard.server import make_app
    from taskupdate_ros.dashboard.state import map_model

    async def main() -> Any:
        hub = Hub({"map": {}, "operator": operator})
        pump = FakePump(answer)
        app = make_app(hub, pump, "tok", operator, map_model(scenario), hosts)
        async with TestClient(TestServer(app)) as client:
            return await fn(client, hub, pump)

    return asyncio.run(main())
