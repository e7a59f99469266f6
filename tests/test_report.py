"""Tests of hansen_core.report, of ``python -m hansen_core report`` and of
hansen_app.report_view (issue 14, item 6). The browser half is tests/browser/test_report.py."""

from __future__ import annotations

import base64
import copy
import html as _html
import json
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hansen_app import report_view
from hansen_app.settings import Settings
from hansen_core import (ExperimentSettings, HansenError, TransferFunction, coprime_factors, cost_surface,
                         figures, gauss_newton, hat, make_problem, simulate, validate)
from hansen_core import report
from hansen_core.cli import main
from hansen_core.report import plotly_js, report_figures, report_html

REPO = Path(__file__).resolve().parent.parent
TRUTH = {"a": 0.2, "b": 0.5, "w": 0.1}
#: convergence, α/β, the validation (the dashboard's 2×2 figure: ε's autocorrelation, its
#: cross-correlation with α's past, the z-tests, y re-simulated), the cost surface
FIGURES = ["convergence", "alpha_beta", "validation", "cost_surface"]


@pytest.fixture(scope="module")
def factors():
    return coprime_factors(TransferFunction((1.0,), (1.0,), "C"), TransferFunction((0.6,), (1.0, 0.1), "P0"))


@pytest.fixture(scope="module")
def problem(factors):
    return make_problem(simulate(ExperimentSettings(sigma2=5e-6, seed=1)), "hansen", factors=factors)


@pytest.fixture(scope="module")
def result(problem):
    return gauss_newton(problem, [0.1, 0.4, 0.0])


@pytest.fixture(scope="module")
def page(problem, result):
    return report_html(problem, result, {"experiment": {"sigma2": 5e-6, "seed": 1}}, truth=TRUTH)


def _table(page: str) -> str:
    return re.search(r"<table class='estimate'.*?</table>", page, re.S).group(0)


def _status(page: str) -> str:
    return re.search(r"<div class='status [a-z]+' id='status'>.*?</div>", page, re.S).group(0)


def _payload(page: str) -> list[dict]:
    text = re.search(r'<script type="application/json" id="report-figures">(.*?)</script>', page, re.S).group(1)

    def no_constant(name):
        raise AssertionError(f"{name} in the figure JSON")
    return json.loads(text, parse_constant=no_constant)


def _array(value) -> np.ndarray:
    """A plotly array from the figure JSON: a list, or plotly ≥ 6's {"dtype", "bdata"}."""
    if isinstance(value, dict):
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"])
    return np.array(value, dtype=float)


def test_the_report_embeds_the_plotly_bundle_and_fetches_nothing(page):
    js, version = plotly_js()
    assert re.fullmatch(r"\d+\.\d+\.\d+", version)
    assert js in page and len(js) > 1_000_000
    rest = page.replace(js, "")
    assert "src=" not in rest and "<link" not in rest
    assert not re.search(r"https?://", rest), re.findall(r"https?://\S{0,40}", rest)



def test_user_strings_in_the_settings_are_escaped(problem, result):
    """A file name or a settings text is shown as text, never as HTML (issue 26)."""
    hostile = "<img src=http://127.0.0.1:9/a.png>"
    page = report_html(problem, result, {"experiment": {"--data": f"{hostile}.csv", "c_num": "<script>x()</script>"},
                                         "<b>section</b>": "<a href=http://127.0.0.1:9/l>l</a>"})
    rest = page.replace(plotly_js()[0], "")
    assert "<img" not in rest and "<script>x()" not in rest and "<a href" not in rest and "<b>section" not in rest
    assert f"<td>{_html.escape(hostile)}.csv</td>" in rest
    assert "&lt;a href=http://127.0.0.1:9/l&gt;l&lt;/a&gt;" in rest

def test_the_estimate_table_holds_estimates_std_errors_and_intervals(page, result):
    table = _table(page)
    intervals = result.intervals(0.95)
    assert set(intervals) == set(result.param_names)
    for name, value, se in zip(result.param_names, result.theta, result.std_errors):
        lo, hi = intervals[name]
        assert f"<td>{value:.6g}</td>" in table and f"<td>{se:.3g}</td>" in table
        assert f"[{lo:.6g}, {hi:.6g}]" in table
        assert f"<td>{TRUTH[name]:.6g}</td>" in table
    assert not re.search(r"nan|none|inf", table, re.I)


