"""The dashboard with a nonlinear controller (issue 22): the Experiment page's choice of φ_c,
α as it changes, the link and the exports that hold it, the Identification page's fit, and
the Monte Carlo page's second study with the linear controller."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app.settings import ExperimentSpec, Settings
from hansen_core import ExperimentSettings, coprime_factors, simulate
from hansen_core.youla import ALPHA_TITLE, ALPHA_TITLE_NONLINEAR, alpha_beta

APP = str(Path(__file__).resolve().parent.parent / "app.py")

pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


@pytest.fixture
def experiment() -> AppTest:
    at = AppTest.from_file(APP, default_timeout=60).run()
    at.switch_page("views/experiment.py").run()
    assert not at.exception
    return at


def _alpha_figure(at: AppTest) -> dict:
    (fig,) = [json.loads(c.proto.spec) for c in at.get("plotly_chart")
              if any(a.get("text", "").startswith("α =")
                     for a in json.loads(c.proto.spec)["layout"].get("annotations", []))]
    return fig


def test_choosing_a_saturating_controller_changes_alpha_and_says_why(experiment, plotly_array):
    at, _array = experiment, plotly_array
    fig = _alpha_figure(at)
    assert ALPHA_TITLE in [a["text"] for a in fig["layout"]["annotations"]] and len(fig["data"]) == 2
    linear_alpha = _array(fig["data"][0]["y"])
    at.radio(key="w_c_nl").set_value("saturation").run()
    assert not at.exception and not at.error
    assert at.number_input(key="w_c_nl_par").value == pytest.approx(0.05)
    assert any("is nonlinear: α = V_l u − U_l(−y)" in c.value for c in at.caption)
    fig = _alpha_figure(at)
    assert ALPHA_TITLE_NONLINEAR in [a["text"] for a in fig["layout"]["annotations"]]
    names = [d["name"] for d in fig["data"]]
    assert names == ["α", "β", "U_lin r1 + V_l r2 (linear C)"]
    # what the page draws is α of the nonlinear loop, computed as the library computes it
    data = simulate(ExperimentSettings(controller_nonlinearity=("saturation", 0.05)))
    alpha = alpha_beta(data, coprime_factors().with_controller_nonlinearity("saturation", 0.05))[0]
    drawn = _array(fig["data"][0]["y"])
    assert np.allclose(drawn, alpha[:drawn.size], rtol=0, atol=1e-12)
    assert np.allclose(_array(fig["data"][2]["y"]), linear_alpha, rtol=0, atol=1e-12)  # the linear C's α
    assert np.max(np.abs(drawn - linear_alpha)) > 1e-3                                # and they part
    assert at.session_state["_settings"].to_query() == {"c_nl": "saturation"}


def test_the_link_reopens_the_controller_and_a_bad_one_is_named():
    link = Settings(experiment=ExperimentSpec(c_nl="deadzone", c_nl_par=0.02)).to_query()
    assert link == {"c_nl": "deadzone", "c_nl_par": "0.02"}
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update(link)
    at.run()
    at.switch_page("views/experiment.py").run()
    assert not at.exception and not at.error
    assert at.radio(key="w_c_nl").value == "deadzone"
    assert at.number_input(key="w_c_nl_par").value == pytest.approx(0.02)
    bad = AppTest.from_file(APP, default_timeout=60)
    bad.query_params.update({"c_nl": "backlash"})
    bad.run()
    assert not bad.exception
    assert any("`c_nl`" in w.value and "none, deadzone, saturation" in w.value for w in bad.warning)


def test_a_zero_saturation_level_is_an_error_naming_the_controller(experiment):
    at = experiment
    at.radio(key="w_c_nl").set_value("saturation").run()
    at.number_input(key="w_c_nl_par").set_value(0.0).run()
    assert not at.exception
    assert any("controller nonlinearity c" in e.value and "> 0" in e.value for e in at.error)


def test_the_settings_export_states_the_controller_it_ran(experiment):
    at = experiment
    at.radio(key="w_c_nl").set_value("saturation").run()
    (button,) = [b for b in at.get("download_button") if b.proto.label == "Settings JSON"]
    del button  # AppTest does not expose a download's content: the same dict is built here
    settings = at.session_state["_settings"]
    core = settings.experiment.settings().to_dict()
    assert core["controller"]["nonlinearity"] == {"kind": "saturation", "parameter": [0.05]}
    assert settings.coprime_factors().to_dict()["controller_nonlinearity"]["kind"] == "saturation"


def test_the_identification_page_fits_the_nonlinear_loop_exactly(experiment):
    at = experiment
    at.radio(key="w_c_nl").set_value("deadzone").run()
    at.number_input(key="w_c_nl_par").set_value(0.02).run()
    at.switch_page("views/identification.py").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception and not at.error
    stored = at.session_state["_ident_result"]
    assert stored.result.status == "converged"
    assert np.all(np.abs(at.dataframe[0].value["error"].to_numpy()) < 1e-8)


def test_the_monte_carlo_page_runs_the_linear_twin_only_when_asked(experiment):
    at = experiment
    at.radio(key="w_c_nl").set_value("saturation").run()
    at.switch_page("views/monte_carlo.py").run()
    at.number_input(key="w_mc_runs").set_value(2).run()
    at.text_input(key="w_mc_sigma2").input("5e-6").run()
    assert any("× 2 controllers" not in i.value for i in at.info)
    at.toggle(key="w_mc_linear_too").set_value(True).run()
    assert any("1 level × 2 estimators × 2 controllers = 8 identifications" in i.value for i in at.info)
    at.button(key="mc_run").click().run()
    assert not at.exception and not at.error
    linear = at.session_state["_mc_result_linear"]
    assert linear.settings.base.controller_nonlinearity is None
    assert at.session_state["_mc_result"].settings.base.controller_nonlinearity == ("saturation", 0.05)
    assert any("The same study with the linear controller" in h.value for h in at.subheader)
    # a linear controller: no toggle, one study
    at.switch_page("views/experiment.py").run()
    at.radio(key="w_c_nl").set_value("none").run()
    at.switch_page("views/monte_carlo.py").run()
    assert not [t for t in at.toggle if t.key == "w_mc_linear_too"]


def test_the_experiment_page_checks_the_factors_differential_coprimeness(experiment):
    at = experiment
    labels = [m.label for m in at.metric]
    assert not any(label.startswith("W_x a unit") for label in labels)  # a linear C: the Bezout identity
    at.radio(key="w_c_nl").set_value("saturation").run()
    (unit,) = [m for m in at.metric if m.label.startswith("W_x a unit")]
    assert unit.value == "yes" and "a unit" in unit.proto.help
    # a dead-zone under a PI controller: V_l(1) = 0, so W_0 = D_l V_l is no unit (Remark 2.2)
    at.radio(key="w_c_nl").set_value("deadzone").run()
    at.number_input(key="w_c_nl_par").set_value(0.02).run()
    at.text_input(key="w_c_num").input("0.5, -0.3").run()
    at.text_input(key="w_c_den").input("1, -1").run()
    assert not at.exception
    (unit,) = [m for m in at.metric if m.label.startswith("W_x a unit")]
    assert unit.value == "no" and "is not a unit" in unit.proto.help
