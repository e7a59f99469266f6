"""The dashboard under streamlit.testing.v1.AppTest, started from the router app.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import streamlit as st
from streamlit.testing.v1 import AppTest

from hansen_core.identify import IterationRecord

APP = str(Path(__file__).resolve().parent.parent / "app.py")
PAGES = ("pages/overview.py", "pages/experiment.py", "pages/identification.py")
TRUTH = np.array([0.2, 0.5, 0.1])


@pytest.fixture(autouse=True)
def _clear_caches():
    st.cache_data.clear()
    yield
    st.cache_data.clear()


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
    at.switch_page("pages/identification.py").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception
    return at


def test_identification_with_defaults_converges_to_the_truth(app):
    at = _run_identification(app)
    result = at.session_state["_ident_result"]["result"]
    assert result.status == "converged"
    np.testing.assert_allclose(result.theta, TRUTH, atol=1e-8)
    table = at.dataframe[0].value
    np.testing.assert_allclose(table["estimate"].to_numpy(), TRUTH, atol=1e-8)
    assert any("converged" in s.value for s in at.success)
    assert at.get("plotly_chart"), "the convergence chart is drawn"


def test_results_survive_a_page_change(app):
    at = _run_identification(app)
    at.switch_page("pages/overview.py").run()
    at.switch_page("pages/identification.py").run()
    assert not at.exception
    np.testing.assert_allclose(at.dataframe[0].value["estimate"], TRUTH, atol=1e-8)


def test_settings_survive_a_page_change(app):
    app.switch_page("pages/experiment.py").run()
    app.number_input(key="w_a").set_value(0.35).run()
    app.switch_page("pages/identification.py").run()
    app.switch_page("pages/experiment.py").run()
    assert app.number_input(key="w_a").value == pytest.approx(0.35)
    assert app.session_state["_spec"]["a"] == pytest.approx(0.35)


def test_unstabilized_nominal_model_shows_an_error_and_keeps_the_last_results(app):
    app.switch_page("pages/experiment.py").run()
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
    app.switch_page("pages/experiment.py").run()
    app.text_input(key=key).input(text).run()
    assert not app.exception
    assert any(message in e for e in _errors(app)), _errors(app)


def test_identification_page_reports_an_invalid_experiment_without_exception(app):
    app.switch_page("pages/experiment.py").run()
    app.text_input(key="w_p0_den").input("1, -3").run()
    app.switch_page("pages/identification.py").run()
    assert not app.exception
    assert any("does not stabilize" in e for e in _errors(app))


def test_url_parameters_open_the_same_experiment():
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params["a"] = "0.3"
    at.query_params["sigma2"] = "5e-06"
    at.run()
    at.switch_page("pages/experiment.py").run()
    assert at.number_input(key="w_a").value == pytest.approx(0.3)
    assert at.number_input(key="w_sigma2").value == pytest.approx(5e-6)


def test_a_shared_link_reopens_the_same_settings(app):
    """The URL a page writes (state.sync_url → spec.to_query) opens the same spec elsewhere.

    AppTest does not expose what a script writes into st.query_params, so the link is
    rebuilt with the same function the app uses; the browser tests check the real URL.
    """
    from hansen_app.spec import to_query
    app.switch_page("pages/experiment.py").run()
    app.number_input(key="w_w").set_value(0.2).run()
    app.text_input(key="w_c_num").input("0.8").run()
    link = to_query(app.session_state["_spec"])
    assert link == {"w": "0.2", "c_num": "0.8"}
    other = AppTest.from_file(APP, default_timeout=60)
    other.query_params.update(link)
    other.run()
    other.switch_page("pages/experiment.py").run()
    assert other.number_input(key="w_w").value == pytest.approx(0.2)
    assert other.text_input(key="w_c_num").value == "0.8"


def test_bad_url_parameter_is_reported_not_raised():
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params["a"] = "not-a-number"
    at.run()
    assert not at.exception
    assert any("`a`" in w.value for w in at.warning)


def test_an_interrupted_run_keeps_its_iterations(app):
    """A run stopped by the Stop button or a page change leaves its records in session state."""
    app.switch_page("pages/identification.py").run()
    records = [IterationRecord(0, (0.1, 0.4, 0.0), 1e-4, 0.0, 0),
               IterationRecord(1, (0.15, 0.45, 0.05), 1e-5, 1.0, 0)]
    app.session_state["_ident_result_live"] = {
        "records": records, "names": ("a", "b", "w"), "exp_key": "x", "ident_key": "y",
        "fixed": (), "truth": dict(a=0.2, b=0.5, w=0.1)}
    app.run()
    assert not app.exception
    result = app.session_state["_ident_result"]["result"]
    assert result.status == "stopped" and result.n_iter == 1
    assert any("stopped by the user — after 1 iteration" in w.value for w in app.warning)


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
    app.switch_page("pages/identification.py").run()
    n = len(calls)
    app.slider(key="w_pause").set_value(0.5).run()
    app.switch_page("pages/experiment.py").run()
    assert len(calls) == n, "same experiment: served from st.cache_data"
    app.number_input(key="w_seed").set_value(7).run()
    assert len(calls) == n + 1


def _export_paper_data(sigma2: float = 5e-6) -> bytes:
    """What the Experiment page's data download holds (the same core function writes it)."""
    from hansen_app import spec as S
    from hansen_app.compute import prepare
    prep = prepare({**S.DEFAULTS, "sigma2": sigma2})
    from hansen_core.io import write_data_csv
    return write_data_csv(prep.data, alpha=prep.alpha, beta=prep.beta).encode()


