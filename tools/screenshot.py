"""Take the screenshots in docs/: what a reader of the README, and a class, sees.

Usage::

    python tools/screenshot.py                 # every scene into docs/
    python tools/screenshot.py --only identification --out-dir /tmp/shots

Starts ``streamlit run app.py`` on 127.0.0.1 at a free port (``tools/browser.py``, which
the browser tests use too) and drives headless Debian chromium through each scene:

* ``identification`` (1400 px, light): the paper's example run with the default settings,
  down to the export buttons — the inputs, Figure 6.1 and the estimate table;
* ``surface`` (1400 px): the same run's "Cost surface" tab, with the Gauss–Newton path;
* ``projector`` (1280×720, dark theme, projector mode): what the back row of a lecture
  sees after Run;
* ``overview-phone`` (390×844): the Overview on a phone, Figure 1.1 readable;
* ``lesson-KEY`` (1280×720, light theme, projector mode), one per lesson: the lesson loaded
  on the Overview, its page opened and its button (Run, Run study, Compare) pressed — the
  screen the room sees when the lecturer talks about it.

Each scene fails (exit code 1, one line) when its run does not converge or the page shows
an error.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script: make `tools` importable as a package
    sys.path.insert(0, str(REPO_ROOT))

from tools.browser import (CHROMIUM, CHROMIUM_ARGS, assert_no_streamlit_exception, go_to_page,  # noqa: E402
                           open_app, run_identification, start_streamlit, stop_streamlit,
                           wait_for_app_idle)

#: Tall enough that the whole page is laid out (Streamlit scrolls inside its main
#: container, so a full-page screenshot does not grow); the image is cropped below.
LAYOUT_HEIGHT = 2400
MARGIN_PX = 32
PAUSE = "pause per iteration (s)"


def _settle(page) -> None:
    """Wait for plotly to draw, and take the pressed button's focus ring and hover away."""
    page.locator(".js-plotly-plot .scatterlayer .trace").first.wait_for(state="attached")
    page.wait_for_timeout(600)
    page.evaluate("document.activeElement && document.activeElement.blur()")
    page.mouse.move(2, 2)


def _run_paper_example(page, base_url: str, link: str | None = None) -> None:
    """Open the Identification page (through the sidebar, or by the ``link`` given: in
    projector mode the sidebar starts closed) and run the paper's example without pause."""
    if link is None:
        open_app(page, base_url)
        go_to_page(page, "Identification", expect_selector=f"text={PAUSE}")
    else:
        page.goto(f"{base_url}/{link}")
        wait_for_app_idle(page, 90_000, expect_selector=f"text={PAUSE}")
    slider = page.get_by_role("slider", name=PAUSE)
    slider.focus()
    slider.press("Home")  # no pause: the screenshot shows the finished run
    wait_for_app_idle(page)
    message = run_identification(page)
    if "converged" not in message.inner_text():
        raise RuntimeError(f"the paper's example did not converge: {message.inner_text()}")


def _down_to_the_downloads(page, width: int) -> dict:
    buttons = page.locator('[data-testid="stDownloadButton"]').last.bounding_box()
    height = min(LAYOUT_HEIGHT, int(buttons["y"] + buttons["height"] + MARGIN_PX))
    return {"x": 0, "y": 0, "width": width, "height": height}


def identification(page, base_url: str) -> dict | None:
    _run_paper_example(page, base_url)
    _settle(page)
    return _down_to_the_downloads(page, 1400)


def surface(page, base_url: str) -> dict | None:
    _run_paper_example(page, base_url)
    page.get_by_role("tab", name="Cost surface").click()
    wait_for_app_idle(page, 120_000, expect_selector='[data-testid="stPlotlyChart"] .contourlayer path')
    _settle(page)
    return _down_to_the_downloads(page, 1400)


def projector(page, base_url: str) -> dict | None:
    _run_paper_example(page, base_url, "identification?projector=1")
    _settle(page)
    return None  # the screen as the class sees it


def overview_phone(page, base_url: str) -> dict | None:
    page.goto(base_url)
    wait_for_app_idle(page, 90_000, expect_selector='[class*="st-key-diagram_"] svg text')
    page.wait_for_timeout(800)
    page.locator('[class*="st-key-diagram_"]').first.scroll_into_view_if_needed()
    return None


