"""The block diagrams of the Overview page (Figures 1.1 and 4.1) as a reader sees them (issue 14:
"diagrams 7 px on a phone"): at 390×844, 1280×720 and 1440×900 every text of both diagrams
must be at least as tall as :data:`MIN_TEXT_PX` says, inside its box, and nothing of the
diagram out of reach: where a screen is narrower than the diagram, its container scrolls
sideways, and the page itself never does.

The heights are ``getBoundingClientRect().height`` of the SVG's ``text`` elements. A planted
page draws the diagram the way the page did before (``st.graphviz_chart`` alone) to show
that the check fails on it.
"""

from __future__ import annotations

import textwrap

import pytest

from helpers import assert_no_streamlit_exception, new_session_page, page_errors, serve, wait_for_app_idle

SIZES = {"390x844": (390, 844), "1280x720": (1280, 720), "1440x900": (1440, 900)}
#: The smallest text height (CSS px) a reader can read at that width.
MIN_TEXT_PX = {"390x844": 11.0, "1280x720": 14.0, "1440x900": 14.0}
#: A diagram's drawing: the page's SVG drawn ahead of time (in its keyed container), or the
#: planted page's ``st.graphviz_chart``.
DIAGRAM = '[class*="st-key-diagram_"] [data-testid="stMarkdown"], [data-testid="stGraphVizChart"]'
DIAGRAM_SVG = '[class*="st-key-diagram_"] svg, [data-testid="stGraphVizChart"] svg'
DIAGRAM_TEXT = '[class*="st-key-diagram_"] svg text, [data-testid="stGraphVizChart"] svg text'

#: Per diagram: the smallest text, the texts that stick out of their node's box, how much of
#: the drawing its container cannot show even when scrolled, and the page's own overflow.
MEASURE_JS = r"""sel => Array.from(document.querySelectorAll(sel)).map(svg => {
  const texts = Array.from(svg.querySelectorAll('text'));
  const heights = texts.map(t => t.getBoundingClientRect().height).filter(h => h > 0);
  const outside = [];
  for (const node of svg.querySelectorAll('g.node')) {
    const shape = Array.from(node.querySelectorAll('path, polygon, ellipse'))
                       .find(s => (s.getAttribute('stroke') || '') !== 'none');
    if (!shape) continue;  // plaintext labels (r1, e, y, ...) have no box
    const box = shape.getBoundingClientRect();
    for (const t of node.querySelectorAll('text')) {
      const r = t.getBoundingClientRect();
      if (r.left < box.left - 1 || r.right > box.right + 1) outside.push(t.textContent);
    }
  }
  // the diagram's container: it may scroll sideways; what lies beyond its reach is lost
  const keyed = svg.closest('[class*="st-key-diagram_"]');
  const frame = svg.closest('.diagram-scroll') || keyed || svg.parentElement;
  const drawn = svg.getBoundingClientRect(), shown = frame.getBoundingClientRect();
  const scrolls = ['auto', 'scroll'].includes(getComputedStyle(frame).overflowX);
  const reach = scrolls ? frame.scrollWidth : frame.clientWidth;
  // a frame that scrolls must say so: the hint after it, on the screen
  const key = keyed && (keyed.className.match(/st-key-diagram_(\w+)/) || [])[1];
  const hint = key ? document.querySelector(`.st-key-swipe_hint_${key}`) : null;
  const hinted = !!hint && hint.getBoundingClientRect().height > 0 && /swipe sideways/.test(hint.textContent);
  return {
    min: Math.min(...heights), outside, svgWidth: drawn.width, frameWidth: shown.width,
    scrolls: frame.scrollWidth > frame.clientWidth + 1, hinted,
    unreachable: Math.max(0, drawn.right - shown.left - reach, shown.left - drawn.left),
    // a frame that scrolls sideways clips at its height: the whole height must be shown
    cutOff: Math.max(0, drawn.bottom - shown.bottom, shown.top - drawn.top),
    pageOverflow: document.documentElement.scrollWidth - window.innerWidth,
  };
})"""


