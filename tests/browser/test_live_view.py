"""The live run is what a class watches (issues 14 and 23): while it runs, the *whole* live
chart (axes and legend included), its Stop button and the progress bar are on the screen at
1440×900, 1280×720 (a projector, light and dark, normal and projector mode) and 390×844 (a
phone); after a run the final chart and the estimate table are on the screen without
scrolling; opening a result tab keeps the layout; step mode shows "Next iteration" and the
cost surface it moves on together. The finished run survives a reload of the page, and a run
left mid-way is not reported as stopped by the user.

The measure, the share of an element's box inside the viewport, is shown to fail on a page
whose element ends below the fold (``test_the_measure_sees_a_chart_cut_at_the_fold``).
"""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from helpers import (assert_no_streamlit_exception, new_session_page, page_errors, set_slider_to_max, set_slider_to_min,
                     wait_for_app_idle)

SIZES = {"1440x900": (1440, 900), "1280x720": (1280, 720), "390x844": (390, 844)}
#: The live test's cases: each size, and the projector's 1280×720 in projector mode, light
#: and dark (size, query, colour scheme).
CASES = {**{size: (wh, "", "light") for size, wh in SIZES.items()},
         "1280x720-dark": ((1280, 720), "", "dark"),
         "1280x720-projector": ((1280, 720), "?projector=1", "light"),
         "1280x720-projector-dark": ((1280, 720), "?projector=1", "dark")}
#: A projector's screen in each mode and theme, and a laptop's: what the room sees after a run
#: and in step mode. (On a phone the columns stack: the chart comes first, the table under it.)
ROOM = {k: v for k, v in CASES.items() if k.startswith("1280x720") or k == "1440x900"}
PAUSE = "pause per iteration (s)"
LIVE_CHART = '[data-testid="stPlotlyChart"]'
TABLE = '[data-testid="stDataFrame"]'
#: Share of an element's box that must be inside the viewport: all of it (a pixel of
#: rounding aside).
MIN_VISIBLE = 0.995

_VISIBLE_SHARE_JS = """el => { const r = el.getBoundingClientRect();
  const top = Math.max(0, r.top), bottom = Math.min(window.innerHeight, r.bottom);
  const left = Math.max(0, r.left), right = Math.min(window.innerWidth, r.right);
  return r.height > 0 && r.width > 0
    ? Math.max(0, bottom - top) * Math.max(0, right - left) / (r.height * r.width) : 0; }"""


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


def _room_page(browser, size: str):
    (width, height), query, scheme = CASES[size]
    page = new_session_page(browser, viewport={"width": width, "height": height}, timeout_ms=60_000,
                            color_scheme=scheme)
    return page, query


def _off_screen(page, selectors: dict[str, str]) -> dict[str, float]:
    shares = {name: _share_on_screen(page, css) for name, css in selectors.items()}
    return {k: round(v, 2) for k, v in shares.items() if v < MIN_VISIBLE}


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
    page, query = _room_page(browser, size)
    try:
        _start_live_run(page, streamlit_server, query)
        assert page.locator('[data-testid="stProgress"]').is_visible(), "the run ended before the check"
        # nothing of the page before Run stays under the live chart, faded (issue 23, item 6)
        assert page.get_by_text("Press Run to start", exact=False).count() == 0
        low = _off_screen(page, {"live chart": LIVE_CHART, "Stop": ".st-key-stop button",
                                 "progress": '[data-testid="stProgress"]'})
        page.screenshot(path=str(tmp_path / f"live_{size}.png"))
        assert not low, f"at {size} these are partly off screen while live: {low} (screenshot in {tmp_path})"
        wait_for_app_idle(page, 120_000)
        assert_no_streamlit_exception(page)
        assert not page_errors(page), page.errors
    finally:
        page.context.close()


