"""Every plotly figure of the project, once: pure functions of core results, no streamlit.

The dashboard (through :mod:`hansen_app.figures`, :mod:`hansen_app.validation_view` and
:mod:`hansen_app.surface_view`) and the HTML report (:mod:`hansen_core.report`) draw their
figures with these functions, so a figure of the report is the dashboard's figure of the same
result: the convergence of θ[i] and V_N (Figure 6.1), α and β (6.8)-(6.9), the validation of
:func:`hansen_core.validate` and the cost surface V_N (5.7) with its overlays
(:class:`SurfaceScene`), its range rule (:func:`surface_ranges`) and its caption
(:func:`surface_caption`). The figures set no background or text colour: the dashboard takes
them from Streamlit's theme, the report from :func:`standalone`.

Layering: this is the one module of hansen_core that imports plotly (never streamlit;
``tests/test_architecture.py`` says so). Nothing imports it when ``hansen_core`` is imported —
the report imports it inside its functions —, so ``import hansen_core`` and the command line
start without plotly (0.15 s of imports here).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .estimators import METHOD_LABELS
from .model import hat
from .nonlinear import KINDS
from .surface import CostSurface, step_directions
from .youla import ALPHA_TITLE, ALPHA_TITLE_NONLINEAR

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

    from .optimizer import IdentificationResult
    from .validation import Validation

__all__ = ["signals", "alpha_beta", "nonlinearity_plot", "study_boxes", "convergence", "prediction", "pole_map",
           "projector", "standalone", "shared_ranges", "validation_figure", "validation_caption",
           "SurfaceScene", "surface_scene", "default_pair", "path_box", "surface_ranges", "gradient_arrows",
           "cost_surface_figure", "surface_caption", "PARAM_STYLE", "PROJECTOR_SCALE", "SHOWN_SAMPLES",
           "MAX_POINTS", "drawn_samples", "time_note", "OTHER_PATHS", "SURFACE_SIGMAS"]

#: Samples a time plot opens on (single steps are visible; the axis zooms out to the rest).
SHOWN_SAMPLES = 300
#: Points of a time signal a figure holds, whatever N (a figure of every sample of N = 10⁶
#: is megabytes the browser needs seconds to draw): :func:`drawn_samples`'s budget.
MAX_POINTS = 4000
#: Figure 6.1's line styles: ŵ solid, â dashed, b̂ dotted; colours for the rest.
PARAM_STYLE = {"a": ("dash", "#1f77b4"), "b": ("dot", "#d62728"), "w": ("solid", "#2ca02c")}
_PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#c7650a", "#8c564b", "#c2409a"]
#: Neutral lines (V_N, the unit circle, zero lines): mid greys that read on the light and
#: on the dark theme (the figures set no background or text colour: Streamlit's theme does).
_NEUTRAL, _FAINT = "#7f7f7f", "rgba(128,128,128,0.35)"
#: How much projector mode enlarges fonts and line widths.
PROJECTOR_SCALE = 1.5


def _style(name: str, i: int) -> tuple[str, str]:
    return PARAM_STYLE.get(name, ("solid", _PALETTE[i % len(_PALETTE)]))


#: The top margin (px) of a figure without a title: its subplot titles start below plotly's
#: toolbar (26 px at the top right), which a touch screen shows all the time.
TOP_MARGIN = 56


def _layout(fig: go.Figure, height: int, title: str | None = None) -> go.Figure:
    """Common frame: the legend below the plot, so it never covers a subplot title; the
    subplot titles below plotly's toolbar (:data:`TOP_MARGIN`); small values on an axis in
    e-notation (5e−6, not plotly's SI "5µ", nor 5×10⁻⁶, whose exponent is drawn at 70 % of
    the text size: 8 px, under the 12 px every chart text keeps)."""
    fig.update_layout(height=height, margin=dict(l=60, r=20, t=TOP_MARGIN + 24 if title else TOP_MARGIN, b=80),
                      title=title, legend=dict(orientation="h", y=-0.16, yanchor="top", x=0),
                      hovermode="x unified")
    fig.update_xaxes(exponentformat="e")
    fig.update_yaxes(exponentformat="e")
    return fig


#: Below the plot area: the tick labels and the axis title take this many px (at 12 px text),
#: a legend row 20 px; :func:`_legend_room` puts a legend under the title, not on it.
_AXIS_TITLE_PX, _LEGEND_ROW_PX = 62, 20


def _legend_below(height: float, top: float, rows: int, scale: float = 1.0, axis_px: float = _AXIS_TITLE_PX) -> dict:
    """The layout that puts the legend (up to ``rows`` rows on the narrowest screen) under
    the x axis's title of a figure ``height`` px high with a top margin ``top``: a bottom
    margin that holds it, and its place in paper units. At a fixed ``y = -0.16`` of the plot
    a legend of more than one row rose onto the title ("Re z", "iteration i" on a phone and
    in projector mode, issue 23). The rows are kept in ``meta`` for :func:`projector`."""
    title, row = axis_px * scale, _LEGEND_ROW_PX * scale
    plot = max(height - top - title - rows * row, 1.0)
    return {"margin_b": title + rows * row + 4, "meta": {"legend_rows": rows, "axis_px": axis_px},
            "legend": dict(orientation="h", x=0, yanchor="top", y=-title / plot)}


def _legend_room(fig: go.Figure, rows: int, scale: float = 1.0, axis_px: float = _AXIS_TITLE_PX) -> go.Figure:
    """:func:`_legend_below` applied to ``fig``; ``axis_px``: the room of the x axis's ticks and
    title (more for tick labels that plotly turns on a phone)."""
    return fig.update_layout(**_legend_below(fig.layout.height or 450, fig.layout.margin.t or 0, rows, scale,
                                             axis_px))


def _legend_entries(fig: go.Figure) -> int:
    """How many entries ``fig``'s legend shows (a legend group's once)."""
    groups, count = set(), 0
    for trace in fig.data:
        if trace.showlegend is False or (trace.legendgroup and trace.legendgroup in groups):
            continue
        groups.add(trace.legendgroup)
        count += 1
    return count


def projector(fig: go.Figure, scale: float = PROJECTOR_SCALE) -> go.Figure:
    """A copy of ``fig`` for a projector: fonts and line widths × ``scale``, markers a
    little larger, the figure taller to hold the larger text."""
    out = go.Figure(fig)
    font = (out.layout.font.size or 12) * scale
    out.update_layout(font_size=font, height=int((out.layout.height or 450) * (1 + (scale - 1) / 2)))
    if out.layout.margin.t is not None:  # the larger titles still below the toolbar
        out.layout.margin.t = out.layout.margin.t * scale
    if out.layout.title.text:
        out.layout.title.font.size = (out.layout.title.font.size or 17) * scale
    for ann in out.layout.annotations:
        ann.font.size = (ann.font.size or 12) * scale
    for shape in out.layout.shapes:
        if shape.line is not None:
            shape.line.width = (shape.line.width or 1) * scale
    meta = out.layout.meta if isinstance(out.layout.meta, dict) else {}
    if meta.get("legend_rows"):  # a legend under the axis title: the larger text takes more room
        _legend_room(out, meta["legend_rows"], scale, meta.get("axis_px", _AXIS_TITLE_PX))
    for trace in out.data:
        if getattr(trace, "line", None) is not None:
            trace.line.width = (trace.line.width or 2) * scale
        marker = getattr(trace, "marker", None)
        if marker is not None and "size" in marker and not isinstance(marker.size, (tuple, list)):
            marker.size = (marker.size or 6) * (1 + (scale - 1) / 2)
    return out


def standalone(fig: go.Figure) -> go.Figure:
    """A copy of ``fig`` for a page of its own (the HTML report): plotly's white template,
    where the dashboard's figures take their background and text colours from Streamlit's
    theme. Nothing else changes: the data, the axes and the legend are the dashboard's."""
    out = go.Figure(fig)
    out.update_layout(template="plotly_white")
    return out