def _measure(browser, url: str, size: str, tmp_path, shot: str) -> list[dict]:
    width, height = SIZES[size]
    page = new_session_page(browser, viewport={"width": width, "height": height}, timeout_ms=60_000)
    try:
        page.goto(url)
        wait_for_app_idle(page, 90_000, expect_selector=f"{DIAGRAM_TEXT} >> nth=0")
        page.locator(DIAGRAM).last.locator("svg text").first.wait_for()
        page.wait_for_timeout(600)  # the planted page's graphviz lays out after the script run
        assert_no_streamlit_exception(page)
        page.locator(DIAGRAM).first.scroll_into_view_if_needed()
        page.screenshot(path=str(tmp_path / f"{shot}_{size}.png"))
        assert not page_errors(page), page.errors
        return page.evaluate(MEASURE_JS, DIAGRAM_SVG)
    finally:
        page.context.close()


@pytest.mark.parametrize("size", SIZES)
def test_the_diagrams_text_is_readable_and_nothing_is_out_of_reach(browser, streamlit_server, size, tmp_path):
    found = _measure(browser, streamlit_server, size, tmp_path, "overview")
    assert len(found) == 2, found
    problems = []
    for figure, d in zip(("1.1", "4.1"), found):
        if d["min"] < MIN_TEXT_PX[size]:
            problems.append(f"Figure {figure}: text {d['min']:.1f} px < {MIN_TEXT_PX[size]} px")
        if d["outside"]:
            problems.append(f"Figure {figure}: text outside its box: {d['outside']}")
        if d["unreachable"] > 1:
            problems.append(f"Figure {figure}: {d['unreachable']:.0f} px of the drawing cannot be scrolled to")
        if d["scrolls"] and not d["hinted"]:
            problems.append(f"Figure {figure}: cut at the side with no hint to swipe")
        if not d["scrolls"] and d["hinted"]:
            problems.append(f"Figure {figure}: a hint to swipe where nothing is cut")
        if d["cutOff"] > 1:
            problems.append(f"Figure {figure}: {d['cutOff']:.0f} px of the drawing's height are cut off")
    if found[0]["pageOverflow"] > 0:
        problems.append(f"the page scrolls sideways by {found[0]['pageOverflow']} px")
    assert not problems, f"at {size} (screenshot in {tmp_path}):\n" + "\n".join(problems) + f"\n{found}"


PLANTED = '''
import streamlit as st
from hansen_app import diagrams
st.graphviz_chart(diagrams.CLOSED_LOOP, width="stretch")  # as the Overview drew it before issue 14
st.graphviz_chart(diagrams.YOULA, width="stretch")
'''
#: A diagram that scrolls sideways on a phone, without the hint (as the Overview drew it before
#: issue 23): the check must find it.
PLANTED_UNHINTED = '''
import streamlit as st
from hansen_app import diagrams
st.html(diagrams._CSS)
with st.container(key="diagram_closed_loop"):
    st.markdown('<div class="diagram-scroll">' + diagrams.prerendered("closed_loop", diagrams.CLOSED_LOOP)
                + "</div>", unsafe_allow_html=True)
'''


def _planted(tmp_path_factory, name: str, source: str):
    """The page ``source`` on a server of its own."""
    folder = tmp_path_factory.mktemp(name)
    app = folder / f"{name}_app.py"
    app.write_text(textwrap.dedent(source))
    yield from serve(app, folder)


@pytest.fixture(scope="module")
def planted_server(tmp_path_factory):
    """The diagrams drawn by ``st.graphviz_chart`` alone."""
    yield from _planted(tmp_path_factory, "planted_diagrams", PLANTED)


@pytest.fixture(scope="module")
def unhinted_server(tmp_path_factory):
    yield from _planted(tmp_path_factory, "planted_unhinted", PLANTED_UNHINTED)


def test_the_check_finds_the_small_text_of_a_plain_graphviz_chart(browser, planted_server, tmp_path):
    # Streamlit's own CSS draws every label at 0.6 rem in the SVG's units: 7 px on a phone.
    found = _measure(browser, planted_server, "390x844", tmp_path, "planted")
    assert len(found) == 2 and all(d["min"] < MIN_TEXT_PX["390x844"] for d in found), found


def test_the_check_finds_a_diagram_cut_without_a_hint(browser, unhinted_server, tmp_path):
    (found,) = _measure(browser, unhinted_server, "390x844", tmp_path, "unhinted")
    assert found["scrolls"] and not found["hinted"], found
