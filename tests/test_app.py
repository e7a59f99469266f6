"""The dashboard under streamlit.testing.v1.AppTest, started from the router app.py."""

from __future__ import annotations

import pickle
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import compute, downloads
from hansen_app.runs import StoredRun
from hansen_app.checks import experiment_checks
from hansen_app.compute import prepare
from hansen_app.settings import (CompareSpec, ExperimentSpec, FactorSpec, IdentSpec, Settings, StudySpec,
                                 UploadSpec, ViewSpec)
from hansen_app.studies import bias_table, largest_bias
from hansen_app.uploads import UPLOAD_LIMIT_BYTES, code_span, size_problem
from hansen_core import MAX_SAMPLES, HansenError, IterationRecord, write_data_csv

APP = str(Path(__file__).resolve().parent.parent / "app.py")
PAGES = ("views/overview.py", "views/experiment.py", "views/identification.py", "views/your_data.py",
         "views/monte_carlo.py", "views/compare.py")
TRUTH = np.array([0.2, 0.5, 0.1])


#: Each test starts with empty Streamlit caches (the fixture is in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


@pytest.fixture
def app() -> AppTest:
    at = AppTest.from_file(APP, default_timeout=60).run()
    assert not at.exception
    return at


def _errors(at: AppTest) -> list[str]:
    return [e.value for e in at.error]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: Path(p).stem)
def test_every_page_runs_with_defaults(app, page):
    app.switch_page(page).run()
    assert not app.exception
    assert not _errors(app)


def _run_identification(at: AppTest) -> AppTest:
    at.switch_page("views/identification.py").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception
    return at


def test_identification_with_defaults_converges_to_the_truth(app):
    at = _run_identification(app)
    result = at.session_state["_ident_result"].result
    assert result.status == "converged"
    np.testing.assert_allclose(result.theta, TRUTH, atol=1e-8)
    table = at.dataframe[0].value
    np.testing.assert_allclose(table["estimate"].to_numpy(), TRUTH, atol=1e-8)
    assert any("converged" in s.value for s in at.success)
    assert at.get("plotly_chart"), "the convergence chart is drawn"


def test_results_survive_a_page_change(app):
    at = _run_identification(app)
    at.switch_page("views/overview.py").run()
    at.switch_page("views/identification.py").run()
    assert not at.exception
    np.testing.assert_allclose(at.dataframe[0].value["estimate"], TRUTH, atol=1e-8)


def test_settings_survive_a_page_change(app):
    app.switch_page("views/experiment.py").run()
    app.number_input(key="w_a").set_value(0.35).run()
    app.switch_page("views/identification.py").run()
    app.switch_page("views/experiment.py").run()
    assert app.number_input(key="w_a").value == pytest.approx(0.35)
    assert app.session_state["_settings"].experiment.a == pytest.approx(0.35)


def test_unstabilized_nominal_model_shows_an_error_and_keeps_the_last_results(app):
    app.switch_page("views/experiment.py").run()
    assert app.get("plotly_chart")
    app.text_input(key="w_p0_den").input("1, -3").run()
    assert not app.exception
    errors = _errors(app)
    assert errors and "does not stabilize P0" in errors[0]
    assert app.get("plotly_chart"), "the last good plots stay on screen"
    assert any("last valid" in i.value for i in app.info)


@pytest.mark.parametrize(("key", "text", "message"), [
    ("w_c_num", "abc", "controller C numerator"),
    ("w_h_den", "1, -1.5", "`H` must be stable"),
    ("w_p0_num", "", "nominal model P0 numerator"),
], ids=["non-numeric", "unstable-noise-filter", "empty"])
def test_invalid_coefficients_name_the_problem(app, key, text, message):
    app.switch_page("views/experiment.py").run()
    app.text_input(key=key).input(text).run()
    assert not app.exception
    assert any(message in e for e in _errors(app)), _errors(app)


def test_identification_page_reports_an_invalid_experiment_without_exception(app):
    app.switch_page("views/experiment.py").run()
    app.text_input(key="w_p0_den").input("1, -3").run()
    app.switch_page("views/identification.py").run()
    assert not app.exception
    assert any("does not stabilize" in e for e in _errors(app))


