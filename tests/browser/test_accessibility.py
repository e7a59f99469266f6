"""Accessible to everyone in the room (issue 23 item 4).

* axe-core (``axe-playwright-python``, which bundles it: nothing is fetched) finds no serious
  or critical violation on any page in the light theme, the dark theme and projector mode,
  nor on the Identification page's result; the check is shown to fail on a planted page.
* The dashboard works from the keyboard: Tab reaches the lesson's button, Run, Next
  iteration and Stop, each with its name; Enter on Run runs the identification; Tab reaches
  the result's open tab, the arrow keys the others, and Enter opens one.

The marks the lessons point at are checked for contrast against both themes in
``tests/test_figures.py`` (they are computed from the figures' colours, not measured here).
"""

from __future__ import annotations

import pytest
from axe_playwright_python.sync_playwright import Axe

from helpers import main_button, new_session_page, set_slider_to_min, wait_for_app_idle

PAGES = ("", "experiment", "identification", "your_data", "monte_carlo", "compare")
#: (query, colour scheme) of each way the room sees the dashboard.
MODES = {"light": ("", "light"), "dark": ("", "dark"), "projector": ("?projector=1", "light"),
         "projector-dark": ("?projector=1", "dark")}
SERIOUS = ("serious", "critical")
_AXE = Axe()


def _violations(page) -> list[str]:
    found = _AXE.run(page).response["violations"]
    return [f"{v['id']} ({v['impact']}, {len(v['nodes'])} element(s)): {v['help']}; first: "
            f"{v['nodes'][0]['target']} {v['nodes'][0].get('failureSummary', '')[:200]}"
            for v in found if v["impact"] in SERIOUS]


#: True once the dashboard's page CSS (hansen_app.display.PAGE_CSS: captions at opacity 0.72)
#: holds for every caption on the page.
_STYLED_JS = """() => Array.from(document.querySelectorAll('[data-testid="stCaptionContainer"]'))
    .every(c => Math.abs(parseFloat(getComputedStyle(c).opacity) - 0.72) < 0.01)"""


def _ready(page) -> None:
    wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stSidebarNavLink"] >> nth=0')
    # A cold server under load showed Streamlit's captions at opacity 0.6 for a moment after
    # the run (3.9 : 1): axe must judge the page as drawn, and the page must get there.
    page.wait_for_function(_STYLED_JS, timeout=30_000)
    page.wait_for_timeout(800)  # the figures and the diagrams lay out after the script run


#: The projector's screen in every mode; a laptop's and a phone's in both themes.
VIEWS = {**{f"1280x720-{mode}": ((1280, 720), mode) for mode in MODES},
         **{f"{w}x{h}-{mode}": ((w, h), mode) for w, h in ((1440, 900), (390, 844)) for mode in ("light", "dark")}}


@pytest.mark.parametrize("view", VIEWS)
@pytest.mark.parametrize("path", PAGES, ids=lambda p: p or "overview")
def test_axe_finds_nothing_serious_on_any_page(browser, streamlit_server, path, view):
    (width, height), mode = VIEWS[view]
    query, scheme = MODES[mode]
    page = new_session_page(browser, viewport={"width": width, "height": height}, timeout_ms=60_000,
                            color_scheme=scheme)
    try:
        page.goto(f"{streamlit_server}/{path}{query}")
        _ready(page)
        problems = _violations(page)
        assert not problems, f"/{path}{query} ({view}):\n" + "\n".join(problems)
    finally:
        page.context.close()


@pytest.mark.parametrize("scheme", ["light", "dark"])
def test_axe_finds_nothing_serious_on_a_result(browser, streamlit_server, scheme):
    page = new_session_page(browser, viewport={"width": 1280, "height": 720}, timeout_ms=60_000,
                            color_scheme=scheme)
    try:
        page.goto(f"{streamlit_server}/identification")
        _ready(page)
        set_slider_to_min(page, "pause per iteration (s)")
        main_button(page, "Run").click()
        wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stDataFrame"]')
        problems = _violations(page)
        page.get_by_role("tab", name="Validation").click()
        wait_for_app_idle(page, 90_000, expect_selector='[role="tabpanel"] [data-testid="stPlotlyChart"]')
        problems += _violations(page)
        assert not problems, f"the result ({scheme}):\n" + "\n".join(problems)
    finally:
        page.context.close()


