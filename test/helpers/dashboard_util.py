"""Helpers for the dashboard tests: start `taskupdate dashboard` as a process, and a headless Chromium.

The browser tests need Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them) and selenium
from PyPI (the ``test`` extras); :func:`chrome` skips the test with the reason when one is missing.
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
