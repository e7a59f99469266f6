"""One self-contained HTML report of an identification run (issue 14, item 6).

The report holds the settings, the estimate table with standard errors and 95 % intervals,
the status with its message and warnings, and the figures: the convergence of θ[i] and of
V_N (Figure 6.1), the signals α and β (6.8)-(6.9), the validation of
:func:`hansen_core.validate` and the cost surface V_N (5.7) over two parameters with the
Gauss–Newton path (:func:`hansen_core.surface.cost_surface`). It opens offline: plotly.js is embedded and nothing is fetched. Each
figure offers a PNG and an SVG download, drawn in the browser by ``Plotly.downloadImage``
(a button under the figure, and the camera and an SVG button in its modebar).

Design: the library never imports plotly (``tests/test_architecture.py``). The figures are
therefore built here as plain dicts in plotly.js's own figure format (``data`` and
``layout``, what ``Plotly.newPlot`` takes), and the JavaScript is the file the installed
plotly *Python* package ships, ``plotly/package_data/plotly.min.js``, located with
:func:`importlib.util.find_spec` — which finds the package without running it — and read
as text (plotly 7.2 ships plotly.js 4.1.1, about 4.8 MB; the report is that size). Without
plotly installed :func:`plotly_js` raises :class:`~hansen_core.errors.HansenError`, which the
command line turns into one line and exit code 2. The same dicts would serve
``plotly.graph_objects.Figure(fig)`` in the dashboard.

>>> from hansen_core import ExperimentSettings, coprime_factors, gauss_newton, make_problem, simulate
>>> problem = make_problem(simulate(ExperimentSettings(sigma2=5e-6)), factors=coprime_factors())
>>> page = report_html(problem, gauss_newton(problem, [0.1, 0.4, 0.0]))
>>> page.startswith("<!DOCTYPE html>"), "converged" in page
(True, True)
"""

from __future__ import annotations

import datetime as _dt
import html
import importlib.util
import json
import math
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import HansenError
from .model import hat
from .optimizer import IdentificationResult
from .summary import parameter_table, shows_bias
from .problems import HansenProblem
from .surface import cost_surface
from .validation import Validation, validate

__all__ = ["ReportFigure", "report_figures", "report_html", "surface_names",
           "plotly_js", "SHOWN_SAMPLES", "SURFACE_POINTS"]

#: Samples the time plots open on (the axis zooms out to the rest).
SHOWN_SAMPLES = 300
#: Samples of a time signal written into the file (a larger N would make it megabytes).
MAX_SAMPLES = 5000
#: Grid points per axis of the cost surface (:func:`hansen_core.surface.cost_surface`).
SURFACE_POINTS = 21

#: Figure 6.1's line styles: ŵ solid, â dashed, b̂ dotted; colours for the rest.
_STYLE = {"a": ("dash", "#1f77b4"), "b": ("dot", "#d62728"), "w": ("solid", "#2ca02c")}
_PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"]
#: The status box colours: a success is green, a result to distrust red, the rest amber.
_STATUS_CLASS = {"converged": "ok", "diverged": "bad", "not_identifiable": "bad"}


@dataclass(frozen=True)
class ReportFigure:
    """One figure of the report: ``figure`` is ``{"data": [...], "layout": {...}}`` in
    plotly.js's format; ``name`` is the file name of its downloads."""

    name: str
    title: str
    caption: str
    figure: dict[str, Any]


# ------------------------------------------------------------------ plotly.js


@lru_cache(maxsize=1)
def plotly_js() -> tuple[str, str]:
    """The plotly.js bundle shipped by the installed plotly package and its version.

    Raises
    ------
    HansenError
        plotly is not installed, or its package holds no ``package_data/plotly.min.js``.
    """
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        raise HansenError("the HTML report embeds plotly.js from the plotly package, which is not "
                          "installed: pip install plotly")
    for folder in spec.submodule_search_locations:
        path = Path(folder) / "package_data" / "plotly.min.js"
        if path.is_file():
            text = path.read_text(encoding="utf-8")
            found = re.search(r"plotly\.js v(\d[\w.\-]*)", text[:500])
            # The bundle sits inside <script>: a literal "</script" would end it early.
            return text.replace("</script", "<\\/script"), found.group(1) if found else "unknown"
    raise HansenError(f"plotly is installed but ships no package_data/plotly.min.js "
                      f"(in {', '.join(spec.submodule_search_locations)}): reinstall plotly")