def _finished_run(page, base: str, query: str) -> None:
    page.goto(f"{base}/identification{query}")
    wait_for_app_idle(page, 90_000, expect_selector=".st-key-run button")
    set_slider_to_min(page, PAUSE)
    page.locator(".st-key-run button").click()
    page.locator(TABLE).first.wait_for(state="visible", timeout=60_000)
    wait_for_app_idle(page, 60_000)


def _top(page, css: str) -> float:
    return page.locator(css).first.evaluate("el => el.getBoundingClientRect().top")


@pytest.mark.parametrize("size", ROOM)
def test_after_a_run_the_chart_and_the_estimate_table_are_on_screen(browser, streamlit_server, size, tmp_path):
    """And opening another result tab keeps that layout: the tabs stay where they were, the
    options stay folded, and the tab's content starts on the screen."""
    page, query = _room_page(browser, size)
    try:
        _finished_run(page, streamlit_server, query)
        low = _off_screen(page, {"final chart": LIVE_CHART, "estimate table": TABLE,
                                 "status": '[data-testid="stAlertContentSuccess"]', "Run": ".st-key-run button"})
        page.screenshot(path=str(tmp_path / f"result_{size}.png"))
        assert not low, f"at {size} these are partly off screen after a run: {low} (screenshot in {tmp_path})"
        tabs = _top(page, '[role="tablist"]')
        page.get_by_role("tab", name="Validation").click()
        verdict = page.locator('[role="tabpanel"] [data-testid="stAlert"]').first
        verdict.wait_for(state="visible", timeout=60_000)
        wait_for_app_idle(page, 60_000)
        page.screenshot(path=str(tmp_path / f"validation_{size}.png"))
        assert abs(_top(page, '[role="tablist"]') - tabs) <= 2, "opening a tab moved the tabs"
        assert page.get_by_text("folded: open to change them").is_visible(), "opening a tab unfolded the options"
        assert verdict.evaluate("el => el.getBoundingClientRect().bottom") < page.viewport_size["height"], \
            "the tab's content starts below the screen"
        assert_no_streamlit_exception(page)
        assert not page_errors(page), page.errors
    finally:
        page.context.close()


@pytest.mark.parametrize("size", ["1280x720", "1280x720-projector"])
def test_a_trap_lessons_warnings_leave_the_estimate_on_screen(browser, streamlit_server, size, tmp_path):
    """The local-minima lesson's run ends "not identifiable" with two long warnings: they come
    under the estimate table, which the room must see with the status (issue 23)."""
    from hansen_app.lessons import LESSONS

    page, query = _room_page(browser, size)
    try:
        page.goto(f"{streamlit_server}/{query}")
        wait_for_app_idle(page, 90_000, expect_selector=".st-key-load_lesson button")
        page.locator(".st-key-lesson_pick input").click()
        page.keyboard.type(LESSONS["local-minima"].title[:24])  # the select box filters as one types
        page.keyboard.press("Enter")
        wait_for_app_idle(page)
        page.locator(".st-key-load_lesson button").click()
        wait_for_app_idle(page, 60_000, expect_selector="text=Every page now uses its settings")
        _finished_run(page, streamlit_server, "?" + page.url.split("?", 1)[1])
        assert page.locator('[data-testid="stAlertContentWarning"]').count() >= 2  # the status and a warning
        low = _off_screen(page, {"final chart": LIVE_CHART, "estimate table": TABLE,
                                 "status": '[data-testid="stAlert"]'})
        page.screenshot(path=str(tmp_path / f"trap_{size}.png"))
        assert not low, f"at {size} these are partly off screen after the trap's run: {low} (in {tmp_path})"
        assert_no_streamlit_exception(page)
    finally:
        page.context.close()