def test_the_axe_check_fails_on_a_planted_page(browser):
    """Grey text of 2.3 : 1 and a button without a name: both serious."""
    context = browser.new_context()
    page = context.new_page()
    try:
        page.set_content('<html lang="en"><head><title>planted</title></head><body><main>'
                         '<p style="color:#aaaaaa;background:#ffffff">faint text</p>'
                         '<button></button></main></body></html>')
        problems = "\n".join(_violations(page))
        assert "color-contrast" in problems and "button-name" in problems, problems
    finally:
        context.close()


#: The focused element's name, as a screen reader announces it.
_FOCUSED_JS = """() => { const e = document.activeElement; if (!e || e === document.body) return '';
  const label = e.getAttribute('aria-label') || (e.labels && e.labels[0] && e.labels[0].innerText);
  return (label || e.innerText || e.getAttribute('title') || '').trim().replace(/\\s+/g, ' ').slice(0, 60); }"""


def _start_in_the_page(page) -> None:
    """A click on the main area's empty top margin: the next Tab goes to the page's first control."""
    box = page.locator('[data-testid="stMain"]').bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + 12)


def _tab_through(page, presses: int = 120) -> list[str]:
    names = []
    _start_in_the_page(page)
    for _ in range(presses):
        page.keyboard.press("Tab")
        names.append(page.evaluate(_FOCUSED_JS))
    return names


def _reaches(names: list[str], wanted: str) -> bool:
    return any(n == wanted or n.endswith(wanted) for n in names)


def test_the_keyboard_reaches_and_runs_everything_a_lecture_needs(browser, streamlit_server):
    page = new_session_page(browser, viewport={"width": 1280, "height": 720}, timeout_ms=60_000)
    try:
        page.goto(f"{streamlit_server}/")
        _ready(page)
        names = _tab_through(page)
        assert _reaches(names, "Load this lesson"), names

        page.goto(f"{streamlit_server}/identification")
        _ready(page)
        set_slider_to_min(page, "pause per iteration (s)")
        names = _tab_through(page)
        for wanted in ("Run", "Next iteration", "Stop"):
            assert _reaches(names, wanted), (wanted, names)
        # Run from the keyboard: focus it by Tab, press Enter
        _start_in_the_page(page)
        for _ in range(120):
            page.keyboard.press("Tab")
            if page.evaluate(_FOCUSED_JS).endswith("Run"):
                break
        page.keyboard.press("Enter")
        wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stAlertContentSuccess"]')
        assert "converged" in page.locator('[data-testid="stAlertContentSuccess"]').first.inner_text()
        # the result's tabs: Tab reaches the open one, the arrow keys the others (the ARIA
        # tabs pattern), and Enter opens the one focused
        _start_in_the_page(page)
        for _ in range(120):
            page.keyboard.press("Tab")
            if page.evaluate(_FOCUSED_JS) == "Convergence and estimate":
                break
        assert page.evaluate(_FOCUSED_JS) == "Convergence and estimate"
        seen = []
        for _ in range(3):
            page.keyboard.press("ArrowRight")
            seen.append(page.evaluate(_FOCUSED_JS))
        assert seen == ["β and ε", "Validation", "Cost surface"], seen
        page.keyboard.press("ArrowLeft")
        page.keyboard.press("Enter")
        wait_for_app_idle(page, 90_000, expect_selector='[role="tabpanel"] [data-testid="stPlotlyChart"]')
        assert page.get_by_role("tab", name="Validation").get_attribute("aria-selected") == "true"
    finally:
        page.context.close()
