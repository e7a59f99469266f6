"""The cost surface on the Identification page: V_N (5.7) over two chosen parameters as
log-scale contours, with the Gauss–Newton path of the run, the step-mode path, θ[0], θ̂, the
truth, the Gauss–Newton paths and end points of the other starts and the exact and paper
Gauss–Newton directions.

:func:`figure` is a pure function from a :class:`hansen_core.CostSurface` to a plotly
figure; :func:`section` draws the controls and the figure, the grid computed by
:func:`hansen_core.cost_surface` through ``st.cache_data``.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
import plotly.graph_objects as go
import streamlit as st

from hansen_core import CostSurface, IdentificationResult, cost_surface, hat, step_directions

from . import display

#: Grid points per axis the page offers (the library takes 2 to 401).
GRID_MIN, GRID_MAX, GRID_DEFAULT = 11, 61, 41
#: Samples × grid points a grid may take: about 1 s of predictor runs (measured with
#: benchmarks/surface.py: 16 ns per sample and point at N = 2000, 55 ns at N = 10⁵); a larger
#: N gets a coarser grid, and the caption says so.
SAMPLE_BUDGET = 2e7
#: Ranges of the axes: "path" covers θ[0], the paths, θ̂ and the truth; a number is the
#: half-width around the point the other parameters are held at.
RANGES = ("path", 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
#: Decades of V_N the colours span below its largest value on the grid (a noise-free
#: minimum is 0: its log would swallow the scale).
DECADES = 10
PATH_COLOR, STEP_COLOR, TRUTH_COLOR, START_COLOR = "#ffffff", "#ff7f0e", "#d62728", "#e377c2"
#: The paths of the other starts: START_COLOR, muted, under the run's path.
OTHER_PATH_COLOR = "rgba(227, 119, 194, 0.55)"
OTHER_PATHS = "paths of the other starts (one per end point)"
ARROW_COLOR = {"exact": "#17becf", "paper": "#bcbd22"}
ARROW_LABEL = {"exact": "exact ψ", "paper": "paper's ψ (6.11)"}


def default_pair(names: Sequence[str]) -> tuple[str, str]:
    """b̂ and ŵ for the paper's model (the gain and the backlash width trade off along a
    curved valley, and the paper's gradient differs in ŵ); the first b and the nonlinearity
    parameter for others; the first a and b for a linear model."""
    bs = [n for n in names if n.startswith("b")]
    nl = [n for n in names if n in ("w", "c")]
    if bs and nl:
        return bs[0], nl[0]
    return names[0], bs[0] if bs else names[1]


def _project(points, ix: int, iy: int) -> tuple[list[float], list[float]]:
    pts = np.atleast_2d(np.asarray(points, float))
    return pts[:, ix].tolist(), pts[:, iy].tolist()


def path_box(points: Sequence[Sequence[float]], lower: Sequence[float], margin: float = 0.2,
             least: float = 0.02) -> tuple[tuple[float, float], ...]:
    """Per parameter ``(low, high)`` covering ``points`` with ``margin`` of the extent on
    each side (at least ``least``), not below the parameter's lower bound."""
    pts = np.asarray(points, float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = np.maximum(margin * (hi - lo), least)
    lo = np.maximum(lo - pad, np.asarray(lower, float))
    return tuple((float(a), float(b)) for a, b in zip(lo, hi + pad))


def _log_cost(s: CostSurface) -> list[list[float | None]]:
    """log10 V_N with None (blank) where there is none, floored DECADES below the largest."""
    if not s.feasible.any():
        return [[None] * s.x.size for _ in s.y]
    top = float(s.cost[s.feasible].max())
    floor = max(top * 10.0 ** -DECADES, 1e-300)
    z = np.log10(np.maximum(np.where(s.feasible, s.cost, top), floor))
    return [[float(v) if ok else None for v, ok in zip(row, mask)] for row, mask in zip(z, s.feasible)]


def _marker(fig: go.Figure, theta, ix: int, iy: int, name: str, symbol: str, color: str,
            size: int = 13) -> None:
    x, y = _project(theta, ix, iy)
    fig.add_trace(go.Scatter(x=x, y=y, mode="markers", name=name,
                             marker=dict(symbol=symbol, size=size, color=color,
                                         line=dict(width=2, color="#222"))))


def figure(s: CostSurface, *, path=None, steps=None, start=None, estimate=None, truth=None,
           ends=(), end_starts=(), paths: Sequence = (),
           directions: Mapping[str, np.ndarray] | None = None,
           base_label: str = "θ̂", start_label: str = "θ[0]", height: int = 560) -> go.Figure:
    """Contours of log10 V_N (5.7) on the grid of ``s``; the overlays are full θ vectors
    projected on the grid's pair of parameters.

    ``path``, ``steps`` : (k, p) iterates of the run and of step mode; ``start``, ``estimate``,
    ``truth`` : (p,); ``ends`` : end points of the starts of a multi-start run, drawn with a
    dotted line from ``end_starts`` (their first start; pass none where ``paths`` show the
    way); ``paths`` : (k_m, p) iterates of other runs, thin lines under ``path`` with one
    legend entry (:data:`OTHER_PATHS`) for all; ``directions`` : the full
    Gauss–Newton steps at ``start`` by gradient variant, drawn as arrows. Grid points
    without V_N are left blank and counted in the legend.
    """
    names = s.param_names
    ix, iy = names.index(s.names[0]), names.index(s.names[1])
    fig = go.Figure()
    fig.add_trace(go.Contour(
        x=s.x.tolist(), y=s.y.tolist(), z=_log_cost(s), colorscale="Viridis", ncontours=28,
        connectgaps=False, line=dict(width=0.6), name="log₁₀ V_N", showscale=True,
        colorbar=dict(title=dict(text="log₁₀ V<sub>N</sub>", side="right"), thickness=14),
        hovertemplate=f"{hat(s.names[0])} = %{{x:.4g}}<br>{hat(s.names[1])} = %{{y:.4g}}"
                      "<br>log₁₀ V<sub>N</sub> = %{z:.2f}<extra></extra>"))
    blank = {"outside the model set": int(s.outside.sum()), "model loop diverges": int(s.diverged.sum())}
    for why, count in blank.items():
        if count:
            fig.add_trace(go.Scatter(x=[None], y=[None], mode="markers", name=f"blank: {why} ({count} points)",
                                     marker=dict(symbol="square", size=12, color="rgba(0,0,0,0)",
                                                 line=dict(width=1, color="#888"))))
    for k, other in enumerate(p for p in paths if len(p)):
        x, y = _project(other, ix, iy)
        fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=OTHER_PATHS, legendgroup=OTHER_PATHS,
                                 showlegend=k == 0, line=dict(color=OTHER_PATH_COLOR, width=1),
                                 hovertemplate="(%{x:.5g}, %{y:.5g})<extra>a start's path</extra>"))
    for pts, label, color in ((path, "Gauss–Newton path θ[i]", PATH_COLOR),
                              (steps, "step mode θ[i]", STEP_COLOR)):
        if pts is not None and len(pts):
            x, y = _project(pts, ix, iy)
            fig.add_trace(go.Scatter(x=x, y=y, mode="lines+markers", name=label,
                                     line=dict(color=color, width=2.5 if color == STEP_COLOR else 2),
                                     marker=dict(size=8, color=color, line=dict(width=1, color="#222")),
                                     text=[f"θ[{i}]" for i in range(len(x))],
                                     hovertemplate="%{text}: (%{x:.5g}, %{y:.5g})<extra></extra>"))
    if len(ends) and len(end_starts):
        xs: list[float | None] = []
        ys: list[float | None] = []
        for a, b in zip(end_starts, ends):
            (x0,), (y0,) = _project(a, ix, iy)
            (x1,), (y1,) = _project(b, ix, iy)
            xs += [x0, x1, None]
            ys += [y0, y1, None]
        fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", name="other starts: start → end (straight)",
                                 line=dict(color=START_COLOR, width=1.2, dash="dot"), hoverinfo="skip"))
    if len(ends):
        _marker(fig, ends, ix, iy, f"end points of the starts ({len(ends)})", "triangle-up", START_COLOR, 11)
    if directions and start is not None:
        (x0,), (y0,) = _project(start, ix, iy)
        for variant, d in directions.items():
            (x1,), (y1,) = _project(np.asarray(start, float) + d, ix, iy)
            fig.add_annotation(x=x1, y=y1, ax=x0, ay=y0, xref="x", yref="y", axref="x", ayref="y",
                               showarrow=True, arrowhead=3, arrowsize=1.4, arrowwidth=2.5,
                               arrowcolor=ARROW_COLOR[variant], text="")
            fig.add_trace(go.Scatter(x=[None], y=[None], mode="lines", name=f"Gauss–Newton step at {start_label}, "
                                     f"{ARROW_LABEL[variant]}", line=dict(color=ARROW_COLOR[variant], width=3)))
    if start is not None:
        _marker(fig, start, ix, iy, start_label, "circle", "#ffffff")
    if estimate is not None:
        _marker(fig, estimate, ix, iy, base_label, "star", "#ffd700", 16)
    if truth is not None:
        _marker(fig, truth, ix, iy, "true θ", "x", TRUTH_COLOR, 13)
    for axis, values, name in ((fig.update_xaxes, s.x, s.names[0]), (fig.update_yaxes, s.y, s.names[1])):
        pad = 0.02 * float(values[-1] - values[0])  # a marker on the edge (ŵ[0] = 0) shows whole
        axis(title_text=hat(name), range=[float(values[0]) - pad, float(values[-1]) + pad],
             showgrid=False, zeroline=False)
    others = ", ".join(f"{hat(n)} = {v:.4g}" for n, v in zip(names, s.theta) if n not in s.names)
    fig.update_layout(height=height, hovermode="closest",
                      title=dict(text=f"V<sub>N</sub>(θ) (5.7) over ({hat(s.names[0])}, {hat(s.names[1])})"
                                      + (f", {others}" if others else ""), font=dict(size=15)),
                      margin=dict(l=60, r=20, t=56, b=40),
                      legend=dict(orientation="h", y=-0.14, yanchor="top", x=0))
    return fig