def test_a_parameter_without_std_error_shows_a_dash_and_the_reason(problem):
    fixed = gauss_newton(problem, [0.1, 0.4, 0.1], fixed=["w"])
    table = _table(report_html(problem, fixed))
    assert "— <span class='why'>(held fixed)</span>" in table
    assert not re.search(r"nan|none", table, re.I)


def test_the_status_is_green_only_for_a_success(page, result, problem):
    assert result.success
    assert _status(page).startswith("<div class='status ok'")
    assert _html.escape(result.message) in _status(page)
    short = gauss_newton(problem, [0.1, 0.4, 0.0], iterations=1)
    assert not short.success
    status = _status(report_html(problem, short))
    assert status.startswith("<div class='status warn'") and _html.escape(short.message) in status


def test_warnings_are_shown(problem, result):
    warned = replace(result, warnings=("the gradient is <unreliable>",))
    assert "warning: the gradient is &lt;unreliable&gt;" in report_html(problem, warned)


def test_one_plot_per_figure_with_png_and_svg_downloads(page, problem, result):
    assert [f.name for f in report_figures(problem, result)] == FIGURES
    payload = _payload(page)
    assert [p["name"] for p in payload] == [f"hansen_{n}" for n in FIGURES]
    assert page.count("class='plot'") == len(FIGURES)
    for p in payload:
        assert f"data-figure='{p['id']}' data-format='png'" in page
        assert f"data-figure='{p['id']}' data-format='svg'" in page
    assert "Plotly.downloadImage" in page and "Download plot as SVG" in page


def test_the_convergence_figure_is_figure_6_1_with_a_log_cost_axis(page, result):
    fig = _payload(page)[0]["figure"]
    lines = {t["name"]: t["line"]["dash"] for t in fig["data"][:3]}
    assert lines == {hat("a"): "dash", hat("b"): "dot", hat("w"): "solid"}
    np.testing.assert_allclose(_array(fig["data"][0]["y"]), [r.theta[0] for r in result.history])
    assert fig["layout"]["yaxis2"]["type"] == "log"
    assert len(fig["layout"]["shapes"]) == 3  # the true values


def test_alpha_beta_opens_on_the_first_300_samples(page, problem):
    fig = _payload(page)[1]["figure"]
    assert fig["layout"]["xaxis2"]["range"] == [0, figures.SHOWN_SAMPLES]
    np.testing.assert_allclose(_array(fig["data"][0]["y"]), problem.alpha)


def _same(report_figure, dashboard_figure) -> None:
    """The report's figure is the dashboard's, on the report's white template."""
    assert report_figure.to_json() == figures.standalone(dashboard_figure).to_json()


def test_the_report_draws_the_dashboards_figures(problem, result):
    drawn = report_figures(problem, result, truth=TRUTH, surface_points=11)
    assert [f.name for f in drawn] == FIGURES
    t = np.arange(problem.data.n, dtype=float)
    _same(drawn[0].figure, figures.convergence(result.to_frame(), result.param_names, TRUTH))
    _same(drawn[1].figure, figures.alpha_beta(t, problem.alpha, problem.beta))
    v = validate(problem, result)
    _same(drawn[2].figure, figures.validation_figure(v, problem.data.y))
    assert drawn[2].caption == report._html(figures.validation_caption(v))
    # the cost surface: the dashboard's default pair, range, overlays and caption
    names = result.param_names
    scene = figures.surface_scene(names, result=result, truth=TRUTH)
    scene = scene.with_directions(figures.gradient_arrows(problem, scene.start))
    pair = figures.default_pair(names)
    bounds = figures.surface_ranges(scene, (1, 2), problem.structure.lower_bounds())
    grid = cost_surface(problem, result.theta, pair, size=11, bounds=dict(zip(pair, bounds)))
    _same(drawn[3].figure, figures.cost_surface_figure(grid, scene))
    caption = figures.surface_caption(grid, scene, held_at="θ̂", nl_index=2)
    assert drawn[3].caption == report._html(caption)
    assert drawn[3].caption.startswith("V<sub>N</sub> on a 11 × 11 grid, the other parameters at θ̂")


def test_the_page_holds_each_figure_as_plotly_writes_it(page, problem, result):
    drawn = report_figures(problem, result, truth=TRUTH)
    for shown, fig in zip(_payload(page), drawn):
        expected = json.loads(fig.figure.to_json())
        assert shown["figure"]["data"] == expected["data"]
        assert shown["figure"]["layout"] == expected["layout"]


