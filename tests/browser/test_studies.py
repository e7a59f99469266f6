"""The study pages in a real browser (issue 5): a tiny Monte Carlo study with its box plots,
summary table and runs CSV, and the Compare-methods page.

K is kept at 4 so each study takes about a second on two cores; the worker pool
(shared by all sessions) starts on the first study of the server.
"""

from __future__ import annotations

import csv
import math
import re

from helpers import (DATAFRAME_SELECTOR, PLOTLY_SELECTOR, PROGRESS_SELECTOR,
                     assert_no_streamlit_exception, dataframe_rows, download, fill_number, go_to_page,
                     main_button, open_app, record_server_texts, wait_for_app_idle)

K = 4
LEVELS = 3  # the page's default σ² levels: 5e-6, 5e-5, 5e-4
METHODS = ("hansen-exact", "direct")  # the page's default estimators
PARAMS = ("a", "b", "w")
RUNS_HEADER = "method,sigma2,snr_db,run,seed,controller,a,b,w,cost,n_iter,status,success"
BOX_TRACES = ".js-plotly-plot .boxlayer .trace"


def _boxes(chart) -> list[int]:
    """For each box trace plotly has drawn in ``chart``: how many points it shows."""
    chart.wait_for(state="visible")
    chart.locator(BOX_TRACES).first.wait_for(state="attached")
    return chart.locator(BOX_TRACES).evaluate_all(
        "traces => traces.map(t => t.querySelectorAll('.points path.point').length)")


def _sent(frames: list[str], pattern: str) -> bool:
    """Whether any websocket frame from the server matches ``pattern`` (a regex)."""
    return any(re.search(pattern, f) for f in frames)


def test_monte_carlo_study_draws_boxes_summary_and_exports_runs(page, streamlit_server, tmp_path):
    frames = record_server_texts(page)
    open_app(page, streamlit_server)
    go_to_page(page, "Monte Carlo", expect_selector=".st-key-mc_run")
    fill_number(page, "realizations K per level", K)

    main_button(page, "Run study").click()
    wait_for_app_idle(page, 120_000, expect_selector=DATAFRAME_SELECTOR)

    # A progress bar ("Monte Carlo: 5 of 12 realizations") was sent while the study ran and
    # is gone now. It is read from the server's messages: a study this small can end before
    # the browser paints the bar, and the server coalesces an element's quick updates.
    total = K * LEVELS
    assert _sent(frames, rf"Monte Carlo: (starting|\d+ of {total} realizations)"), "no progress bar"
    assert page.locator(PROGRESS_SELECTOR).count() == 0

    # one box per parameter and estimator, each with the K × levels estimates as points
    charts = page.locator(PLOTLY_SELECTOR)
    assert charts.count() == 1
    boxes = _boxes(charts.first)
    assert len(boxes) == len(PARAMS) * len(METHODS), boxes
    assert all(n == K * LEVELS for n in boxes), boxes
    # one subplot per parameter, titled with its true value
    for true in ("(true 0.2)", "(true 0.5)", "(true 0.1)"):
        assert charts.first.locator(".annotation-text", has_text=true).count() == 1, true

    rows = dataframe_rows(page.locator(DATAFRAME_SELECTOR))
    assert {"method", "parameter", "bias", "std", "rmse"} <= rows[0].keys(), rows[0]
    assert rows[0]["method"] == "Hansen (exact ψ)" and rows[0]["parameter"] == "a", rows[0]
    for row in rows:
        assert all(math.isfinite(float(row[c])) for c in ("bias", "std", "rmse")), row
        assert row["n"] == str(K), row

    suggested, path = download(page, "Runs CSV (one row per run)", tmp_path)
    assert suggested == "hansen_mc_runs.csv"
    text = path.read_text()
    assert text.splitlines()[0].startswith(RUNS_HEADER), text.splitlines()[0]
    runs = list(csv.DictReader(text.splitlines()))
    assert len(runs) == K * LEVELS * len(METHODS), len(runs)
    assert {r["method"] for r in runs} == set(METHODS)
    assert sorted({int(r["run"]) for r in runs}) == list(range(K))

    # the download does not rerun the page away
    wait_for_app_idle(page)
    assert charts.first.is_visible() and page.locator(DATAFRAME_SELECTOR).is_visible()
    page.screenshot(path=str(tmp_path / "monte_carlo.png"))
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_compare_methods_shows_white_and_coloured_noise_side_by_side(page, streamlit_server, tmp_path):
    frames = record_server_texts(page)
    open_app(page, streamlit_server)
    go_to_page(page, "Compare methods", expect_selector=".st-key-cmp_run")
    fill_number(page, "realizations K", K)

    main_button(page, "Compare").click()
    wait_for_app_idle(page, 120_000, expect_selector=f"{DATAFRAME_SELECTOR} >> nth=1")

    # a progress bar per study, one after the other
    for label in ("white noise", "coloured noise"):
        assert _sent(frames, rf"{label}: (starting|\d+ of {K} realizations)"), label
    assert page.locator(PROGRESS_SELECTOR).count() == 0

    assert page.get_by_role("heading", name="white noise, H = 1").count() == 1
    assert page.get_by_role("heading", name="coloured noise, H = z/(z − 0.9)").count() == 1
    charts = page.locator(PLOTLY_SELECTOR)
    assert charts.count() == 2
    for i in range(2):
        boxes = _boxes(charts.nth(i))
        assert len(boxes) == len(PARAMS) * len(METHODS) and all(n == K for n in boxes), (i, boxes)

    # the two panels' bias tables, then every method side by side (issue 25)
    tables = page.locator(DATAFRAME_SELECTOR)
    assert tables.count() == 3
    for i in range(2):
        rows = dataframe_rows(tables.nth(i))
        assert [r["parameter"] for r in rows] == list(PARAMS), rows
        for r in rows:
            assert all(math.isfinite(float(r[m])) for m in ("Hansen (exact ψ)", "direct method")), r
    assert page.get_by_text("largest |bias|").count() == 2
    side_by_side = dataframe_rows(tables.nth(2))
    assert len(side_by_side) == 2 * len(METHODS) * len(PARAMS), side_by_side
    assert {r["noise"] for r in side_by_side} == {"white noise", "coloured noise (ρ = 0.9)"}
    assert page.get_by_role("heading", name="Every method, side by side").count() == 1

    page.screenshot(path=str(tmp_path / "compare.png"))
    assert_no_streamlit_exception(page)
    assert page.errors == []