def signals(t: np.ndarray, r: np.ndarray, u: np.ndarray, y: np.ndarray,
            v: np.ndarray | None = None, max_points: int = MAX_POINTS) -> go.Figure:
    """Reference r, plant input u, output y and (when known) the noise v over time."""
    rows = 3 if v is not None else 2
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        subplot_titles=("reference r and plant input u", "output y",
                                        "noise v = H e")[:rows])
    fig.add_trace(_trace(t, u, max_points, name="u", line=dict(width=1.2, color="#1f77b4")), 1, 1)
    fig.add_trace(_trace(t, r, max_points, name="r", line=dict(width=1, color="#c7650a", dash="dot")), 1, 1)
    fig.add_trace(_trace(t, y, max_points, name="y", line=dict(width=1.2, color="#d62728")), 2, 1)
    if v is not None:
        fig.add_trace(_trace(t, v, max_points, name="v", line=dict(width=1, color="#9467bd")), 3, 1)
    fig.update_xaxes(title_text="sample t", row=rows, col=1)
    _zoom_start(fig, t)
    return _layout(fig, 190 * rows + 90)


def drawn_samples(x: np.ndarray, max_points: int = MAX_POINTS, head: int | None = None) -> np.ndarray:
    """The indices of ``x`` a time plot draws: every sample when there are at most
    ``max_points``; else min–max decimation, the documented rule of every time figure here:

    * the first ``head`` samples (``max_points // 4``, 1000 by default: the plot opens on
      the first :data:`SHOWN_SAMPLES`) are all drawn;
    * the rest is cut into ``(max_points - head) // 2`` columns of equal length (1500, more
      than a chart has pixel columns) and each column is drawn by its smallest and its
      largest sample, in their time order.

    So the zoomed-out line covers exactly the band the record covers, every extreme of it is
    a drawn point with its true value and time (a spike is never averaged away), and a figure
    holds at most ``max_points`` points per trace. Non-finite samples are never picked as
    a column's extreme (a column of nothing else is drawn as a gap). Exports are not
    decimated: they write every sample."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n <= max_points:
        return np.arange(n)
    head, columns, width = _columns(n, max_points, head)
    rest = x[head:]
    pad = columns * width - rest.size
    finite = np.isfinite(rest)
    if finite.all():
        lo = hi = np.pad(rest, (0, pad), mode="edge").reshape(columns, width)
    else:
        lo = np.pad(np.where(finite, rest, np.inf), (0, pad), mode="edge").reshape(columns, width)
        hi = np.pad(np.where(finite, rest, -np.inf), (0, pad), mode="edge").reshape(columns, width)
    start = head + width * np.arange(columns)
    picks = np.concatenate([start + lo.argmin(axis=1), start + hi.argmax(axis=1)])
    picks = np.minimum(picks, n - 1)  # padding repeats the last sample: it stands for that sample
    return np.concatenate([np.arange(head), np.unique(picks)])  # unique sorts: time order


def _columns(n: int, max_points: int, head: int | None = None) -> tuple[int, int, int]:
    """:func:`drawn_samples`'s cut of ``n`` samples: the samples drawn whole, the number of
    columns and their length (the last columns may be short or empty, padded)."""
    head = max_points // 4 if head is None else int(head)
    columns = max(1, (max_points - head) // 2)
    return head, columns, -(-(n - head) // columns)  # ceil


def _trace(t: np.ndarray, x: np.ndarray, max_points: int, **kwargs) -> go.Scatter:
    """A line of the time signal ``x`` over ``t``, decimated by :func:`drawn_samples`."""
    x = np.asarray(x)
    idx = drawn_samples(x, max_points)
    return go.Scatter(x=np.asarray(t)[idx], y=x[idx], **kwargs)


def time_note(n: int, max_points: int = MAX_POINTS) -> str:
    """What a time plot of ``n`` samples shows, as a phrase for a caption ("Time plots …"):
    where it opens, and the decimation rule of :func:`drawn_samples` when it applies."""
    if n <= SHOWN_SAMPLES:
        return f"show all {n} samples"
    if n <= max_points:
        return f"open on the first {SHOWN_SAMPLES} samples (double-click to see all {n})"
    head, _, width = _columns(n, max_points)
    return (f"open on the first {SHOWN_SAMPLES} samples (double-click to see all {n}; after sample {head}, each "
            f"run of {width} samples is drawn by its smallest and its largest value, so every peak shows; "
            "exports keep every sample)")


def _zoom_start(fig: go.Figure, t: np.ndarray, samples: int = SHOWN_SAMPLES) -> None:
    """Open on the first samples, where single steps are visible; zoom out to see all."""
    if len(t) > samples:
        fig.update_xaxes(range=[float(t[0]), float(t[samples])])




def alpha_beta(t: np.ndarray, alpha: np.ndarray, beta: np.ndarray, max_points: int = MAX_POINTS,
               alpha_linear: np.ndarray | None = None) -> go.Figure:
    """The open-loop signals of the Youla–Kučera parameter: α (6.8) and β (6.9).

    With ``alpha_linear`` (a nonlinear controller), α is that of section 4.2 and the α a
    linear controller's factors would give, ``U_lin r1 + V_l r2``, is drawn dashed beside it:
    where they differ, the controller's nonlinearity acted (and α carries the noise)."""
    title = ALPHA_TITLE if alpha_linear is None else ALPHA_TITLE_NONLINEAR
    fig = fitted_map(t, alpha, beta, ("α", "β"), (title, "β = −N_l u + D_l y   (6.9)"), max_points)
    if alpha_linear is not None:
        fig.add_trace(_trace(t, alpha_linear, max_points, name="U_lin r1 + V_l r2 (linear C)",
                             line=dict(width=1.2, color="#1f77b4", dash="dash")), 1, 1)
    return fig