def test_the_cost_surface_spans_the_path_and_stays_in_the_model_set(problem, result):
    surface = report_figures(problem, result, surface_params=("b", "w"), surface_points=11)[-1]
    contour = surface.figure.data[0]
    x, y = np.asarray(contour.x), np.asarray(contour.y)
    assert len(x) == len(y) == 11 and y[0] == 0.0  # ŵ >= 0: the grid stops where the model set ends
    path = np.array([r.theta for r in result.history])
    assert x[0] < path[:, 1].min() and path[:, 1].max() < x[-1]
    assert y[0] <= path[:, 2].min() and path[:, 2].max() < y[-1]
    assert all(v is not None for row in contour.z for v in row) and "Blank" not in surface.caption


def test_a_missing_validation_is_said_and_its_plots_left_out(problem, result, monkeypatch):
    def diverges(*args, **kwargs):
        raise HansenError("the model loop diverges at sample 7 at this θ")
    monkeypatch.setattr(report, "validate", diverges)
    page = report_html(problem, result)
    assert "No validation: the model loop diverges at sample 7" in page
    assert page.count("class='plot'") == len(FIGURES) - 1  # the validation figure


def test_the_direct_method_shows_u_and_y(problem, result):
    direct = make_problem(problem.data, "direct")
    names = [f.name for f in report_figures(direct, gauss_newton(direct, [0.1, 0.4, 0.0]))]
    assert names == ["convergence", "u_y", *FIGURES[2:]]


@pytest.mark.parametrize("params, match", [(("a", "a"), "two different"), (("a", "q"), "a, q"),
                                           (("a",), "got a$")], ids=["same", "unknown", "one"])
def test_bad_surface_parameters_are_named(problem, result, params, match):
    with pytest.raises(HansenError, match=match):
        report_figures(problem, result, surface_params=params)


@pytest.fixture
def no_plotly(monkeypatch):
    plotly_js.cache_clear()
    monkeypatch.setattr(report.importlib.util, "find_spec", lambda name: None)
    yield
    monkeypatch.undo()
    plotly_js.cache_clear()


def test_without_plotly_the_report_says_so(no_plotly, problem, result):
    with pytest.raises(HansenError, match="plotly .* not installed: pip install plotly"):
        report_html(problem, result)


# ------------------------------------------------------------------ the command line


def _exit_code(argv) -> int:
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's errors
        return exc.code


@pytest.fixture
def cli(capsys):
    """``python -m hansen_core ARGV`` in-process -> (exit code, stdout, stderr)."""
    return lambda *argv: (_exit_code(argv), *capsys.readouterr())