# ------------------------------------------------------------------ figure helpers


def _style(name: str, i: int) -> tuple[str, str]:
    return _STYLE.get(name, ("solid", _PALETTE[i % len(_PALETTE)]))


def _values(x: Any) -> list[Any]:
    """A JSON array: floats, with None (a gap) where a value is not finite."""
    arr = np.asarray(x, dtype=float).ravel()
    return [float(v) if math.isfinite(v) else None for v in arr.tolist()]


def _title(text: str, x: float, y: float = 1.0) -> dict[str, Any]:
    return dict(text=text, x=x, y=y, xref="paper", yref="paper", xanchor="center", yanchor="bottom",
                showarrow=False, font=dict(size=14))


def _layout(height: int, **extra: Any) -> dict[str, Any]:
    """The common frame: white template, the legend below the plot."""
    frame = dict(height=height, margin=dict(l=64, r=24, t=48, b=72), plot_bgcolor="#fff",
                 paper_bgcolor="#fff", font=dict(family="Helvetica, Arial, sans-serif", size=13),
                 legend=dict(orientation="h", y=-0.2, yanchor="top", x=0), hovermode="closest")
    return {**frame, **extra}


def _axis(title: str, **extra: Any) -> dict[str, Any]:
    return dict(title=dict(text=title), showline=True, linecolor="#444", mirror=True, ticks="outside",
                gridcolor="#e5e5e5", zeroline=False, **extra)


def _hline(y: float, xref: str, yref: str, color: str, dash: str = "dash") -> dict[str, Any]:
    return dict(type="line", xref=f"{xref} domain", x0=0, x1=1, yref=yref, y0=y, y1=y,
                line=dict(color=color, dash=dash, width=1))


# ------------------------------------------------------------------ the figures


def _convergence(result: IdentificationResult, truth: Mapping[str, float] | None) -> dict[str, Any]:
    """θ[i] per iteration (Figure 6.1: ŵ solid, â dashed, b̂ dotted) and V_N on a log axis."""
    it = [r.iteration for r in result.history]
    thetas = np.array([r.theta for r in result.history], dtype=float).reshape(len(it), -1)
    data, shapes = [], []
    for i, name in enumerate(result.param_names):
        dash, color = _style(name, i)
        data.append(dict(type="scatter", x=it, y=_values(thetas[:, i]), name=hat(name), mode="lines+markers",
                         line=dict(dash=dash, color=color, width=2), marker=dict(size=5),
                         xaxis="x", yaxis="y"))
        if truth and name in truth:
            shapes.append(_hline(float(truth[name]), "x", "y", color))
    cost = [max(float(r.cost), 1e-300) if math.isfinite(r.cost) else None for r in result.history]
    data.append(dict(type="scatter", x=it, y=cost, name="V<sub>N</sub>", mode="lines+markers",
                     line=dict(color="#444", width=1.5), xaxis="x2", yaxis="y2"))
    span = max(it[-1] if it else 0, 6)
    xr = dict(range=[-0.3, span + 0.3], tick0=0, dtick=max(1, math.ceil(span / 10)))
    return dict(data=data, layout=_layout(
        400, shapes=shapes, hovermode="x",
        xaxis=_axis("iteration i", domain=[0, 0.58], anchor="y", **xr),
        yaxis=_axis("estimate", anchor="x"),
        xaxis2=_axis("iteration i", domain=[0.7, 1], anchor="y2", **xr),
        yaxis2=_axis("V<sub>N</sub>", anchor="x2", type="log", exponentformat="power"),
        annotations=[_title("parameter estimates θ[i]" + ("  (true: thin dashed)" if shapes else ""), 0.29),
                     _title("criterion V<sub>N</sub>(θ[i])  (5.7)", 0.85)]))


