"""Plotly figures of the dashboard: pure functions of core results, no streamlit."""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from hansen_core import METHOD_LABELS, hat

if TYPE_CHECKING:  # pandas is imported where it is used: it takes 0.3 s to import
    import pandas as pd

__all__ = ["signals", "alpha_beta", "nonlinearity_plot", "study_boxes", "convergence", "prediction", "pole_map",
           "projector", "shared_ranges", "PARAM_STYLE", "PROJECTOR_SCALE"]

#: Figure 6.1's line styles: ŵ solid, â dashed, b̂ dotted; colours for the rest.
PARAM_STYLE = {"a": ("dash", "#1f77b4"), "b": ("dot", "#d62728"), "w": ("solid", "#2ca02c")}
_PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"]
#: Neutral lines (V_N, the unit circle, zero lines): mid greys that read on the light and
#: on the dark theme (the figures set no background or text colour: Streamlit's theme does).
_NEUTRAL, _FAINT = "#7f7f7f", "rgba(128,128,128,0.35)"
#: How much projector mode enlarges fonts and line widths.
PROJECTOR_SCALE = 1.5


def _style(name: str, i: int) -> tuple[str, str]:
    return PARAM_STYLE.get(name, ("solid", _PALETTE[i % len(_PALETTE)]))


def _layout(fig: go.Figure, height: int, title: str | None = None) -> go.Figure:
    """Common frame: the legend below the plot, so it never covers a subplot title; small
    values on an axis as powers of ten (5×10⁻⁶, not plotly's SI "5µ")."""
    fig.update_layout(height=height, margin=dict(l=60, r=20, t=60 if title else 36, b=80),
                      title=title, legend=dict(orientation="h", y=-0.16, yanchor="top", x=0),
                      hovermode="x unified")
    fig.update_xaxes(exponentformat="power")
    fig.update_yaxes(exponentformat="power")
    return fig


def projector(fig: go.Figure, scale: float = PROJECTOR_SCALE) -> go.Figure:
    """A copy of ``fig`` for a projector: fonts and line widths × ``scale``, markers a
    little larger, the figure taller to hold the larger text."""
    out = go.Figure(fig)
    font = (out.layout.font.size or 12) * scale
    out.update_layout(font_size=font, height=int((out.layout.height or 450) * (1 + (scale - 1) / 2)))
    if out.layout.title.text:
        out.layout.title.font.size = (out.layout.title.font.size or 17) * scale
    for ann in out.layout.annotations:
        ann.font.size = (ann.font.size or 12) * scale
    for shape in out.layout.shapes:
        if shape.line is not None:
            shape.line.width = (shape.line.width or 1) * scale
    for trace in out.data:
        if getattr(trace, "line", None) is not None:
            trace.line.width = (trace.line.width or 2) * scale
        marker = getattr(trace, "marker", None)
        if marker is not None and not isinstance(marker.size, (tuple, list)):
            marker.size = (marker.size or 6) * (1 + (scale - 1) / 2)
    return out


def signals(t: np.ndarray, r: np.ndarray, u: np.ndarray, y: np.ndarray,
            v: np.ndarray | None = None, max_points: int = 4000) -> go.Figure:
    """Reference r, plant input u, output y and (when known) the noise v over time."""
    sl = slice(0, min(len(t), max_points))
    rows = 3 if v is not None else 2
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        subplot_titles=("reference r and plant input u", "output y",
                                        "noise v = H e")[:rows])
    fig.add_trace(go.Scatter(x=t[sl], y=u[sl], name="u", line=dict(width=1.2, color="#1f77b4")), 1, 1)
    fig.add_trace(go.Scatter(x=t[sl], y=r[sl], name="r", line=dict(width=1, color="#ff7f0e", dash="dot")),
                  1, 1)
    fig.add_trace(go.Scatter(x=t[sl], y=y[sl], name="y", line=dict(width=1.2, color="#d62728")), 2, 1)
    if v is not None:
        fig.add_trace(go.Scatter(x=t[sl], y=v[sl], name="v", line=dict(width=1, color="#9467bd")), 3, 1)
    fig.update_xaxes(title_text="sample t", row=rows, col=1)
    _zoom_start(fig, t)
    return _layout(fig, 190 * rows + 90)


def _zoom_start(fig: go.Figure, t: np.ndarray, samples: int = 300) -> None:
    """Open on the first samples, where single steps are visible; zoom out to see all."""
    if len(t) > samples:
        fig.update_xaxes(range=[float(t[0]), float(t[samples])])