@st.cache_data(max_entries=24, show_spinner="Computing V_N on the grid …")
def _surface(_problem, problem_key: str, theta: tuple[float, ...], pair: tuple[str, str], size: int,
             bounds: tuple[tuple[float, float], tuple[float, float]] | None) -> CostSurface:
    """The grid of :func:`hansen_core.cost_surface`; ``problem_key`` identifies ``_problem``
    (the experiment and the model), which is not hashed."""
    return cost_surface(_problem, theta, pair, size=size, bounds=dict(zip(pair, bounds)) if bounds else None)


@st.cache_data(max_entries=24, show_spinner=False)
def _directions(_problem, problem_key: str, theta: tuple[float, ...],
                fixed: tuple[str, ...]) -> dict[str, np.ndarray]:
    return step_directions(_problem, theta, fixed)


def grid_size(wanted: int, n_samples: int) -> int:
    """The grid size for ``n_samples``: ``wanted``, or less within :data:`SAMPLE_BUDGET`
    (at least 5 points per axis)."""
    fits = int(math.sqrt(SAMPLE_BUDGET / max(n_samples, 1)))
    return max(5, min(wanted, fits))


def _selectbox(label: str, key: str, options: Sequence[str], default: str, **kwargs) -> str:
    if st.session_state.get(key) not in options:  # a new model structure: start from the default
        st.session_state[key] = default
    return st.selectbox(label, list(options), key=key, format_func=hat, **kwargs)