def test_url_parameters_open_the_same_experiment():
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params["a"] = "0.3"
    at.query_params["sigma2"] = "5e-06"
    at.run()
    at.switch_page("views/experiment.py").run()
    assert at.number_input(key="w_a").value == pytest.approx(0.3)
    assert at.number_input(key="w_sigma2").value == pytest.approx(5e-6)


def test_a_shared_link_reopens_the_same_settings(app):
    """The URL a page writes (state.sync_url → Settings.to_query) opens the same settings elsewhere.

    AppTest does not expose what a script writes into st.query_params, so the link is
    rebuilt with the same function the app uses; the browser tests check the real URL.
    """
    app.switch_page("views/experiment.py").run()
    app.number_input(key="w_w").set_value(0.2).run()
    app.text_input(key="w_c_num").input("0.8").run()
    link = app.session_state["_settings"].to_query()
    assert link == {"w": "0.2", "c_num": "0.8"}
    other = AppTest.from_file(APP, default_timeout=60)
    other.query_params.update(link)
    other.run()
    other.switch_page("views/experiment.py").run()
    assert other.number_input(key="w_w").value == pytest.approx(0.2)
    assert other.text_input(key="w_c_num").value == "0.8"


def test_bad_url_parameter_is_reported_not_raised():
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params["a"] = "not-a-number"
    at.run()
    assert not at.exception
    assert any("`a`" in w.value for w in at.warning)


def test_an_interrupted_run_keeps_its_iterations(app):
    """A run cut short (here by a rerun: a page change or a setting) leaves its records in
    session state; test_app_live checks the words for a Stop."""
    app.switch_page("views/identification.py").run()
    records = [IterationRecord(0, (0.1, 0.4, 0.0), 1e-4, 0.0, 0),
               IterationRecord(1, (0.15, 0.45, 0.05), 1e-5, 1.0, 0)]
    app.session_state["_ident_result_live"] = StoredRun(
        ("a", "b", "w"), (), dict(a=0.2, b=0.5, w=0.1), "y", {"exp_key": "x"}, records)
    app.run()
    assert not app.exception
    result = app.session_state["_ident_result"].result
    assert result.status == "stopped" and result.n_iter == 1
    assert any("interrupted before it ended" in w.value and "— after 1 iteration" in w.value
               for w in app.info)


def test_overview_reproduces_the_paper_example(app):
    app.button(key="reproduce").click().run()
    assert not app.exception
    assert len(app.get("plotly_chart")) == 2
    table = app.dataframe[0].value
    clean = table[table["σ²"] == 0.0]
    np.testing.assert_allclose(clean["estimate"], TRUTH, atol=1e-8)
    noisy = table[table["σ²"] > 0]
    assert np.all(np.abs(noisy["error"]) < 0.02) and np.any(np.abs(noisy["error"]) > 1e-6)


def test_a_display_only_change_does_not_recompute_the_experiment(app, monkeypatch):
    import hansen_app.compute as compute
    calls = []
    real = compute.simulate
    monkeypatch.setattr(compute, "simulate", lambda s: calls.append(s) or real(s))
    app.switch_page("views/identification.py").run()
    n = len(calls)
    app.slider(key="w_pause").set_value(0.5).run()
    app.switch_page("views/experiment.py").run()
    assert len(calls) == n, "same experiment: served from the cache"
    app.number_input(key="w_seed").set_value(7).run()
    assert len(calls) == n + 1


def _export_paper_data(sigma2: float = 5e-6) -> bytes:
    """What the Experiment page's data download holds (the same core function writes it)."""
    prep = prepare(ExperimentSpec(sigma2=sigma2), FactorSpec())
    return write_data_csv(prep.data, alpha=prep.alpha, beta=prep.beta).encode()


def test_round_trip_export_upload_identify_gives_the_same_estimate(app):
    at = app
    at.switch_page("views/experiment.py").run()
    at.number_input(key="w_sigma2").set_value(5e-6).run()
    at = _run_identification(at)
    in_place = at.session_state["_ident_result"].result.theta
    at.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload("exported.csv", _export_paper_data(), "text/csv").run()
    assert not at.exception and not _errors(at)
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception
    uploaded = at.session_state["_upload_result"].result
    np.testing.assert_allclose(uploaded.theta, in_place, rtol=0, atol=1e-12)
    assert uploaded.success


