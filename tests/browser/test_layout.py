"""What a class sees (issue 14): every page at 1440×900, 1280×720 (a projector) and 390×844
(a phone), with nothing a reader needs clipped, broken or overlapping.

Per page and size, in a fresh session (the Monte Carlo and Compare pages after a tiny study,
K = 2, so their figures are drawn), the page fails when

* a widget label, metric, button, radio option, chip, row of pills, tab or equation is cut off: the
  element, or a descendant that hides what overflows it, has ``scrollWidth >
  clientWidth`` (the visually hidden helpers — radio inputs, KaTeX's MathML copy — are
  1 px boxes by design and skipped);
* a word of such a text is drawn on two lines ("dead-/zone", "saturatio/n");
* text fields side by side in one row do not line up (a wrapped label pushed one down);
* a figure's axis titles, subplot titles or title overlap each other;
* the block diagrams' text (Figures 1.1 and 4.1) is smaller than 12 px at 1280 px and wider.

Only what is on screen counts: the main area, and the sidebar when it is open (on a phone
it starts closed).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import PLOTLY_SELECTOR, assert_no_streamlit_exception, main_button, serve, wait_for_app_idle


SIZES = {"1440x900": (1440, 900), "1280x720": (1280, 720), "390x844": (390, 844)}
#: Page URL path → (a button to press first or None, what shows that the page is drawn).
PAGES = {
    "overview": ("", None, '[class*="st-key-diagram_"] svg text'),
    "experiment": ("experiment", None, PLOTLY_SELECTOR),
    "identification": ("identification", None, "text=pause per iteration (s)"),
    "your_data": ("your_data", None, '[data-testid="stFileUploader"]'),
    "monte_carlo": ("monte_carlo?mc_runs=2", "Run study", PLOTLY_SELECTOR),
    "compare": ("compare?cmp_runs=2", "Compare", f"{PLOTLY_SELECTOR} >> nth=1"),
    # a nonlinear controller (issue 22): its φ_c fields and the W_x check; the Monte Carlo page's
    # second study under the linear C, with the table of both biases
    "experiment_nonlinear_c": ("experiment?c_nl=saturation", None, "text=W_x a unit along the data"),
    # every method side by side (issue 25): the wide tables, the consistency table, the notes
    "compare_all_methods": ("compare?cmp_runs=2&cmp_plant=linear&cmp_kind=snr&cmp_snr=20&cmp_methods="
                            "hansen-exact,direct,direct-pem,indirect,two-stage,projection", "Compare",
                            "text=Every method, side by side"),
    "monte_carlo_nonlinear_c": ("monte_carlo?mc_runs=2&c_nl=saturation&mc_linear_too=1", "Run study",
                                "text=The same study with the linear controller C_lin alone"),
    # projector mode (item 5): larger fonts, the inputs folded, and still nothing cut
    "experiment_projector": ("experiment?projector=1", None, PLOTLY_SELECTOR),
    # the backlash plot (its legend beside the axis titles, issue 23 item 6)
    "experiment_backlash": ("experiment", None, PLOTLY_SELECTOR, "Nonlinearity: p against u"),
    "experiment_backlash_projector": ("experiment?projector=1", None, PLOTLY_SELECTOR, "Nonlinearity: p against u"),
    "identification_projector": ("identification?projector=1", None, "text=pause per iteration (s)"),
    "compare_projector": ("compare?cmp_runs=2&projector=1", "Compare", f"{PLOTLY_SELECTOR} >> nth=1"),
    # a run's result, and each of its tabs (issue 23 item 3: every chart's text)
    "identification_result": ("identification", "Run", '[data-testid="stDataFrame"]'),
    "identification_prediction": ("identification", "Run", '[data-testid="stDataFrame"]', "β and ε"),
    "identification_validation": ("identification", "Run", '[data-testid="stDataFrame"]', "Validation"),
    "identification_surface": ("identification", "Run", '[data-testid="stDataFrame"]', "Cost surface"),
    "identification_result_projector": ("identification?projector=1", "Run", '[data-testid="stDataFrame"]'),
    # the dark theme (a name ending in "_dark"): the same text, on the other background
    "experiment_dark": ("experiment", None, PLOTLY_SELECTOR),
    "identification_result_dark": ("identification", "Run", '[data-testid="stDataFrame"]'),
    "identification_result_projector_dark": ("identification?projector=1", "Run", '[data-testid="stDataFrame"]'),
    "monte_carlo_dark": ("monte_carlo?mc_runs=2", "Run study", PLOTLY_SELECTOR),
}
MIN_DIAGRAM_TEXT_PX = 12.0

#: Where a reader looks: the main area, and the sidebar when it is open.
_ROOTS_JS = r"""
  const roots = [document.querySelector('[data-testid="stMain"]')];
  const side = document.querySelector('[data-testid="stSidebar"]');
  if (side) { const r = side.getBoundingClientRect();
              if (r.right > 50 && r.width > 100) roots.push(side); }
  const visible = el => { const r = el.getBoundingClientRect(); const s = getComputedStyle(el);
    return r.width > 0 && r.height > 0 && s.visibility !== 'hidden' && s.display !== 'none'
           && !el.closest('details:not([open])'); };
  const all = css => roots.flatMap(root => Array.from(root.querySelectorAll(css))).filter(visible);
  const say = el => (el.innerText || el.textContent || '').trim().replace(/\s+/g, ' ').slice(0, 80);
