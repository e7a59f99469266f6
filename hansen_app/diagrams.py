"""Block diagrams of the paper (Figures 1.1 and 4.1): Graphviz DOT text, and how a page shows it.

A page shows each diagram from an SVG drawn ahead of time from its DOT
(``hansen_app/diagrams_svg/``, by ``tools/render_diagrams.py``): laid out in the browser,
the Overview loaded 770 kB of Graphviz code and ran its layout for every new visitor, 0.3 s
of a cold start (benchmarks/README.md). A file whose DOT has changed since is not used
(:func:`prerendered`): the diagram is then laid out by ``st.graphviz_chart`` as before, and
a test fails until the file is drawn again.

Markdown's container has a negative bottom margin (for the paragraph's own), which the
container's sideways scrolling turned into 16 px cut off the drawing's bottom: the margin
is 0 in a diagram's container.

Either way :func:`show` bounds the diagram's width (:data:`MIN_WIDTH_REM`,
:data:`MAX_WIDTH_REM`) in a container that scrolls sideways when a screen is narrower than
the minimum, so the text a reader sees is about

    1.33 × fontsize × drawn width / natural width (pt)

— 12 to 13 px on a 390 px phone, 20 to 22 px at 1280 and 1440 px, 25 px in projector mode
(measured by tests/browser/test_diagrams_view.py). For the fallback, Streamlit's own CSS
sets every text of a graphviz chart to 0.6 rem (9.6 px in the SVG's units), half the size
their boxes were made for (7 px on a phone); :func:`font_css` gives the texts back the
DOT's sizes.
"""

from __future__ import annotations

import html

import hashlib
import re
from functools import lru_cache
from pathlib import Path

import streamlit as st

__all__ = ["CLOSED_LOOP", "YOULA", "FIGURES", "SVG_DIR", "NODE_FONT_PT", "EDGE_FONT_PT", "MIN_WIDTH_REM",
           "MAX_WIDTH_REM", "font_sizes", "font_css", "svg_path", "svg_header", "prerendered", "show"]

#: Font sizes in points of the diagrams' nodes and edge labels.
NODE_FONT_PT, EDGE_FONT_PT = 20, 18

#: The opening both diagrams share: left to right, one node and edge style. The edges
#: and outlines take the theme's text colour (``currentColor`` is not understood by
#: Graphviz, so a mid grey that reads on light and on dark backgrounds).
_HEADER = r"""
digraph G {
  rankdir=LR; bgcolor="transparent"; nodesep=0.25; ranksep=0.35; pad=0.05;
  node [shape=box, style="rounded,filled", fillcolor="#eef3fb", color="#5a6b85", fontcolor="#1b2a41",
        fontname="Helvetica", fontsize=%d, margin="0.08,0.04"];
  edge [fontname="Helvetica", fontsize=%d, color="#7f8ca3", fontcolor="#7f8ca3"];
""" % (NODE_FONT_PT, EDGE_FONT_PT)

CLOSED_LOOP = _HEADER + r"""  r1 [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="r1"];
  r2 [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="r2"];
  e  [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="e"];
  s1 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  s2 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  s3 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  C  [label="C\ncontroller"];
  P  [label="P\nb/(z+a) ∘ backlash(w)", fillcolor="#fdecea"];
  H  [label="H\nnoise filter"];
  y  [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="y"];
  r1 -> s1; s1 -> C; C -> s2; r2 -> s2; s2 -> P [label="u"]; P -> s3; e -> H; H -> s3 [label="v"];
  s3 -> y; s3 -> s1 [constraint=false, label="y", headlabel="−", labeldistance=1.6];
}
"""

YOULA = _HEADER + r"""  u [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="u"];
  y [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="y"];
  Ul [label="U_l"]; Vl [label="V_l"];
  sa [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  R  [label="R\nYoula–Kučera\nparameter", fillcolor="#fdecea"];
  Nl [label="N_l"]; Dinv [label="D_l⁻¹"];
  sb [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  u -> Vl; Vl -> sa; Ul -> sa [label="(y fed back)"]; sa -> R [label="α"];
  R -> sb [label="β"]; u -> Nl; Nl -> sb; sb -> Dinv; Dinv -> y;
  y -> Ul [constraint=false];
}
"""


#: Bounds of a diagram's drawn width, in rem (16 px; 20 px in projector mode). Below the
#: minimum the diagram scrolls sideways instead of shrinking its text (at 390 px, a phone,
#: it is 17 px tall instead of 7 px, and the diagram scrolls); above the
#: maximum it would only grow the text (to 33 px at 1440 px) and push the page down.
MIN_WIDTH_REM, MAX_WIDTH_REM = 30.0, 36.0