def alpha_beta(t: np.ndarray, alpha: np.ndarray, beta: np.ndarray, max_points: int = 4000) -> go.Figure:
    """The open-loop signals of the Youla–Kučera parameter: α (6.8) and β (6.9)."""
    sl = slice(0, min(len(t), max_points))
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=("α = U_l r1 + V_l r2   (6.8)", "β = −N_l u + D_l y   (6.9)"))
    fig.add_trace(go.Scatter(x=t[sl], y=alpha[sl], name="α", line=dict(width=1.2, color="#ff7f0e")), 1, 1)
    fig.add_trace(go.Scatter(x=t[sl], y=beta[sl], name="β", line=dict(width=1.2, color="#8c564b")), 2, 1)
    fig.update_xaxes(title_text="sample t", row=2, col=1)
    _zoom_start(fig, t)
    return _layout(fig, 420)


def nonlinearity_plot(u: np.ndarray, p: np.ndarray, w: float | None, samples: int = 600) -> go.Figure:
    """The input–output plot p against u over the first samples, as markers.

    The reference is white noise, so consecutive samples jump across the plot and lines
    joining them in time order would cover it. For a backlash of width ``w`` the markers
    are coloured by what it does at that sample (6.2)-(6.3): moving up (on p = u − w/2),
    moving down (on p = u + w/2) or stuck (p held between the two lines): the hysteresis loop.
    """
    k = min(len(u), samples)
    u, p = np.asarray(u[:k], float), np.asarray(p[:k], float)
    fig = go.Figure()
    if w is None or k < 2:
        fig.add_trace(go.Scatter(x=u, y=p, mode="markers", name=f"p against u (first {k} samples)",
                                 marker=dict(size=5, color="#1f77b4", opacity=0.7)))
    else:
        step = np.diff(p, prepend=p[0])
        scale = max(float(np.max(np.abs(p))), 1e-300)
        moving = np.abs(step) > 1e-12 * scale
        for mask, name, color in ((moving & (step > 0), "moving up", "#2ca02c"),
                                  (moving & (step < 0), "moving down", "#d62728"),
                                  (~moving, "stuck: p held", "#1f77b4")):
            fig.add_trace(go.Scatter(x=u[mask], y=p[mask], mode="markers", name=f"{name} ({mask.sum()})",
                                     marker=dict(size=5, color=color, opacity=0.75)))
        edge = np.array([float(np.min(u)), float(np.max(u))])
        fig.add_trace(go.Scatter(x=edge, y=edge - w / 2, name="p = u − w/2", mode="lines",
                                 line=dict(dash="dash", color="#2ca02c", width=1.2)))
        fig.add_trace(go.Scatter(x=edge, y=edge + w / 2, name="p = u + w/2", mode="lines",
                                 line=dict(dash="dash", color="#d62728", width=1.2)))
    fig.update_xaxes(title_text=f"nonlinearity input u (first {k} samples)")
    fig.update_yaxes(title_text="nonlinearity output p")
    _layout(fig, 480)
    fig.update_layout(hovermode="closest")
    return fig


def convergence(history: pd.DataFrame, param_names: Sequence[str],
                truth: Mapping[str, float] | None = None, title: str | None = None,
                iterations: int | None = None) -> go.Figure:
    """Parameter estimates against the iteration (Figure 6.1) and V_N on a log axis.

    True values, when known, are dashed horizontal lines in the parameter's colour.

    This figure is drawn after every live iteration and on every result, so it is built
    fast: plotly builds and validates the frame (subplots, styles, truth lines, labels) once
    per model and truth (:func:`_convergence_frame`, 100–200 ms here, most of a Run's script
    time before); each call copies that frame and puts in the numbers, the iterations, θ and
    V_N, and the axis ranges that follow from them, without validating them again (about
    1 ms). ``tests/test_figures.py`` checks the result against plotly's validation.
    """
    names = tuple(param_names)
    known = tuple((n, float(truth[n])) for n in names if truth and n in truth)
    frame = _convergence_frame(names, known, title)
    it = history["iteration"].to_numpy()
    cost = np.maximum(history["cost"].to_numpy(dtype=float), 1e-300)
    # The frame is shared (and cached): what changes is written into new dicts, never into it;
    # plotly's Figure copies the rest.
    ys = [history[n].to_numpy(dtype=float) for n in names] + [cost]
    data = [{**trace, "x": it, "y": y} for trace, y in zip(frame["data"], ys)]
    layout = dict(frame["layout"])
    decades = _decades(cost)
    layout["yaxis2"] = {**layout["yaxis2"],
                        "dtick": max(1, int(np.ceil(decades / 6))) if decades > 1.5 else "D2"}
    last = int(it.max()) if it.size else 0
    span = max(iterations or 0, last, 6)
    for axis in ("xaxis", "xaxis2"):
        layout[axis] = {**layout[axis], "range": [-0.3, span + 0.3], "tick0": 0,
                        "dtick": max(1, int(np.ceil(span / 10)))}
    # ``_validate=False`` (plotly's own switch, used by its copy paths): the frame has been
    # validated, and what is set here are numbers and arrays in fields plotly accepts.
    return go.Figure({"data": data, "layout": layout}, _validate=False)