"""

#: Texts cut off, or a word drawn on two lines.
CLIPPED_JS = "() => {" + _ROOTS_JS + r"""
  const kinds = [
    ['label', '[data-testid="stWidgetLabel"]'],
    ['metric label', '[data-testid="stMetricLabel"]'],
    ['metric value', '[data-testid="stMetricValue"]'],
    ['metric delta', '[data-testid="stMetricDelta"]'],
    ['button', 'button[data-testid^="stBaseButton"]:not([data-testid*="header"]):not([data-testid*="elementToolbar"])'],
    ['radio option', '[data-testid="stRadio"] label'],
    ['chip', '[data-baseweb="tag"]'],
    ['pills', '[data-testid="stButtonGroup"]'],
    ['tab', '[data-baseweb="tab"]'],
    ['equation', '.katex-display'],
  ];
  const brokenWords = el => {
    const out = [];
    const walk = document.createTreeWalker(el, NodeFilter.SHOW_TEXT);
    for (let node; (node = walk.nextNode());) {
      if (node.parentElement.closest('.katex-mathml, [data-testid="stTooltipIcon"]')) continue;
      for (const m of node.textContent.matchAll(/\S+/g)) {
        const range = document.createRange();
        range.setStart(node, m.index); range.setEnd(node, m.index + m[0].length);
        const lines = new Set(Array.from(range.getClientRects()).filter(r => r.width > 0)
                              .map(r => Math.round(r.top)));
        if (lines.size > 1) out.push(m[0]);
      }
    }
    return out;
  };
  const found = [];
  for (const [kind, css] of kinds) {
    for (const el of all(css)) {
      for (const box of [el, ...el.querySelectorAll('*')]) {
        if (!visible(box) || box.clientWidth < 4 || box.tagName === 'INPUT' || box.closest('.katex-mathml'))
          continue;  // visually hidden helpers are 1 px boxes by design
        const s = getComputedStyle(box);
        if ((s.overflowX !== 'visible' || s.textOverflow === 'ellipsis') && box.scrollWidth > box.clientWidth + 1) {
          found.push(`${kind} "${say(el)}": cut, ${box.scrollWidth} px of text in ${box.clientWidth} px`);
          break;
        }
      }
      if (kind !== 'equation') {
        const broken = brokenWords(el);
        if (broken.length) found.push(`${kind} "${say(el)}": word broken across lines: ${broken.join(', ')}`);
      }
    }
  }
  return found;
}"""

#: Text and number fields that open the columns of one row: their boxes must line up.
MISALIGNED_JS = "() => {" + _ROOTS_JS + r"""
  const found = [];
  for (const row of all('[data-testid="stHorizontalBlock"]')) {
    const tops = [];
    for (const col of row.querySelectorAll(':scope > [data-testid="stColumn"]')) {
      const first = col.querySelector('[data-testid="stElementContainer"]');
      const field = first && first.querySelector('[data-testid="stTextInput"] input, [data-testid="stNumberInput"] input');
      if (field && visible(field) && !first.querySelector('[data-testid="stHorizontalBlock"]'))
        tops.push([say(first.querySelector('[data-testid="stWidgetLabel"]') || first), field.getBoundingClientRect()]);
    }
    // fields side by side (same row on screen, not stacked on a phone)
    for (let i = 1; i < tops.length; i++) {
      const [la, a] = tops[i - 1], [lb, b] = tops[i];
      if (b.left > a.left && Math.abs(b.top - a.top) > 2 && Math.abs(b.top - a.top) < 80)
        found.push(`fields "${la}" and "${lb}" do not line up: tops ${Math.round(a.top)} and ${Math.round(b.top)} px`);
    }
  }
  return found;
}"""

#: Titles inside a figure that overlap: axis titles, subplot titles, the figure title.
OVERLAP_JS = "() => {" + _ROOTS_JS + r"""
  const found = [];
  all('.js-plotly-plot').forEach((plot, n) => {
    const texts = Array.from(plot.querySelectorAll(
        '.g-xtitle text, .g-x2title text, .g-x3title text, .g-ytitle text, .g-y2title text, .g-y3title text, '
        + '.gtitle, .infolayer .annotation-text'))
      .map(t => [t.textContent.trim(), t.getBoundingClientRect()])
      .filter(([s, r]) => s && r.width > 0 && r.height > 0);
    for (let i = 0; i < texts.length; i++) for (let j = i + 1; j < texts.length; j++) {
      const [sa, a] = texts[i], [sb, b] = texts[j];
      const w = Math.min(a.right, b.right) - Math.max(a.left, b.left);
      const h = Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top);
      if (w > 1 && h > 1) found.push(`figure ${n + 1}: "${sa}" overlaps "${sb}"`);
    }
  });
  return found;
}"""

#: Chart text a reader cannot read (issue 23 item 3): any text of a figure — tick labels and
#: their exponents, annotations, legend, titles — below MIN_CHART_TEXT_PX as rendered (the
#: computed font size of the innermost element holding it), tick labels of one axis that
#: overlap each other, and the plotly toolbar over a title (on a touch screen it stays shown).
CHART_TEXT_JS = "(least) => {" + _ROOTS_JS + r"""
  const found = [];
  const box = el => el.getBoundingClientRect();
  const meets = (a, b) => Math.min(a.right, b.right) - Math.max(a.left, b.left) > 1
                          && Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top) > 1;
  all('.js-plotly-plot').forEach((plot, n) => {
    const small = new Set();
    for (const t of plot.querySelectorAll('svg text, svg tspan')) {
      const own = Array.from(t.childNodes).some(c => c.nodeType === 3 && c.textContent.trim());
      const r = box(t);
      if (!own || r.width === 0 || r.height === 0) continue;
      const px = parseFloat(getComputedStyle(t).fontSize);
      if (px < least - 0.05) small.add(`"${t.textContent.trim().slice(0, 30)}" ${px.toFixed(1)} px`);
    }
    if (small.size) found.push(`figure ${n + 1}: text under ${least} px: ${Array.from(small).slice(0, 6).join(', ')}`);
    for (const axis of plot.querySelectorAll('.xaxislayer-above, .yaxislayer-above')) {
      const ticks = Array.from(axis.querySelectorAll('.xtick text, .ytick text'))
        .filter(t => t.textContent.trim() && box(t).width > 0);
      for (let i = 1; i < ticks.length; i++) if (meets(box(ticks[i - 1]), box(ticks[i])))
        found.push(`figure ${n + 1}: tick labels "${ticks[i - 1].textContent}" and "${ticks[i].textContent}" overlap`);
    }
    const legend = plot.querySelector('.legend .bg');
    if (legend && box(legend).width > 0) {  // the legend over an axis title or a tick label
      for (const t of plot.querySelectorAll('.g-xtitle text, .g-x2title text, .g-ytitle text, .g-y2title text, .xtick text, .ytick text')) {
        const s = t.textContent.trim();
        if (s && box(t).width > 0 && meets(box(legend), box(t)))
          found.push(`figure ${n + 1}: the legend covers "${s.slice(0, 40)}"`);
      }
    }
    const bar = plot.querySelector('.modebar');
    if (bar && box(bar).width > 0) {
      for (const t of plot.querySelectorAll('.gtitle, .infolayer .annotation-text, .g-ytitle text, .g-y2title text')) {
        const s = t.textContent.trim();
        if (s && box(t).width > 0 && meets(box(bar), box(t)))
          found.push(`figure ${n + 1}: the toolbar covers "${s.slice(0, 40)}"`);
      }
    }
  });
  return found;
}"""
MIN_CHART_TEXT_PX = 12.0

#: The smallest text of each block diagram as drawn, in CSS px.
DIAGRAM_TEXT_JS = """() => Array.from(document.querySelectorAll('[class*="st-key-diagram_"] svg')).map(svg =>
  Math.min(...Array.from(svg.querySelectorAll('text')).map(t => t.getBoundingClientRect().height)
                                                       .filter(h => h > 0)))"""


def _click_until(page, button, ready: str) -> None:
    """Click ``button`` and wait for ``ready``. A page error is reported with its text. If
    neither comes within 120 s and the app is idle, the click is taken as lost (seen once in
    30 runs on a loaded machine, a study page at 390 px in projector mode) and repeated once,
    saying so in the output; a second miss fails."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    for attempt in (1, 2):
        button.wait_for(state="visible", timeout=60_000)
        button.click()
        try:
            wait_for_app_idle(page, 120_000, expect_selector=ready)
            return
        except PlaywrightTimeout:
            alerts = page.locator('[data-testid="stAlertContentError"]')
            if alerts.count():
                raise AssertionError("the page shows an error: " + alerts.first.inner_text()) from None
            if attempt == 2:
                raise
            print(f"no result 120 s after the click on {page.url}: clicking once more")