def _two_signals(t: np.ndarray, first: np.ndarray, second: np.ndarray,
                 names: tuple[str, str], titles: tuple[str, str]) -> dict[str, Any]:
    """Two signals over time, one panel each, sharing the time axis, opened on the first
    :data:`SHOWN_SAMPLES` samples."""
    k = min(t.size, MAX_SAMPLES)
    shown = [float(t[0]), float(t[min(SHOWN_SAMPLES, k - 1)])] if k else [0, 1]
    data = [dict(type="scatter", x=_values(t[:k]), y=_values(first[:k]), name=names[0],
                 line=dict(width=1.2, color="#ff7f0e"), xaxis="x", yaxis="y"),
            dict(type="scatter", x=_values(t[:k]), y=_values(second[:k]), name=names[1],
                 line=dict(width=1.2, color="#8c564b"), xaxis="x2", yaxis="y2")]
    return dict(data=data, layout=_layout(
        460, hovermode="x unified",
        xaxis=_axis("", anchor="y", matches="x2", showticklabels=False, range=shown),
        yaxis=_axis(names[0], domain=[0.56, 1], anchor="x"),
        xaxis2=_axis("sample t", anchor="y2", range=shown),
        yaxis2=_axis(names[1], domain=[0, 0.44], anchor="x2"),
        annotations=[_title(titles[0], 0.5, 1.0), _title(titles[1], 0.5, 0.44)]))


def _band_lines(lags: np.ndarray, band, name: str, color: str, dash: str) -> list[dict[str, Any]]:
    """± the band: one level over all lags (a number), or one per lag (an array, as steps)."""
    if np.ndim(band) == 0:
        x, y = [float(lags[0]), float(lags[-1])], [float(band)] * 2
        shape = "linear"
    else:
        x, y, shape = [float(t) for t in lags], [float(b) for b in band], "hvh"
    return [dict(type="scatter", x=x, y=[s * b for b in y], mode="lines", name=name, showlegend=s > 0,
                 line=dict(color=color, dash=dash, width=1, shape=shape), hoverinfo="skip") for s in (1, -1)]


def _autocorr(v: Validation) -> dict[str, Any]:
    data = [dict(type="bar", x=v.lags.tolist(), y=_values(v.autocorr), name="r<sub>ε</sub>(τ)",
                 marker=dict(color="#4c78a8"))]
    data += _band_lines(v.lags, v.autocorr_band, "99 % band", "#888", "dash")
    return dict(data=data, layout=_layout(340, xaxis=_axis("lag τ"), yaxis=_axis("normalized")))


def _crosscorr(v: Validation) -> dict[str, Any]:
    bad = set(v.outside())
    outside = [int(t) in bad for t in v.cross_lags]
    data = [dict(type="bar", x=v.cross_lags.tolist(), y=_values(v.crosscorr),
                 name=f"r<sub>ε{v.input_name}</sub>(τ)",
                 marker=dict(color=["#e45756" if o else "#4c78a8" for o in outside]))]
    data += _band_lines(v.cross_lags, v.crosscorr_band, "99 % band per lag", "#888", "dash")
    data += _band_lines(v.cross_lags, v.joint_band, "joint 99 % band (the verdict)", "#e45756", "dot")
    return dict(data=data, layout=_layout(340, xaxis=_axis("lag τ"), yaxis=_axis("normalized")))


def _dependence(v: Validation) -> dict[str, Any]:
    dep = v.dependence
    colors = {"linear": "#4c78a8", "quadratic": "#f58518", "cubic": "#54a24b"}
    data = [dict(type="scatter", mode="lines+markers", x=dep.lags.tolist(),
                 y=_values(np.abs(dep.correlation[i]) / dep.sigma[i]), name=f"{t}",
                 line=dict(color=colors.get(t, "#888"), width=1.5)) for i, t in enumerate(dep.tests)]
    data += _band_lines(dep.lags, dep.joint_z(), "joint 99 % band (the verdict)", "#e45756", "dot")[:1]
    return dict(data=data, layout=_layout(340, xaxis=_axis("lag τ"), yaxis=_axis("|z|")))