#: A lesson's page → the button that computes what the lesson's text points at (None: the
#: page draws it as it opens) and what shows the result.
_LESSON_ACTION = {
    "experiment": (None, '[data-testid="stPlotlyChart"]'),
    "identification": ("Run", '[data-testid="stDataFrame"]'),
    "monte_carlo": ("Run study", '[data-testid="stPlotlyChart"]'),
    "compare": ("Compare", '[data-testid="stPlotlyChart"] >> nth=1'),
}


def _lesson(key: str):
    """The scene of one lesson as a lecturer gives it on a projector: loaded on the Overview
    in projector mode, then its page, its button pressed, the screen after the result."""
    from hansen_app.lessons import LESSONS

    lesson = LESSONS[key]

    def scene(page, base_url: str) -> dict | None:
        page.goto(f"{base_url}/?projector=1")
        wait_for_app_idle(page, 90_000, expect_selector=".st-key-load_lesson button")
        page.locator(".st-key-lesson_pick input").click()
        page.keyboard.type(lesson.title[:24])  # the select box filters its options as one types
        page.keyboard.press("Enter")
        wait_for_app_idle(page)
        page.locator(".st-key-load_lesson button").click()
        wait_for_app_idle(page, 60_000, expect_selector="text=Every page now uses its settings")
        query = page.url.split("?", 1)[1] if "?" in page.url else ""
        slug = Path(lesson.next_page).stem
        page.goto(f"{base_url}/{slug}?{query}")
        button, ready = _LESSON_ACTION[slug]
        wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stSidebarNavLink"] >> nth=0')
        if button is not None:
            if slug != "identification":  # projector mode folds the study's inputs, its button among them
                page.locator("details summary", has_text="settings").first.click()
            page.locator('[data-testid="stMain"]').get_by_role("button", name=button, exact=True).click()
        wait_for_app_idle(page, 600_000, expect_selector=ready)
        page.locator(".js-plotly-plot .main-svg").first.wait_for(state="attached")
        page.wait_for_timeout(1000)  # plotly lays out after the script run
        if slug != "identification":  # its result is laid out for the screen; elsewhere, the first figure
            page.locator('[data-testid="stPlotlyChart"]').first.scroll_into_view_if_needed()
            page.wait_for_timeout(400)
        page.evaluate("document.activeElement && document.activeElement.blur()")
        page.mouse.move(2, 2)
        return None  # the screen as the class sees it

    return scene


def _lesson_scenes() -> dict:
    from hansen_app.lessons import LESSONS

    return {f"lesson-{key}": (_lesson(key), (1280, 720), "light") for key in LESSONS}


#: name → (function, viewport, colour scheme).
SCENES = {
    "identification": (identification, (1400, LAYOUT_HEIGHT), "light"),
    "surface": (surface, (1400, LAYOUT_HEIGHT), "light"),
    "projector": (projector, (1280, 720), "dark"),
    "overview-phone": (overview_phone, (390, 844), "light"),
    **_lesson_scenes(),
}


def take(names, out_dir: Path, log_path: Path) -> list[Path]:
    from playwright.sync_api import sync_playwright

    # "minimal" hides the developer toolbar (Deploy, ⋮) that a reader does not need.
    proc, base_url = start_streamlit(REPO_ROOT / "app.py", log_path,
                                     extra_args=("--client.toolbarMode", "minimal"))
    written = []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            try:
                for name in names:
                    scene, (width, height), scheme = SCENES[name]
                    context = browser.new_context(viewport={"width": width, "height": height},
                                                  color_scheme=scheme)
                    page = context.new_page()
                    errors: list[str] = []
                    page.on("pageerror", lambda exc: errors.append(str(exc)))
                    clip = scene(page, base_url)
                    assert_no_streamlit_exception(page)
                    if errors:
                        raise RuntimeError(f"{name}: page errors: " + "; ".join(errors))
                    out = out_dir / f"{name}.png"
                    out.parent.mkdir(parents=True, exist_ok=True)
                    page.screenshot(path=str(out), clip=clip, animations="disabled")
                    written.append(out)
                    context.close()
            finally:
                browser.close()
    finally:
        stop_streamlit(proc)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out-dir", type=Path, default=REPO_ROOT / "docs",
                        help="directory of the PNGs (default: docs/)")
    parser.add_argument("--only", choices=sorted(SCENES), action="append",
                        help="take only this scene (repeatable; default: all)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="hansen-screenshot-") as tmp:
        try:
            written = take(args.only or list(SCENES), args.out_dir, Path(tmp) / "server.log")
        except (RuntimeError, FileNotFoundError, AssertionError) as exc:
            print(f"screenshot failed: {exc}", file=sys.stderr)
            return 1
    for out in written:
        print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
