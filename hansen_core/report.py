"""One self-contained HTML report of an identification run (issue 14, item 6).

The report holds the settings, the estimate table with standard errors and 95 % intervals
(:func:`hansen_core.summary.parameter_table`, the table of the command line and of the
dashboard too), the status with its message and warnings, and the figures: the convergence
of θ[i] and of V_N (Figure 6.1), the signals α and β (6.8)-(6.9), the validation of
:func:`hansen_core.validate` and the cost surface V_N (5.7) over two parameters with the
Gauss–Newton path (:func:`hansen_core.surface.cost_surface`). It opens offline: plotly.js is
embedded and nothing is fetched. Each figure offers a PNG and an SVG download, drawn in the
browser by ``Plotly.downloadImage`` (a button under the figure, and the camera and an SVG
button in its modebar).

Design: the figures are the dashboard's. They come from :mod:`hansen_core.figures`, the one
figure source, which the dashboard draws with too: the same functions of the same result
give the same figure, in the report on plotly's white template
(:func:`hansen_core.figures.standalone`) where the dashboard takes Streamlit's theme. That
module imports plotly, so this one imports it inside its functions, never at ``import
hansen_core``. Each figure goes into the page as its ``Figure.to_json()``, drawn by
``Plotly.newPlot``; the JavaScript is the file the installed plotly package ships,
``plotly/package_data/plotly.min.js``, located with :func:`importlib.util.find_spec` —
which finds the package without running it — and read as text (plotly 7.2 ships plotly.js
4.1.1, about 4.8 MB; the report is that size). Without plotly installed :func:`plotly_js`
raises :class:`~hansen_core.errors.HansenError`, which the command line turns into one line
and exit code 2.

>>> from hansen_core import ExperimentSettings, coprime_factors, gauss_newton, make_problem, simulate
>>> problem = make_problem(simulate(ExperimentSettings(sigma2=5e-6)), factors=coprime_factors())
>>> page = report_html(problem, gauss_newton(problem, [0.1, 0.4, 0.0]))
>>> page.startswith("<!DOCTYPE html>"), "converged" in page
(True, True)
"""

from __future__ import annotations

import dataclasses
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
from .estimators import estimator_of
from .surface import cost_surface
from .validation import Validation, validate

__all__ = ["ReportFigure", "report_figures", "report_html", "surface_names",
           "plotly_js", "SURFACE_POINTS"]

#: Grid points per axis of the cost surface (:func:`hansen_core.surface.cost_surface`).
SURFACE_POINTS = 21

#: The status box colours: a success is green, a result to distrust red, the rest amber.
_STATUS_CLASS = {"converged": "ok", "diverged": "bad", "not_identifiable": "bad"}


@dataclass(frozen=True)
class ReportFigure:
    """One figure of the report: ``figure`` is the ``plotly.graph_objects.Figure`` of
    :mod:`hansen_core.figures` (on the white template); ``name`` is the file name of its
    downloads; ``caption`` is HTML."""

    name: str
    title: str
    caption: str
    figure: Any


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


# ------------------------------------------------------------------ the figures


def _figure_source():
    """:mod:`hansen_core.figures`, imported on first use: it imports plotly."""
    try:
        from . import figures
    except ImportError as exc:
        raise HansenError(f"the HTML report draws its figures with plotly, which cannot be imported "
                          f"({exc}): pip install plotly") from None
    return figures


def _html(markdown: str) -> str:
    """A caption of :mod:`hansen_core.figures` (plain text with `code` and V_N) as HTML."""
    text = re.sub(r"`([^`]*)`", r"<code>\1</code>", html.escape(markdown, quote=False))
    return re.sub(r"\b([A-Za-z])_(\w)\b", r"\1<sub>\2</sub>", text)


def surface_names(result: IdentificationResult, params: Sequence[str] | None) -> tuple[str, str]:
    """The two parameters of the cost surface: ``params`` checked, or by default the
    dashboard's (:func:`hansen_core.figures.default_pair` of the free parameters)."""
    names = result.param_names
    if params is None:
        params = _figure_source().default_pair(names, result.fixed)
    params = tuple(params)
    if len(params) != 2 or params[0] == params[1] or not set(params) <= set(names):
        raise HansenError(f"the cost surface needs two different parameters of {', '.join(names)}, "
                          f"got {', '.join(map(str, params)) or 'none'}")
    return params  # type: ignore[return-value]