def _output(v: Validation, y: np.ndarray) -> dict[str, Any]:
    k = min(y.size, MAX_SAMPLES)
    t = np.arange(k)
    data = [dict(type="scatter", x=t.tolist(), y=_values(y[:k]), name="y measured",
                 line=dict(color="#555", width=1.5)),
            dict(type="scatter", x=t.tolist(), y=_values(v.y_sim[:k]), name="y re-simulated",
                 line=dict(color="#f58518", width=1.5, dash="dot"))]
    return dict(data=data, layout=_layout(
        340, hovermode="x unified", xaxis=_axis("sample t", range=[0, min(SHOWN_SAMPLES, max(k - 1, 1))]),
        yaxis=_axis("y")))


# ------------------------------------------------------------------ the cost surface


def surface_names(result: IdentificationResult, params: Sequence[str] | None) -> tuple[str, str]:
    """The two parameters of the cost surface: ``params`` checked, or by default the first
    two free ones."""
    names = result.param_names
    if params is None:
        free = [n for n in names if n not in result.fixed]
        params = (free + [n for n in names if n not in free])[:2]
    params = tuple(params)
    if len(params) != 2 or params[0] == params[1] or not set(params) <= set(names):
        raise HansenError(f"the cost surface needs two different parameters of {', '.join(names)}, "
                          f"got {', '.join(map(str, params)) or 'none'}")
    return params  # type: ignore[return-value]


def _surface_axis(k: int, result: IdentificationResult,
                  truth: Mapping[str, float] | None) -> tuple[float, float]:
    """The range of parameter ``k`` on the cost surface: the Gauss–Newton path, θ̂ and the
    truth, with a margin of at least four standard errors."""
    name = result.param_names[k]
    seen = [r.theta[k] for r in result.history] + [float(result.theta[k])]
    if truth and name in truth:
        seen.append(float(truth[name]))
    lo, hi = min(seen), max(seen)
    se = float(result.std_errors[k]) if k < result.std_errors.size else math.nan
    pad = max(0.15 * (hi - lo), 4 * se if math.isfinite(se) else 0.0, 0.02 * max(1.0, abs(hi)))
    return lo - pad, hi + pad


def _surface(problem: Any, result: IdentificationResult, params: Sequence[str] | None,
             points: int, truth: Mapping[str, float] | None) -> tuple[dict[str, Any], str]:
    names = surface_names(result, params)
    i, j = (result.param_names.index(n) for n in names)
    grid = cost_surface(problem, result.theta, names, size=points, bounds={
        names[0]: _surface_axis(i, result, truth), names[1]: _surface_axis(j, result, truth)})
    x, y = grid.x, grid.y
    positive = np.where(grid.feasible & (grid.cost > 0), grid.cost, np.nan)
    z = np.log10(positive)
    data = [dict(type="contour", x=_values(x), y=_values(y), z=[_values(r) for r in z],
                 colorscale="Viridis", ncontours=24, connectgaps=False, name="log₁₀ V<sub>N</sub>",
                 colorbar=dict(title=dict(text="log₁₀ V<sub>N</sub>"), thickness=12),
                 hovertemplate=f"{hat(names[0])} = %{{x:.4g}}<br>{hat(names[1])} = %{{y:.4g}}"
                               "<br>log₁₀ V<sub>N</sub> = %{z:.3f}<extra></extra>"),
            dict(type="scatter", x=[r.theta[i] for r in result.history],
                 y=[r.theta[j] for r in result.history], mode="lines+markers+text",
                 text=[str(r.iteration) for r in result.history], textposition="top right",
                 textfont=dict(color="#fff", size=11), name="Gauss–Newton path θ[i]",
                 line=dict(color="#fff", width=2), marker=dict(color="#fff", size=7,
                                                               line=dict(color="#000", width=1))),
            dict(type="scatter", x=[float(result.theta[i])], y=[float(result.theta[j])], mode="markers",
                 name="estimate θ̂", marker=dict(symbol="star", size=15, color="#ff7f0e",
                                                 line=dict(color="#000", width=1)))]
    if truth and all(n in truth for n in names):
        data.append(dict(type="scatter", x=[float(truth[names[0]])], y=[float(truth[names[1]])],
                         mode="markers", name="true θ",
                         marker=dict(symbol="x", size=12, color="#d62728", line=dict(width=1))))
    fixed = [f"{n} = {v:.4g}" for k, (n, v) in enumerate(zip(result.param_names, result.theta))
             if k not in (i, j)]
    dropped = int((~grid.feasible).sum())
    caption = (f"V<sub>N</sub> (5.7) on a {x.size} × {y.size} grid of {html.escape(names[0])} and "
               f"{html.escape(names[1])}" + (f", {html.escape(', '.join(fixed))} at the estimate" if fixed else "")
               + "; contours of log₁₀ V<sub>N</sub>, the Gauss–Newton path numbered by iteration."
               + (f" {dropped} grid point(s) outside the model set are left blank." if dropped else ""))
    layout = _layout(520, xaxis=_axis(hat(names[0])), yaxis=_axis(hat(names[1])))
    layout["legend"] = dict(orientation="h", y=-0.16, yanchor="top", x=0)
    return dict(data=data, layout=layout), caption


