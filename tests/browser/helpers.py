"""Helpers for the real-browser (Playwright) tests.

Import them in a test module as::

    from helpers import wait_for_app_idle, assert_no_streamlit_exception

(``tests/browser/conftest.py`` puts this directory and the repository root on
``sys.path``.) The chromium to launch, the waits, the exception check, starting the
server and the basic drivers (sidebar navigation, the identification run) live in
``tools/browser.py`` (shared with ``tools/screenshot.py``) and are re-exported here;
this module adds the test-only drivers: sliders, number fields, reading plotly traces
and ``st.dataframe`` cells, sessions, script-run logs, URLs and downloads.
"""

from __future__ import annotations

from pathlib import Path

from tools.browser import (ALERT_CONTENT, ALERT_SELECTOR, APP_IDLE_SELECTOR, CHROMIUM,  # noqa: F401
                           CHROMIUM_ARGS, DATAFRAME_SELECTOR, EXCEPTION_SELECTOR, PLOTLY_SELECTOR,
                           SIDEBAR_LINK_SELECTOR, assert_no_streamlit_exception, go_to_page, open_app,
                           run_identification, wait_for_app_idle)


#: A deep link's page asks PAGE/_stcore/host-config and /health first; the two 404s are
#: logged as console errors (streamlit#7074) and are not the app's.
KNOWN_404 = "console error: Failed to load resource: the server responded with a status of 404"


def page_errors(page) -> list[str]:
    """The page's errors and console errors (:func:`new_session_page`) without the known 404s."""
    return [e for e in page.errors if not e.startswith(KNOWN_404)]


def _slider_to_end(page, label: str, key: str, bound: str) -> None:
    """Move the slider labelled ``label`` with the keyboard (Home/End) to its min/max."""
    thumb = page.get_by_role("slider", name=label)
    thumb.focus()
    thumb.press(key)
    value = thumb.get_attribute(bound)
    page.wait_for_function(
        "([el, v]) => el.value === v", arg=[thumb.element_handle(), value], timeout=5_000)
    wait_for_app_idle(page)


def set_slider_to_min(page, label: str) -> None:
    _slider_to_end(page, label, "Home", "min")


def plotly_chart(page, has_text: str):
    """The ``st.plotly_chart`` element whose SVG text contains ``has_text`` (e.g. a title)."""
    return page.locator(PLOTLY_SELECTOR, has_text=has_text)


def drawn_traces(chart) -> list[dict]:
    """The scatter traces plotly has drawn in ``chart``: for each, whether it has a
    non-empty line path and how many marker points."""
    chart.locator(".js-plotly-plot .scatterlayer .trace").first.wait_for(state="attached")
    return chart.locator(".js-plotly-plot .scatterlayer .trace").evaluate_all("""
        traces => traces.map(t => ({
            line: Array.from(t.querySelectorAll('path.js-line'))
                       .some(p => (p.getAttribute('d') || '').length > 2),
            points: t.querySelectorAll('.points path.point').length,
        }))""")


def dataframe_rows(frame, timeout_ms: int = 10_000) -> list[dict[str, str]]:
    """The cells of an ``st.dataframe`` as ``{column header: text}`` rows.

    The grid draws on a canvas; the text is read from the accessibility table the
    grid (glide-data-grid) renders inside it, shortly after the canvas. It holds the
    raw values (e.g. ``0.20000000000000004``), not the column format.
    """
    rows = frame.locator("table[role=grid] tbody tr")
    rows.first.wait_for(state="attached", timeout=timeout_ms)
    header = frame.locator("table[role=grid] thead th").all_text_contents()
    return [dict(zip(header, row.locator("td").all_text_contents())) for row in rows.all()]


# ---------------------------------------------------------------- sessions, live runs, studies

from urllib.parse import parse_qs, urlsplit  # noqa: E402

PROGRESS_SELECTOR = '[data-testid="stProgress"]'
#: The main area (the header has Streamlit's own "Stop" while a script runs).
MAIN_SELECTOR = '[data-testid="stMain"]'
DEFAULT_VIEWPORT = {"width": 1400, "height": 2200}

# A log of the page's script runs from the app's data-test-script-state, with Date.now()
# (shared by all contexts of one browser). A run shorter than a frame or two may never
# show as "running" in the DOM (React batches both state changes), so this is for runs
# of a second or more, e.g. a live identification. Sidebar navigation keeps the log;
# page.goto does not.
_TRACKER_JS = """() => {
  if (window.__hansenRuns) return;
  const runs = window.__hansenRuns = [];
  const stateOf = () => {
    const app = document.querySelector('[data-testid="stApp"]');
    return app ? app.getAttribute('data-test-script-state') : null;
  };
  let last = stateOf();
  if (last === 'running') runs.push({start: Date.now(), end: null});
  new MutationObserver(() => {
    const now = stateOf();
    if (now === last) return;
    if (now === 'running') runs.push({start: Date.now(), end: null});
    else if (last === 'running' && runs.length) runs[runs.length - 1].end = Date.now();
    last = now;
  }).observe(document.documentElement, {subtree: true, childList: true, attributes: true,
                                        attributeFilter: ['data-test-script-state']});
}"""


