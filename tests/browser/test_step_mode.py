"""Step mode and the cost surface in a real browser: after a run the surface is drawn with
its contours; "Next iteration" takes one step per click to the paper's θ, drawn on it."""

from __future__ import annotations

import re

from helpers import (ALERT_CONTENT, ALERT_SELECTOR, PLOTLY_SELECTOR, assert_no_streamlit_exception, drawn_traces,
                     go_to_page, main_button, open_app, run_identification, set_slider_to_min, wait_for_app_idle)

SURFACE = "over ("  # the surface's title: "V_N(θ) (5.7) over (b̂, ŵ), â = …"


def _surface(page):
    chart = page.locator(PLOTLY_SELECTOR, has_text=SURFACE)
    chart.wait_for(state="visible")
    chart.locator(".js-plotly-plot .contourlayer path").first.wait_for(state="attached")
    return chart


def test_the_surface_after_a_run_and_step_mode_to_the_truth(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Identification", expect_selector="text=pause per iteration (s)")
    set_slider_to_min(page, "pause per iteration (s)")
    assert "converged" in run_identification(page).inner_text()
    page.get_by_role("tab", name="Cost surface").click()  # drawn when its tab is opened
    chart = _surface(page)
    assert chart.locator(".contourlayer path").count() > 10  # filled contour bands
    assert any(t["line"] and t["points"] >= 2 for t in drawn_traces(chart))  # the Gauss–Newton path

    for step in range(1, 10):
        main_button(page, "Next iteration").click()
        ended = page.locator(ALERT_CONTENT["success"], has_text="Step mode ended")
        taken = page.locator(ALERT_SELECTOR, has_text=re.compile(rf"Step {step}:"))
        taken.or_(ended).first.wait_for(state="visible")
        wait_for_app_idle(page)
        if ended.count():
            break
    assert "converged" in ended.inner_text() and step <= 8
    assert main_button(page, "Next iteration").is_disabled()
    chart = _surface(page)
    names = chart.locator(".legendtext").evaluate_all("els => els.map(e => e.textContent)")
    assert any(n.startswith("step mode") for n in names) and any(n.startswith("Gauss–Newton path") for n in names)
    assert_no_streamlit_exception(page)
    assert not page.errors, page.errors
    page.evaluate("document.activeElement && document.activeElement.blur()")
    shot = tmp_path / "identification_step_mode.png"
    page.screenshot(path=str(shot), animations="disabled")
    print(f"\nscreenshot: {shot}")
