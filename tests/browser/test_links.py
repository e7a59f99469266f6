"""Shared links in a real browser: each of the six pages opened from a URL with
non-default settings shows them in its widgets, and changing a widget updates the URL.

Each test opens the page's own address (``/monte_carlo?mc_runs=5``), a new session
that starts from the URL alone. Widgets are found by their key (``w_`` + the URL
parameter name, see ``hansen_app/state.py``).
"""

from __future__ import annotations

from urllib.parse import urlencode

from playwright.sync_api import expect

from helpers import (PLOTLY_SELECTOR, SIDEBAR_LINK_SELECTOR, assert_no_streamlit_exception, fill_number,
                     go_to_page, page_errors, query_params, wait_for_app_idle, wait_for_query, widget)


def _open(page, base_url: str, path: str, query: dict[str, str], ready: str) -> None:
    page.goto(f"{base_url}/{path}?{urlencode(query)}")
    wait_for_app_idle(page, 60_000, expect_selector=ready)
    wait_for_app_idle(page, 60_000, expect_selector=SIDEBAR_LINK_SELECTOR)
    assert query_params(page) == query, page.url


def _shows(page, key: str, want: str) -> None:
    """The widget ``key`` shows ``want``, within a few seconds.

    On a page opened from a link the frontend draws a number or text input with its
    default for a moment (a few hundred ms, measured on 12 loads) before it applies the
    value the script sent; Playwright's ``expect`` waits out that frame, and still fails
    when the value never arrives.
    """
    expect(widget(page, key).locator("input").first).to_have_value(want, timeout=5_000)


def _shows_option(page, key: str, want: str) -> None:
    """The radio ``key`` has ``want`` selected, within a few seconds (see :func:`_shows`)."""
    expect(widget(page, key).locator("label:has(input:checked)")).to_have_text(want, timeout=5_000)


def _fill_text(page, key: str, text: str, want: dict[str, str]) -> None:
    field = widget(page, key).locator("input")
    field.fill(text)
    field.press("Enter")
    wait_for_query(page, want)


def _clean(page) -> None:
    assert_no_streamlit_exception(page)
    assert page_errors(page) == [], page.errors


def test_overview_link_keeps_the_settings(page, streamlit_server):
    query = {"a": "0.3", "seed": "7"}
    _open(page, streamlit_server, "", query, ready="text=Reproduce the paper's example")
    sidebar = page.locator('[data-testid="stSidebar"]')
    assert sidebar.get_by_text("(z + 0.3)").count() == 1
    assert sidebar.get_by_text("seed 7").count() == 1
    # the settings go along to the pages, and a change there comes back with the URL
    go_to_page(page, "Experiment", expect_selector=PLOTLY_SELECTOR)
    _shows(page, "w_a", "0.3000")
    fill_number(page, "seed", 8, expect_query={"a": "0.3", "seed": "8"})
    go_to_page(page, "Overview", expect_selector="text=Reproduce the paper's example")
    assert query_params(page) == {"a": "0.3", "seed": "8"}, page.url
    _clean(page)


def test_experiment_link_shows_its_settings(page, streamlit_server):
    query = {"w": "0.05", "sigma2": "5e-06", "c_num": "0.8", "p0_den": "1, 0.2"}
    _open(page, streamlit_server, "experiment", query, ready=PLOTLY_SELECTOR)
    _shows(page, "w_w", "0.0500")
    _shows(page, "w_sigma2", "5.00e-6")
    _shows(page, "w_c_num", "0.8")
    _shows(page, "w_p0_den", "1, 0.2")
    assert page.locator('[data-testid="stSidebar"]').get_by_text("σ² = 5e-06").count() == 1
    fill_number(page, "seed", 3, expect_query={**query, "seed": "3"})
    assert query_params(page) == {**query, "seed": "3"}
    _clean(page)


def test_identification_link_shows_its_settings(page, streamlit_server):
    query = {"model_nl": "deadzone", "theta0_w": "0.05", "iterations": "30", "gradient": "paper"}
    _open(page, streamlit_server, "identification", query, ready="text=pause per iteration (s)")
    _shows_option(page, "w_model_nl", "dead-zone")
    _shows(page, "w_theta0_w", "0.0500")
    _shows(page, "w_iterations", "30")
    _shows_option(page, "w_gradient", "paper's (6.11)")
    fill_number(page, "step γ", 0.5, expect_query={**query, "step": "0.5"})
    _clean(page)


def test_your_data_link_shows_its_settings(page, streamlit_server):
    query = {"columns": "r", "c_num": "0.8", "p0_den": "1, 0.2"}
    _open(page, streamlit_server, "your_data", query, ready=".st-key-w_columns")
    _shows_option(page, "w_columns", "r, u, y (r1 = r2 = r/2)")
    _shows(page, "w_c_num", "0.8")
    _shows(page, "w_p0_den", "1, 0.2")
    widget(page, "w_columns").get_by_text("r1, r2, u, y").click()
    wait_for_query(page, {"c_num": "0.8", "p0_den": "1, 0.2"})
    _fill_text(page, "w_c_num", "0.9", {"c_num": "0.9", "p0_den": "1, 0.2"})
    _clean(page)


def test_monte_carlo_link_shows_its_settings(page, streamlit_server):
    query = {"mc_kind": "snr", "mc_snr": "40, 20", "mc_runs": "5", "mc_methods": "hansen-paper,direct"}
    _open(page, streamlit_server, "monte_carlo", query, ready=".st-key-mc_run")
    _shows_option(page, "w_mc_kind", "SNR (dB)")
    _shows(page, "w_mc_snr", "40, 20")
    _shows(page, "w_mc_runs", "5")
    tags = widget(page, "w_mc_methods").locator("[data-tag]")
    tags.nth(1).wait_for(state="attached")
    labels = [tags.nth(i).get_attribute("aria-label") for i in range(tags.count())]
    assert labels == ["Hansen (paper's ψ, 6.11)", "direct method"], labels
    fill_number(page, "realizations K per level", 6, expect_query={**query, "mc_runs": "6"})
    _fill_text(page, "w_mc_snr", "30", {**query, "mc_runs": "6", "mc_snr": "30"})
    _clean(page)


def test_compare_link_shows_its_settings(page, streamlit_server):
    query = {"cmp_sigma2": "0.0001", "cmp_rho": "0.5", "cmp_runs": "4"}
    _open(page, streamlit_server, "compare", query, ready=".st-key-cmp_run")
    _shows(page, "w_cmp_sigma2", "1.0e-4")
    expect(page.get_by_role("slider", name="pole ρ")).to_have_value("0.5", timeout=5_000)
    _shows(page, "w_cmp_runs", "4")
    fill_number(page, "realizations K", 6, expect_query={**query, "cmp_runs": "6"})
    _clean(page)