# ------------------------------------------------------------------ assembling


def _validated(problem: Any, result: IdentificationResult) -> tuple[Validation | None, str | None]:
    """:func:`hansen_core.validate` of ``result``, or why there is none (the model loop
    diverges at θ̂)."""
    try:
        return validate(problem, result), None
    except HansenError as exc:
        return None, str(exc)


def report_figures(problem: Any, result: IdentificationResult, *,
                   truth: Mapping[str, float] | None = None,
                   validation: Validation | None = None,
                   surface_params: Sequence[str] | None = None,
                   surface_points: int = SURFACE_POINTS) -> list[ReportFigure]:
    """The report's figures, in order: convergence, α/β (u/y for the direct method), the
    three validation plots (left out when θ̂ has no validation) and the cost surface.

    ``validation`` is computed by :func:`hansen_core.validate` when not given.
    """
    if validation is None:
        validation, _ = _validated(problem, result)
    return _figures(problem, result, truth, validation, surface_params, surface_points)


def _figures(problem: Any, result: IdentificationResult, truth: Mapping[str, float] | None,
             validation: Validation | None, surface_params: Sequence[str] | None,
             surface_points: int) -> list[ReportFigure]:
    hist = ", ".join(f"{hat(n)} {d}" for n, (d, _) in _STYLE.items() if n in result.param_names)
    figs = [ReportFigure("convergence", "Convergence (Figure 6.1)",
                         "Parameter estimates per Gauss–Newton iteration"
                         + (f" ({html.escape(hist)})" if hist else "")
                         + " and the criterion V<sub>N</sub> on a log axis.",
                         _convergence(result, truth))]
    data = problem.data
    t = np.arange(data.n, dtype=float)
    more = f", up to {MAX_SAMPLES}" if data.n > MAX_SAMPLES else ""
    if isinstance(problem, HansenProblem):
        figs.append(ReportFigure("alpha_beta", "The signals α and β",
                                 "α = U<sub>l</sub> r1 + V<sub>l</sub> r2 (6.8) and β = −N<sub>l</sub> u + "
                                 "D<sub>l</sub> y (6.9), the input and output of the map the scheme "
                                 f"identifies; the first {SHOWN_SAMPLES} samples (zoom out for more{more}).",
                                 _two_signals(t, problem.alpha, problem.beta, ("α", "β"),
                                              ("α = U<sub>l</sub> r1 + V<sub>l</sub> r2   (6.8)",
                                               "β = −N<sub>l</sub> u + D<sub>l</sub> y   (6.9)"))))
    else:
        figs.append(ReportFigure("u_y", "The signals u and y",
                                 "The direct method fits y from u, ignoring the feedback; the first "
                                 f"{SHOWN_SAMPLES} samples (zoom out for more{more}).",
                                 _two_signals(t, data.u, data.y, ("u", "y"),
                                              ("plant input u", "plant output y"))))
    if validation is not None:
        x = validation.input_name
        figs += [ReportFigure("autocorrelation", "Validation: autocorrelation of ε",
                              "r<sub>ε</sub>(τ)/r<sub>ε</sub>(0) with its 99 % band. In the Hansen scheme "
                              "ε is the noise filtered by D<sub>l</sub>, so it need not be white.",
                              _autocorr(validation)),
                 ReportFigure("crosscorrelation", f"Validation: cross-correlation of ε with the past of {x}",
                              f"The linear test: a right model leaves ε independent of the past of {x} "
                              "(ε<sub>t</sub> against " + x + "<sub>t−τ</sub>). Dashed: the 99 % band of each lag "
                              "(it accounts for the fit); dotted: the joint band over lags 0…M (red bars "
                              "leave it).", _crosscorr(validation)),
                 ReportFigure("nonlinear_tests", f"Validation: ε against {x}, {x}² and {x}³",
                              "Every test of the verdict as a z-value (the correlation over its standard "
                              "deviation if ε were independent of the input): linear, quadratic (an even "
                              "nonlinearity the model misses) and cubic (an odd one). Dotted: the joint 99 % "
                              "band of all of them, on which the verdict is taken.", _dependence(validation)),
                 ReportFigure("output", "Validation: y re-simulated",
                              "The measured y against the identified loop re-simulated without noise: "
                              f"fit {validation.fit_y:.1f} %.", _output(validation, data.y))]
    surface, caption = _surface(problem, result, surface_params, surface_points, truth)
    names = " and ".join(hat(n) for n in surface_names(result, surface_params))
    figs.append(ReportFigure("cost_surface", f"The criterion over {names} with the Gauss–Newton path",
                            caption, surface))
    return figs


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else "—"
    if isinstance(v, (list, tuple)):
        return " ".join(_fmt(x) for x in v) if v else "—"
    if v is None or v == "":
        return "—"
    return str(v)