@pytest.mark.parametrize(("content", "message"), [
    (b"", "the file is empty"),
    (b"r1,r2,u\n" + b"1,2,3\n" * 20, "missing column(s) y"),
    (b"r1;r2;u;y\n" + b"1;2;3;4\n" * 20, "another delimiter"),
    (b"r1,r2,u,y\n" + b"1,2,3,4\n" * 5 + b"1,oops,3,4\n" + b"1,2,3,4\n" * 10, "line 7 (data row 6), column r2"),
    (b"r1,r2,u,y\n" + b"1,2,3,4\n" * 5 + b"1,2,3,nan\n" + b"1,2,3,4\n" * 10, "column y: 'nan'"),
    (b"r1,r2,u,y\n" + b"1,2,3,4\n" * 3, "at least 10 are needed"),
    (b"\xff\xfe\x00\x01garbage", "not UTF-8"),
    (b"r1,r2,u,y" + b",x" * 20_000 + b"\n1,2,3,4\n", "the header has 20004 columns"),  # issue 27: 82 s before
], ids=["empty", "missing-column", "semicolons", "non-numeric", "nan", "too-few-rows", "binary",
        "20000-duplicate-names"])
def test_malformed_uploads_are_refused_with_their_reason(app, content, message):
    app.switch_page("views/your_data.py").run()
    app.file_uploader(key="upload_file").upload("bad.csv", content, "text/csv").run()
    assert not app.exception
    errors = _errors(app)
    assert errors and message in errors[0], errors
    assert "bad.csv" in errors[0]


def test_upload_with_a_single_reference_column(app):
    import pandas as pd
    from io import StringIO
    frame = pd.read_csv(StringIO(_export_paper_data(0.0).decode()))
    frame = frame.assign(r=frame.r1 + frame.r2)[["r", "u", "y"]]
    app.switch_page("views/your_data.py").run()
    app.radio(key="w_columns").set_value("r").run()
    app.file_uploader(key="upload_file").upload("r.csv", frame.to_csv(index=False).encode(), "text/csv").run()
    app.slider(key="w_pause").set_value(0.0).run()
    app.button(key="run").click().run()
    assert not app.exception
    np.testing.assert_allclose(app.session_state["_upload_result"].result.theta, TRUTH, atol=1e-8)


def test_a_wrong_model_structure_is_allowed_and_leaves_a_residual(app):
    app.switch_page("views/identification.py").run()
    app.radio(key="w_model_nl").set_value("none").run()
    app.slider(key="w_pause").set_value(0.0).run()
    app.button(key="run").click().run()
    assert not app.exception
    result = app.session_state["_ident_result"].result
    assert result.param_names == ("a", "b") and result.cost > 1e-6


def test_second_order_plant_and_model(app):
    app.switch_page("views/experiment.py").run()
    app.radio(key="w_plant_order").set_value(2).run()
    app.number_input(key="w_a2").set_value(0.1).run()
    app.number_input(key="w_b2").set_value(0.2).run()
    app.switch_page("views/identification.py").run()
    app.radio(key="w_model_order").set_value(2).run()
    app.number_input(key="w_theta0_b2").set_value(0.1).run()
    app.slider(key="w_pause").set_value(0.0).run()
    app.button(key="run").click().run()
    assert not app.exception
    result = app.session_state["_ident_result"].result
    assert result.param_names == ("a1", "a2", "b1", "b2", "w")
    np.testing.assert_allclose(result.theta, [0.2, 0.1, 0.5, 0.2, 0.1], atol=1e-6)


def test_monte_carlo_page_runs_a_tiny_study_and_shows_the_table(app):
    app.switch_page("views/monte_carlo.py").run()
    app.number_input(key="w_mc_runs").set_value(3).run()
    app.text_input(key="w_mc_sigma2").input("5e-6, 5e-5").run()
    app.button(key="mc_run").click().run()
    assert not app.exception and not _errors(app)
    summary = app.dataframe[0].value
    assert set(summary["method"]) == {"Hansen (exact ψ)", "direct method"}
    assert len(summary) == 2 * 2 * 3  # methods × levels × parameters
    assert app.get("plotly_chart")


def test_monte_carlo_page_refuses_bad_levels(app):
    app.switch_page("views/monte_carlo.py").run()
    app.text_input(key="w_mc_sigma2").input("5e-6, lots").run()
    app.button(key="mc_run").click().run()
    assert not app.exception
    assert any("levels" in e for e in _errors(app))


