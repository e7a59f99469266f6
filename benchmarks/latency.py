"""What a user waits for, measured in a real browser against a real server.

Starts ``streamlit run app.py`` on 127.0.0.1 (a free port, stopped by its PID) and drives
headless Chromium (``/usr/bin/chromium``, Playwright) through what a class does, timing
each step from the click to the element that shows its result. A click is timed in the
page, from its click event to the first frame that shows the result, rendered (the
driver's own clock adds its checks before a click and its polling after, 50-100 ms; the
Run row gives both):

* **cold start**: from the server process start to the Overview page's button, in a
  browser already running (the numba kernel is loaded from its on-disk cache; a first ever
  run compiles it, much slower);
* **Figure 6.1 in one click**: Overview → "Reproduce the paper's example" → both charts,
  each in a new browser context (nothing cached), clicked 2 s after the page is drawn and,
  for comparison, at once;
* **Run → final chart**: Identification (from the Overview by the sidebar) with pause 0 →
  Run → the result's chart drawn and its table shown (paper's example, warm server); and
  the same on the page just loaded by its URL, whose new document evaluates the chart and
  table code again;
* **N students in lockstep** (``--students``): N browser pages each click "Reproduce" at
  the same moment on a server that has not cached the example yet; p50/p90 of their waits.

    python benchmarks/latency.py                 # one user, 3 repetitions of each step
    python benchmarks/latency.py --students 10   # and 10 in lockstep
    python benchmarks/latency.py --repeat 1 --large 1000000   # and the Validation tab at N = 10⁶

The machine is shared: read the numbers against each other and against the targets of
issue 15 (Run → final ≤ 0.5 s, Figure 6.1 ≤ 1 s, cold start ≤ 3 s, 20 students p90 ≤ 5 s).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tools.browser import (CHROMIUM, CHROMIUM_ARGS, go_to_page, start_streamlit,  # noqa: E402
                           stop_streamlit, wait_for_app_idle)

REPRODUCE = ".st-key-reproduce button"
CHART = '[data-testid="stPlotlyChart"]'
#: Seconds a student looks at the Overview before clicking "Reproduce" (its text is a
#: paragraph, two diagrams and the equations: a class reads for longer).
READ_S = 2.0
TABLE = '[data-testid="stDataFrame"]'


def drawn_charts(count: int) -> tuple[str, str, int]:
    """``count`` charts plotly has drawn (their SVG), not only the elements that will hold them."""
    return (CHART, ".main-svg", count)


# In the page, from the button's click event to the end of the first animation frame in
# which, for every (selector, inner, count), at least count elements of the selector have a
# height and hold an element of ``inner`` (none: any), that frame rendered: what a user sees,
# without the driver's share (Playwright's actionability checks before a click, 30-50 ms,
# and its polling afterwards).
_WATCH_JS = """([button, wanted]) => {
  window.__hansenDrawn = null;
  button.addEventListener('click', () => {
    const t0 = performance.now();
    const shown = ([sel, inner, count]) => [...document.querySelectorAll(sel)]
      .filter(e => e.getBoundingClientRect().height > 0 && (!inner || e.querySelector(inner))).length >= count;
    // a frame's callbacks run before its style, layout and paint: the time is taken in a
    // task queued from the callback, which runs once that frame has been rendered
    const painted = () => { window.__hansenDrawn = (performance.now() - t0) / 1000; };
    const frame = () => wanted.every(shown) ? setTimeout(painted, 0) : requestAnimationFrame(frame);
    requestAnimationFrame(frame);
  }, {capture: true, once: true});
}"""


def _click_until_drawn(page, button: str, wanted: list[tuple[str, str | None, int]]) -> tuple[float, float]:
    """Click ``button`` and wait until every ``(selector, inner, count)`` of ``wanted`` is drawn;
    seconds in the page (:data:`_WATCH_JS`) and by the driver's clock."""
    page.evaluate(_WATCH_JS, [page.locator(button).element_handle(), wanted])
    t0 = time.perf_counter()
    page.locator(button).click()
    page.wait_for_function("() => window.__hansenDrawn !== null", timeout=120_000, polling=50)
    wall = time.perf_counter() - t0
    return page.evaluate("window.__hansenDrawn"), wall