def _surface(problem: Any, result: IdentificationResult, pair: tuple[str, str], points: int,
             truth: Mapping[str, float] | None) -> tuple[Any, str]:
    """The dashboard's cost surface of ``result`` over ``pair`` with its default range ("fit
    the path", :func:`hansen_core.figures.surface_ranges`) and the other parameters at θ̂,
    and its caption."""
    fg = _figure_source()
    structure = problem.structure
    names = structure.param_names
    scene = fg.surface_scene(names, result=result, truth=truth)
    scene = scene.with_directions(fg.gradient_arrows(problem, scene.start, result.fixed))
    bounds = fg.surface_ranges(scene, (names.index(pair[0]), names.index(pair[1])), structure.lower_bounds())
    grid = cost_surface(problem, result.theta, pair, size=points, bounds=dict(zip(pair, bounds)))
    caption = fg.surface_caption(grid, scene, held_at="θ̂", nl_index=structure.nl_index)
    return fg.cost_surface_figure(grid, scene), _html(caption)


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
    """The report's figures, in order: convergence, α/β (r, u and y for the direct method),
    the validation (left out when θ̂ has no validation) and the cost surface — each the
    dashboard's figure of ``result`` from :mod:`hansen_core.figures`, on the white template.

    ``validation`` is computed by :func:`hansen_core.validate` when not given.
    """
    if validation is None:
        validation, _ = _validated(problem, result)
    return _figures(problem, result, truth, validation, surface_params, surface_points)


def _figures(problem: Any, result: IdentificationResult, truth: Mapping[str, float] | None,
             validation: Validation | None, surface_params: Sequence[str] | None,
             surface_points: int) -> list[ReportFigure]:
    fg = _figure_source()
    hist = ", ".join(f"{hat(n)} {d}" for n, (d, _) in fg.PARAM_STYLE.items() if n in result.param_names)
    figs = [ReportFigure("convergence", "Convergence (Figure 6.1)",
                         "Parameter estimates per Gauss–Newton iteration"
                         + (f" ({html.escape(hist)})" if hist else "")
                         + " and the criterion V<sub>N</sub> on a log axis"
                         + ("; the true values as thin dashed lines." if truth else "."),
                         fg.convergence(result.to_frame(), result.param_names, truth))]
    data = problem.data
    t = np.arange(data.n, dtype=float)
    shown = f"the plots {fg.time_note(data.n)}"
    record = estimator_of(problem)
    input_title = getattr(problem, "input_title", None) or record.input_title  # α of a nonlinear C
    figs.append(ReportFigure(record.signals_key, f"The signals {record.input_name} and {record.target_name}",
                             f"{_html(input_title)} and {_html(record.target_title)}, the input and the "
                             f"fitted signal of the map the {_html(record.label)} identifies "
                             f"({_html(record.summary)}); {shown}.",
                             fg.fitted_map(t, getattr(problem, "map_input", problem.input_signal), problem.target,
                                           (record.input_name, record.target_name),
                                           (input_title, record.target_title))))
    if validation is not None:
        x = validation.input_name
        figs.append(ReportFigure("validation", f"Validation: ε against the past of {x}, and y re-simulated",
                                 _html(fg.validation_caption(validation)),
                                 fg.validation_figure(validation, data.y)))
    pair = surface_names(result, surface_params)
    surface, caption = _surface(problem, result, pair, surface_points, truth)
    figs.append(ReportFigure("cost_surface", f"The criterion over {hat(pair[0])} and {hat(pair[1])} with the "
                             "Gauss–Newton path", caption, surface))
    return [dataclasses.replace(f, figure=fg.standalone(f.figure)) for f in figs]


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
    problem : Problem (:mod:`hansen_core.estimators`)
        The problem the estimate was fitted on.
    result : IdentificationResult
    settings : mapping of a section name ("experiment", "factors", "identification", …) to a
        mapping of setting → value, shown as tables.
    truth : the true θ by name, when known (a simulation).
    validation : a :class:`~hansen_core.validation.Validation`; computed when not given.
    surface_params, surface_points : the two parameters (default: the dashboard's,
        :func:`hansen_core.figures.default_pair`, b̂ and ŵ for the paper's model) and the grid
        points per axis of the cost surface (:func:`hansen_core.surface.cost_surface`), whose
        range is the dashboard's "fit the path" (:func:`hansen_core.figures.surface_ranges`):
        everything drawn and θ̂ ± four standard errors, with a margin.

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
    payload = [{"id": f"figure-{n + 1}-{f.name}", "name": f"hansen_{f.name}",
                "figure": json.loads(f.figure.to_json())} for n, f in enumerate(figs)]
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
