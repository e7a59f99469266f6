"""Sessions in a real browser: isolation of concurrent sessions, stopped and interrupted
runs, and the shareable link (issue 7: "two browser sessions at once see only their own
results"; "a run stopped by the user or by a page change leaves the session usable and
keeps the iterations done so far").

Each browser context is its own Streamlit session. Pages are reached through the sidebar
(a ``page.goto`` would start a new session); every wait is on a selector or on the app's
script state, never a sleep.
"""

from __future__ import annotations

import math
import re
import time
import unicodedata

import pytest
from playwright.sync_api import expect

from helpers import (ALERT_CONTENT, ALERT_SELECTOR, DATAFRAME_SELECTOR, PLOTLY_SELECTOR,
                     SIDEBAR_LINK_SELECTOR, assert_no_streamlit_exception, dataframe_rows, download,
                     drawn_traces, fill_number, go_to_page, main_button, open_app,
                     plotly_chart, query_params, script_runs, set_slider_to_max, set_slider_to_min,
                     track_script_runs, wait_for_app_idle)

TRUTH = {"a": 0.2, "b": 0.5, "w": 0.1}
PAUSE = "pause per iteration (s)"
IDENT_READY = f"text={PAUSE}"
#: The live run's progress text: "iteration 3: V_N = … (stops on convergence, at most 30)".
LIVE_ITERATION = re.compile(r"^iteration (\d+): V_N")
STOPPED = "stopped by the user"
#: What a run cut short by leaving the page says instead (hansen_app.live.INTERRUPTED).
INTERRUPTED = "interrupted before it ended"
#: Streamlit's own probe of a page path as the base path on a deep link (streamlit#7074).
KNOWN_404 = re.compile(r"/[a-z_]+/_stcore/(health|host-config)$")


def _base(label: str) -> str:
    """``"â"`` → ``"a"`` (either Unicode spelling of the hat)."""
    return "".join(c for c in unicodedata.normalize("NFD", label) if not unicodedata.combining(c))


def _estimates(page) -> dict[str, float]:
    rows = dataframe_rows(page.locator(DATAFRAME_SELECTOR))
    return {_base(r["parameter"]): float(r["estimate"]) for r in rows}


def _estimates_settled(page, expected: dict[str, float], abs_tol: float,
                       timeout_s: float = 10.0) -> dict[str, float]:
    """The estimate table once it reads ``expected`` (or the last reading after
    ``timeout_s``). The grid redraws its canvas first and its accessibility table, which
    is what is read here, a little later: right after a rerun it can still hold the
    previous run's values while the screen already shows the new ones."""
    deadline = time.monotonic() + timeout_s
    while True:
        est = _estimates(page)
        if est.keys() == expected.keys() and all(
                abs(est[k] - v) <= abs_tol for k, v in expected.items()):
            return est
        if time.monotonic() > deadline:
            return est
        page.wait_for_timeout(200)


def _termination(page, text: str):
    """The termination alert containing ``text``, once it is shown and the run is over."""
    alert = page.locator(ALERT_SELECTOR, has_text=text)
    wait_for_app_idle(page, 60_000, expect_selector=f'{ALERT_SELECTOR}:has-text("{text}")')
    return alert


def _run_again(page, previous):
    """Press Run with the ``previous`` run's termination alert on screen; return the new
    run's alert once its text differs from the previous one and the run is over."""
    old = previous.inner_text()
    main_button(page, "Run").click()
    page.wait_for_function(
        """old => { const a = Array.from(document.querySelectorAll('[data-testid="stAlert"]'))
                              .filter(e => e.innerText.includes('predictor runs'));
                    return a.length === 1 && a[0].innerText !== old; }""", arg=old, timeout=60_000)
    wait_for_app_idle(page, 60_000)
    alerts = page.locator(ALERT_SELECTOR, has_text="predictor runs")
    assert alerts.count() == 1, alerts.all_inner_texts()
    return alerts


def _n_iter(alert) -> int:
    m = re.search(r"after (\d+) iteration\(s\)", alert.inner_text())
    assert m, alert.inner_text()
    return int(m.group(1))


