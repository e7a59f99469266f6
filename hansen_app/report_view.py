"""The HTML report of an identification run as a download button (issue 14, item 6).

The report is :func:`hansen_core.report.report_html`: one self-contained file (plotly.js
embedded, nothing fetched) with the settings, the estimates with standard errors and 95 %
intervals, the status and warnings, and the convergence, α/β, validation and cost-surface
figures — the dashboard's own, from :mod:`hansen_core.figures` —, each downloadable as PNG
and SVG in the browser.

The file is about 5 MB and takes a few hundred predictor runs (the cost surface), so it is
built on click, not on every rerun: ``st.download_button(data=...)`` takes a callable with
no arguments in Streamlit 1.68 and runs it, in a thread of its own, when the button is
pressed (see :mod:`hansen_app.downloads`). The button holds a *recipe* for the problem,
not the problem: Streamlit keeps the callable for as long as the session lives (also a
disconnected one, for ``server.disconnectedSessionTTL``), and a problem's predictor holds
work arrays of about 110 bytes per sample (110 MB at N = 10⁶). On the Identification page::

    recipe = report_view.problem_recipe(settings.ident, compute.weakly(prepared))
    report_view.report_button(recipe, saved["result"], report_view.sections(settings),
                              key="ident", truth=saved["truth"])

The recipe is made here, not in the page: a function defined in a page script holds the
page's globals (``__globals__``), and with them the page's problem and experiment, for as
long as Streamlit keeps the button's callable. A soak (benchmarks/soak.py) found about
100 MB per closed Identification session held that way until Streamlit dropped it.
"""

from __future__ import annotations

import html
from typing import Any, Callable, Mapping

import streamlit as st

from hansen_core import HansenError, IdentificationResult
from hansen_core.report import report_html

__all__ = ["report_button", "report_data", "problem_recipe", "sections"]


def sections(settings: Any) -> dict[str, dict[str, Any]]:
    """The report's settings tables from the dashboard's :class:`~hansen_app.settings.Settings`:
    the experiment, the factors and the identification, under their URL parameter names."""
    return {"experiment": settings.experiment.to_dict(), "factors": settings.factors.to_dict(),
            "identification": settings.ident.to_dict()}


def problem_recipe(ident: Any, get: Callable[[], Any]) -> Callable[[], Any]:
    """``make_problem`` for :func:`report_button`: the problem of the identification settings
    ``ident`` (a :class:`~hansen_app.settings.IdentSpec`) on the experiment ``get()`` returns
    (:func:`hansen_app.compute.weakly`), built when it is called."""
    def make_problem() -> Any:
        prepared = get()
        return ident.problem(prepared.data, prepared.factors)
    return make_problem


def report_data(make_problem: Callable[[], Any], result: IdentificationResult,
                settings: Mapping[str, Any], truth: Mapping[str, float] | None = None) -> Callable[[], str]:
    """A callable that builds the problem ``result`` was fitted on with ``make_problem()``
    and writes its HTML report, when it is called.

    The problem is built in the call: a problem of its own (its predictor reuses work arrays,
    and the callable runs in a thread of its own while the page may rerun), and none held
    until then. A report that cannot be written (no plotly, a problem that cannot be built)
    comes back as a short page that says why, not as a broken download.
    """
    settings = {k: dict(v) if isinstance(v, Mapping) else v for k, v in settings.items()}
    truth = dict(truth) if truth else None

    def build() -> str:
        try:
            problem = make_problem()
            if problem.structure.param_names != result.param_names:
                raise HansenError("the model of the run differs from the current settings' model: run again")
            return report_html(problem, result, settings, truth=truth)
        except HansenError as exc:
            return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>No report</title></head>"
                    f"<body><p>The report could not be written: {html.escape(str(exc))}</p></body></html>")
    return build


def report_button(make_problem: Callable[[], Any] | None, result: IdentificationResult,
                  settings: Mapping[str, Any], key: str, *, truth: Mapping[str, float] | None = None) -> None:
    """``st.download_button("Report (HTML)")`` of :func:`report_data`, built on click.

    ``make_problem()`` must build the problem ``result`` was fitted on (the report draws α,
    β, the validation and the cost surface from its data); with none (the current settings
    are not the run's) the button is drawn disabled with the reason.
    """
    if make_problem is None:
        st.download_button("Report (HTML)", "", file_name="hansen_report.html", mime="text/html",
                           disabled=True, key=f"dl_report_{key}", icon=":material/download:",
                           help="Run again: the report needs the data of the run.")
        return
    st.download_button("Report (HTML)", report_data(make_problem, result, settings, truth),
                       file_name="hansen_report.html", mime="text/html", on_click="ignore",
                       key=f"dl_report_{key}", icon=":material/download:",
                       help="One HTML file that opens offline: settings, estimates, convergence, α/β, "
                            "validation and the cost surface; each figure downloads as PNG and SVG.")