@lru_cache(maxsize=64)
def _convergence_frame(names: tuple[str, ...], truth: tuple[tuple[str, float], ...],
                       title: str | None) -> dict:
    """:func:`convergence`'s figure without its numbers, built and validated by plotly:
    one trace per parameter and one of V_N, empty, with their styles; the truth lines; the
    axes. A plain dict, shared: callers copy it."""
    fig = make_subplots(rows=1, cols=2, column_widths=[0.62, 0.38], horizontal_spacing=0.1,
                        subplot_titles=("parameter estimates θ[i]", "criterion V<sub>N</sub>(θ[i])  (5.7)"))
    known = dict(truth)
    for i, name in enumerate(names):
        dash, color = _style(name, i)
        fig.add_trace(go.Scatter(x=[], y=[], name=hat(name), mode="lines+markers",
                                 line=dict(dash=dash, color=color, width=2), marker=dict(size=5)), 1, 1)
        if name in known:
            fig.add_hline(y=known[name], line=dict(dash="dash", color=color, width=1), opacity=0.6,
                          row=1, col=1, annotation_text=f"{name} = {known[name]:g}",
                          annotation_position="top left", annotation_font_size=10)
    fig.add_trace(go.Scatter(x=[], y=[], name="V<sub>N</sub>", mode="lines+markers",
                             line=dict(color=_NEUTRAL, width=1.5)), 1, 2)
    fig.update_yaxes(type="log", exponentformat="power", dtick="D2", row=1, col=2)
    fig.update_xaxes(title_text="iteration i", range=[-0.3, 6.3], tick0=0, dtick=1)
    fig.update_yaxes(title_text="estimate", row=1, col=1)
    _layout(fig, 400, title)
    fig.update_layout(hovermode="x")
    return go.Figure(fig.to_dict()).to_dict()  # as plotly validates a figure: no empty fields


def _decades(values: np.ndarray) -> float:
    v = values[values > 0]
    return float(np.log10(v.max() / v.min())) if v.size else 0.0


def prediction(t: np.ndarray, beta: np.ndarray, beta_hat: np.ndarray, eps: np.ndarray,
               max_points: int = 4000) -> go.Figure:
    """β against the model's β(θ) (5.3) and the prediction error ε = L[β − β(θ)] (5.7)."""
    sl = slice(0, min(len(t), max_points))
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08, row_heights=[0.6, 0.4],
                        subplot_titles=("β (measured) and β(θ̂) (model)", "prediction error ε"))
    fig.add_trace(go.Scatter(x=t[sl], y=beta[sl], name="β", line=dict(width=1.5, color="#8c564b")), 1, 1)
    fig.add_trace(go.Scatter(x=t[sl], y=beta_hat[sl], name="β(θ̂)",
                             line=dict(width=1.2, color="#17becf", dash="dot")), 1, 1)
    fig.add_trace(go.Scatter(x=t[sl], y=eps[sl], name="ε", line=dict(width=1, color="#7f7f7f")), 2, 1)
    fig.update_xaxes(title_text="sample t", row=2, col=1)
    _zoom_start(fig, t)
    return _layout(fig, 470)


_METHOD_COLOR = {"hansen-exact": "#1f77b4", "hansen-paper": "#ff7f0e", "direct": "#d62728"}


