"""Draw the Overview's block diagrams (Figures 1.1 and 4.1) to SVG ahead of time.

Usage::

    python tools/render_diagrams.py          # needs Graphviz's `dot` (Debian: apt install graphviz)

Writes ``hansen_app/diagrams_svg/<key>.svg`` for each diagram of
:data:`hansen_app.diagrams.FIGURES`. The dashboard shows these files instead of laying the
DOT out in the browser, which loads 770 kB of Graphviz code and runs its layout on every new
visitor's first page (0.3 s of a cold start on the 2-core machine, benchmarks/README.md).
Each file begins with the SHA-256 of the DOT it was drawn from: the page falls back to
``st.graphviz_chart`` for a DOT that has changed since, and ``tests/test_diagrams_view.py``
fails until this script is run again. Only a developer who changes a diagram needs ``dot``;
the dashboard and the tests do not.
"""

from __future__ import annotations

import html
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script
    sys.path.insert(0, str(REPO_ROOT))

from hansen_app import diagrams  # noqa: E402


def render(dot: str, label: str) -> str:
    """The SVG of ``dot`` as the page embeds it: Graphviz's drawing on one line, without
    its XML prologue, comments and hover titles, as wide as its container (the height
    follows from the viewBox), and named ``label`` for screen readers."""
    svg = subprocess.run(["dot", "-Tsvg"], input=dot, capture_output=True, text=True, check=True).stdout
    svg = svg[svg.index("<svg"):]
    svg = re.sub(r"<!--.*?-->", "", svg, flags=re.S)
    svg = re.sub(r"<title>.*?</title>", "", svg, flags=re.S)
    svg, n = re.subn(r'<svg width="[^"]*" height="[^"]*"',
                     f'<svg width="100%" role="img" aria-label="{html.escape(label, quote=True)}"', svg, count=1)
    if n != 1:
        raise RuntimeError("dot's SVG has no width and height to replace")
    # Markdown passes an HTML block through untouched when its first line is an open tag
    # alone, and ends it at a blank line: the <svg> tag on a line of its own, the rest on one
    body = " ".join(line.strip() for line in svg.splitlines() if line.strip())
    tag, rest = body.split(">", 1)
    return f"{tag}>\n{rest.strip()}"


def main() -> int:
    if shutil.which("dot") is None:
        print("render_diagrams: Graphviz's `dot` is not installed (Debian: apt install graphviz)",
              file=sys.stderr)
        return 2
    diagrams.SVG_DIR.mkdir(exist_ok=True)
    for key, (dot, label) in diagrams.FIGURES.items():
        path = diagrams.svg_path(key)
        path.write_text(diagrams.svg_header(dot) + render(dot, label) + "\n", encoding="utf-8")
        print(f"wrote {path.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
