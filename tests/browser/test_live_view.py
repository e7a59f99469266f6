"""The live run is what a class watches (issue 14): while it runs, its chart and its Stop
button are on the screen at 1440×900, 1280×720 (a projector) and 390×844 (a phone), not
below the fold; the finished run survives a reload of the page; and a run left mid-way is
not reported as stopped by the user.
"""

from __future__ import annotations

import pytest

from helpers import (assert_no_streamlit_exception, new_session_page, page_errors, set_slider_to_max, set_slider_to_min,
                     wait_for_app_idle)

SIZES = {"1440x900": (1440, 900), "1280x720": (1280, 720), "390x844": (390, 844)}
#: The live test's cases: each size, and the projector's 1280×720 in projector mode.
CASES = {**{size: (wh, "") for size, wh in SIZES.items()}, "1280x720-projector": ((1280, 720), "?projector=1")}
PAUSE = "pause per iteration (s)"
LIVE_CHART = '[data-testid="stPlotlyChart"]'
#: Share of an element's height that must be inside the viewport.
MIN_VISIBLE = 0.6

_VISIBLE_SHARE_JS = """el => { const r = el.getBoundingClientRect();
  const top = Math.max(0, r.top), bottom = Math.min(window.innerHeight, r.bottom);
  return r.height > 0 ? Math.max(0, bottom - top) / r.height : 0; }"""


def _share_on_screen(page, selector: str, tries: int = 10) -> float:
    """The largest share of an element matching ``selector`` inside the viewport, the best
    of a few looks 0.2 s apart: the live chart is replaced at each iteration, and a look
    in the middle of a replacement sees an element of no height."""
    best = 0.0
    for _ in range(tries):
        shares = page.locator(selector).evaluate_all(f"els => els.map({_VISIBLE_SHARE_JS})")
        best = max([best, *shares])
        if best >= MIN_VISIBLE:
            break
        page.wait_for_timeout(200)
    return best


def _start_live_run(page, base: str, query: str = "") -> None:
    page.goto(f"{base}/identification{query}")
    wait_for_app_idle(page, 90_000, expect_selector=".st-key-run button")
    set_slider_to_max(page, PAUSE)  # 1 s per iteration: the paper's example is live for seconds
    page.locator(".st-key-run button").click()
    # the live chart is drawn with the first iteration, while the progress bar runs
    page.locator('[data-testid="stProgress"]').wait_for(state="visible", timeout=60_000)
    page.locator(LIVE_CHART).first.wait_for(state="visible", timeout=60_000)


@pytest.mark.parametrize("size", CASES)
def test_the_live_chart_and_stop_are_on_screen_while_the_run_is_live(browser, streamlit_server, size,
                                                                       tmp_path):
    (width, height), query = CASES[size]
    page = new_session_page(browser, viewport={"width": width, "height": height}, timeout_ms=60_000)
    try:
        _start_live_run(page, streamlit_server, query)
        assert page.locator('[data-testid="stProgress"]').is_visible(), "the run ended before the check"
        shares = {"live chart": _share_on_screen(page, LIVE_CHART),
                  "Stop": _share_on_screen(page, ".st-key-stop button"),
                  "progress": _share_on_screen(page, '[data-testid="stProgress"]')}
        page.screenshot(path=str(tmp_path / f"live_{size}.png"))
        low = {k: round(v, 2) for k, v in shares.items() if v < MIN_VISIBLE}
        assert not low, f"at {size} these are mostly off screen while live: {low} (screenshot in {tmp_path})"
        wait_for_app_idle(page, 120_000)
        assert_no_streamlit_exception(page)
        assert not page_errors(page), page.errors
    finally:
        page.context.close()


def test_a_finished_run_survives_a_reload(browser, streamlit_server):
    page = new_session_page(browser)
    try:
        page.goto(f"{streamlit_server}/identification")
        wait_for_app_idle(page, 90_000, expect_selector=".st-key-run button")
        set_slider_to_min(page, PAUSE)
        no_run_yet = page.get_by_text("to start from θ[0], or")  # the "Press Run …" hint, rendered
        assert no_run_yet.count() == 1
        page.locator(".st-key-run button").click()
        page.wait_for_url("**result=*", timeout=60_000)  # the run is kept and the URL points to it
        wait_for_app_idle(page, 60_000, expect_selector='[data-testid="stAlertContentSuccess"]')
        page.reload()
        wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stAlertContentSuccess"]')
        assert "converged" in page.locator('[data-testid="stAlertContentSuccess"]').first.inner_text()
        assert no_run_yet.count() == 0
        assert_no_streamlit_exception(page)
    finally:
        page.context.close()


def test_leaving_mid_run_is_not_stopped_by_the_user(browser, streamlit_server):
    page = new_session_page(browser, timeout_ms=60_000)
    try:
        _start_live_run(page, streamlit_server)
        page.locator('[data-testid="stSidebarNavLink"]', has_text="Experiment").click()
        wait_for_app_idle(page, 60_000, expect_selector='[data-testid="stPlotlyChart"]')
        page.locator('[data-testid="stSidebarNavLink"]', has_text="Identification").click()
        warning = page.locator('[data-testid="stAlertContentInfo"]', has_text="interrupted")
        warning.first.wait_for(state="visible", timeout=60_000)
        assert "stopped by the user" not in warning.first.inner_text()
    finally:
        page.context.close()


def test_an_out_of_range_entry_is_refused_with_its_bounds_not_press_enter(browser, streamlit_server):
    """Streamlit's own bounded field kept "Press Enter to apply" after Enter and applied nothing."""
    page = new_session_page(browser)
    try:
        page.goto(f"{streamlit_server}/identification")
        wait_for_app_idle(page, 90_000, expect_selector=".st-key-run button")
        field = page.locator(".st-key-w_theta0_a input")
        field.fill("9")
        field.press("Enter")
        error = page.locator('[data-testid="stAlertContentError"]', has_text="must be")
        error.wait_for(state="visible", timeout=30_000)
        assert "≤ 5" in error.inner_text() or "<= 5" in error.inner_text()
        wait_for_app_idle(page, 30_000)
        assert float(field.input_value()) == 0.1
        assert page.get_by_text("Press Enter to apply").count() == 0
    finally:
        page.context.close()