def fitted_map(t: np.ndarray, x: np.ndarray, y: np.ndarray, names: tuple[str, str],
               titles: tuple[str, str], max_points: int = MAX_POINTS) -> go.Figure:
    """The input ``x`` and the fitted signal ``y`` of the map an estimator identifies (α and
    β for the Hansen scheme, u and y for the direct method), one panel each."""
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08, subplot_titles=titles)
    fig.add_trace(_trace(t, x, max_points, name=names[0], line=dict(width=1.2, color="#c7650a")), 1, 1)
    fig.add_trace(_trace(t, y, max_points, name=names[1], line=dict(width=1.2, color="#8c564b")), 2, 1)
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
                                 marker=dict(size=5, color="#1f77b4")))
    else:
        step = np.diff(p, prepend=p[0])
        scale = max(float(np.max(np.abs(p))), 1e-300)
        moving = np.abs(step) > 1e-12 * scale
        for mask, name, color in ((moving & (step > 0), "moving up", "#2ca02c"),
                                  (moving & (step < 0), "moving down", "#d62728"),
                                  (~moving, "stuck: p held", "#1f77b4")):
            fig.add_trace(go.Scatter(x=u[mask], y=p[mask], mode="markers", name=f"{name} ({mask.sum()})",
                                     marker=dict(size=5, color=color)))
        edge = np.array([float(np.min(u)), float(np.max(u))])
        fig.add_trace(go.Scatter(x=edge, y=edge - w / 2, name="p = u − w/2", mode="lines",
                                 line=dict(dash="dash", color="#2ca02c", width=1.2)))
        fig.add_trace(go.Scatter(x=edge, y=edge + w / 2, name="p = u + w/2", mode="lines",
                                 line=dict(dash="dash", color="#d62728", width=1.2)))
    fig.update_xaxes(title_text=f"nonlinearity input u (first {k} samples)")
    fig.update_yaxes(title_text="nonlinearity output p")
    _layout(fig, 480)
    fig.update_layout(hovermode="closest")
    return _legend_room(fig, rows=5 if w is not None and k >= 2 else 1)  # five entries: one a row on a phone