def _wait_for_live_iteration(page, at_least: int, timeout_ms: int = 30_000) -> int:
    """Wait until the live progress text reports iteration ``at_least`` or later."""
    page.wait_for_function(
        """n => Array.from(document.querySelectorAll('[data-testid="stProgress"]'))
                 .some(e => { const m = /iteration (\\d+):/.exec(e.innerText); return m && +m[1] >= n; })""",
        arg=at_least, timeout=timeout_ms)
    text = page.get_by_text(LIVE_ITERATION).first.inner_text()
    return int(LIVE_ITERATION.match(text).group(1))


def _assert_stopped_result(page, alert, tmp_path, name: str) -> int:
    """The stopped run's panel: information (neither success nor a fault), its iterations in
    the chart, the table and the history CSV. Returns the number of iterations done."""
    assert alert.locator(ALERT_CONTENT["info"]).count() == 1, alert.inner_text()
    n_iter = _n_iter(alert)
    assert 1 <= n_iter < 30, alert.inner_text()
    traces = drawn_traces(plotly_chart(page, "parameter estimates"))
    assert len(traces) >= 4 and all(t["points"] == n_iter + 1 for t in traces[:4]), (n_iter, traces)
    est = _estimates(page)
    assert est.keys() == TRUTH.keys(), est
    assert all(math.isfinite(v) for v in est.values()), est
    # moved from θ[0] = (0.1, 0.4, 0) towards the truth, but not (exactly) there
    assert abs(est["a"] - TRUTH["a"]) < 0.1 and est != TRUTH, est
    _, path = download(page, "Iteration history CSV", tmp_path, f"{name}_history.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "iteration,a,b,w,cost" and len(lines) == 1 + n_iter + 1, lines
    wait_for_app_idle(page)
    return n_iter


def test_two_sessions_at_once_see_only_their_own_settings_and_results(page, other_session,
                                                                        streamlit_server, tmp_path):
    a, b = page, other_session()
    b.goto(streamlit_server)  # B loads while A is set up
    open_app(a, streamlit_server)

    # Session A: plant a = 0.3 on the Experiment page, then Identification, with the longest
    # pause (1 s per iteration), so that its run is still going when B's starts even on a
    # loaded machine (the identification itself takes milliseconds).
    go_to_page(a, "Experiment", expect_selector=PLOTLY_SELECTOR)
    field = fill_number(a, "pole at z", 0.3, expect_query={"a": "0.3"})
    assert field.input_value() == "0.3000"
    assert query_params(a) == {"a": "0.3"}, a.url
    go_to_page(a, "Identification", expect_selector=IDENT_READY)
    set_slider_to_max(a, PAUSE)
    # Session B: all defaults (pause 0.15 s per iteration).
    wait_for_app_idle(b, 60_000, expect_selector=SIDEBAR_LINK_SELECTOR)
    go_to_page(b, "Identification", expect_selector=IDENT_READY)

    # Interleaved: A's run is under way on the server (its live chart at iteration 1 or
    # later, of about 7) when B's starts.
    track_script_runs(a)
    track_script_runs(b)
    main_button(a, "Run").click()
    _wait_for_live_iteration(a, 1)
    main_button(b, "Run").click()
    alert_a = _termination(a, "predictor runs")
    alert_b = _termination(b, "predictor runs")
    run_a, run_b = script_runs(a)[-1], script_runs(b)[-1]
    assert run_b["start"] < run_a["end"] and run_a["start"] < run_b["end"], (run_a, run_b)

    for pg, alert, a_true in ((a, alert_a, 0.3), (b, alert_b, 0.2)):
        assert "converged" in alert.inner_text(), alert.inner_text()
        est = _estimates(pg)
        assert est == pytest.approx({**TRUTH, "a": a_true}, abs=1e-6), est
        # the sidebar's summary of the plant is the session's own
        assert pg.locator('[data-testid="stSidebar"]').get_by_text(f"(z + {a_true})").count() == 1
    # each URL holds its own settings and its own finished run (hansen_app.kept)
    qa, qb = query_params(a), query_params(b)
    assert qa.pop("result") != qb.pop("result"), (a.url, b.url)
    assert qa == {"a": "0.3"}, a.url
    assert qb == {}, b.url

    a.screenshot(path=str(tmp_path / "session_a.png"))
    b.screenshot(path=str(tmp_path / "session_b.png"))
    for pg in (a, b):
        assert_no_streamlit_exception(pg)
        assert pg.errors == []


def test_stop_keeps_the_iterations_done_and_a_new_run_works(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Identification", expect_selector=IDENT_READY)
    set_slider_to_max(page, PAUSE)  # 1 s per iteration
    fill_number(page, "most iterations", 30, expect_query={"iterations": "30"})
    assert query_params(page) == {"iterations": "30"}, page.url

    main_button(page, "Run").click()
    live_at = _wait_for_live_iteration(page, 2)
    assert live_at in (2, 3), live_at
    main_button(page, "Stop").click()
    alert = _termination(page, STOPPED)
    n_iter = _assert_stopped_result(page, alert, tmp_path, "stopped")
    assert n_iter >= live_at, (n_iter, live_at)
    assert_no_streamlit_exception(page)
    page.screenshot(path=str(tmp_path / "stopped.png"))

    # The session is still usable: a new run (no pause) converges. Move the mouse off
    # Stop first: its help tooltip stays open while hovered and covers the Run button.
    page.mouse.move(5, 5)
    set_slider_to_min(page, PAUSE)
    message = _run_again(page, alert)
    assert message.locator(ALERT_CONTENT["success"]).count() == 1, message.inner_text()
    assert "converged" in message.inner_text()
    assert page.locator(ALERT_SELECTOR, has_text=STOPPED).count() == 0
    assert _estimates_settled(page, TRUTH, 1e-8) == pytest.approx(TRUTH, abs=1e-8)
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_leaving_the_page_mid_run_keeps_the_iterations_done(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Identification", expect_selector=IDENT_READY)
    set_slider_to_max(page, PAUSE)
    main_button(page, "Run").click()
    _wait_for_live_iteration(page, 1)

    go_to_page(page, "Monte Carlo", expect_selector=".st-key-mc_run")
    assert_no_streamlit_exception(page)
    go_to_page(page, "Identification", expect_selector=IDENT_READY)
    alert = _termination(page, INTERRUPTED)
    assert STOPPED not in alert.inner_text()  # the user did not press Stop
    _assert_stopped_result(page, alert, tmp_path, "left")
    assert_no_streamlit_exception(page)
    page.screenshot(path=str(tmp_path / "left_mid_run.png"))

    # and the session still runs (the pause slider is back at its default after the page change)
    set_slider_to_min(page, PAUSE)
    message = _run_again(page, alert)
    assert "converged" in message.inner_text()
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_the_url_is_a_shareable_link_to_the_same_settings(page, other_session, streamlit_server,
                                                          tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Experiment", expect_selector=PLOTLY_SELECTOR)
    fill_number(page, "pole at z", 0.35, expect_query={"a": "0.35"})
    fill_number(page, "seed", 7, expect_query={"a": "0.35", "seed": "7"})
    link = page.url
    assert query_params(page) == {"a": "0.35", "seed": "7"}, link

    other = other_session()  # a new context: a new session, nothing shared but the link
    not_found = []
    other.on("response", lambda r: not_found.append(r.url) if r.status == 404 else None)
    other.goto(link)
    wait_for_app_idle(other, 60_000, expect_selector=PLOTLY_SELECTOR)
    # a page opened from a link shows a field's default for a moment before its value
    expect(other.get_by_role("spinbutton", name="pole at z")).to_have_value("0.3500", timeout=5_000)
    expect(other.get_by_role("spinbutton", name="seed")).to_have_value("7", timeout=5_000)
    sidebar = other.locator('[data-testid="stSidebar"]')
    assert sidebar.get_by_text("(z + 0.35)").count() == 1
    assert sidebar.get_by_text("seed 7").count() == 1
    assert query_params(other) == {"a": "0.35", "seed": "7"}, other.url
    other.screenshot(path=str(tmp_path / "shared_link_experiment.png"))
    # the settings stay with the new session when it changes page
    go_to_page(other, "Identification", expect_selector=IDENT_READY)
    assert query_params(other) == {"a": "0.35", "seed": "7"}, other.url

    for pg in (page, other):
        assert_no_streamlit_exception(pg)
    assert page.errors == []
    # Opening a page's URL directly makes Streamlit's frontend probe PAGE/_stcore/health and
    # PAGE/_stcore/host-config first (two 404s, logged as console errors), then the root.
    assert all(KNOWN_404.search(u) for u in not_found), not_found
    not_found_logged = "console error: Failed to load resource: the server responded with a status of 404"
    others = [e for e in other.errors if not e.startswith(not_found_logged)]
    assert others == [] and len(other.errors) - len(others) == len(not_found), other.errors
