"""Fixtures for real-browser tests: a Streamlit server and headless Debian chromium.

* ``streamlit_server`` (module scope) -> base URL, e.g. ``http://127.0.0.1:PORT``.
  Serves ``<repo>/app.py``, or the file named by ``$HANSEN_APP_PATH``.
* ``browser`` (session scope) -> Playwright ``Browser`` (``/usr/bin/chromium``).
* ``page`` (function scope) -> Playwright ``Page`` in a fresh context
  (1400x2200 viewport, downloads accepted); ``page.errors`` is a list of
  page errors and console errors collected during the test.
* ``other_session`` (function scope) -> a factory of further pages, each in a new
  context (a new Streamlit session), closed after the test.

Helpers ``wait_for_app_idle`` and ``assert_no_streamlit_exception`` are importable from
``helpers.py`` next to this file (``from helpers import ...``); starting and stopping
the server, the chromium and the basic drivers live in ``tools/browser.py`` (shared with
``tools/screenshot.py``; tests may import tools, tools never import tests).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
SERVER_START_TIMEOUT_S = 60.0
VIEWPORT = {"width": 1400, "height": 2200}

for path in (HERE, ROOT):  # helpers.py, and tools/ as a package
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

from helpers import assert_no_streamlit_exception, new_session_page, serve, wait_for_app_idle  # noqa: E402,F401

from tools.browser import CHROMIUM, CHROMIUM_ARGS, REPO_ROOT, WAIT_MS  # noqa: E402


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


def _app_path() -> Path:
    override = os.environ.get("HANSEN_APP_PATH")
    return Path(override).resolve() if override else REPO_ROOT / "app.py"


@pytest.fixture(scope="session")
def compiled_kernel() -> None:
    """The sample loop compiled into numba's on-disk cache before a first server starts.

    On a clean checkout (CI) nothing is cached: the server's warm-up then compiles for tens
    of seconds holding the GIL, and the first page a test opens waits past its timeout. The
    servers load what this compiles (the cache sits beside the source), as a lecturer's
    server does after its first start.
    """
    from hansen_core import warm_up
    warm_up()


@pytest.fixture(scope="module")
def streamlit_server(tmp_path_factory, compiled_kernel):
    app = _app_path()
    if not app.is_file():
        pytest.fail(f"Streamlit app not found: {app} (set HANSEN_APP_PATH to override)")
    yield from serve(app, tmp_path_factory.mktemp("streamlit"), timeout=SERVER_START_TIMEOUT_S)


# ---------------------------------------------------------------- browser


@pytest.fixture(scope="module")  # a Playwright loop left running upsets later asyncio users (dask)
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
    pg.set_default_timeout(WAIT_MS)  # tools.browser: a loaded CI machine draws a cold page slowly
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


@pytest.fixture
def other_session(browser, request, tmp_path):
    """A factory of pages in new browser contexts (new sessions), closed after the test;
    on failure each one's screenshot goes next to the ``page`` fixture's."""
    pages = []

    def make():
        pg = new_session_page(browser)
        pages.append(pg)
        return pg
    yield make
    rep = getattr(request.node, "rep_call", None)
    for i, pg in enumerate(pages):
        if rep is not None and rep.failed:
            try:
                pg.screenshot(path=str(tmp_path / f"failure_session{i + 1}.png"))
            except Exception:
                pass
        pg.context.close()