def _reproduce(page, base: str, read_s: float = 0.0) -> float:
    """Seconds from the click on "Reproduce" to Figure 6.1's two charts drawn, in the page,
    the click coming ``read_s`` after the Overview is drawn (the browser loads plotly.js
    once the page is drawn and it is idle: hansen_app.startup.preload_components)."""
    page.goto(base)
    wait_for_app_idle(page, 120_000, expect_selector=REPRODUCE)
    page.wait_for_timeout(read_s * 1000)
    return _click_until_drawn(page, REPRODUCE, [drawn_charts(2)])[0]


def _run(page, base: str, reload: bool = False) -> tuple[float, float, float]:
    """Seconds from Run to the result, its chart (Figure 6.1) and its table drawn, in the
    page and by the driver's clock; and to the end of the script run (the result's open tab
    and the downloads drawn). The Identification page is reached from the Overview as a
    student does, by the sidebar (the same browser document), or with ``reload`` by loading
    its URL, a new document that evaluates the chart and table code again."""
    if reload:
        page.goto(f"{base}/identification")
        wait_for_app_idle(page, 120_000, expect_selector=".st-key-run button")
    else:
        go_to_page(page, "Identification", expect_selector=".st-key-run button", timeout_ms=120_000)
    pause = page.get_by_role("slider", name="pause per iteration (s)")  # not in the URL: a session's
    pause.focus()
    pause.press("Home")
    page.wait_for_function("el => Number(el.getAttribute('aria-valuenow')) === 0", arg=pause.element_handle())
    wait_for_app_idle(page, 60_000)
    t0 = time.perf_counter()
    drawn, wall = _click_until_drawn(page, ".st-key-run button", [drawn_charts(1), (TABLE, None, 1)])
    wait_for_app_idle(page, 120_000)  # the script run over: the open tab and the downloads drawn
    return drawn, wall, time.perf_counter() - t0


VALIDATION = '[class*="st-key-fig_validation"]'


