"""Plotly figures of the dashboard: pure functions of core results, no streamlit."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from hansen_core import METHOD_LABELS, hat

__all__ = ["signals", "alpha_beta", "nonlinearity_plot", "study_boxes", "convergence", "prediction", "PARAM_STYLE"]

#: Figure 6.1's line styles: ŵ solid, â dashed, b̂ dotted; colours for the rest.
PARAM_STYLE = {"a": ("dash", "#1f77b4"), "b": ("dot", "#d62728"), "w": ("solid", "#2ca02c")}
_PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"]


def _style(name: str, i: int) -> tuple[str, str]:
    return PARAM_STYLE.get(name, ("solid", _PALETTE[i % len(_PALETTE)]))


def _layout(fig: go.Figure, height: int, title: str | None = None) -> go.Figure:
    """Common frame: the legend below the plot, so it never covers a subplot title."""
    fig.update_layout(height=height, margin=dict(l=60, r=20, t=60 if title else 36, b=80),
                      title=title, legend=dict(orientation="h", y=-0.16, yanchor="top", x=0),
                      hovermode="x unified")
    return fig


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
    return _layout(fig, 420)


def nonlinearity_plot(u: np.ndarray, p: np.ndarray, w: float | None, samples: int = 300) -> go.Figure:
    """The input–output plot p against u over the first samples; for a backlash of width
    ``w`` it traces the hysteresis loop (6.2)-(6.3) between the lines p = u ∓ w/2."""
    k = min(len(u), samples)
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=u[:k], y=p[:k], mode="lines+markers", name=f"p against u (first {k} samples)",
                             line=dict(width=0.8, color="rgba(31,119,180,0.55)"),
                             marker=dict(size=4, color=np.arange(k), colorscale="Viridis",
                                         colorbar=dict(title="t", thickness=10))))
    if w is not None and k:
        edge = np.array([float(np.min(u[:k])), float(np.max(u[:k]))])
        fig.add_trace(go.Scatter(x=edge, y=edge - w / 2, name="moving up: p = u − w/2", mode="lines",
                                 line=dict(dash="dash", color="#2ca02c", width=1.2)))
        fig.add_trace(go.Scatter(x=edge, y=edge + w / 2, name="moving down: p = u + w/2", mode="lines",
                                 line=dict(dash="dash", color="#d62728", width=1.2)))
    fig.update_xaxes(title_text="nonlinearity input u")
    fig.update_yaxes(title_text="nonlinearity output p")
    _layout(fig, 480)
    fig.update_layout(hovermode="closest")
    return fig


def convergence(history: pd.DataFrame, param_names: Sequence[str],
                truth: Mapping[str, float] | None = None, title: str | None = None,
                iterations: int | None = None) -> go.Figure:
    """Parameter estimates against the iteration (Figure 6.1) and V_N on a log axis.

    True values, when known, are dashed horizontal lines in the parameter's colour.
    """
    fig = make_subplots(rows=1, cols=2, column_widths=[0.62, 0.38], horizontal_spacing=0.1,
                        subplot_titles=("parameter estimates θ[i]", "criterion V<sub>N</sub>(θ[i])  (5.7)"))
    it = history["iteration"].to_numpy()
    for i, name in enumerate(param_names):
        dash, color = _style(name, i)
        fig.add_trace(go.Scatter(x=it, y=history[name], name=hat(name),
                                 mode="lines+markers", line=dict(dash=dash, color=color, width=2),
                                 marker=dict(size=5)), 1, 1)
        if truth and name in truth:
            fig.add_hline(y=truth[name], line=dict(dash="dash", color=color, width=1), opacity=0.6,
                          row=1, col=1, annotation_text=f"{name} = {truth[name]:g}",
                          annotation_position="top left", annotation_font_size=10)
    cost = np.maximum(history["cost"].to_numpy(dtype=float), 1e-300)
    fig.add_trace(go.Scatter(x=it, y=cost, name="V<sub>N</sub>", mode="lines+markers",
                             line=dict(color="#444", width=1.5)), 1, 2)
    decades = _decades(cost)
    fig.update_yaxes(type="log", exponentformat="power",
                     dtick=max(1, int(np.ceil(decades / 6))) if decades > 1.5 else "D2", row=1, col=2)
    last = int(it.max()) if it.size else 0
    span = max(iterations or 0, last, 6)
    fig.update_xaxes(title_text="iteration i", range=[-0.3, span + 0.3], tick0=0,
                     dtick=max(1, int(np.ceil(span / 10))))
    fig.update_yaxes(title_text="estimate", row=1, col=1)
    _layout(fig, 400, title)
    fig.update_layout(hovermode="x")
    return fig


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


def study_boxes(runs: pd.DataFrame, truth: Mapping[str, float], param_names: Sequence[str],
                group: str = "level", title: str | None = None) -> go.Figure:
    """Box plots with all points: each parameter's estimates per noise level and method.

    ``group`` is the column on the x axis (a label per noise level); the truth is a dashed line.
    """
    fig = make_subplots(rows=1, cols=len(param_names), horizontal_spacing=0.07,
                        subplot_titles=[hat(p) + (f"  (true {truth[p]:g})" if p in truth else "")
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
        fig.update_xaxes(title_text="noise level σ² and SNR", tickangle=0, row=1, col=col)
    _layout(fig, 480, title)
    fig.update_layout(boxmode="group", hovermode="closest", margin=dict(b=120),
                      legend=dict(y=-0.3))
    return fig