def convergence(history: pd.DataFrame, param_names: Sequence[str],
                truth: Mapping[str, float] | None = None, title: str | None = None,
                iterations: int | None = None, stacked: bool = False,
                height: int | None = None) -> go.Figure:
    """Parameter estimates against the iteration (Figure 6.1) and V_N on a log axis, side
    by side, or with ``stacked`` V_N under the estimates on one iteration axis (for a
    column half the page wide, beside the estimate table); ``height`` in pixels (default
    400, stacked 310).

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
    frame = _convergence_frame(names, known, title, stacked)
    it = history["iteration"].to_numpy()
    cost = np.maximum(history["cost"].to_numpy(dtype=float), 1e-300)
    # The frame is shared (and cached): what changes is written into new dicts, never into it;
    # plotly's Figure copies the rest.
    ys = [history[n].to_numpy(dtype=float) for n in names] + [cost]
    data = [{**trace, "x": it, "y": y} for trace, y in zip(frame["data"], ys)]
    layout = dict(frame["layout"])
    if height is not None:
        layout["height"] = height
    below = _legend_below(layout["height"], layout["margin"]["t"], rows=1)  # 4 short entries: one row
    layout |= {"margin": {**layout["margin"], "b": below["margin_b"]}, "meta": below["meta"],
               "legend": {**layout.get("legend", {}), **below["legend"]}}
    decades = _decades(cost)
    if decades > 1.5:  # a tick every few decades
        layout["yaxis2"] = {**layout["yaxis2"], "dtick": max(1, int(np.ceil(decades / (3 if stacked else 6))))}
    else:  # within a decade or so: "D2" wrote a bare "5", or nothing at all (a trap's 3.37e-3 → 3.41e-3)
        ticks = _cost_ticks(cost)
        layout["yaxis2"] = {k: v for k, v in layout["yaxis2"].items() if k != "dtick"} | {
            "tickmode": "array", "tickvals": ticks, "ticktext": [_sci(v) for v in ticks]}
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
                       title: str | None, stacked: bool = False) -> dict:
    """:func:`convergence`'s figure without its numbers, built and validated by plotly:
    one trace per parameter and one of V_N, empty, with their styles; the truth lines; the
    axes. A plain dict, shared: callers copy it."""
    titles = ("parameter estimates θ[i]", "criterion V_N(θ[i])  (5.7)")
    if stacked:
        fig = make_subplots(rows=2, cols=1, row_heights=[0.62, 0.38], vertical_spacing=0.12,
                            shared_xaxes=True, subplot_titles=titles)
    else:
        fig = make_subplots(rows=1, cols=2, column_widths=[0.62, 0.38], horizontal_spacing=0.1,
                            subplot_titles=titles)
    second = dict(row=2, col=1) if stacked else dict(row=1, col=2)
    known = dict(truth)
    # the truth lines' labels on alternate sides in the order of their values, so that two
    # close values (a = 0.2, w = 0.1) do not put their labels on one another
    ranked = sorted(known, key=known.get)
    side = {n: ("top left", "top right")[k % 2] for k, n in enumerate(ranked)}
    for i, name in enumerate(names):
        dash, color = _style(name, i)
        fig.add_trace(go.Scatter(x=[], y=[], name=hat(name), mode="lines+markers",
                                 line=dict(dash=dash, color=color, width=2), marker=dict(size=5)), 1, 1)
        if name in known:
            fig.add_hline(y=known[name], line=dict(dash="dash", color=color, width=1),
                          row=1, col=1, annotation_text=f"{name} = {known[name]:g}",
                          annotation_position=side[name], annotation_font_size=12)
    fig.add_trace(go.Scatter(x=[], y=[], name="V_N", mode="lines+markers",
                             line=dict(color=_NEUTRAL, width=1.5)), **second)
    fig.update_yaxes(type="log", dtick="D2", **second)
    fig.update_xaxes(range=[-0.3, 6.3], tick0=0, dtick=1)
    fig.update_xaxes(title_text="iteration i", **(second if stacked else {}))
    fig.update_yaxes(title_text="estimate", row=1, col=1)
    _layout(fig, 310 if stacked else 400, title)
    fig.update_layout(hovermode="x")
    return go.Figure(fig.to_dict()).to_dict()  # as plotly validates a figure: no empty fields


def _cost_ticks(cost: np.ndarray) -> list[float]:
    """Three ticks (one when V_N did not change) from the smallest to the largest V_N drawn:
    the panel is 80 px high when stacked, where plotly's own ticks ran into each other."""
    v = cost[np.isfinite(cost) & (cost > 0)]
    if not v.size:
        return []
    lo, hi = float(v.min()), float(v.max())
    return [lo] if hi <= lo * 1.001 else [float(x) for x in np.geomspace(lo, hi, 3)]


def _sci(value: float) -> str:
    """``3.37e−3``: three significant digits, the axes' e-notation (a real minus sign)."""
    mantissa, exponent = f"{value:.2e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exponent)}".replace("-", "−")


def _decades(values: np.ndarray) -> float:
    v = values[values > 0]
    return float(np.log10(v.max() / v.min())) if v.size else 0.0


def prediction(t: np.ndarray, beta: np.ndarray, beta_hat: np.ndarray, eps: np.ndarray,
               max_points: int = MAX_POINTS) -> go.Figure:
    """β against the model's β(θ) (5.3) and the prediction error ε = L[β − β(θ)] (5.7)."""
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08, row_heights=[0.6, 0.4],
                        subplot_titles=("β (measured) and β(θ̂) (model)", "prediction error ε"))
    fig.add_trace(_trace(t, beta, max_points, name="β", line=dict(width=1.5, color="#8c564b")), 1, 1)
    fig.add_trace(_trace(t, beta_hat, max_points, name="β(θ̂)", line=dict(width=1.2, color="#138d9a", dash="dot")),
                  1, 1)
    fig.add_trace(_trace(t, eps, max_points, name="ε", line=dict(width=1, color="#7f7f7f")), 2, 1)
    fig.update_xaxes(title_text="sample t", row=2, col=1)
    _zoom_start(fig, t)
    return _layout(fig, 470)