def section(problem, problem_key: str, *, result: IdentificationResult | None = None,
            steps: Sequence = (), truth: Mapping[str, float] | None = None,
            fixed: Sequence[str] = ()) -> CostSurface | None:
    """The "Cost surface" section: pair, grid, range and the figure for ``problem``.

    ``result`` is the run drawn (its path, θ̂ and, for several starts, their end points and
    the path of the lowest run to each, :attr:`hansen_core.multistart.Minimum.path`), ``steps``
    the iteration records of step mode; the grid is centred on θ̂ (the last step without a
    run) or on the truth, as chosen.
    """
    st.subheader("Cost surface")
    structure = problem.structure
    names = structure.param_names
    path = np.array([r.theta for r in result.history]) if result is not None else None
    walked = np.array([r.theta for r in steps]) if len(steps) else None
    if path is None and walked is None:
        return None
    estimate = result.theta if result is not None else walked[-1]
    start = path[0] if path is not None else walked[0]
    true = np.array([truth[n] for n in names]) if truth and all(n in truth for n in names) else None
    minima = result.minima if result is not None else ()
    own = tuple(result.theta.tolist()) if result is not None else None
    others = [np.array(m.path) for m in minima if m.path and m.theta != own]  # the run's own is `path`
    end_starts = [] if any(m.path for m in minima) else [m.first_start for m in minima]
    c0, c1, c2, c3, c4 = st.columns([1, 1, 1.3, 1.3, 1.3], gap="small")
    default = default_pair(names)
    with c0:
        x = _selectbox("x axis", "surface_x", names, default[0])
    with c1:
        y = _selectbox("y axis", "surface_y", [n for n in names if n != x],
                       default[1] if default[1] != x else next(n for n in names if n != x))
    with c2:
        wanted = st.slider("grid points per axis", GRID_MIN, GRID_MAX, GRID_DEFAULT, step=2, key="surface_size",
                           help="each point is one run of the compiled predictor (5.3)-(5.4)")
    with c3:
        span = st.select_slider("range", RANGES, value="path", key="surface_range",
                                format_func=lambda r: "fit the path" if r == "path" else f"± {r:g}",
                                help="fit the path: θ[0], the path, θ̂ and the truth with a margin; "
                                     "± h: the point the others are held at ± h")
    with c4:
        bases = {"estimate": "θ̂" if result is not None else "the last step", "truth": "the true θ"}
        if true is None:
            bases.pop("truth")
        on = st.radio("other parameters at", tuple(bases), format_func=bases.get, key="surface_base",
                      horizontal=True)
    base = estimate if on == "estimate" else true
    pair = (x, y)
    ix, iy = names.index(x), names.index(y)
    directions = None
    if structure.nonlinearity == "backlash":
        try:
            directions = _directions(problem, problem_key, tuple(map(float, start)), tuple(fixed))
        except ValueError:
            directions = None
    if span == "path":
        cover = [start, estimate] + ([] if path is None else list(path)) + ([] if walked is None else list(walked))
        cover += [] if true is None else [true]
        cover += [start + d for d in (directions or {}).values()]
        cover += [m.theta for m in minima] + list(end_starts) + [t for p in others for t in p]
        box = path_box(cover, structure.lower_bounds())
        bounds = (box[ix], box[iy])
    else:
        lower = structure.lower_bounds()
        bounds = tuple((max(float(base[i]) - span, float(lower[i])), float(base[i]) + span) for i in (ix, iy))
    size = grid_size(wanted, problem.data.n)
    surface = _surface(problem, problem_key, tuple(map(float, base)), pair, size, bounds)
    fig = figure(surface, path=path, steps=walked, start=start, estimate=estimate, truth=true,
                 ends=[m.theta for m in minima], end_starts=end_starts, paths=others,
                 directions=directions, base_label="θ̂" if result is not None else "last step",
                 start_label="start of the lowest run" if minima else "θ[0]")
    display.chart(fig, key="fig_surface")
    notes = [(f"V_N on a {size} × {size} grid, the other parameters at {bases[on]}; θ[i] are projected "
              "on this plane, so where the others move a path need not cross the contours at right angles.")]
    if others:
        notes.append(f"Thin lines: the Gauss–Newton path of the lowest start to each of the other "
                     f"{len(others)} end point(s).")
    if size < wanted:
        notes.append(f"The grid is {size} × {size}, not {wanted} × {wanted}: N = {problem.data.n:,} "
                     "samples per point.")
    if (~surface.feasible).any():
        notes.append("Blank cells have no V_N: θ is outside the model set (ŵ < 0, or C does not "
                     "stabilize the model's linear part) or the model loop diverges.")
    if directions is not None:
        d_exact, d_paper = (np.array([directions[v][ix], directions[v][iy]]) for v in ("exact", "paper"))
        same = np.allclose(d_exact, d_paper, rtol=1e-6, atol=1e-12)
        w0 = float(start[structure.nl_index])
        why = (" (at ŵ[0] = 0 the backlash never sticks; start with ŵ[0] > 0 to see them part)"
               if w0 == 0 else "")
        notes.append("Arrows: the full Gauss–Newton step (5.9) at the start with the exact ψ and with the "
                     "paper's (6.11)" + (f"; here they coincide{why}." if same else "."))
    st.caption(" ".join(notes))
    return surface
