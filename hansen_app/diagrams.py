"""Block diagrams of the paper (Figures 1.1 and 4.1) as Graphviz DOT text.

The browser scales a diagram to the width of its column, so the text size a reader sees
is ``fontsize × column width / diagram width``. The diagrams are drawn compactly (small
gaps between ranks and nodes) with large fonts, and the pages give each one the full
width: about 16 px text at 1280 px, where two side by side were 7 px.
"""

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
  s1 [shape=circle, label="+\n−", width=0.35, fixedsize=true, fillcolor=white];
  s2 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  s3 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  C  [label="C\ncontroller"];
  P  [label="P\nb/(z+a) ∘ backlash(w)", fillcolor="#fdecea"];
  H  [label="H\nnoise filter"];
  y  [shape=plaintext, fillcolor=none, fontcolor="#7f8ca3", label="y"];
  r1 -> s1; s1 -> C; C -> s2; r2 -> s2; s2 -> P [label="u"]; P -> s3; e -> H; H -> s3 [label="v"];
  s3 -> y; s3 -> s1 [constraint=false, label="y"];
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