_METHOD_COLOR = {"hansen-exact": "#1f77b4", "hansen-paper": "#c7650a", "direct": "#d62728"}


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
                                 jitter=0.4, pointpos=0, marker=dict(size=4),
                                 line=dict(width=1.2), fillcolor="rgba(0,0,0,0)",
                                 marker_color=_METHOD_COLOR.get(method)), 1, col)
            seen.add(method)
        if p in truth:
            fig.add_hline(y=truth[p], line=dict(dash="dash", color="#2ca02c", width=1.5), row=1, col=col)
        if y_ranges and p in y_ranges:
            fig.update_yaxes(range=list(y_ranges[p]), row=1, col=col)
    fig.update_xaxes(title_text="noise level σ² and SNR", row=1, col=(n + 1) // 2)
    for ann in fig.layout.annotations:  # the subplot titles: one size that fits three panels on a phone
        ann.font.size = 14
    _layout(fig, 480, title)
    fig.update_layout(boxmode="group", hovermode="closest")
    _legend_room(fig, rows=len(seen), axis_px=120)  # one estimator a row, the level labels turned, on a phone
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
                                 marker=dict(symbol=symbol, size=size, color=color, line=dict(width=2.5, color=color)),
                                 hovertemplate="z = %{x:.4g} %{y:+.4g}j<extra>" + name + "</extra>"))
    every = np.concatenate([np.asarray(open_loop, complex), np.asarray(closed_loop, complex), [0j]])
    reach = max(1.25, 1.1 * float(np.max(np.abs(np.concatenate([every.real, every.imag])))))
    fig.update_xaxes(title_text="Re z", range=[-reach, reach], zeroline=True, zerolinecolor=_FAINT)
    fig.update_yaxes(title_text="Im z", range=[-reach, reach], zeroline=True, zerolinecolor=_FAINT,
                     scaleanchor="x", scaleratio=1)
    _layout(fig, height)
    fig.update_layout(hovermode="closest", margin=dict(l=50, r=10, t=20))
    return _legend_room(fig, rows=3)  # one entry per row on a phone


# ------------------------------------------------------------------ validation


def _band(fig: go.Figure, lags, band, row: int, col: int, *, name: str, color: str, dash: str,
          legend: bool = False) -> None:
    """± a band: one level (a number) or one per lag (an array, drawn as steps)."""
    lags = np.asarray(lags)
    flat = np.ndim(band) == 0
    x = [lags[0], lags[-1]] if flat else lags
    y = np.array([band, band]) if flat else np.asarray(band)
    for sign in (1, -1):
        fig.add_scatter(x=x, y=sign * y, mode="lines", row=row, col=col, name=name,
                        line=dict(color=color, dash=dash, width=1, shape="linear" if flat else "hvh"),
                        showlegend=legend and sign == 1, hoverinfo="skip")


def validation_figure(v: Validation, y: np.ndarray, max_points: int = MAX_POINTS) -> go.Figure:
    """Four panels of :func:`hansen_core.validate`'s result ``v``: the autocorrelation of ε,
    its cross-correlation with the input's past (both with their 99 % bands), every test of
    the verdict as a z-value against the joint band, and the measured ``y`` against the
    re-simulated output (opened on :data:`SHOWN_SAMPLES`, decimated by :func:`drawn_samples`)."""
    x = v.input_name
    # two-line titles: on a phone's 390 px two one-line titles side by side ran into each other
    fig = make_subplots(rows=2, cols=2, horizontal_spacing=0.08, vertical_spacing=0.3, subplot_titles=(
        "autocorrelation<br>of ε", f"cross-correlation of ε<br>with the past of {x}",
        f"ε against {x}, {x}², {x}³:<br>|z| (the verdict)", f"y, re-simulated:<br>fit {v.fit_y:.0f} %"))
    fig.add_bar(x=v.lags, y=v.autocorr, row=1, col=1, name="r_ε(τ)", marker_color="#4c78a8",
                showlegend=False)
    bad = set(v.outside())
    fig.add_bar(x=v.cross_lags, y=v.crosscorr, row=1, col=2, name=f"r_ε{x}(τ)",
                marker_color=["#e45756" if int(t) in bad else "#4c78a8" for t in v.cross_lags],
                showlegend=False)
    _band(fig, v.lags, v.autocorr_band, 1, 1, name="99 % band", color="#888", dash="dash")
    _band(fig, v.cross_lags, v.crosscorr_band, 1, 2, name="99 % band per lag", color="#888", dash="dash")
    _band(fig, v.cross_lags, v.joint_band, 1, 2, name="joint 99 % band", color="#e45756", dash="dot")
    dep = v.dependence
    colors = {"linear": "#4c78a8", "quadratic": "#c7650a", "cubic": "#54a24b"}
    for i, test in enumerate(dep.tests):
        fig.add_scatter(x=dep.lags, y=np.abs(dep.correlation[i]) / dep.sigma[i], row=2, col=1,
                        mode="lines+markers", name=f"{test} test", marker=dict(size=4),
                        line=dict(color=colors.get(test, "#888"), width=1.2))
    _band(fig, dep.lags, dep.joint_z(), 2, 1, name="joint 99 % band (the verdict)", color="#e45756",
          dash="dot", legend=True)
    t = np.arange(y.size, dtype=float)
    fig.add_trace(_trace(t, y, max_points, name="y measured", line=dict(color="#888888", width=1)), 2, 2)
    fig.add_trace(_trace(t, v.y_sim, max_points, name="re-simulated", line=dict(color="#c7650a", width=1.5)),
                  2, 2)
    fig.update_xaxes(title_text="lag τ", row=1, col=1)
    fig.update_xaxes(title_text="lag τ", row=1, col=2)
    fig.update_xaxes(title_text="lag τ", row=2, col=1)
    fig.update_yaxes(title_text="|z|", rangemode="tozero", row=2, col=1)
    fig.update_xaxes(title_text="t", range=[0, min(SHOWN_SAMPLES, y.size)], row=2, col=2)
    fig.update_layout(height=620, margin=dict(l=60, r=20, t=TOP_MARGIN + 20, b=80), hovermode="closest",
                      legend=dict(orientation="h", y=-0.12, yanchor="top", x=0))
    return fig


