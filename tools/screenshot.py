"""Take the README's screenshot of the Identification page after the paper's example.

Usage::

    python tools/screenshot.py [--out docs/identification.png] [--width 1400]

Starts ``streamlit run app.py`` on 127.0.0.1 at a free port (``tools/browser.py``, which
the browser tests use too), opens the Identification page through the sidebar in
headless Debian chromium, runs the identification with the default settings (the
paper's section 6), waits until it is done and saves the page down to the export
buttons: the inputs, the convergence chart (Figure 6.1) and the result table.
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
                           open_app, run_identification, start_streamlit, stop_streamlit)

#: Tall enough that the whole page is laid out (Streamlit scrolls inside its main
#: container, so a full-page screenshot does not grow); the image is cropped below.
LAYOUT_HEIGHT = 2400
MARGIN_PX = 32


def take(out: Path, width: int, log_path: Path) -> Path:
    from playwright.sync_api import sync_playwright

    # "minimal" hides the developer toolbar (Deploy, ⋮) that a reader does not need.
    proc, base_url = start_streamlit(REPO_ROOT / "app.py", log_path,
                                     extra_args=("--client.toolbarMode", "minimal"))
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": width, "height": LAYOUT_HEIGHT})
                errors: list[str] = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                open_app(page, base_url)
                go_to_page(page, "Identification", expect_selector="text=pause per iteration (s)")
                message = run_identification(page)
                if "converged" not in message.inner_text():
                    raise RuntimeError(f"the paper's example did not converge: {message.inner_text()}")
                assert_no_streamlit_exception(page)
                if errors:
                    raise RuntimeError("page errors: " + "; ".join(errors))
                # wait until plotly has drawn, and take the pressed button's focus ring away
                page.locator(".js-plotly-plot .scatterlayer .trace").first.wait_for(state="attached")
                page.evaluate("document.activeElement && document.activeElement.blur()")
                page.mouse.move(width - 20, LAYOUT_HEIGHT - 20)  # blank, below the crop
                buttons = page.locator('[data-testid="stDownloadButton"]').last.bounding_box()
                height = min(LAYOUT_HEIGHT, int(buttons["y"] + buttons["height"] + MARGIN_PX))
                out.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(out), clip={"x": 0, "y": 0, "width": width, "height": height},
                                animations="disabled")
            finally:
                browser.close()
    finally:
        stop_streamlit(proc)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "docs" / "identification.png",
                        help="PNG to write (default: docs/identification.png)")
    parser.add_argument("--width", type=int, default=1400, help="viewport width in px (default 1400)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="hansen-screenshot-") as tmp:
        log_path = Path(tmp) / "server.log"
        try:
            out = take(args.out, args.width, log_path)
        except (RuntimeError, FileNotFoundError, AssertionError) as exc:
            print(f"screenshot failed: {exc}", file=sys.stderr)
            return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
