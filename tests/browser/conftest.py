"""Fixtures for real-browser tests: a Streamlit server and headless Debian chromium.

* ``streamlit_server`` (module scope) -> base URL, e.g. ``http://127.0.0.1:PORT``.
  Serves ``<repo>/app.py``, or the file named by ``$HANSEN_APP_PATH``.
* ``browser`` (session scope) -> Playwright ``Browser`` (``/usr/bin/chromium``).
* ``page`` (function scope) -> Playwright ``Page`` in a fresh context
  (1400x2200 viewport, downloads accepted); ``page.errors`` is a list of
  page errors and console errors collected during the test.

Helpers ``wait_for_app_idle`` and ``assert_no_streamlit_exception`` live in
``helpers.py`` next to this file (``from helpers import ...``).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent.parent  # tests/browser/ -> tests/ -> repo root
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SERVER_START_TIMEOUT_S = 60.0
VIEWPORT = {"width": 1400, "height": 2200}

if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from helpers import assert_no_streamlit_exception, wait_for_app_idle  # noqa: E402,F401


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "browser: real-browser test (Streamlit server + headless chromium via Playwright)"
    )


def pytest_collection_modifyitems(config, items):
    # Everything under tests/browser/ carries the marker, so `-m "not browser"` works.
    for item in items:
        try:
            item.path.relative_to(HERE)
        except ValueError:
            continue
        item.add_marker(pytest.mark.browser)


# ---------------------------------------------------------------- server


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _app_path() -> Path:
    override = os.environ.get("HANSEN_APP_PATH")
    return Path(override).resolve() if override else REPO_ROOT / "app.py"


def _read_log(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError as exc:
        return f"<could not read {path}: {exc}>"


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


@pytest.fixture(scope="module")
def streamlit_server(tmp_path_factory):
    app = _app_path()
    if not app.is_file():
        pytest.fail(f"Streamlit app not found: {app} (set HANSEN_APP_PATH to override)")
    port = _free_port()
    log_path = tmp_path_factory.mktemp("streamlit") / "server.log"
    cmd = [
        sys.executable, "-m", "streamlit", "run", str(app),
        "--server.headless", "true",
        "--server.address", "127.0.0.1",
        "--server.port", str(port),
        "--browser.gatherUsageStats", "false",
        "--server.fileWatcherType", "none",
    ]
    base_url = f"http://127.0.0.1:{port}"
    health_url = base_url + "/_stcore/health"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            cmd,
            cwd=str(REPO_ROOT),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while True:
            rc = proc.poll()
            if rc is not None:
                pytest.fail(
                    f"streamlit exited early with code {rc}\ncommand: {' '.join(cmd)}\n"
                    f"--- server log ({log_path}) ---\n{_read_log(log_path)}"
                )
            try:
                with urllib.request.urlopen(health_url, timeout=2) as resp:
                    if resp.status == 200 and resp.read().decode().strip() == "ok":
                        break
            except (urllib.error.URLError, ConnectionError, OSError):
                pass
            if time.monotonic() > deadline:
                pytest.fail(
                    f"streamlit did not answer {health_url} within {SERVER_START_TIMEOUT_S:.0f} s\n"
                    f"command: {' '.join(cmd)}\n"
                    f"--- server log ({log_path}) ---\n{_read_log(log_path)}"
                )
            time.sleep(0.25)
        yield base_url
    finally:
        _stop(proc)


# ---------------------------------------------------------------- browser


@pytest.fixture(scope="session")
def browser():
    # Fail (never skip): CI installs both, so a missing one is a broken setup.
    if not os.path.exists(CHROMIUM):
        pytest.fail(
            f"{CHROMIUM} not found: install Debian chromium (apt-get install -y chromium); "
            "do not use `playwright install`"
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        pytest.fail(f"playwright is not importable ({exc}): pip install -r requirements-dev.txt")
    pw = sync_playwright().start()
    try:
        try:
            b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        except Exception as exc:
            pytest.fail(f"could not launch {CHROMIUM} through Playwright: {exc}")
        try:
            yield b
        finally:
            b.close()
    finally:
        pw.stop()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


@pytest.fixture
def page(browser, request, tmp_path):
    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    pg = context.new_page()
    pg.set_default_timeout(30_000)
    errors: list[str] = []

    def on_console(msg):
        if msg.type == "error":
            errors.append(f"console error: {msg.text}")

    pg.on("pageerror", lambda exc: errors.append(f"pageerror: {exc}"))
    pg.on("console", on_console)
    pg.errors = errors
    try:
        yield pg
    finally:
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed:
            shot = tmp_path / "failure.png"
            try:
                pg.screenshot(path=str(shot))
                print(f"\nfailure screenshot: {shot}")
            except Exception:
                pass
        context.close()
