"""The dashboard in a real browser: `streamlit run app.py` driven through headless chromium.

Pages are reached through the sidebar links (one session per test); every wait is on
a selector, never a sleep.
"""

from __future__ import annotations

import unicodedata

import pytest
from helpers import (ALERT_CONTENT, ALERT_SELECTOR, DATAFRAME_SELECTOR, PLOTLY_SELECTOR,
                     assert_no_streamlit_exception, dataframe_rows, download, drawn_traces, go_to_page,
                     open_app, plotly_chart, run_identification, set_slider_to_min, wait_for_app_idle)

#: The paper's example (section 6): the true θ the identification must recover.
TRUTH = {"a": 0.2, "b": 0.5, "w": 0.1}
HISTORY_HEADER = "iteration,a,b,w,cost"


def _base_letters(label: str) -> str:
    """``"â"`` (either spelling) → ``"a"``: the parameter name without its hat."""
    return "".join(c for c in unicodedata.normalize("NFD", label) if not unicodedata.combining(c))


def _drawn(chart, n_traces: int) -> list[dict]:
    """Assert ``chart`` shows at least ``n_traces`` scatter traces drawn as lines."""
    chart.wait_for(state="visible")
    traces = drawn_traces(chart)
    assert len(traces) >= n_traces, traces
    assert all(t["line"] for t in traces), traces
    return traces


def test_identification_runs_the_paper_example_and_exports_history(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Identification", expect_selector="text=pause per iteration (s)")
    set_slider_to_min(page, "pause per iteration (s)")

    message = run_identification(page)
    assert message.locator(ALERT_CONTENT["success"]).count() == 1, message.inner_text()
    assert "converged" in message.inner_text()

    # Figure 6.1: â, b̂, ŵ and V_N (4 traces), one marker per iteration 0..n_iter.
    convergence = plotly_chart(page, "parameter estimates")
    traces = _drawn(convergence, 4)
    assert len({t["points"] for t in traces[:4]}) == 1 and traces[0]["points"] >= 2, traces
    # the true values as dashed lines, labelled
    for label in ("a = 0.2", "b = 0.5", "w = 0.1"):
        assert convergence.locator(".annotation-text", has_text=label).count() == 1, label

    rows = dataframe_rows(page.locator(DATAFRAME_SELECTOR))
    # "â" may be one code point or "a" + combining circumflex: compare the base letters.
    estimates = {_base_letters(row["parameter"]): float(row["estimate"]) for row in rows}
    assert estimates.keys() == TRUTH.keys(), rows
    for name, true in TRUTH.items():
        assert estimates[name] == pytest.approx(true, abs=1e-8), (name, rows)

    suggested, path = download(page, "Iteration history CSV", tmp_path)
    assert suggested == "hansen_history.csv"
    lines = path.read_text().splitlines()
    assert lines[0] == HISTORY_HEADER
    assert len(lines) == 1 + traces[0]["points"], lines  # one row per iteration drawn

    # The download must not wipe the page (on_click="ignore": no rerun).
    wait_for_app_idle(page)
    assert message.is_visible()
    assert convergence.is_visible()
    assert page.locator(DATAFRAME_SELECTOR).is_visible()

    # the other sections are drawn when their tab is opened
    assert plotly_chart(page, "prediction error").count() == 0
    page.get_by_role("tab", name="β and ε").click()
    wait_for_app_idle(page, 60_000, expect_selector='[data-testid="stPlotlyChart"] >> text=prediction error')
    _drawn(plotly_chart(page, "prediction error"), 3)
    assert message.is_visible()

    page.screenshot(path=str(tmp_path / "identification.png"))
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_overview_reproduces_the_paper_example(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    # once the page is drawn and the browser idle, plotly.js and the table's code are loaded
    # (startup.preload_components), though no chart is on the page yet: the click waits only for the figure
    page.wait_for_function("""() => ['PlotlyChart', 'DataFrame'].every(chunk =>
        performance.getEntriesByType('resource').some(e => e.name.includes(`/static/js/${chunk}.`)))""",
                           timeout=20_000)
    assert page.locator(PLOTLY_SELECTOR).count() == 0
    page.get_by_role("button", name="Reproduce the paper's example").click()
    wait_for_app_idle(page, 120_000, expect_selector=DATAFRAME_SELECTOR)

    charts = page.locator(PLOTLY_SELECTOR)
    charts.nth(1).wait_for(state="visible")
    assert charts.count() == 2
    for i in range(2):
        _drawn(charts.nth(i), 4)
    rows = dataframe_rows(page.locator(DATAFRAME_SELECTOR))
    assert len(rows) == 6, rows  # two noise levels × three parameters
    assert page.get_by_text("converged", exact=False).count() >= 2

    page.screenshot(path=str(tmp_path / "overview.png"))
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_experiment_refuses_a_nominal_model_that_c_does_not_stabilize(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Experiment", expect_selector=PLOTLY_SELECTOR)
    _drawn(plotly_chart(page, "output y"), 2)  # the signals (the pole map above has markers only)

    # C = 1 puts the closed-loop pole of 0.6/(z - 3) at z = 2.4.
    field = page.get_by_label("P0 denominator")
    field.fill("1, -3")
    field.press("Enter")
    error = page.locator(ALERT_SELECTOR, has=page.locator(ALERT_CONTENT["error"]))
    wait_for_app_idle(page, expect_selector=ALERT_CONTENT["error"])
    text = error.inner_text()
    assert "does not stabilize" in text and "P0" in text, text

    # The last good experiment stays on screen.
    assert page.get_by_text("Showing the last valid settings' results").is_visible()
    _drawn(plotly_chart(page, "output y"), 2)
    assert page.get_by_role("button", name="Data CSV").is_visible()

    page.screenshot(path=str(tmp_path / "experiment_error.png"))
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_a_long_record_is_drawn_whole_by_its_extremes_and_exported_whole(page, streamlit_server, tmp_path):
    """Issue 23, item 5: at N = 200 000 every time plot holds at most MAX_POINTS points per
    trace, yet reaches the end of the record (min–max decimation, not the first samples),
    the caption states the rule, and the CSV export still has every sample."""
    from hansen_core.figures import MAX_POINTS

    n = 200_000
    page.goto(f"{streamlit_server}/experiment?n={n}")
    wait_for_app_idle(page, 120_000, expect_selector=PLOTLY_SELECTOR)
    assert page.get_by_text("each run of 133 samples is drawn by its smallest and its largest value",
                            exact=False).count() == 1
    chart = plotly_chart(page, "output y")
    chart.wait_for(state="visible")
    traces = chart.locator(".js-plotly-plot").evaluate(
        "gd => gd._fullData.map(d => ({points: d._length, last: d.x[d._length - 1]}))")
    assert len(traces) >= 2, traces
    for tr in traces:
        assert tr["points"] <= MAX_POINTS, traces
        assert tr["last"] >= n - 140, traces  # the last column of the record is drawn
    # the page opens on the first samples; a double-click zooms out to the whole record
    box = chart.locator(".nsewdrag").first.bounding_box()
    page.mouse.dblclick(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_function("gd => gd.layout.xaxis.range[1] >= %d" % (n - 140),
                           arg=chart.locator(".js-plotly-plot").element_handle(), timeout=10_000)
    _, path = download(page, "Data CSV (t, r1, r2, u, y, alpha, beta)", tmp_path)
    with open(path) as f:
        rows = sum(1 for line in f if line[:1].isdigit() or line[:1] == "-")
    assert rows == n
    assert_no_streamlit_exception(page)