def _settings_html(settings: Mapping[str, Any]) -> str:
    parts = []
    for section, values in settings.items():
        if isinstance(values, Mapping):
            rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(_fmt(v))}</td></tr>"
                           for k, v in values.items())
            parts.append(f"<div class='settings'><h3>{html.escape(str(section))}</h3>"
                         f"<table>{rows}</table></div>")
        else:
            parts.append(f"<p><b>{html.escape(str(section))}</b>: {html.escape(_fmt(values))}</p>")
    return "<div class='settings-grid'>" + "".join(parts) + "</div>"


def _estimate_table(result: IdentificationResult, truth: Mapping[str, float] | None) -> str:
    """Estimate, std.err, the estimated bias and the 95 % interval (:func:`~hansen_core.summary.parameter_table`);
    "—" with the reason where there is none; what the interval is worth under the table."""
    rows = parameter_table(result, truth)
    biased = shows_bias(rows)
    has_truth = any(r.true is not None for r in rows)
    head = (["parameter", "estimate", "std. error"] + (["bias"] if biased else []) + ["95 % interval"]
            + (["true", "error"] if has_truth else []))
    body = []
    for r in rows:
        if r.interval is not None:
            lo, hi = r.interval
            cells = [f"{r.estimate:.6g}", f"{r.std_error:.3g}"]
            cells += [f"{r.bias:.3g}" if r.bias is not None else "—"] if biased else []
            cells += [f"[{lo:.6g}, {hi:.6g}]"]
        else:
            cells = [f"{r.estimate:.6g}", f"— <span class='why'>({html.escape(r.note)})</span>"]
            cells += ["—"] if biased else []
            cells += ["—"]
        if has_truth:
            cells += [f"{r.true:.6g}", f"{r.error:.3e}"] if r.true is not None else ["—", "—"]
        body.append(f"<tr><th>{html.escape(r.label)}</th>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    header = "".join(f"<th>{h}</th>" for h in head)
    note = (f"<p class='caption' id='interval-note'>Intervals: {html.escape(result.interval_note)}.</p>"
            if result.interval_note else "")
    return (f"<table class='estimate' id='estimate'><thead><tr>{header}</tr></thead>"
            f"<tbody>{''.join(body)}</tbody></table>{note}")


def _minima_table(result: IdentificationResult) -> str:
    if not result.minima:
        return ""
    head = "".join(f"<th>{html.escape(hat(n))}</th>" for n in result.param_names)
    rows = "".join("<tr><td>" + f"{m.cost:.6g}</td>" + "".join(f"<td>{x:.6g}</td>" for x in m.theta)
                   + f"<td>{html.escape(m.status)}</td><td>{m.count}</td></tr>" for m in result.minima)
    return ("<h3>End points of the starts (lowest V<sub>N</sub> first)</h3><table class='minima'>"
            f"<thead><tr><th>V<sub>N</sub></th>{head}<th>status</th><th>starts</th></tr></thead>"
            f"<tbody>{rows}</tbody></table>")


def _status_html(result: IdentificationResult) -> str:
    cls = "ok" if result.success else _STATUS_CLASS.get(result.status, "warn")
    if cls == "ok" and not result.success:  # never green without a success
        cls = "warn"
    box = (f"<div class='status {cls}' id='status'><b>{html.escape(result.status)}</b> — "
           f"{html.escape(result.message)}<br>after {result.n_iter} iteration(s) and {result.nfev} "
           f"predictor runs; V<sub>N</sub> = {result.cost:.6g}</div>")
    return box + "".join(f"<div class='status warn warning'>warning: {html.escape(w)}</div>"
                         for w in result.warnings)


_CSS = """
body{font-family:Helvetica,Arial,sans-serif;max-width:1180px;margin:24px auto;padding:0 16px;color:#222}
h1{font-size:1.6em;margin-bottom:4px}h2{margin-top:32px;border-bottom:1px solid #ddd;padding-bottom:4px}
table{border-collapse:collapse;margin:8px 0}th,td{border:1px solid #ddd;padding:4px 10px;text-align:left}
table.estimate td,table.minima td{font-variant-numeric:tabular-nums;text-align:right}
.why{color:#666;font-size:.9em}.caption{color:#444;margin:4px 0 8px}
.settings-grid{display:flex;flex-wrap:wrap;gap:16px}.settings h3{margin:8px 0 4px;font-size:1.05em}
.status{padding:10px 14px;border-radius:6px;margin:8px 0;border:1px solid}
.ok{background:#e6f4ea;border-color:#34a853}.warn{background:#fff4e5;border-color:#f9ab00}
.bad{background:#fce8e6;border-color:#d93025}
.figure{margin:24px 0}.downloads button{margin-right:8px;padding:4px 12px;cursor:pointer}
footer{margin-top:40px;color:#777;font-size:.85em}
"""

_SCRIPT = """
(function () {
  var figures = JSON.parse(document.getElementById("report-figures").textContent);
  function download(gd, format, name) {
    return Plotly.downloadImage(gd, {format: format, filename: name, scale: format === "png" ? 2 : 1});
  }
  figures.forEach(function (f) {
    var gd = document.getElementById(f.id);
    Plotly.newPlot(gd, f.figure.data, f.figure.layout, {
      responsive: true, displaylogo: false,
      toImageButtonOptions: {format: "png", filename: f.name, scale: 2},
      modeBarButtonsToAdd: [{name: "downloadSvg", title: "Download plot as SVG",
                             icon: Plotly.Icons.disk, click: function (g) { download(g, "svg", f.name); }}]
    });
  });
  document.querySelectorAll("button[data-format]").forEach(function (b) {
    b.addEventListener("click", function () {
      download(document.getElementById(b.dataset.figure), b.dataset.format, b.dataset.name);
    });
  });
})();
"""


def _json_script(value: Any) -> str:
    # Inside <script>, "</" must not appear; "\\u003c" is the same string to JSON.parse.
    return json.dumps(value, allow_nan=False, ensure_ascii=False).replace("<", "\\u003c")


def report_html(problem: Any, result: IdentificationResult, settings: Mapping[str, Any] | None = None,
                *, truth: Mapping[str, float] | None = None, validation: Validation | None = None,
                surface_params: Sequence[str] | None = None, surface_points: int = SURFACE_POINTS,
                title: str = "Hansen scheme: identification report") -> str:
    """One self-contained HTML page of ``result`` on ``problem`` (see the module docstring).

    Parameters
    ----------
    problem : HansenProblem or DirectProblem
        The problem the estimate was fitted on.
    result : IdentificationResult
    settings : mapping of a section name ("experiment", "factors", "identification", …) to a
        mapping of setting → value, shown as tables.
    truth : the true θ by name, when known (a simulation).
    validation : a :class:`~hansen_core.validation.Validation`; computed when not given.
    surface_params, surface_points : the two parameters (default: the first two free ones)
        and the grid points per axis of the cost surface
        (:func:`hansen_core.surface.cost_surface`), which spans the Gauss–Newton path, θ̂ and
        ``truth`` with a margin of four standard errors.

    Raises
    ------
    HansenError
        plotly is not installed (:func:`plotly_js`), or ``surface_params`` are not two
        parameters of the model.
    """
    js, js_version = plotly_js()
    missing = None
    if validation is None:
        validation, missing = _validated(problem, result)
    figs = _figures(problem, result, truth, validation, surface_params, surface_points)
    sections = []
    for n, f in enumerate(figs):
        fid = f"figure-{n + 1}-{f.name}"
        sections.append(
            f"<section class='figure'><h3>{html.escape(f.title)}</h3><p class='caption'>{f.caption}</p>"
            f"<div id='{fid}' class='plot'></div><div class='downloads'>"
            + "".join(f"<button type='button' data-figure='{fid}' data-format='{fmt}' "
                      f"data-name='hansen_{f.name}'>Download {fmt.upper()}</button>" for fmt in ("png", "svg"))
            + "</div></section>")
    payload = [{"id": f"figure-{n + 1}-{f.name}", "name": f"hansen_{f.name}", "figure": f.figure}
               for n, f in enumerate(figs)]
    if validation is not None:
        summary = "".join(f"<li>{html.escape(line)}</li>" for line in validation.summary().splitlines())
        verdict = (f"<div class='status {'ok' if validation.adequate else 'warn'}'>"
                   f"<ul>{summary}</ul></div>")
    else:
        verdict = f"<div class='status bad'>No validation: {html.escape(missing or '')}</div>"
    model = problem.structure.describe(result.theta)
    stamp = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    body = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title><style>{_CSS}</style>
<script>window.PlotlyConfig = {{MathJaxConfig: "local"}};</script>
<script>{js}</script>
</head><body>
<h1>{html.escape(title)}</h1>
<p>Identified model P(θ̂) = {html.escape(model)}; {problem.data.n} samples.</p>
<h2>Result</h2>
{_status_html(result)}
{_estimate_table(result, truth)}
<p class='caption'>Standard errors and the 95 % intervals θ̂ ± 1.96 σ̂ from the sandwich covariance,
which holds for the coloured ε of the scheme. "—" where there is none, with the reason.</p>
{_minima_table(result)}
<h2>Settings</h2>
{_settings_html(settings or {})}
<h2>Figures</h2>
<p class='caption'>Each figure downloads as PNG or SVG (the buttons below it, or its toolbar).</p>
{"".join(sections[:2])}
<h2>Validation</h2>
{verdict}
{"".join(sections[2:-1])}
<h2>Cost surface</h2>
{sections[-1]}
<footer>hansen_core · plotly.js {html.escape(js_version)} embedded
(works offline) · written {html.escape(stamp)}</footer>
<script type="application/json" id="report-figures">{_json_script(payload)}</script>
<script>{_SCRIPT}</script>
</body></html>
"""
    return body