def _large(page, base: str, n: int) -> tuple[float, float, float, float]:
    """Seconds, at N = ``n`` (σ² = 5e-6): the Experiment page by its URL to its charts drawn
    (the simulation and the decimated time plots); Run → final chart and table; the
    Validation tab's first opening and its reopening (after β and ε) to its figure drawn."""
    t0 = time.perf_counter()
    page.goto(f"{base}/experiment?n={n}&sigma2=5e-6")
    wait_for_app_idle(page, 300_000, expect_selector=f"{CHART} .main-svg")
    experiment = time.perf_counter() - t0
    page.goto(f"{base}/identification?n={n}&sigma2=5e-6")
    wait_for_app_idle(page, 300_000, expect_selector=".st-key-run button")
    pause = page.get_by_role("slider", name="pause per iteration (s)")
    pause.focus()
    pause.press("Home")
    page.wait_for_function("el => Number(el.getAttribute('aria-valuenow')) === 0", arg=pause.element_handle())
    wait_for_app_idle(page, 60_000)
    run, _ = _click_until_drawn(page, ".st-key-run button", [drawn_charts(1), (TABLE, None, 1)])
    wait_for_app_idle(page, 300_000)
    tab = '[role="tab"]:has-text("Validation")'
    first, _ = _click_until_drawn(page, tab, [(VALIDATION, ".main-svg", 1)])
    wait_for_app_idle(page, 60_000)
    page.locator('[role="tab"]:has-text("β and ε")').click()
    wait_for_app_idle(page, 60_000)
    again, _ = _click_until_drawn(page, tab, [(VALIDATION, ".main-svg", 1)])
    wait_for_app_idle(page, 60_000)
    return experiment, run, first, again


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--students", type=int, default=0)
    ap.add_argument("--large", type=int, default=0, metavar="N",
                    help="also time the Experiment page, Run and the Validation tab at this N (e.g. 1000000)")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    log = Path(tempfile.mkdtemp()) / "server.log"
    rows = []
    with sync_playwright() as p:
        # the browser first: a student's browser is open before the lecturer starts the server
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        cold, proc = [], None
        try:
            for i in range(args.repeat):  # a new server each time; the last one stays for the rest
                page = browser.new_page(viewport={"width": 1440, "height": 900})
                t0 = time.perf_counter()
                proc, base = start_streamlit(REPO / "app.py", log,
                                             extra_args=("--client.toolbarMode", "minimal"))
                page.goto(base)
                wait_for_app_idle(page, 120_000, expect_selector=REPRODUCE)
                cold.append(time.perf_counter() - t0)
                page.close()
                if i < args.repeat - 1:
                    stop_streamlit(proc)
                    proc = None
            rows.append(("cold start to a usable Overview", cold, 3.0))
            if args.students:
                pages = [browser.new_context().new_page() for _ in range(args.students)]
                for pg in pages:
                    pg.goto(base)
                for pg in pages:
                    wait_for_app_idle(pg, 120_000, expect_selector=REPRODUCE)
                start = time.perf_counter()
                for pg in pages:
                    pg.locator(REPRODUCE).click(no_wait_after=True)
                waits = []
                for pg in pages:
                    pg.locator(CHART).nth(1).wait_for(state="visible", timeout=300_000)
                    waits.append(time.perf_counter() - start)
                waits.sort()
                rows.append((f"{args.students} students in lockstep, p50", [waits[len(waits) // 2]], None))
                rows.append((f"{args.students} students in lockstep, p90",
                             [waits[min(len(waits) - 1, int(0.9 * len(waits)))]], 5.0))
                for pg in pages:
                    pg.context.close()
            fig, fig_at_once, run, run_wall, whole, run_reload = [], [], [], [], [], []
            for _ in range(args.repeat):
                ctx = browser.new_context(viewport={"width": 1440, "height": 900})
                pg = ctx.new_page()
                fig_at_once.append(_reproduce(pg, base))
                ctx.close()
                ctx = browser.new_context(viewport={"width": 1440, "height": 900})  # a new browser profile
                pg = ctx.new_page()
                fig.append(_reproduce(pg, base, READ_S))
                drawn, wall, page_s = _run(pg, base)
                run.append(drawn)
                run_wall.append(wall)
                whole.append(page_s)
                run_reload.append(_run(pg, base, reload=True)[0])
                ctx.close()
            rows.append((f"Figure 6.1 in one click, {READ_S:g} s after the page", fig, 1.0))
            rows.append(("Figure 6.1, clicked as soon as the page is drawn", fig_at_once, None))
            rows.append(("Run → final chart and table (Identification, pause 0)", run, 0.5))
            rows.append(("  the same, by the driver's clock", run_wall, None))
            rows.append(("Run → the whole result page drawn (driver's clock)", whole, None))
            rows.append(("Run → final chart and table, page loaded by its URL", run_reload, None))
            if args.large:
                ctx = browser.new_context(viewport={"width": 1280, "height": 720})
                exp, run_l, first, again = _large(ctx.new_page(), base, args.large)
                ctx.close()
                rows.append((f"N = {args.large}: Experiment page by URL → charts", [exp], None))
                rows.append((f"N = {args.large}: Run → final chart and table", [run_l], None))
                rows.append((f"N = {args.large}: Validation tab, first opening", [first], 2.0))
                rows.append((f"N = {args.large}: Validation tab, reopened", [again], 2.0))
        finally:
            if proc is not None:
                stop_streamlit(proc)
    print(f"{'step':<52} {'median s':>9} {'min–max s':>11} {'runs':>5} {'target s':>9}  met")
    for name, values, target in rows:
        med = statistics.median(values)
        met = "" if target is None else ("yes" if med <= target else "no")
        spread = f"{min(values):.2f}–{max(values):.2f}"
        print(f"{name:<52} {med:>9.2f} {spread:>11} {len(values):>5} "
              f"{'' if target is None else f'{target:g}':>9}  {met}")


if __name__ == "__main__":
    main()