def _open(page, base_url: str, name: str) -> None:
    path, button, ready, *tab = PAGES[name]
    page.goto(f"{base_url}/{path}")
    wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stSidebarNavLink"] >> nth=0')
    if button:
        if "projector=1" in path and button != "Run":  # the inputs, the button among them, are folded
            page.locator("details summary", has_text="settings").click()
        _click_until(page, main_button(page, button), ready)
    else:
        page.wait_for_selector(ready, state="visible", timeout=60_000)
    if tab:  # a result's tab: drawn when it is opened
        page.get_by_role("tab", name=tab[0]).click()
        page.locator(f'[role="tabpanel"] {PLOTLY_SELECTOR}').first.wait_for(state="visible", timeout=120_000)
        wait_for_app_idle(page, 120_000)
    page.wait_for_timeout(600)  # plotly and the graphviz renderer lay out after the script run


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("name", PAGES)
def test_nothing_a_reader_needs_is_cut_or_overlaps(browser, streamlit_server, name, size, tmp_path):
    width, height = SIZES[size]
    context = browser.new_context(viewport={"width": width, "height": height},
                                  color_scheme="dark" if name.endswith("_dark") else "light")
    page = context.new_page()
    page.set_default_timeout(60_000)
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        _open(page, streamlit_server, name)
        assert_no_streamlit_exception(page)
        problems = (page.evaluate(CLIPPED_JS) + page.evaluate(MISALIGNED_JS) + page.evaluate(OVERLAP_JS)
                    + page.evaluate(CHART_TEXT_JS, MIN_CHART_TEXT_PX))
        if name.removesuffix("_dark").endswith("_projector"):
            assert page.evaluate("getComputedStyle(document.documentElement).fontSize") == "20px"
            assert page.locator("details summary", has_text="settings").count() == 1  # folded inputs
        if name == "overview" and width >= 1280:
            smallest = page.evaluate(DIAGRAM_TEXT_JS)
            assert len(smallest) == 2, smallest
            problems += [f"diagram {i + 1}: text {px:.1f} px < {MIN_DIAGRAM_TEXT_PX} px"
                         for i, px in enumerate(smallest) if px < MIN_DIAGRAM_TEXT_PX]
        if problems:
            page.screenshot(path=str(tmp_path / f"{name}_{size}.png"))
        assert not problems, f"{name} at {size} (screenshot in {tmp_path}):\n" + "\n".join(problems)
        assert not errors, errors
    finally:
        context.close()


