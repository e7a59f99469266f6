"""Block diagrams of the paper (Figures 1.1 and 4.1) as Graphviz DOT text."""

#: The opening both diagrams share: left to right, one node and edge style.
_HEADER = r"""
digraph G {
  rankdir=LR; bgcolor="transparent";
  node [shape=box, style="rounded,filled", fillcolor="#eef3fb", fontname="Helvetica", fontsize=16];
  edge [fontname="Helvetica", fontsize=14];
"""

CLOSED_LOOP = _HEADER + r"""  r1 [shape=plaintext, fillcolor=none, label="r1"];
  r2 [shape=plaintext, fillcolor=none, label="r2"];
  e  [shape=plaintext, fillcolor=none, label="e"];
  s1 [shape=circle, label="+\n−", width=0.35, fixedsize=true, fillcolor=white];
  s2 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  s3 [shape=circle, label="+", width=0.3, fixedsize=true, fillcolor=white];
  C  [label="C\ncontroller"];
  P  [label="P\nb/(z+a) ∘ backlash(w)", fillcolor="#fdecea"];
  H  [label="H\nnoise filter"];
  y  [shape=plaintext, fillcolor=none, label="y"];
  r1 -> s1; s1 -> C; C -> s2; r2 -> s2; s2 -> P [label="u"]; P -> s3; e -> H; H -> s3 [label="v"];
  s3 -> y; s3 -> s1 [constraint=false, label="y"];
}
"""

YOULA = _HEADER + r"""  u [shape=plaintext, fillcolor=none, label="u"];
  y [shape=plaintext, fillcolor=none, label="y"];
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