@pytest.mark.parametrize("size", ROOM)
def test_step_mode_shows_next_iteration_and_the_surface_it_moves_on_together(browser, streamlit_server, size,
                                                                              tmp_path):
    page, query = _room_page(browser, size)
    try:
        page.goto(f"{streamlit_server}/identification{query}")
        wait_for_app_idle(page, 90_000, expect_selector=".st-key-step_next button")
        for step in (1, 2):
            page.locator(".st-key-step_next button").first.click()
            page.locator('[data-testid="stAlert"]', has_text=f"Step {step}:").first.wait_for(state="visible")
            wait_for_app_idle(page, 60_000)
        surface = page.locator(LIVE_CHART, has_text="over (")
        surface.locator(".contourlayer path").first.wait_for(state="attached", timeout=60_000)
        plot_area = surface.locator(".nsewdrag").first  # the surface's plot area, without its legend
        page.screenshot(path=str(tmp_path / f"steps_{size}.png"))
        wait_for_app_idle(page, 60_000)
        shares = {"Next iteration": _share_on_screen(page, ".st-key-step_next button"),
                  "the step's status": _share_on_screen(page, '[data-testid="stAlert"]'),
                  "the surface's plot area": plot_area.evaluate(_VISIBLE_SHARE_JS)}
        low = {k: round(v, 2) for k, v in shares.items() if v < MIN_VISIBLE}
        assert not low, f"at {size} these are partly off screen in step mode: {low} (screenshot in {tmp_path})"
        assert_no_streamlit_exception(page)
    finally:
        page.context.close()


def test_the_measure_sees_a_chart_cut_at_the_fold(browser):
    """The planted defect: a chart box that ends 40 px below a 720 px screen, and a button
    beside the screen's right edge, are not "on screen"."""
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    page = context.new_page()
    try:
        page.set_content('<div data-testid="stPlotlyChart" style="position:absolute;top:360px;height:400px;'
                         'width:800px"></div><div class="st-key-stop" style="position:absolute;top:10px;'
                         'left:1250px"><button style="width:80px">Stop</button></div>')
        assert _share_on_screen(page, LIVE_CHART, tries=1) == pytest.approx(0.9)
        assert _share_on_screen(page, ".st-key-stop button", tries=1) < 0.5
        assert _off_screen(page, {"live chart": LIVE_CHART}) == {"live chart": 0.9}
    finally:
        context.close()


def test_a_finished_run_survives_a_reload(browser, streamlit_server):
    page = new_session_page(browser)
    try:
        page.goto(f"{streamlit_server}/identification")
        wait_for_app_idle(page, 90_000, expect_selector=".st-key-run button")
        set_slider_to_min(page, PAUSE)
        no_run_yet = page.get_by_text("to start from θ[0], or")  # the "Press Run …" hint, rendered
        expect(no_run_yet).to_have_count(1, timeout=30_000)  # after the slider's rerun (under load: later)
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


@pytest.mark.parametrize("size", CASES)
def test_a_link_with_invalid_settings_fits_nothing_and_says_why(browser, streamlit_server, size):
    """Issue 23, item 1, as the room sees it: a link whose controller does not stabilise the
    loop (C numerator 5) opens Identification with the error and the way to fix it on the
    screen, and no Run: there is no valid experiment to fit, and none behind the error.
    (Settings made invalid within a session, with a valid one before: Run is off with the
    reason, tests/test_app_computed.py.)"""
    page, query = _room_page(browser, size)
    try:
        sep = "&" if query else "?"
        page.goto(f"{streamlit_server}/identification{query}{sep}c_num=5")
        fix = page.get_by_role("link", name="Fix the experiment")
        fix.wait_for(state="visible", timeout=90_000)
        wait_for_app_idle(page, 60_000)
        error = page.locator('[data-testid="stAlertContentError"]').first
        assert "stabil" in error.inner_text(), error.inner_text()
        assert _share_on_screen(page, '[data-testid="stAlertContentError"]') >= MIN_VISIBLE
        assert page.locator(".st-key-run button").count() == 0 and page.locator(TABLE).count() == 0
        assert_no_streamlit_exception(page)
    finally:
        page.context.close()