def shared_ranges(frames: Sequence[pd.DataFrame], truth: Mapping[str, float],
                  param_names: Sequence[str], pad: float = 0.06) -> dict[str, tuple[float, float]]:
    """One y range per parameter that holds the estimates of every frame and the truth, so
    figures drawn side by side compare their spread and bias at one scale."""
    out = {}
    for p in param_names:
        values = np.concatenate([f[p].to_numpy(dtype=float) for f in frames if p in f]
                                + [np.array([truth[p]]) if p in truth else np.zeros(0)])
        values = values[np.isfinite(values)]
        if not values.size:
            continue
        lo, hi = float(values.min()), float(values.max())
        margin = pad * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 1e-3
        out[p] = (lo - margin, hi + margin)
    return out


def study_boxes(runs: pd.DataFrame, truth: Mapping[str, float], param_names: Sequence[str],
                group: str = "level", title: str | None = None,
                y_ranges: Mapping[str, tuple[float, float]] | None = None) -> go.Figure:
    """Box plots with all points: each parameter's estimates per noise level and method.

    ``group`` is the column on the x axis (a label per noise level); the truth is a dashed
    line. ``y_ranges`` fixes a parameter's y axis (see :func:`shared_ranges`). The x title
    is written once, under the middle panel: under each it overlapped at 1280 px.
    """
    n = len(param_names)
    fig = make_subplots(rows=1, cols=n, horizontal_spacing=0.1 if n > 2 else 0.08,
                        subplot_titles=[hat(p) + (f" (true {truth[p]:g})" if p in truth else "")
                                        for p in param_names])
    seen = set()
    for col, p in enumerate(param_names, start=1):
        for method, g in runs.groupby("method", sort=False):
            fig.add_trace(go.Box(x=g[group], y=g[p], name=METHOD_LABELS.get(method, method),
                                 legendgroup=method, showlegend=method not in seen, boxpoints="all",
                                 jitter=0.4, pointpos=0, marker=dict(size=4, opacity=0.6),
                                 line=dict(width=1.2), fillcolor="rgba(0,0,0,0)",
                                 marker_color=_METHOD_COLOR.get(method)), 1, col)
            seen.add(method)
        if p in truth:
            fig.add_hline(y=truth[p], line=dict(dash="dash", color="#2ca02c", width=1.5), row=1, col=col)
        fig.update_xaxes(tickangle=0, row=1, col=col)
        if y_ranges and p in y_ranges:
            fig.update_yaxes(range=list(y_ranges[p]), row=1, col=col)
    fig.update_xaxes(title_text="noise level σ² and SNR", row=1, col=(n + 1) // 2)
    for ann in fig.layout.annotations:  # the subplot titles: one size that fits three panels on a phone
        ann.font.size = 14
    _layout(fig, 480, title)
    fig.update_layout(boxmode="group", hovermode="closest", margin=dict(b=120),
                      legend=dict(y=-0.3))
    return fig


def pole_map(open_loop: np.ndarray, closed_loop: np.ndarray, height: int = 400) -> go.Figure:
    """The unit circle with the plant's open-loop poles (×) and the closed-loop poles (○).

    A pole on or outside the circle is unstable; the axes always show the whole circle and
    grow to show every pole. Equal scales, so the circle is round.
    """
    phi = np.linspace(0.0, 2.0 * np.pi, 361)
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=np.cos(phi), y=np.sin(phi), mode="lines", name="unit circle |z| = 1",
                             line=dict(color=_NEUTRAL, width=1), hoverinfo="skip"))
    for poles, name, symbol, color, size in (
            (open_loop, "plant, open loop (×)", "x-thin", "#d62728", 16),
            (closed_loop, "loop with C, closed loop (○)", "circle-open", "#1f77b4", 14)):
        poles = np.asarray(poles, dtype=complex)
        fig.add_trace(go.Scatter(x=poles.real, y=poles.imag, mode="markers", name=name,
                                 marker=dict(symbol=symbol, size=size, color=color, line=dict(width=2.5)),
                                 hovertemplate="z = %{x:.4g} %{y:+.4g}j<extra>" + name + "</extra>"))
    every = np.concatenate([np.asarray(open_loop, complex), np.asarray(closed_loop, complex), [0j]])
    reach = max(1.25, 1.1 * float(np.max(np.abs(np.concatenate([every.real, every.imag])))))
    fig.update_xaxes(title_text="Re z", range=[-reach, reach], zeroline=True, zerolinecolor=_FAINT)
    fig.update_yaxes(title_text="Im z", range=[-reach, reach], zeroline=True, zerolinecolor=_FAINT,
                     scaleanchor="x", scaleratio=1)
    _layout(fig, height)
    fig.update_layout(hovermode="closest", margin=dict(l=50, r=10, t=20, b=90))
    return fig