def test_round_trip_export_upload_identify_gives_the_same_estimate(app):
    at = app
    at.switch_page("pages/experiment.py").run()
    at.number_input(key="w_sigma2").set_value(5e-6).run()
    at = _run_identification(at)
    in_place = at.session_state["_ident_result"]["result"].theta
    at.switch_page("pages/your_data.py").run()
    at.file_uploader(key="upload_file").upload("exported.csv", _export_paper_data(), "text/csv").run()
    assert not at.exception and not _errors(at)
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception
    uploaded = at.session_state["_upload_result"]["result"]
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
], ids=["empty", "missing-column", "semicolons", "non-numeric", "nan", "too-few-rows", "binary"])
def test_malformed_uploads_are_refused_with_their_reason(app, content, message):
    app.switch_page("pages/your_data.py").run()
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
    app.switch_page("pages/your_data.py").run()
    app.radio(key="upload_layout").set_value("r").run()
    app.file_uploader(key="upload_file").upload("r.csv", frame.to_csv(index=False).encode(), "text/csv").run()
    app.slider(key="w_pause").set_value(0.0).run()
    app.button(key="run").click().run()
    assert not app.exception
    np.testing.assert_allclose(app.session_state["_upload_result"]["result"].theta, TRUTH, atol=1e-8)


def test_a_wrong_model_structure_is_allowed_and_leaves_a_residual(app):
    app.switch_page("pages/identification.py").run()
    app.radio(key="w_model_nl").set_value("none").run()
    app.slider(key="w_pause").set_value(0.0).run()
    app.button(key="run").click().run()
    assert not app.exception
    result = app.session_state["_ident_result"]["result"]
    assert result.param_names == ("a", "b") and result.cost > 1e-6


def test_second_order_plant_and_model(app):
    app.switch_page("pages/experiment.py").run()
    app.radio(key="w_plant_order").set_value(2).run()
    app.number_input(key="w_a2").set_value(0.1).run()
    app.number_input(key="w_b2").set_value(0.2).run()
    app.switch_page("pages/identification.py").run()
    app.radio(key="w_model_order").set_value(2).run()
    app.number_input(key="w_theta0_b2").set_value(0.1).run()
    app.slider(key="w_pause").set_value(0.0).run()
    app.button(key="run").click().run()
    assert not app.exception
    result = app.session_state["_ident_result"]["result"]
    assert result.param_names == ("a1", "a2", "b1", "b2", "w")
    np.testing.assert_allclose(result.theta, [0.2, 0.1, 0.5, 0.2, 0.1], atol=1e-6)


def test_monte_carlo_page_runs_a_tiny_study_and_shows_the_table(app):
    app.switch_page("pages/monte_carlo.py").run()
    app.number_input(key="mc_runs").set_value(3).run()
    app.text_input(key="mc_levels_σ²").input("5e-6, 5e-5").run()
    app.button(key="mc_run").click().run()
    assert not app.exception and not _errors(app)
    summary = app.dataframe[0].value
    assert set(summary["method"]) == {"Hansen (exact ψ)", "direct method"}
    assert len(summary) == 2 * 2 * 3  # methods × levels × parameters
    assert app.get("plotly_chart")


def test_monte_carlo_page_refuses_bad_levels(app):
    app.switch_page("pages/monte_carlo.py").run()
    app.text_input(key="mc_levels_σ²").input("5e-6, lots").run()
    app.button(key="mc_run").click().run()
    assert not app.exception
    assert any("levels" in e for e in _errors(app))


def test_compare_page_shows_the_direct_method_bias_under_coloured_noise(app):
    app.switch_page("pages/compare.py").run()
    app.number_input(key="cmp_runs").set_value(4).run()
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
    app.switch_page("pages/identification.py").run()
    app.text_input(key="w_l_den").input("1, -1.5").run()
    assert not app.exception
    assert any("`L` must be stable" in e for e in _errors(app))