def new_session_page(browser, viewport: dict | None = None, timeout_ms: int = 30_000,
                     color_scheme: str = "light"):
    """A page in a fresh browser context (a separate Streamlit session), like the ``page``
    fixture: downloads accepted, page and console errors collected in ``page.errors``;
    ``color_scheme`` "dark" gives the dashboard its dark theme (it follows the system's).
    Close it with ``page.context.close()``."""
    context = browser.new_context(viewport=viewport or DEFAULT_VIEWPORT, accept_downloads=True,
                                  color_scheme=color_scheme)
    pg = context.new_page()
    pg.set_default_timeout(timeout_ms)
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(f"pageerror: {exc}"))
    pg.on("console", lambda msg: errors.append(f"console error: {msg.text}") if msg.type == "error" else None)
    pg.errors = errors
    return pg


def track_script_runs(page) -> None:
    """Start logging the page's script runs (idempotent; see :func:`script_runs`)."""
    page.evaluate(_TRACKER_JS)


def script_runs(page) -> list[dict]:
    """Script runs seen since :func:`track_script_runs`: ``{"start": ms, "end": ms or None}``."""
    return page.evaluate("() => window.__hansenRuns || []")


def query_params(page) -> dict[str, str]:
    """The page URL's query parameters (the last value of each)."""
    return {k: v[-1] for k, v in parse_qs(urlsplit(page.url).query, keep_blank_values=True).items()}


def fill_number(page, label: str, value, expect_query: dict[str, str] | None = None,
                timeout_ms: int = 30_000):
    """Type ``value`` into the ``st.number_input`` whose accessible name contains ``label``
    and press Enter (which commits it); returns the field.

    A setting mirrored in the URL passes ``expect_query`` (e.g. ``{"a": "0.3"}``): the wait
    is then until the URL holds it, i.e. the rerun with the new value is over. Without it
    the wait is only for the idle state; the value is in the browser's widget state either
    way and goes with the next button click's rerun.
    """
    field = page.get_by_role("spinbutton", name=label)
    field.fill(str(value))
    field.press("Enter")
    if expect_query:
        page.wait_for_function(
            """want => { const q = new URLSearchParams(location.search);
                         return Object.entries(want).every(([k, v]) => q.get(k) === v); }""",
            arg=expect_query, timeout=timeout_ms)
    wait_for_app_idle(page, timeout_ms)
    return field


def set_slider_to_max(page, label: str) -> None:
    _slider_to_end(page, label, "End", "max")


def main_button(page, name: str):
    """The button named ``name`` in the page's main area (not the header's, not the sidebar's)."""
    return page.locator(MAIN_SELECTOR).get_by_role("button", name=name, exact=True)


def record_server_texts(page) -> list[str]:
    """Collect the websocket frames the page receives from the Streamlit server, decoded
    as UTF-8 with errors replaced (the protobuf's strings stay readable). Call it before
    ``open_app`` (the socket opens with the page); the list fills as frames arrive.

    It sees elements too short-lived for the DOM (e.g. a quick study's progress bar), but
    not every update: the server coalesces updates of one element sent within a few ms.
    """
    frames: list[str] = []

    def on_ws(ws):
        ws.on("framereceived", lambda payload: frames.append(
            payload.decode("utf-8", "replace") if isinstance(payload, bytes) else payload))
    page.on("websocket", on_ws)
    return frames


def download(page, button: str, directory, name: str | None = None):
    """Click the download button named ``button`` and save the file in ``directory``, under
    ``name`` or the name the app suggests; returns ``(suggested filename, saved path)``."""
    with page.expect_download() as info:
        page.get_by_role("button", name=button).click()
    path = Path(directory) / (name or info.value.suggested_filename)
    info.value.save_as(path)
    return info.value.suggested_filename, path


def wait_for_query(page, want: dict[str, str], timeout_ms: int = 30_000) -> None:
    """Wait until the page URL's query parameters are exactly ``want``, then for the idle state."""
    page.wait_for_function(
        """want => { const q = new URLSearchParams(location.search);
                     const keys = Array.from(q.keys());
                     return keys.length === Object.keys(want).length
                            && Object.entries(want).every(([k, v]) => q.get(k) === v); }""",
        arg=want, timeout=timeout_ms)
    wait_for_app_idle(page, timeout_ms)


def widget(page, key: str):
    """The container of the widget with Streamlit key ``key`` (its ``st-key-…`` class)."""
    return page.locator(f".st-key-{key}")


def checked_option(page, key: str) -> str:
    """The label of the selected option of the ``st.radio`` with key ``key``."""
    return widget(page, key).locator("label:has(input:checked)").inner_text().strip()


def serve(app: Path, log_dir: Path, **options):
    """Serve ``app`` for a module fixture (a generator: ``yield from serve(...)`` yields the
    base URL); a server that does not start fails the test with its log, not a traceback."""
    import pytest

    from tools.browser import serving

    try:
        with serving(app, log_dir / "server.log", **options) as base_url:
            yield base_url
    except RuntimeError as exc:
        pytest.fail(str(exc), pytrace=False)