def validation_caption(v: Validation) -> str:
    """What :func:`validation_figure`'s panels show, in Markdown (the dashboard writes it
    under the figure as it is, the report as HTML); the fits and the verdict are
    ``v.summary()``."""
    return (f"Top right: the correlation of ε with the past of {v.input_name}, dashed the 99 % band "
            "of each lag (it accounts for the fit), dotted the joint band over lags 0…M. Bottom left: "
            "every test of the verdict — the linear one of MATLAB's `resid`, and the quadratic and "
            "cubic ones of Billings & Voon that see a wrong nonlinearity — as |correlation| over its "
            "standard deviation, against the joint 99 % band of all of them.")


# ------------------------------------------------------------------ the cost surface

#: Decades of V_N the colours span below its largest value on the grid (a noise-free
#: minimum is 0: its log would swallow the scale).
DECADES = 10
#: Standard errors either side of θ̂ that the surface's "fit the path" range always shows.
SURFACE_SIGMAS = 4.0
PATH_COLOR, STEP_COLOR, TRUTH_COLOR, START_COLOR = "#ffffff", "#ff7f0e", "#d62728", "#e377c2"
#: The paths of the other starts: START_COLOR, muted, under the run's path.
OTHER_PATH_COLOR = "rgba(227, 119, 194, 0.55)"
OTHER_PATHS = "paths of the other starts (one per end point)"
ARROW_COLOR = {"exact": "#17becf", "paper": "#bcbd22"}
ARROW_LABEL = {"exact": "exact ψ", "paper": "paper's ψ (6.11)"}


@dataclass(frozen=True, eq=False)
class SurfaceScene:
    """What the cost surface draws over its grid: full θ vectors, projected on the grid's pair.

    Attributes
    ----------
    start, estimate : (p,) θ[0] of the run drawn and its end point (θ̂, or the last step of
        step mode).
    path, steps : (k, p) the iterates of the run and of step mode, or None.
    truth : (p,) the true θ, or None.
    ends : end points of the starts of a multi-start run; ``end_starts`` their first starts,
        joined to them by dotted lines where the starts kept no ``paths``.
    paths : (k_m, p) the Gauss–Newton paths of the lowest start to each other end point.
    directions : the full Gauss–Newton steps at ``start`` by gradient variant (arrows), or None
        (:func:`gradient_arrows`).
    std_errors : (p,) the standard errors of ``estimate`` (NaN where there is none), or None.
    base_label, start_label : how the figure names ``estimate`` and ``start``.
    """

    start: np.ndarray
    estimate: np.ndarray
    path: np.ndarray | None = None
    steps: np.ndarray | None = None
    truth: np.ndarray | None = None
    ends: tuple = ()
    end_starts: tuple = ()
    paths: tuple = ()
    directions: Mapping[str, np.ndarray] | None = None
    std_errors: np.ndarray | None = None
    base_label: str = "θ̂"
    start_label: str = "θ[0]"

    def with_directions(self, directions: Mapping[str, np.ndarray] | None) -> SurfaceScene:
        return dataclasses.replace(self, directions=directions)

    def points(self) -> list[np.ndarray]:
        """Every θ the figure draws: the start, θ̂, the paths, the truth, the arrows' heads, the
        end points of the starts and their first starts."""
        drawn = [self.start, self.estimate]
        drawn += [p for pts in (self.path, self.steps) if pts is not None for p in pts]
        drawn += [] if self.truth is None else [self.truth]
        drawn += [self.start + d for d in (self.directions or {}).values()]
        drawn += list(self.ends) + list(self.end_starts) + [t for p in self.paths for t in p]
        return [np.asarray(p, float) for p in drawn]


def surface_scene(names: Sequence[str], *, result: IdentificationResult | None = None, steps: Sequence = (),
                  truth: Mapping[str, float] | None = None) -> SurfaceScene | None:
    """The scene of ``result`` (its path, θ̂, std. errors and, for several starts, their end
    points and the path of the lowest run to each, :attr:`hansen_core.multistart.Minimum.path`)
    and of step mode's iteration records ``steps``; None when there is neither. ``truth`` is
    drawn when it names every parameter of ``names``."""
    path = np.array([r.theta for r in result.history], dtype=float) if result is not None else None
    walked = np.array([r.theta for r in steps], dtype=float) if len(steps) else None
    if path is None and walked is None:
        return None
    true = np.array([truth[n] for n in names], dtype=float) if truth and all(n in truth for n in names) else None
    minima = result.minima if result is not None else ()
    own = tuple(result.theta.tolist()) if result is not None else None
    se = None
    if result is not None and np.size(result.std_errors) == len(names):
        se = np.asarray(result.std_errors, dtype=float)
    return SurfaceScene(
        start=path[0] if path is not None else walked[0],
        estimate=np.asarray(result.theta, float) if result is not None else walked[-1],
        path=path, steps=walked, truth=true,
        ends=tuple(m.theta for m in minima),
        end_starts=() if any(m.path for m in minima) else tuple(m.first_start for m in minima),
        paths=tuple(np.array(m.path) for m in minima if m.path and m.theta != own),  # the run's own is `path`
        std_errors=se, base_label="θ̂" if result is not None else "last step",
        start_label="start of the lowest run" if minima else "θ[0]")


#: Every nonlinearity's parameter names (the registry's), to tell them from the linear part's.
_NONLINEARITY_PARAMETERS = frozenset(p for kind in KINDS for p in kind.parameters)