def test_compare_page_shows_the_direct_method_bias_under_coloured_noise(app):
    app.switch_page("views/compare.py").run()
    app.number_input(key="w_cmp_runs").set_value(4).run()
    app.button(key="cmp_run").click().run()
    assert not app.exception and not _errors(app)
    white, coloured = app.dataframe[0].value, app.dataframe[1].value
    assert abs(coloured.loc["a", "direct method"]) > 5 * abs(coloured.loc["a", "Hansen (exact ψ)"])
    assert abs(white.loc["a", "direct method"]) < 0.01


def test_changing_the_model_after_a_run_keeps_the_old_result_without_error(app):
    """The stored estimate has three parameters; a linear model now has two."""
    at = _run_identification(app)
    at.radio(key="w_model_nl").set_value("none").run()
    assert not at.exception
    assert any("settings changed" in i.value for i in at.info)


def test_a_bad_data_filter_is_reported_on_the_page(app):
    app.switch_page("views/identification.py").run()
    app.text_input(key="w_l_den").input("1, -1.5").run()
    assert not app.exception
    assert any("`L` must be stable" in e for e in _errors(app))


# ---------------------------------------------------------------- typed settings and their URL

#: One instance per settings class with every shared field away from its default.
NON_DEFAULT = {
    "experiment": ExperimentSpec(plant_order=2, plant_nl="deadzone",
                                 plant_theta={"a": 0.3, "a2": 0.1, "b": 0.7, "b2": 0.2, "w": 0.05}, sigma2=5e-6, h_num="1, 0", h_den="1, -0.9", r_std=0.2, r_pole=0.5, n=500,
                                 seed=7, c_num="0.8", c_den="1, -0.2", c_nl="deadzone", c_nl_par=0.03),
    "factors": FactorSpec(mode="explicit", p0_num="0.5", p0_den="1, 0.2", nl_num="0.5", nl_den="1, 0.6",
                          dl_num="1, 0.2", dl_den="1, 0.6", ul_num="0.8", ul_den="1, 0", vl_num="1, -0.2",
                          vl_den="1, 0", p0_nl="saturation", p0_nl_par=0.3),
    "ident": IdentSpec(model_order=2, model_nl="saturation",
                       theta0_by_name={"a": 0.15, "a2": 0.05, "b": 0.3, "b2": 0.1, "w": 1.5}, step=0.5, iterations=20, tol=1e-6, ftol=1e-10, gtol=1e-6, starts=4,
                       gradient="paper",
                       fix=("a1", "c"), l_num="0.5", l_den="1, -0.5"),
    "study": StudySpec(kind="snr", sigma2_levels="1e-6", snr_levels="40, 20", runs=5,
                       methods=("hansen-paper",), linear_too=True),
    "compare": CompareSpec(sigma2=1e-4, rho=0.5, runs=4, plant="deadzone", kind="snr", snr=15.0,
                           methods=("indirect", "projection")),
    "upload": UploadSpec(layout="r"),
}


def test_every_settings_group_is_in_the_url_round_trip():
    assert set(NON_DEFAULT) | {"view"} == set(Settings.groups())


@pytest.mark.parametrize("spec", NON_DEFAULT.values(), ids=NON_DEFAULT.keys())
def test_settings_round_trip_through_the_url(spec):
    cls = type(spec)
    assert cls().to_query() == {}, "defaults leave the URL empty"
    query = spec.to_query()
    urls = {f.metadata["url"] for f in fields(cls) if not f.metadata.get("vector")}
    urls |= {f.metadata["url"] + key for f in fields(cls) if f.metadata.get("vector")  # θ: per element
             for key, _ in getattr(spec, f.name)}
    assert set(query) == urls, "every changed field is in the URL"
    assert all(isinstance(v, str) for v in query.values())
    problems: list[str] = []
    assert cls.from_query(query, problems) == spec
    assert problems == []


def test_a_link_with_every_group_reopens_the_same_settings():
    """The app's own start (state.init) from the URL of non-default settings in every group."""
    settings = Settings(**NON_DEFAULT)
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update(settings.to_query())
    at.run()
    assert not at.exception
    assert at.session_state["_settings"] == settings
    assert at.session_state["_url_problems"] == []