@pytest.fixture(scope="module")
def planted_server(tmp_path_factory):
    """The page with one of each defect (``planted_layout_app.py``), on its own server."""
    yield from serve(Path(__file__).with_name("planted_layout_app.py"), tmp_path_factory.mktemp("planted"))


def test_the_checks_find_planted_defects(browser, planted_server):
    # Each check above can fail: a cut metric, a broken word, a cut equation, cut pills,
    # fields out of line, overlapping axis titles, chart text under 12 px, tick labels run
    # together and a title under the toolbar, all planted on one page.
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    page = context.new_page()
    try:
        page.goto(planted_server)
        wait_for_app_idle(page, 60_000, expect_selector=f"{PLOTLY_SELECTOR} .g-xtitle")
        page.wait_for_timeout(600)
        clipped = "\n".join(page.evaluate(CLIPPED_JS))
        assert 'metric value "∞ (noise free)": cut' in clipped, clipped
        assert "word broken across lines: saturation" in clipped, clipped
        assert "equation" in clipped, clipped
        assert 'pills "estimators' in clipped, clipped
        assert "do not line up" in "\n".join(page.evaluate(MISALIGNED_JS))
        assert "overlaps" in "\n".join(page.evaluate(OVERLAP_JS))
        chart_text = "\n".join(page.evaluate(CHART_TEXT_JS, MIN_CHART_TEXT_PX))
        assert 'text under 12 px: "9 px" 9.0 px' in chart_text, chart_text
        assert 'tick labels "a long category label" and "another long category label" overlap' in chart_text, \
            chart_text
        assert 'the toolbar covers "a title under plotly\'s toolbar"' in chart_text, chart_text
        assert 'figure 3: the legend covers' in chart_text, chart_text
    finally:
        context.close()


#: The font size of the text a metric's value shows (its innermost element with text).
METRIC_VALUE_PX_JS = """() => {
  const value = document.querySelector('[data-testid="stMetricValue"]');
  let inner = value;
  for (const e of value.querySelectorAll('*')) if (e.textContent.trim()) inner = e;
  return parseFloat(getComputedStyle(inner).fontSize);
}"""


def test_projector_mode_shows_metric_values_at_least_as_large_as_normal_mode(browser, streamlit_server):
    sizes = {}
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    try:
        page = context.new_page()
        for name in ("experiment", "experiment_projector"):
            _open(page, streamlit_server, name)
            sizes[name] = page.evaluate(METRIC_VALUE_PX_JS)
    finally:
        context.close()
    assert sizes["experiment"] >= 30, sizes  # Streamlit's 2.25rem
    assert sizes["experiment_projector"] >= sizes["experiment"], sizes