def default_pair(names: Sequence[str], fixed: Sequence[str] = ()) -> tuple[str, str]:
    """The surface's parameters when none are chosen, among the free ones while two are free:
    b̂ and ŵ for the paper's model (the gain and the backlash width trade off along a curved
    valley, and the paper's gradient differs in ŵ); the first b and the nonlinearity parameter
    for others; the first a and b for a linear model."""
    free = [n for n in names if n not in fixed]
    names = free if len(free) >= 2 else list(names)
    bs = [n for n in names if n.startswith("b")]
    nl = [n for n in names if n in _NONLINEARITY_PARAMETERS]
    if bs and nl:
        return bs[0], nl[0]
    first = names[0]
    return first, next((n for n in bs if n != first), names[1])


def path_box(points: Sequence[Sequence[float]], lower: Sequence[float], margin: float = 0.2,
             least: float = 0.02) -> tuple[tuple[float, float], ...]:
    """Per parameter ``(low, high)`` covering ``points`` with ``margin`` of the extent on
    each side (at least ``least``), not below the parameter's lower bound."""
    pts = np.asarray(points, float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = np.maximum(margin * (hi - lo), least)
    lo = np.maximum(lo - pad, np.asarray(lower, float))
    return tuple((float(a), float(b)) for a, b in zip(lo, hi + pad))


def surface_ranges(scene: SurfaceScene, pair: tuple[int, int], lower: Sequence[float], *,
                   span: float | str = "path", base: Sequence[float] | None = None,
                   sigmas: float = SURFACE_SIGMAS) -> tuple[tuple[float, float], tuple[float, float]]:
    """The plotted ranges ``((x_low, x_high), (y_low, y_high))`` of the parameters at indices
    ``pair``, the one rule of the dashboard and of the report.

    ``span="path"`` fits the drawing: every point of :meth:`SurfaceScene.points` and θ̂ ±
    ``sigmas`` standard errors (where it has them), with a margin of 20 % of the extent (at
    least 0.02) on each side (:func:`path_box`). A number ``span`` is the half-width around
    ``base`` (the point the other parameters are held at; default θ̂). Neither goes below
    the parameter's ``lower`` bound (ŵ ≥ 0).
    """
    if span == "path":
        cover = scene.points()
        if scene.std_errors is not None:
            se = np.where(np.isfinite(scene.std_errors), scene.std_errors, 0.0)
            cover += [scene.estimate - sigmas * se, scene.estimate + sigmas * se]
        box = path_box(cover, lower)
        return box[pair[0]], box[pair[1]]
    centre = scene.estimate if base is None else np.asarray(base, float)
    h = float(span)
    (x0, x1), (y0, y1) = ((max(float(centre[i]) - h, float(lower[i])), float(centre[i]) + h) for i in pair)
    return (x0, x1), (y0, y1)


def gradient_arrows(problem: Any, start: Sequence[float], fixed: Sequence[str] = ()) -> dict[str, np.ndarray] | None:
    """The surface's arrows: the full Gauss–Newton steps at ``start`` with the exact ψ and the
    paper's (6.11) (:func:`hansen_core.surface.step_directions`); None for a model without a
    nonlinearity that holds its output (a stuck backlash), where the two gradients are one, or where ``start`` has no step (outside the
    model set, or the model loop diverges)."""
    if not problem.structure.kind.holds:  # (6.11) differs only where φ holds its output
        return None
    try:
        return step_directions(problem, start, fixed)
    except ValueError:
        return None


def _project(points, ix: int, iy: int) -> tuple[list[float], list[float]]:
    pts = np.atleast_2d(np.asarray(points, float))
    return pts[:, ix].tolist(), pts[:, iy].tolist()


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


def cost_surface_figure(s: CostSurface, scene: SurfaceScene, height: int = 560) -> go.Figure:
    """Contours of log10 V_N (5.7) on the grid of ``s`` with ``scene`` over them: the other
    starts' paths (thin, one legend entry :data:`OTHER_PATHS` for all) under the run's path
    and step mode's, the end points of the starts, the two Gauss–Newton arrows at the start,
    the start, θ̂ and the truth. Grid points without V_N are left blank and counted in the
    legend."""
    names = s.param_names
    ix, iy = names.index(s.names[0]), names.index(s.names[1])
    fig = go.Figure()
    fig.add_trace(go.Contour(
        x=s.x.tolist(), y=s.y.tolist(), z=_log_cost(s), colorscale="Viridis", ncontours=28,
        connectgaps=False, line=dict(width=0.6), name="log₁₀ V_N", showscale=True,
        colorbar=dict(title=dict(text="log₁₀ V_N", side="right"), thickness=14),
        hovertemplate=f"{hat(s.names[0])} = %{{x:.4g}}<br>{hat(s.names[1])} = %{{y:.4g}}"
                      "<br>log₁₀ V<sub>N</sub> = %{z:.2f}<extra></extra>"))
    blank = {"outside the model set": int(s.outside.sum()), "model loop diverges": int(s.diverged.sum())}
    for why, count in blank.items():
        if count:
            fig.add_trace(go.Scatter(x=[None], y=[None], mode="markers", name=f"blank: {why} ({count} points)",
                                     marker=dict(symbol="square", size=12, color="rgba(0,0,0,0)",
                                                 line=dict(width=1, color="#888"))))
    for k, other in enumerate(p for p in scene.paths if len(p)):
        x, y = _project(other, ix, iy)
        fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=OTHER_PATHS, legendgroup=OTHER_PATHS,
                                 showlegend=k == 0, line=dict(color=OTHER_PATH_COLOR, width=1),
                                 hovertemplate="(%{x:.5g}, %{y:.5g})<extra>a start's path</extra>"))
    for pts, label, color in ((scene.path, "Gauss–Newton path θ[i]", PATH_COLOR),
                              (scene.steps, "step mode θ[i]", STEP_COLOR)):
        if pts is not None and len(pts):
            x, y = _project(pts, ix, iy)
            fig.add_trace(go.Scatter(x=x, y=y, mode="lines+markers", name=label,
                                     line=dict(color=color, width=2.5 if color == STEP_COLOR else 2),
                                     marker=dict(size=8, color=color, line=dict(width=1, color="#222")),
                                     text=[f"θ[{i}]" for i in range(len(x))],
                                     hovertemplate="%{text}: (%{x:.5g}, %{y:.5g})<extra></extra>"))
    if len(scene.ends) and len(scene.end_starts):
        xs: list[float | None] = []
        ys: list[float | None] = []
        for a, b in zip(scene.end_starts, scene.ends):
            (x0,), (y0,) = _project(a, ix, iy)
            (x1,), (y1,) = _project(b, ix, iy)
            xs += [x0, x1, None]
            ys += [y0, y1, None]
        fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", name="other starts: start → end (straight)",
                                 line=dict(color=START_COLOR, width=1.2, dash="dot"), hoverinfo="skip"))
    if len(scene.ends):
        _marker(fig, scene.ends, ix, iy, f"end points of the starts ({len(scene.ends)})", "triangle-up",
                START_COLOR, 11)
    if scene.directions:
        (x0,), (y0,) = _project(scene.start, ix, iy)
        for variant, d in scene.directions.items():
            (x1,), (y1,) = _project(np.asarray(scene.start, float) + d, ix, iy)
            fig.add_annotation(x=x1, y=y1, ax=x0, ay=y0, xref="x", yref="y", axref="x", ayref="y",
                               showarrow=True, arrowhead=3, arrowsize=1.4, arrowwidth=2.5,
                               arrowcolor=ARROW_COLOR[variant], text="")
            fig.add_trace(go.Scatter(x=[None], y=[None], mode="lines",
                                     name=f"Gauss–Newton step at {scene.start_label}, {ARROW_LABEL[variant]}",
                                     line=dict(color=ARROW_COLOR[variant], width=3)))
    _marker(fig, scene.start, ix, iy, scene.start_label, "circle", "#ffffff")
    _marker(fig, scene.estimate, ix, iy, scene.base_label, "star", "#ffd700", 16)
    if scene.truth is not None:
        _marker(fig, scene.truth, ix, iy, "true θ", "x", TRUTH_COLOR, 13)
    for axis, values, name in ((fig.update_xaxes, s.x, s.names[0]), (fig.update_yaxes, s.y, s.names[1])):
        pad = 0.02 * float(values[-1] - values[0])  # a marker on the edge (ŵ[0] = 0) shows whole
        axis(title_text=hat(name), range=[float(values[0]) - pad, float(values[-1]) + pad],
             showgrid=False, zeroline=False)
    others = ", ".join(f"{hat(n)} = {v:.4g}" for n, v in zip(names, s.theta) if n not in s.names)
    fig.update_layout(height=height, hovermode="closest",
                      title=dict(text=f"V_N(θ) (5.7) over ({hat(s.names[0])}, {hat(s.names[1])})"
                                      + (f", {others}" if others else ""), font=dict(size=15),
                                 # right above the plot, below the toolbar
                                 y=1, yref="paper", yanchor="bottom", pad=dict(b=8)),
                      margin=dict(l=60, r=20, t=TOP_MARGIN + 24))
    # the legend (up to seven entries, one a row on a phone) under the axis title, the figure
    # taller by its rows so that the surface keeps its size
    rows = _legend_entries(fig)
    fig.update_layout(height=height + rows * _LEGEND_ROW_PX)
    return _legend_room(fig, rows)