def test_display_only_settings_stay_out_of_the_url():
    assert Settings(view=ViewSpec(pause=0.5)).to_query() == {}
    assert ViewSpec.from_query({"pause": "0.9"}) == ViewSpec()


@pytest.mark.parametrize(("param", "raw", "message"), [
    ("a", "abc", "`a`='abc' is not a number; using 0.2"),
    ("n", "1e3", "`n`='1e3' is not an integer; using 2000"),
    ("n", "3", "`n`='3' must be >= 10; using 2000"),
    ("n", "1000000000000", "`n`='1000000000000' must be <= 1000000; using 2000"),
    ("sigma2", "nan", "`sigma2`='nan' is not a finite number"),
    ("gradient", "newton", "`gradient`='newton' is not one of exact, paper; using exact"),
    ("plant_nl", "hysteresis", "`plant_nl`='hysteresis' is not one of backlash, deadzone"),
    ("theta0_w", "inf", "`theta0_w`='inf' is not a finite number; using the model's default"),
    ("mc_methods", "hansen,direct", "`mc_methods`='hansen,direct' is not one of hansen-exact"),
    ("mc_kind", "db", "`mc_kind`='db' is not one of sigma2, snr"),
    ("cmp_rho", "0.99", "`cmp_rho`='0.99' must be <= 0.98; using 0.9"),
    ("columns", "ruy", "`columns`='ruy' is not one of r1r2, r"),
], ids=lambda v: v if isinstance(v, str) and len(v) < 12 else None)
def test_a_bad_url_value_names_its_parameter_and_falls_back_to_the_default(param, raw, message):
    problems: list[str] = []
    settings = Settings.from_query({param: raw, "seed": "3"}, problems)
    assert len(problems) == 1 and message in problems[0], problems
    assert settings == Settings(experiment=ExperimentSpec(seed=3)), "the other parameters are kept"


def test_bad_url_values_of_the_study_pages_are_reported_and_replaced():
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update({"mc_runs": "many", "cmp_rho": "2"})
    at.run()
    assert not at.exception
    warnings = [w.value for w in at.warning]
    assert any("`mc_runs`" in w for w in warnings) and any("`cmp_rho`" in w for w in warnings), warnings
    at.switch_page("views/monte_carlo.py").run()
    assert at.number_input(key="w_mc_runs").value == 20
    at.switch_page("views/compare.py").run()
    assert at.slider(key="w_cmp_rho").value == pytest.approx(0.9)


@pytest.mark.parametrize(("page", "query", "widgets"), [
    ("views/monte_carlo.py", {"mc_kind": "snr", "mc_snr": "40, 20", "mc_runs": "5",
                              "mc_methods": "hansen-paper,direct"},
     {("radio", "w_mc_kind"): "snr", ("text_input", "w_mc_snr"): "40, 20",
      ("number_input", "w_mc_runs"): 5, ("multiselect", "w_mc_methods"): ["hansen-paper", "direct"]}),
    ("views/compare.py", {"cmp_sigma2": "0.0001", "cmp_rho": "0.5", "cmp_runs": "4"},
     {("number_input", "w_cmp_sigma2"): 1e-4, ("slider", "w_cmp_rho"): 0.5,
      ("number_input", "w_cmp_runs"): 4}),
    ("views/your_data.py", {"columns": "r", "c_num": "0.8", "p0_den": "1, 0.2"},
     {("radio", "w_columns"): "r", ("text_input", "w_c_num"): "0.8", ("text_input", "w_p0_den"): "1, 0.2"}),
    ("views/identification.py", {"model_nl": "deadzone", "theta0_w": "0.05", "fix": "a", "step": "0.5"},
     {("radio", "w_model_nl"): "deadzone", ("number_input", "w_theta0_w"): 0.05,
      ("number_input", "w_step"): 0.5}),
], ids=["monte_carlo", "compare", "your_data", "identification"])
def test_a_link_opens_each_page_with_its_settings(page, query, widgets):
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update(query)
    at.run()
    at.switch_page(page).run()
    assert not at.exception and not at.warning
    for (kind, key), value in widgets.items():
        shown = getattr(at, kind)(key=key).value
        assert shown == (pytest.approx(value) if isinstance(value, float) else value), (key, shown)
    assert at.session_state["_settings"].to_query() == query


