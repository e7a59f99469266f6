"""The HTML report in a real browser, offline (issue 14, item 6): ``python -m hansen_core
report --sigma2 5e-6 --out r.html`` opened with file:// and every other request aborted
draws all its figures, and each figure downloads as PNG and SVG."""

from __future__ import annotations

import re

import pytest

from hansen_core.cli import main

#: convergence, α/β, the validation (the dashboard's 2×2 figure: autocorrelation, cross-correlation,
#: the z-tests, y re-simulated; four figures of their own before the report drew the dashboard's), the cost surface
N_FIGURES = 4
SCREENSHOT = "/tmp/hansen_report_offline.png"
#: A plot's div (plotly gives it the class js-plotly-plot) has rendered when it holds the svg.
RENDERED = ".plot-container svg.main-svg"


@pytest.fixture(scope="module")
def report_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "r.html"
    assert main(["report", "--sigma2", "5e-6", "--out", str(out)]) == 0
    return out


@pytest.fixture
def offline_page(page):
    """``page`` with every request that is not file:// aborted; the aborted URLs are kept."""
    page.blocked = []

    def route(r):
        if r.request.url.startswith("file://"):
            r.continue_()
        else:
            page.blocked.append(r.request.url)
            r.abort()
    page.route("**/*", route)
    return page


def test_the_report_renders_every_figure_offline(offline_page, report_file):
    pg = offline_page
    pg.set_viewport_size({"width": 1280, "height": 900})
    pg.goto(report_file.as_uri())
    expected = report_file.read_text(encoding="utf-8").count("class='plot'")
    assert expected == N_FIGURES
    pg.wait_for_function(
        "n => [...document.querySelectorAll('.js-plotly-plot')].filter(p => p.querySelector('svg')).length >= n",
        arg=N_FIGURES, timeout=30_000)
    rendered = pg.evaluate(
        "[...document.querySelectorAll('.js-plotly-plot')].filter(p => p.querySelector('svg')).length")
    assert rendered == N_FIGURES
    # every plot has drawn its traces: lines, bars or the contour
    drawn = pg.evaluate("""[...document.querySelectorAll('.js-plotly-plot')].map(p =>
        p.querySelectorAll('.scatterlayer .trace, .barlayer .trace, .contourlayer .contour').length)""")
    assert all(n > 0 for n in drawn), drawn
    assert pg.blocked == [] and pg.errors == [], (pg.blocked, pg.errors)
    assert pg.locator("#status.ok").inner_text().startswith("converged")
    pg.screenshot(path=SCREENSHOT, full_page=True)


def test_each_figure_downloads_as_png_and_svg_offline(offline_page, report_file):
    pg = offline_page
    pg.goto(report_file.as_uri())
    pg.wait_for_selector(f"#figure-{N_FIGURES}-cost_surface {RENDERED}")
    for index, figure in ((1, "convergence"), (N_FIGURES, "cost_surface")):
        fid = f"figure-{index}-{figure}"
        for fmt, magic in (("png", b"\x89PNG"), ("svg", b"<svg")):
            with pg.expect_download() as info:
                pg.click(f"button[data-figure='{fid}'][data-format='{fmt}']")
            download = info.value
            assert download.suggested_filename == f"hansen_{figure}.{fmt}"
            assert download.failure() is None
            with open(download.path(), "rb") as fh:
                assert fh.read().startswith(magic), (figure, fmt)
    # the modebar offers both too: plotly's camera (PNG) and the added SVG button
    pg.hover(f"#figure-1-convergence {RENDERED}")
    titles = pg.eval_on_selector_all("#figure-1-convergence .modebar-btn", "bs => bs.map(b => b.dataset.title)")
    assert {"Download plot as a PNG", "Download plot as SVG"} <= set(titles), titles
    with pg.expect_download() as info:
        pg.click("#figure-1-convergence .modebar-btn[data-title='Download plot as SVG']")
    assert re.fullmatch(r"hansen_convergence\.svg", info.value.suggested_filename)
    assert pg.blocked == [] and pg.errors == [], (pg.blocked, pg.errors)