def test_the_command_writes_the_report(tmp_path):
    # The command, end to end in a fresh interpreter.
    out = tmp_path / "r.html"
    proc = subprocess.run([sys.executable, "-m", "hansen_core", "report", "--sigma2", "5e-6", "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "" and f"report written to {out}" in proc.stdout
    page = out.read_text(encoding="utf-8")
    assert plotly_js()[0] in page and page.count("class='plot'") == len(FIGURES)
    assert "<div class='status ok' id='status'>" in page
    for option in ("--sigma2", "--nominal-num", "--ftol", "--gtol", "--starts", "--validate"):
        assert f"<th>{option}</th>" in page, option  # the settings tables take identify's options


def test_the_command_takes_identifys_options(tmp_path, cli):
    out = tmp_path / "r.html"
    code, stdout, err = cli("report", "--sigma2", "5e-6", "--starts", "2", "--fix", "a", "--theta0", "0.2",
                            "0.4", "0", "--ftol", "1e-10", "--gtol", "1e-10", "--validate",
                            "--surface", "b", "w", "--grid", "7", "--out", out)
    assert code == 0, err
    page = out.read_text(encoding="utf-8")
    assert "End points of the starts" in page and "(held fixed)" in page
    assert f"The criterion over {hat('b')} and {hat('w')}" in page
    assert "V<sub>N</sub> on a 7 × 7 grid, the other parameters at θ̂" in page
    assert re.search(r"<th>--ftol</th><td>1e-10</td>", page)


def test_the_command_reports_measured_data(tmp_path, cli):
    data = tmp_path / "d.csv"
    assert cli("simulate", "--sigma2", "5e-6", "--out", data)[0] == 0
    out = tmp_path / "r.html"
    code, _, err = cli("report", "--data", data, "--out", out)
    assert code == 0, err
    page = out.read_text(encoding="utf-8")
    assert f"<th>--data</th><td>{data}</td>" in page and "<th>--sigma2</th>" not in page


@pytest.mark.parametrize("argv, match", [
    (["report", "--sigma2", "5e-6"], "the following arguments are required: --out"),
    (["report", "--sigma2", "-1", "--out", "{tmp}/r.html"], r"`sigma2` must be >= 0, got -1"),
    (["report", "--ftol", "x", "--out", "{tmp}/r.html"], "--ftol expects a number, got 'x'"),
    (["report", "--surface", "a", "q", "--out", "{tmp}/r.html"], "cost surface needs two different"),
    (["report", "--grid", "1", "--out", "{tmp}/r.html"], r"--grid must be in 2 … 401, got 1"),
    (["report", "--out", "{tmp}/no/such/dir/r.html"], "cannot write"),
], ids=["no-out", "sigma2", "ftol", "surface", "grid", "unwritable"])
def test_bad_options_exit_2_with_one_line(argv, match, tmp_path, cli):
    code, out, err = cli(*(a.format(tmp=tmp_path) for a in argv))
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(match, lines[0]), lines[0]


def test_without_plotly_the_command_fails_with_one_line(no_plotly, tmp_path, cli):
    code, out, err = cli("report", "--out", tmp_path / "r.html")
    assert code == 2 and out == "" and not (tmp_path / "r.html").exists()
    assert err == "error: the HTML report embeds plotly.js from the plotly package, which is not " \
                  "installed: pip install plotly\n"


# ------------------------------------------------------------------ the dashboard's button


def test_the_dashboard_report_is_built_only_on_click(problem, result, monkeypatch):
    calls = []
    monkeypatch.setattr(report_view, "report_html",
                        lambda *a, **k: calls.append((a, k)) or report_html(*a, **k))
    made = []
    build = report_view.report_data(lambda: made.append(copy.deepcopy(problem)) or made[-1], result,
                                    report_view.sections(Settings()), TRUTH)
    assert calls == [] and made == []  # nothing built, no problem held, until the click
    page = build()
    assert len(made) == 1 and len(calls) == 1 and calls[0][0][0] is made[0]
    assert "<h3>identification</h3>" in page and page.count("class='plot'") == len(FIGURES)


def test_a_dashboard_report_that_cannot_be_written_says_why(no_plotly, problem, result):
    page = report_view.report_data(lambda: problem, result, {})()
    assert "The report could not be written" in page and "pip install plotly" in page


def test_a_report_of_another_model_says_run_again(problem, result):
    from hansen_core import ModelStructure, make_problem
    other = make_problem(problem.data, factors=problem.factors, structure=ModelStructure(nonlinearity="none"))
    page = report_view.report_data(lambda: other, result, {})()
    assert "The report could not be written" in page and "run again" in page


def test_the_report_button_is_drawn_with_its_label():
    from streamlit.testing.v1 import AppTest

    def script():
        from hansen_app import report_view
        from hansen_core import gauss_newton, make_problem, simulate
        prob = make_problem(simulate())
        report_view.report_button(lambda: prob, gauss_newton(prob, [0.1, 0.4, 0.0]), {}, key="t")
        report_view.report_button(None, gauss_newton(prob, [0.1, 0.4, 0.0]), {}, key="none")

    at = AppTest.from_function(script, default_timeout=60).run()
    assert not at.exception
    buttons = at.get("download_button")
    assert [b.proto.label for b in buttons] == ["Report (HTML)", "Report (HTML)"]
    assert [b.proto.disabled for b in buttons] == [False, True]


def test_the_dashboard_draws_the_reports_figures(problem, result, clear_streamlit_caches):
    # The Identification page's validation panel and cost surface (default controls, its
    # 41 × 41 grid) against the report of the same run: the same figures but for the template.
    from streamlit.testing.v1 import AppTest

    def script(problem, result, truth):
        from hansen_app import surface_view, validation_view
        validation_view.show(problem, result, key="t")
        surface_view.section(problem, "paper", result=result, truth=truth)

    at = AppTest.from_function(script, args=(problem, result, TRUTH), default_timeout=60).run()
    assert not at.exception
    drawn = [json.loads(c.proto.spec) for c in at.get("plotly_chart")]
    reported = [json.loads(f.figure.to_json()) for f in report_figures(problem, result, truth=TRUTH,
                                                                       surface_points=41)[2:]]
    assert len(drawn) == len(reported) == 2
    for page_fig, report_fig in zip(drawn, reported):
        assert page_fig["data"] == report_fig["data"]
        assert ({k: v for k, v in page_fig["layout"].items() if k != "template"}
                == {k: v for k, v in report_fig["layout"].items() if k != "template"})