def test_changing_a_study_widget_changes_the_settings(app):
    app.switch_page("views/monte_carlo.py").run()
    app.radio(key="w_mc_kind").set_value("snr").run()
    app.text_input(key="w_mc_snr").input("25").run()
    app.multiselect(key="w_mc_methods").set_value(["direct"]).run()
    assert app.session_state["_settings"].study == StudySpec(kind="snr", snr_levels="25", methods=("direct",))
    app.switch_page("views/compare.py").run()
    app.slider(key="w_cmp_rho").set_value(0.6).run()
    assert app.session_state["_settings"].to_query() == {
        "mc_kind": "snr", "mc_snr": "25", "mc_methods": "direct", "cmp_rho": "0.6"}


def test_theta0_defaults_to_the_model_structures():
    assert IdentSpec().theta0() == (0.1, 0.4, 0.0)
    for order, kind in ((2, "backlash"), (1, "saturation"), (2, "none")):
        ident = IdentSpec(model_order=order, model_nl=kind)
        assert ident.theta0() == ident.structure().default_theta0()
    assert IdentSpec(model_nl="saturation", theta0_by_name={"w": 2.0}).theta0() == (0.1, 0.4, 2.0)


# ---------------------------------------------------------------- page logic outside the pages

def test_experiment_checks_pass_for_the_paper_and_give_their_reasons():
    from hansen_core import StabilityError
    from hansen_core.factors import BEZOUT_TOLERANCE
    prep = prepare(ExperimentSpec(), FactorSpec())
    bezout, stable, stuck = experiment_checks(prep.factors, prep.data)
    assert bezout.passed and stable.passed and stuck.passed is None
    assert f"{BEZOUT_TOLERANCE:g}" in bezout.reason
    _, stable, _ = experiment_checks(prep.factors, prep.data, StabilityError("C does not stabilize P0"))
    assert stable.passed is False and stable.value == "no" and "does not stabilize" in stable.reason
    _, other, _ = experiment_checks(prep.factors, prep.data, HansenError("`C` numerator is empty"))
    assert other.passed is None and "`C` numerator" in other.reason


def test_experiment_checks_fail_a_bezout_residual_above_the_tolerance():
    from hansen_core.factors import BEZOUT_TOLERANCE
    prep = prepare(ExperimentSpec(), FactorSpec())
    bad = replace(prep.factors, bezout_residual=10 * BEZOUT_TOLERANCE)
    assert experiment_checks(bad, prep.data)[0].passed is False


@pytest.mark.parametrize(("text", "expected"), [("5e-6, 5e-5", (5e-6, 5e-5)),
                                               ("30 20;10", (30.0, 20.0, 10.0))], ids=["commas", "mixed"])
def test_study_levels_are_parsed(text, expected):
    assert StudySpec(sigma2_levels=text).levels() == expected


@pytest.mark.parametrize(("text", "message"), [("", "`levels` needs at least one value"),
                                               ("5e-6, lots", "`levels` must be numbers")],
                         ids=["empty", "word"])
def test_bad_study_levels_name_levels(text, message):
    with pytest.raises(HansenError, match=message):
        StudySpec(sigma2_levels=text).levels()


def test_a_study_in_snr_builds_the_core_settings():
    from hansen_core import sigma2_for_snr
    settings = Settings(study=StudySpec(kind="snr", snr_levels="30, 20", runs=3))
    base = settings.experiment.settings()
    study = settings.study.study_settings(base, settings.coprime_factors(), settings.ident)
    assert study.sigma2 == pytest.approx(sigma2_for_snr(base, [30.0, 20.0]))
    assert (study.runs, study.methods, study.theta0) == (3, ("hansen-exact", "direct"), (0.1, 0.4, 0.0))


def test_compare_builds_white_and_coloured_noise_studies():
    settings = Settings(compare=CompareSpec(rho=0.5, runs=3))
    studies = settings.compare.study_settings(settings.experiment.settings(), settings.coprime_factors(),
                                              settings.ident)
    assert set(studies) == {"white", "coloured"}
    assert studies["white"].base.noise.den == (1.0,)
    assert studies["coloured"].base.noise.den == (1.0, -0.5)
    assert all(s.methods == ("hansen-exact", "direct") and s.runs == 3 for s in studies.values())