def surface_caption(s: CostSurface, scene: SurfaceScene, *, held_at: str, wanted: int | None = None,
                    n_samples: int | None = None, nl_index: int | None = None) -> str:
    """What :func:`cost_surface_figure` of ``s`` and ``scene`` shows, in Markdown: the grid and
    the point ``held_at`` (a label: "θ̂", "the true θ") the other parameters are held at, the
    other starts' paths, a grid coarser than the ``wanted`` one (for ``n_samples`` samples a
    point), the blank cells, and whether the two arrows part (``nl_index``: the index of the
    backlash width, whose value 0 at the start keeps them together)."""
    notes = [f"V_N on a {s.x.size} × {s.y.size} grid, the other parameters at {held_at}; θ[i] are projected "
             "on this plane, so where the others move a path need not cross the contours at right angles."]
    if scene.paths:
        notes.append(f"Thin lines: the Gauss–Newton path of the lowest start to each of the other "
                     f"{len(scene.paths)} end point(s).")
    if wanted is not None and s.x.size < wanted:
        notes.append(f"The grid is {s.x.size} × {s.y.size}, not {wanted} × {wanted}: N = {n_samples:,} "
                     "samples per point.")
    if (~s.feasible).any():
        notes.append("Blank cells have no V_N: θ is outside the model set (ŵ < 0, or C does not "
                     "stabilize the model's linear part) or the model loop diverges.")
    if scene.directions is not None:
        ix, iy = s.param_names.index(s.names[0]), s.param_names.index(s.names[1])
        d_exact, d_paper = (np.array([scene.directions[v][ix], scene.directions[v][iy]]) for v in ("exact", "paper"))
        same = np.allclose(d_exact, d_paper, rtol=1e-6, atol=1e-12)
        why = (" (at ŵ[0] = 0 the backlash never sticks; start with ŵ[0] > 0 to see them part)"
               if nl_index is not None and float(scene.start[nl_index]) == 0 else "")
        notes.append("Arrows: the full Gauss–Newton step (5.9) at the start with the exact ψ and with the "
                     "paper's (6.11)" + (f"; here they coincide{why}." if same else "."))
    return " ".join(notes)