#: The class of every diagram's container (Streamlit's ``st-key-<key>``), see :func:`show`.
_KEY_PREFIX = "diagram_"
#: The container of the "swipe sideways" hint under a diagram, shown on a screen narrower than
#: :data:`NARROW_REM`: the diagram's minimum width and the page's side padding (2 × 1 rem on
#: a phone), the widest screen on which the diagram scrolls.
_HINT_PREFIX = "swipe_hint_"
#: The element that scrolls sideways around a drawn-ahead SVG: focusable (``tabindex=0``) and
#: named, so that a keyboard can scroll it too (axe-core's "scrollable-region-focusable").
SCROLL_CLASS = "diagram-scroll"
NARROW_REM = MIN_WIDTH_REM + 2.0


def font_sizes(*dots: str) -> list[float]:
    """The font sizes (pt) set in the DOT texts ``dots``, ascending, each once."""
    return sorted({float(m) for dot in dots for m in re.findall(r"fontsize\s*=\s*([0-9.]+)", dot)})


def font_css(*dots: str) -> str:
    """CSS that draws each text of the diagrams at the size its DOT gave it.

    The SVG states it as ``font-size="20.00"`` (Graphviz's two decimals); Streamlit's rule
    ``.<chart class> * {font-size: 0.6rem}`` outranks that presentation attribute, so each
    size in use gets a rule of its own, with a higher specificity, in the SVG's units.
    """
    chart = f'[class*="st-key-{_KEY_PREFIX}"] [data-testid="stGraphVizChart"] svg'
    return "\n".join(f'{chart} text[font-size="{pt:.2f}"] {{ font-size: {pt:g}px; }}'
                     for pt in font_sizes(*dots))


_CSS = """<style>
.%(scroll)s { overflow-x: auto; max-width: %(max)grem; }
.%(scroll)s > svg { min-width: %(min)grem; display: block; }
.%(scroll)s:focus-visible { outline: 2px solid currentColor; outline-offset: 2px; }
[class*="st-key-%(prefix)s"]:has([data-testid="stGraphVizChart"]) { overflow-x: auto; }
[class*="st-key-%(prefix)s"] > [data-testid="stElementContainer"]:has([data-testid="stGraphVizChart"]) {
  min-width: %(min)grem; max-width: %(max)grem; }
[class*="st-key-%(prefix)s"] [data-testid="stMarkdownContainer"] { margin-bottom: 0; }
[class*="st-key-%(hint)s"] { display: none; }
@media (max-width: %(narrow)grem) { [class*="st-key-%(hint)s"] { display: block; } }
%(fonts)s
</style>""" % {"prefix": _KEY_PREFIX, "min": MIN_WIDTH_REM, "max": MAX_WIDTH_REM, "hint": _HINT_PREFIX,
               "scroll": SCROLL_CLASS,
               "narrow": NARROW_REM, "fonts": font_css(CLOSED_LOOP, YOULA)}


#: The diagrams by key (the name of the SVG file and of the container): DOT, and the label a
#: screen reader gives the drawing.
FIGURES = {"closed_loop": (CLOSED_LOOP, "Figure 1.1: the closed loop of the experiment"),
           "youla": (YOULA, "Figure 4.1: the plant through the Youla–Kučera parameter R")}
#: Where the SVGs drawn ahead of time are kept.
SVG_DIR = Path(__file__).resolve().parent / "diagrams_svg"


def svg_path(key: str) -> Path:
    """The SVG file drawn ahead of time for diagram ``key``."""
    return SVG_DIR / f"{key}.svg"


def svg_header(dot: str) -> str:
    """The first line of an SVG file drawn from ``dot``: the SHA-256 of the DOT."""
    return f"<!-- dot sha256 {hashlib.sha256(dot.encode('utf-8')).hexdigest()} -->\n"


@lru_cache(maxsize=8)
def prerendered(key: str, dot: str) -> str | None:
    """The SVG drawn ahead of time for diagram ``key``, if it was drawn from this ``dot``;
    None when there is no file or it is from another DOT."""
    try:
        text = svg_path(key).read_text(encoding="utf-8")
    except OSError:
        return None
    header = svg_header(dot)
    return text[len(header):].strip() if text.startswith(header) else None


def show(key: str) -> None:
    """Draw the diagram ``key`` of :data:`FIGURES` in a container with key
    ``diagram_<key>``: its texts at the DOT's sizes, its width between the bounds; from
    its SVG drawn ahead of time when that is up to date (:func:`prerendered`)."""
    dot, _ = FIGURES[key]
    st.html(_CSS)  # a <style> only takes no room on the page
    svg = prerendered(key, dot)
    with st.container(key=_KEY_PREFIX + key):
        if svg is not None:  # Graphviz's own SVG, as an HTML block that Markdown passes on
            name = html.escape(FIGURES[key][1], quote=True)
            st.markdown(f'<div class="{SCROLL_CLASS}" tabindex="0" role="region" aria-label="{name}">{svg}</div>',
                        unsafe_allow_html=True)
        else:
            st.graphviz_chart(dot, width="stretch")
    with st.container(key=_HINT_PREFIX + key):  # CSS shows it only where the diagram scrolls
        st.caption(":material/swipe: The figure is wider than the screen: swipe sideways to see all of it.")
