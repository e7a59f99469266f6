"""The block diagrams of the Overview page (Figures 1.1 and 4.1) under AppTest: drawn at the
font sizes of their DOT text, in containers that bound their width (issue 14: "diagrams 7 px
on a phone"). What a reader sees is measured in the browser: tests/browser/test_diagrams_view.py.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import diagrams

APP = str(Path(__file__).resolve().parent.parent / "app.py")

#: Each test starts with empty Streamlit caches (the fixture is in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def test_font_sizes_reads_every_size_a_dot_text_sets():
    dot = 'digraph { node [fontsize=20]; a [fontsize = 9.5]; a -> b [fontsize=20, label="x"]; }'
    assert diagrams.font_sizes(dot) == [9.5, 20.0]
    assert diagrams.font_sizes(diagrams.CLOSED_LOOP, diagrams.YOULA) == sorted(
        {float(diagrams.NODE_FONT_PT), float(diagrams.EDGE_FONT_PT)})


@pytest.mark.parametrize("dot", [diagrams.CLOSED_LOOP, diagrams.YOULA], ids=["figure-1.1", "figure-4.1"])
def test_every_font_size_of_a_diagram_gets_its_own_css_rule(dot):
    # Streamlit's `.<chart> * {font-size: 0.6rem}` outranks the SVG's font-size attribute:
    # each size Graphviz writes ("20.00") needs a rule that gives it back, in SVG units.
    css = diagrams.font_css(diagrams.CLOSED_LOOP, diagrams.YOULA)
    for pt in diagrams.font_sizes(dot):
        assert f'text[font-size="{pt:.2f}"] {{ font-size: {pt:g}px; }}' in css, (pt, css)


def test_a_planted_size_gets_a_rule_too():
    css = diagrams.font_css('digraph { a [fontsize=13.5] }')
    assert re.fullmatch(r'\[class\*="st-key-diagram_"\] \[data-testid="stGraphVizChart"\] svg '
                        r'text\[font-size="13\.50"\] \{ font-size: 13\.5px; \}', css), css


def test_the_overview_draws_both_diagrams_with_their_style_in_width_bounded_containers():
    at = AppTest.from_file(APP, default_timeout=60).run()
    assert not at.exception
    # from the SVGs drawn ahead of time, not laid out in the browser
    assert not at.get("graphviz_chart")
    # each in a named region a keyboard can scroll (axe-core: scrollable-region-focusable)
    drawn = [m.value for m in at.markdown if m.value.startswith(f'<div class="{diagrams.SCROLL_CLASS}"')]
    assert [d.split(">", 1)[1].removesuffix("</div>") for d in drawn] == [
        diagrams.prerendered(k, dot) for k, (dot, _) in diagrams.FIGURES.items()]
    assert all('tabindex="0" role="region"' in d for d in drawn)
    assert [d.split('aria-label="', 1)[1].split('"', 1)[0] for d in drawn] == [
        label for _, label in diagrams.FIGURES.values()]
    styles = [h.proto.body for h in at.get("html") if "st-key-diagram_" in h.proto.body]
    assert styles, "no style for the diagrams"
    assert all(diagrams.font_css(diagrams.CLOSED_LOOP, diagrams.YOULA) in s for s in styles)
    assert f"max-width: {diagrams.MAX_WIDTH_REM:g}rem" in styles[0]
    assert f"min-width: {diagrams.MIN_WIDTH_REM:g}rem" in styles[0]
    blocks = [b.proto.id for b in at.main if "diagram_" in (getattr(b.proto, "id", "") or "")]
    assert [b.rsplit("-", 1)[-1] for b in blocks] == ["diagram_closed_loop", "diagram_youla"], blocks


def _labels(dot: str) -> list[str]:
    """Every label text of a DOT, one entry per line of a multi-line label."""
    found = []
    for label in re.findall(r'(?:head)?label="([^"]*)"', dot):
        found += [line for line in label.replace("\\n", "\n").split("\n") if line]
    return found


@pytest.mark.parametrize("key", list(diagrams.FIGURES))
def test_each_svg_drawn_ahead_of_time_is_drawn_from_the_current_dot(key):
    dot, label = diagrams.FIGURES[key]
    svg = diagrams.prerendered(key, dot)
    assert svg is not None, (f"hansen_app/diagrams_svg/{key}.svg is missing or was drawn from another "
                             "DOT: run python tools/render_diagrams.py")
    # what the page embeds: an HTML block (the <svg> tag alone on its first line, no blank
    # line), named for screen readers, with every label of the DOT as a text of the drawing
    first, rest = svg.split("\n", 1)
    assert first.startswith("<svg ") and first.endswith(">") and "\n\n" not in svg
    assert f'aria-label="{label}"' in first and 'width="100%"' in first and "viewBox=" in first
    texts = [html.unescape(t) for t in re.findall(r"<text[^>]*>([^<]*)</text>", rest)]
    missing = [t for t in _labels(dot) if t not in texts]
    assert not missing, (missing, texts)


def test_a_changed_dot_falls_back_to_graphviz_in_the_browser(monkeypatch):
    dot, _ = diagrams.FIGURES["closed_loop"]
    assert diagrams.prerendered("closed_loop", dot.replace("controller", "regulator")) is None
    assert diagrams.prerendered("no_such_diagram", dot) is None
    monkeypatch.setattr(diagrams, "prerendered", lambda key, dot: None)
    at = AppTest.from_file(APP, default_timeout=60).run()
    assert not at.exception
    assert [c.proto.spec for c in at.get("graphviz_chart")] == [diagrams.CLOSED_LOOP, diagrams.YOULA]