def test_bias_table_pivots_the_summary_by_method_label():
    import pandas as pd
    from hansen_core import METHOD_LABELS, StudyResult, StudySettings
    summary = pd.DataFrame({"method": ["hansen-exact", "direct"] * 2, "param": ["a", "a", "b", "b"],
                            "bias": [1e-4, -3e-2, 2e-4, 5e-3]})
    result = StudyResult(StudySettings(), pd.DataFrame(), summary)
    table = bias_table(result, ("hansen-exact", "direct"))
    assert list(table.columns) == [METHOD_LABELS["hansen-exact"], METHOD_LABELS["direct"]]
    assert table.loc["b", "direct method"] == pytest.approx(5e-3)
    assert largest_bias(result) == pytest.approx({"hansen-exact": 2e-4, "direct": 3e-2})


# ---------------------------------------------------------------- a classroom server (issue 15)


def test_a_zero_data_filter_is_refused_on_the_page_naming_l(app):
    app.switch_page("views/identification.py").run()
    app.text_input(key="w_l_num").input("0").run()
    assert not app.exception
    assert any("`L` must not be zero" in e for e in _errors(app)), _errors(app)
    app.button(key="run").click().run()  # and Run does not report a "fit" after no iteration
    assert "_ident_result" not in app.session_state


def test_a_link_with_n_above_the_limit_says_so_and_runs_the_default():
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params["n"] = "1000000000000"
    at.run()
    at.switch_page("views/experiment.py").run()
    assert not at.exception
    problems = at.session_state["_url_problems"]
    assert problems == [f"URL parameter `n`='1000000000000' must be <= {MAX_SAMPLES}; using 2000"]
    assert at.number_input(key="w_n").value == 2000
    assert ExperimentSpec.meta("n")["hi"] == MAX_SAMPLES


def test_the_experiment_caches_are_bounded_in_bytes():
    small = compute.SMALL_ENTRIES * compute.LARGE_N * compute.BYTES_PER_SAMPLE
    large = compute.LARGE_ENTRIES * MAX_SAMPLES * compute.BYTES_PER_SAMPLE
    assert small <= 60e6 and large <= 170e6, (small, large)
    # the stated size of an entry is what st.cache_data stores (the pickled Prepared)
    n = 50_000
    stored = len(pickle.dumps(prepare(ExperimentSpec(n=n), FactorSpec())))
    assert stored == pytest.approx(n * compute.BYTES_PER_SAMPLE, rel=0.02)


#: A file name that Markdown would turn into a link, code, emphasis and math.
HOSTILE_NAME = "[x](https://example.com) `tick` ``two`` *b* $a$ _c_.csv"


def test_an_uploaded_file_name_is_shown_verbatim(app):
    at = app.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload(HOSTILE_NAME, _export_paper_data(), "text/csv").run()
    assert not at.exception and not _errors(at)
    shown = [m.value for m in at.markdown if "samples" in m.value]
    assert shown == [f"{code_span(HOSTILE_NAME)}: 2000 samples"], shown


def test_a_refused_upload_names_the_file_verbatim(app):
    at = app.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload(HOSTILE_NAME, b"r1,r2,u\n" + b"1,2,3\n" * 20, "text/csv").run()
    assert _errors(at) == [f"{code_span(HOSTILE_NAME)}: missing column(s) y; found r1, r2, u"]


def test_an_upload_above_the_limit_gets_the_apps_message(app):
    at = app.switch_page("views/your_data.py").run()
    big = b"r1,r2,u,y\n" + b"0.1,0.2,0.3,0.4\n" * (UPLOAD_LIMIT_BYTES // 16 + 1)
    at.file_uploader(key="upload_file").upload("big.csv", big, "text/csv").run()
    assert not at.exception
    assert _errors(at) == [size_problem("big.csv", len(big))]


def test_the_data_csv_is_not_built_on_a_rerun(app, monkeypatch):
    # The download button gets downloads.data_csv(...), a callable Streamlit runs on a click.
    calls = []
    monkeypatch.setattr(downloads, "write_data_csv",
                        lambda *args: calls.append(args) or write_data_csv(*args))
    at = app.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload("d.csv", _export_paper_data(), "text/csv").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception and at.session_state["_upload_result"].result.success
    at.slider(key="w_pause").set_value(0.1).run()  # a rerun with the result and its downloads
    assert at.get("download_button") and calls == []
