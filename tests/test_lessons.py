"""Tests of hansen_app.lessons, the lesson picker of the Overview page, and each lesson's
claim checked on the numbers its page shows (issue 14): loaded from the Overview, run on
the page the lesson names. Also what the servo lesson shows on the other pages: the pole
plot of the Experiment page and the direct method's refusal on the Monte Carlo and
Compare pages (issue 13).

The lessons' numbers come from fixed seeds; the stories only claim what holds over other
seeds too. Measured with the library (study seeds or experiment seeds 0..19):

* coloured noise (σ² = 5e-5, ρ = 0.9, K = 10): largest |bias| with white noise ≤ 4.4e-3
  (Hansen) and ≤ 2.8e-3 (direct, below the Hansen scheme's in 20 of 20); with coloured
  noise ≤ 4.2e-3 (Hansen) and ≥ 3.4e-2 (direct, always in â): ≥ 10.7 times the Hansen bias.
* linear model (σ² = 5e-6): converged in 20 of 20; fit β 73.0–75.1 %, y 65.6–67.7 %;
  with the backlash model 94.8–95.3 % and 93.2–93.9 %; V_N 24–29 times larger.
* low SNR (σ² = 5e-6, 5e-4, 5e-3, K = 10): at 5e-6 the Hansen |bias| ≤ 1.1e-3 and below
  its std; at 5e-3 the bias of b̂ and ŵ ≤ −0.049 and ≥ 1.47 std; the direct method's
  |bias| of ŵ ≤ 1/9 of the Hansen scheme's.
* paper gradient (σ² = 5e-6): the paper's (6.11) converges for none of seeds 0..19
  (stalled or the iteration limit), the exact gradient for all, in 6–14 iterations,
  ending within 6e-5 of the paper's end point.
* local minima (θ[0] = (−0.5, 1.0, 0.3)): one start "not_identifiable" for all seeds,
  σ² = 0 and 5e-6; 16 starts converged at the truth (6 or 7 of them reach it).
* nonlinear controller (C = 1 ∘ saturation(0.05), 24 and 14 dB, K = 20, study and experiment
  seeds 0, 1, 2): at 14 dB the bias of b̂ is −8.1e-3 … −9.6e-3 under the saturating controller
  and −3.3e-3 … −4.4e-3 under C_lin = 1 alone, 2.2–2.4 times as much, and 1.7–2.2 times b̂'s
  spread (std 4.3e-3 … 4.8e-3).
* closed-loop methods (the paper's plant at 14 dB, K = 20, study seeds 0..2): two-stage and
  projection â +0.045 … +0.050 with white and coloured noise, 10.7–14 times the largest |bias|
  of the Hansen scheme, indirect and direct PEM over every parameter (3.3e-3 … 4.2e-3); the
  direct method's â +7.7e-3 … +1.1e-2 with coloured noise, |â| ≤ 8.5e-4 with white; direct
  PEM's |â| ≤ 4.8e-4 with coloured noise.
"""

from __future__ import annotations

import base64
import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import figures, live
from hansen_app.checks import loop_poles, refusals, study_settings_note, without_refused
from hansen_app.lessons import LESSONS, lesson
from hansen_app.settings import IdentSpec, Settings, StudySpec, ViewSpec
from hansen_core import (
    METHOD_LABELS,
    STATUS_MESSAGES,
    ExperimentSettings,
    ModelStructure,
    Plant,
    StudySettings,
    TransferFunction,
    coprime_factors,
    gauss_newton,
    simulate,
)

APP = str(Path(__file__).resolve().parent.parent / "app.py")
SERVO = LESSONS["servo"]
SERVO_TRUTH = np.array([-1.0, 0.5, 0.1])
#: The sentence of the library's refusal (hansen_core.problems.DirectProblem.infeasibility).
DIRECT_NEEDS_STABLE = ("the direct output-error predictor runs the model open loop and needs a stable "
                       "model; the Hansen scheme does not")


#: Each test starts with empty Streamlit caches (the fixture is in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _identify(settings: Settings):
    data = simulate(settings.experiment.settings())
    ident = settings.ident
    return gauss_newton(ident.problem(data, settings.coprime_factors()), ident.theta0(), **ident.options())


# ---------------------------------------------------------------- the lessons as data

@pytest.mark.parametrize("key", LESSONS, ids=LESSONS.keys())
def test_every_lesson_builds_valid_settings_and_points_to_a_page(key):
    x = lesson(key)
    assert x.key == key and x.title and len(x.story.split()) > 30
    experiment = x.settings.experiment.settings()   # validated by the core: C stabilises the plant
    factors = x.settings.coprime_factors()          # and P0
    data = simulate(experiment)                     # the experiment simulates
    assert np.all(np.isfinite(data.y))
    x.settings.ident.problem(data, factors)         # the model, its θ[0] and the data filter
    x.settings.study.study_settings(experiment, factors, x.settings.ident)      # Monte Carlo levels
    x.settings.compare.study_settings(experiment, factors, x.settings.ident)    # Compare methods
    assert (Path(APP).parent / x.next_page).is_file()


def test_loading_a_lesson_keeps_the_sessions_display_options():
    current = Settings(view=ViewSpec(pause=0.0))
    loaded = SERVO.apply(current)
    assert loaded.view == replace(current.view, lesson="servo")  # and the lesson named, for the link
    assert replace(loaded, view=SERVO.settings.view) == SERVO.settings


def test_an_unknown_lesson_names_the_known_ones():
    with pytest.raises(KeyError, match=r"no lesson 'x'; known: figure-6.1, coloured-noise, linear-model, low-snr, "
                                 r"paper-gradient, local-minima, servo"):
        lesson("x")


def test_the_servo_lesson_is_an_integrator_under_proportional_control_and_the_loop_is_stable():
    exp = SERVO.settings.experiment.settings()
    assert exp.plant.theta == tuple(SERVO_TRUTH)
    assert exp.controller.num == (0.8,) and exp.controller.den == (1.0,)
    poles = loop_poles(exp.plant, exp.controller)
    np.testing.assert_allclose(poles.open_loop, [1.0], atol=1e-15)     # the integrator
    np.testing.assert_allclose(poles.closed_loop, [0.6], atol=1e-15)   # 1 − b·C = 1 − 0.4
    assert not poles.plant_stable and poles.loop_stable
    # the integrating nominal model: D_l = (z − 1)/(z − 0.68) has its zero on the circle
    f = SERVO.settings.coprime_factors()
    np.testing.assert_allclose(f.D_l.zeros(), [1.0], atol=1e-15)
    assert f.D_l.is_stable and f.bezout_residual <= 1e-12


def test_the_servo_lessons_claim_the_hansen_scheme_recovers_the_plant():
    # The story says: from θ[0] = [0.1, 0.4, 0] the Hansen scheme recovers a = −1, b = 0.5,
    # w = 0.1, close but not exact at σ² = 5·10⁻⁶ (SNR ≈ 28 dB). Measured over seeds 0..9:
    # largest errors 1.2e-3 (a), 1.6e-3 (b), 5e-4 (w); seed 0 (the lesson's) 8e-4.
    result = _identify(SERVO.settings)
    assert result.success, result.message
    assert SERVO.settings.ident.theta0() == (0.1, 0.4, 0.0)
    np.testing.assert_allclose(result.theta, SERVO_TRUTH, atol=2e-3)
    assert np.max(np.abs(result.theta - SERVO_TRUTH)) > 1e-5     # "not exact": noise is present
    # and without noise exactly
    clean = _identify(replace(SERVO.settings, experiment=replace(SERVO.settings.experiment, sigma2=0.0)))
    assert clean.success
    np.testing.assert_allclose(clean.theta, SERVO_TRUTH, atol=1e-8)


def test_the_servo_lessons_claim_the_direct_method_is_refused():
    data = simulate(SERVO.settings.experiment.settings())
    why = refusals(data.settings.plant, ("hansen-exact", "hansen-paper", "direct"))
    assert list(why) == ["direct"] and DIRECT_NEEDS_STABLE in why["direct"]
    paper = simulate(Settings().experiment.settings())
    assert refusals(paper.settings.plant, ("hansen-exact", "direct")) == {}


def test_the_figure_6_1_lesson_is_the_papers_example():
    x = LESSONS["figure-6.1"]
    assert x.settings == Settings()
    result = _identify(x.settings)
    assert result.status == "converged"
    np.testing.assert_allclose(result.theta, [0.2, 0.5, 0.1], atol=1e-8)


# ---------------------------------------------------------------- page logic outside the pages

@pytest.mark.parametrize("a, b, expected", [
    (-1.0, 0.5, ["open-loop unstable (a pole at z = 1, on the unit circle)", "the loop is stable",
                 "largest |z| = 0.6"]),
    (-1.2, 0.5, ["open-loop unstable (a pole at z = 1.2)", "the loop is stable", "largest |z| = 0.8"]),
    (0.2, 0.5, ["No pole is outside the unit circle", "largest |z| = 0.6"]),
    (1.2, 0.5, ["The loop is unstable (a closed-loop pole at z = -1.6)", "C does not stabilise"]),
], ids=["integrator", "unstable-pole", "stable", "unstable-loop"])
def test_the_pole_caption_says_which_poles_are_outside_the_unit_circle(a, b, expected):
    caption = loop_poles(Plant.first_order(a, b, 0.1), TransferFunction((0.8,), (1.0,))).caption()
    for text in expected:
        assert text in caption, caption


def test_the_pole_caption_lists_a_complex_pair_outside_the_circle():
    plant = Plant(ModelStructure(2, 2), (-2.2, 1.3, 1.7, -1.24, 0.1))   # poles 1.1 ± 0.3j
    caption = loop_poles(plant, TransferFunction((1.0,), (1.0,))).caption()
    assert "poles at z = 1.1+0.3j (|z| = 1.14); z = 1.1-0.3j (|z| = 1.14)" in caption
    assert "the loop is stable" in caption


def test_the_pole_map_draws_the_circle_and_both_sets_of_poles():
    fig = figures.pole_map(np.array([1.2]), np.array([0.3 + 0.4j, 0.3 - 0.4j]))
    circle, plant, loop = fig.data
    np.testing.assert_allclose(np.hypot(circle.x, circle.y), 1.0, atol=1e-12)
    assert tuple(plant.x) == (1.2,) and tuple(loop.y) == (0.4, -0.4)
    assert fig.layout.yaxis.scaleanchor == "x"
    assert fig.layout.xaxis.range[1] >= 1.2


def test_without_refused_drops_only_the_refused_method():
    study = StudySettings(runs=2, methods=("hansen-exact", "direct"))
    assert without_refused(study, {}) is study
    assert without_refused(study, {"direct": "refused"}).methods == ("hansen-exact",)
    assert without_refused(replace(study, methods=("direct",)), {"direct": "refused"}) is None


def test_the_study_takes_every_identification_setting_but_the_starts():
    caption, warning = study_settings_note(IdentSpec())
    assert "θ[0]" in caption and "step γ" in caption and "data filter L" in caption and warning is None
    _, warning = study_settings_note(IdentSpec(starts=8))
    assert warning == "The Identification page asks for 8 starts: each run of the study uses one, from θ[0]."
    ident = IdentSpec(fix=("w",), step=0.5, l_num="1", l_den="1, -0.5", ftol=1e-6)
    study = StudySpec(runs=2).study_settings(ExperimentSettings(), coprime_factors(), ident)
    assert (study.fixed, study.step, study.ftol) == (("w",), 0.5, 1e-6)
    assert study.data_filter.den == (1.0, -0.5)


# ---------------------------------------------------------------- the dashboard

def _array(value) -> np.ndarray:
    """A plotly array from the figure JSON (plotly ≥ 6 encodes them as base64 ``bdata``)."""
    if isinstance(value, dict):
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"])
    return np.asarray(value, dtype=float)


def _loaded(key: str) -> AppTest:
    """A new session with the lesson ``key`` loaded from the Overview's picker in one click."""
    at = AppTest.from_file(APP, default_timeout=60).run()
    at.selectbox(key="lesson_pick").set_value(key).run()
    at.button(key="load_lesson").click().run()
    assert not at.exception
    assert at.session_state["_settings"] == LESSONS[key].apply(Settings())
    return at


def _on_its_page(key: str) -> AppTest:
    """The lesson ``key`` loaded, on the page it names."""
    return _loaded(key).switch_page(LESSONS[key].next_page).run()


def _run_identification(at: AppTest):
    """Press Run on the Identification page without the live pause; the stored result."""
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception and not at.error
    return at.session_state["_ident_result"].result


def _status_line(at: AppTest) -> str:
    """The status box of the Identification page: green when converged, else a warning."""
    lines = [x.value for x in [*at.success, *at.warning] if x.value.startswith(tuple(STATUS_MESSAGES.values()))]
    assert len(lines) == 1, lines
    return lines[0]


def _fits(at: AppTest) -> tuple[float, float]:
    """Fit % of β and of y as the validation panel's caption shows them (its tab opened)."""
    at.session_state[live.tab_key("_ident_result")] = "Validation"
    at.run()
    found = [re.search(r"fit: β (-?[\d.]+) %, y \(re-simulated\) (-?[\d.]+) %", c.value) for c in at.caption]
    (match,) = [m for m in found if m]
    return float(match[1]), float(match[2])


@pytest.fixture
def servo_app() -> AppTest:
    return _loaded("servo")


def test_the_overview_loads_the_servo_lesson_in_one_click(servo_app):
    at = servo_app
    assert at.session_state["_settings"] == SERVO.apply(Settings())
    assert any("Loaded: A position servo" in s.value for s in at.success)
    links = at.get("page_link")
    assert [link.proto.label for link in links] == [SERVO.next_label]
    assert links[0].proto.page == "experiment"
    # the shared link holds the lesson too
    query = at.session_state["_settings"].to_query()
    assert {k: query[k] for k in ("a", "sigma2", "c_num", "p0_num", "p0_den")} == {
        "a": "-1.0", "sigma2": "5e-06", "c_num": "0.8", "p0_num": "0.4", "p0_den": "1, -1"}


def test_the_experiment_page_shows_an_unstable_plant_in_a_stable_loop(servo_app):
    at = servo_app.switch_page("views/experiment.py").run()
    assert not at.exception and not at.error
    assert at.number_input(key="w_a").value == -1.0          # not clamped to a stable plant
    assert at.text_input(key="w_c_num").value == "0.8"
    assert at.text_input(key="w_p0_den").value == "1, -1"
    charts = {c.proto.id.rsplit("-", 1)[-1]: json.loads(c.proto.spec) for c in at.get("plotly_chart")}
    traces = {t["name"]: t for t in charts["fig_poles"]["data"]}
    plant, loop = traces["plant, open loop (×)"], traces["loop with C, closed loop (○)"]
    np.testing.assert_allclose(_array(plant["x"]), [1.0], atol=1e-12)
    np.testing.assert_allclose(_array(loop["x"]), [0.6], atol=1e-12)
    captions = [c.value for c in at.caption]
    assert any("The plant is open-loop unstable" in c and "the loop is stable" in c for c in captions), captions
    assert [m.value for m in at.metric if m.label.startswith("C stabilizes")] == ["yes"]


def test_the_experiment_page_draws_the_poles_of_an_unstable_loop_with_its_error():
    at = AppTest.from_file(APP, default_timeout=60).run()
    at.switch_page("views/experiment.py").run()
    at.number_input(key="w_a").set_value(-1.2).run()
    at.text_input(key="w_c_num").input("0.1").run()          # χ = z − 1.15: not stabilised
    assert not at.exception
    assert any("does not stabilize the plant's linear part" in e.value for e in at.error)
    assert any("The loop is unstable (a closed-loop pole at z = 1.15)" in c.value for c in at.caption)


def test_the_monte_carlo_page_leaves_the_direct_method_out_and_says_why(servo_app):
    at = servo_app.switch_page("views/monte_carlo.py").run()
    assert not at.exception
    assert any(DIRECT_NEEDS_STABLE in i.value for i in at.info)
    at.number_input(key="w_mc_runs").set_value(2).run()
    at.text_input(key="w_mc_sigma2").input("5e-6").run()
    at.button(key="mc_run").click().run()
    assert not at.exception and not at.error
    assert at.session_state["_mc_result"].settings.methods == ("hansen-exact",)
    assert set(at.dataframe[0].value["method"]) == {"Hansen (exact ψ)"}
    assert any(DIRECT_NEEDS_STABLE in i.value for i in at.info)   # still said after the run


def test_the_monte_carlo_page_says_a_study_uses_one_start(servo_app):
    at = servo_app
    at.session_state["_settings"] = replace(at.session_state["_settings"],
                                            ident=IdentSpec(fix=("w",), step=0.5, starts=4))
    at.switch_page("views/monte_carlo.py").run()
    assert not at.exception
    assert any("asks for 4 starts" in w.value for w in at.warning)


def test_the_compare_page_runs_the_hansen_scheme_alone_and_says_why(servo_app):
    at = servo_app.switch_page("views/compare.py").run()
    at.number_input(key="w_cmp_runs").set_value(2).run()
    at.button(key="cmp_run").click().run()
    assert not at.exception and not at.error
    assert any(DIRECT_NEEDS_STABLE in i.value and "Only Hansen (exact ψ) is run" in i.value for i in at.info)
    white, coloured = at.dataframe[0].value, at.dataframe[1].value
    assert list(white.columns) == list(coloured.columns) == ["Hansen (exact ψ)"]
    assert np.all(np.abs(white["Hansen (exact ψ)"]) < 0.01)


# ---------------------------------------------------------------- each lesson's claim on its page

HANSEN, DIRECT = METHOD_LABELS["hansen-exact"], METHOD_LABELS["direct"]


@pytest.mark.parametrize("key", LESSONS, ids=LESSONS.keys())
def test_every_lesson_loads_in_one_click_and_links_to_its_page(key):
    at = _loaded(key)
    assert any(f"Loaded: {LESSONS[key].title}" in s.value for s in at.success)
    (link,) = at.get("page_link")
    assert link.proto.label == LESSONS[key].next_label
    at.switch_page(LESSONS[key].next_page).run()
    assert not at.exception and not at.error


def test_the_figure_6_1_lesson_reaches_the_truth_and_is_close_with_noise():
    # "Without noise the estimates reach the true values"; at σ² = 5e-6 "close, but not exact".
    at = _on_its_page("figure-6.1")
    assert _run_identification(at).status == "converged" and _status_line(at).startswith("converged")
    errors = at.dataframe[0].value["error"].to_numpy()
    assert np.all(np.abs(errors) < 1e-8), errors
    at.switch_page("views/experiment.py").run()
    at.number_input(key="w_sigma2").set_value(5e-6).run()
    at.switch_page("views/identification.py").run()
    noisy = _run_identification(at)
    errors = at.dataframe[0].value["error"].to_numpy()
    assert noisy.status == "converged" and np.all(np.abs(errors) < 5e-3) and np.max(np.abs(errors)) > 1e-4


def test_the_servo_lesson_recovers_the_integrator_on_the_identification_page():
    at = _loaded("servo").switch_page("views/identification.py").run()
    result = _run_identification(at)
    assert _status_line(at).startswith("converged") and result.theta[0] < -0.99   # â → −1
    errors = at.dataframe[0].value["error"].to_numpy()
    assert np.all(np.abs(errors) < 2e-3) and np.max(np.abs(errors)) > 1e-5     # close, not exact


def test_the_coloured_noise_lesson_the_direct_method_is_biased_only_with_coloured_noise():
    at = _on_its_page("coloured-noise")
    at.button(key="cmp_run").click().run()
    assert not at.exception and not at.error
    white, coloured = (at.dataframe[i].value.abs().max() for i in (0, 1))   # largest |bias| per method
    # white noise: the direct method's noise model is right, so it is consistent (here even
    # less biased than the Hansen scheme); both below 5e-3
    assert white[DIRECT] < white[HANSEN] < 5e-3
    # coloured noise: the direct â is off by about 0.04, ten times the Hansen scheme's bias,
    # which stays at its white-noise size
    assert coloured[DIRECT] > 0.03 and coloured[DIRECT] > 5 * coloured[HANSEN]
    assert at.dataframe[1].value[DIRECT].abs().idxmax() == "a"
    assert coloured[HANSEN] < 5e-3
    captions = [c.value for c in at.caption if c.value.startswith("largest |bias|")]
    assert captions[1] == f"largest |bias|: {HANSEN} {coloured[HANSEN]:.1e}, {DIRECT} {coloured[DIRECT]:.1e}"


def test_the_linear_model_lesson_converges_but_fits_worse_than_the_backlash_model():
    at = _on_its_page("linear-model")
    linear = _run_identification(at)
    assert linear.param_names == ("a", "b")
    assert linear.status == "inadequate" and linear.termination     # Gauss–Newton converged …
    assert _status_line(at).startswith("not adequate")              # … to a fit that is not adequate
    fit_beta, fit_y = _fits(at)
    assert 70 < fit_beta < 78 and 62 < fit_y < 71              # … to about 74 % and 66 %
    at.radio(key="w_model_nl").set_value("backlash").run()
    backlash = _run_identification(at)
    assert backlash.param_names == ("a", "b", "w") and backlash.status == "converged"
    bl_beta, bl_y = _fits(at)
    assert bl_beta > 93 and bl_y > 91 and bl_beta > fit_beta + 15 and bl_y > fit_y + 20
    assert linear.cost > 20 * backlash.cost                    # V_N about 25-fold


def test_the_low_snr_lesson_shows_the_schemes_own_bias_at_low_snr():
    at = _on_its_page("low-snr")
    at.button(key="mc_run").click().run()
    assert not at.exception and not at.error
    table = at.dataframe[0].value.set_index(["method", "σ²", "parameter"])
    hansen, direct = table.loc[HANSEN], table.loc[DIRECT]
    high, low = 5e-6, 5e-3
    assert round(hansen.loc[high, "SNR (dB)"].iloc[0]) == 25 and round(hansen.loc[low, "SNR (dB)"].iloc[0]) == -2
    # at 25 dB: about 1e-3 or less, inside the spread
    assert np.all(hansen.loc[high, "bias"].abs() < 2e-3)
    assert np.all(hansen.loc[high, "bias"].abs() < hansen.loc[high, "std"])
    # at −2 dB: b̂ and ŵ 0.05–0.08 too small, more than their std
    for name in ("b", "w"):
        bias, std = hansen.loc[(low, name), ["bias", "std"]]
        assert -0.09 < bias < -0.04 and abs(bias) > std, (name, bias, std)
    # the direct method (white noise: its noise model is right) is far less biased
    assert abs(direct.loc[(low, "w"), "bias"]) < abs(hansen.loc[(low, "w"), "bias"]) / 5


def test_the_nonlinear_controller_lesson_the_noise_in_alpha_adds_to_the_bias():
    at = _on_its_page("nonlinear-controller")
    assert at.toggle(key="w_mc_linear_too").value                  # the study runs twice
    at.button(key="mc_run").click().run()
    assert not at.exception and not at.error
    (table,) = [d.value for d in at.dataframe if "bias φ_c" in d.value.columns]
    table = table.set_index(["method", "parameter"])
    low = table[table["SNR φ_c (dB)"] < 20].loc[HANSEN]
    assert len(table) == 6 and np.all(np.abs(low["SNR φ_c (dB)"] - 14) < 1) and np.all(np.abs(low["SNR linear C (dB)"] - 14) < 1)
    bias_nl, bias_lin, std_nl = low.loc["b", ["bias φ_c", "bias linear C", "std φ_c"]]
    # "b̂ about 0.008 too small under the saturating controller, more than twice its bias under
    # the linear one (about 0.003), and about twice its spread"
    assert -0.011 < bias_nl < -0.006 and -0.005 < bias_lin < -0.002, (bias_nl, bias_lin)
    assert abs(bias_nl) > 2 * abs(bias_lin) and abs(bias_nl) > 1.5 * std_nl
    note = [i.value for i in at.info if i.value.startswith("At 14 dB")]
    assert note and "estimate of b is biased by" in note[0] and "times as much" in note[0]
    # and without noise the scheme recovers the plant exactly under this controller
    at.switch_page("views/identification.py").run()
    assert _run_identification(at).status == "converged"
    assert np.all(np.abs(at.dataframe[0].value["error"].to_numpy()) < 1e-8)


def test_the_closed_loop_methods_lesson_two_stage_fails_on_the_nonlinear_plant():
    at = _on_its_page("closed-loop-methods")
    at.button(key="cmp_run").click().run(timeout=300)  # 2 noises × 6 methods × K: about a minute
    assert not at.exception and not at.error
    (table,) = [d.value for d in at.dataframe if "bias / s.e." in d.value.columns]
    assert (table["SNR (dB)"].round() == 14).all()
    bias = table.set_index(["method", "noise", "parameter"])["bias"]
    white, coloured = "white noise", "coloured noise (ρ = 0.9)"
    label = METHOD_LABELS.get
    good = [label(m) for m in ("hansen-exact", "direct-pem", "indirect")]
    for noise in (white, coloured):
        for m in ("two-stage", "projection"):                      # "â about 0.05 too large"
            assert 0.03 < bias[(label(m), noise, "a")] < 0.07
            others = max(abs(bias[(g, noise, p)]) for g in good for p in ("a", "b", "w"))
            assert bias[(label(m), noise, "a")] > 10 * others       # "ten times and more"
    assert 0.005 < bias[(DIRECT, coloured, "a")] < 0.02             # "about 0.01 too large"
    assert abs(bias[(DIRECT, white, "a")]) < 0.002                  # "fine with white noise"
    assert abs(bias[(label("direct-pem"), coloured, "a")]) < 0.002  # "unbiased again"
    assert np.allclose(bias.xs(HANSEN, level="method"), bias.xs(label("indirect"), level="method"), atol=1e-9)
    notes = [i.value for i in at.info if i.value.startswith("With coloured noise")]
    assert notes and "two-stage" in notes[0] and "projection" in notes[0]


def test_the_paper_gradient_lesson_stalls_and_the_exact_gradient_converges():
    at = _on_its_page("paper-gradient")
    assert at.radio(key="w_gradient").value == "paper"
    paper = _run_identification(at)
    assert paper.status == "stalled" and _status_line(at).startswith("stalled") and 12 <= paper.n_iter <= 30
    # it creeps on by probes of V_N (steps of size 0), since its step is not downhill
    assert sum(r.step == 0.0 for r in paper.history[1:]) >= 5
    at.radio(key="w_gradient").set_value("exact").run()
    exact = _run_identification(at)
    assert exact.status == "converged" and _status_line(at).startswith("converged") and exact.n_iter == 6
    np.testing.assert_allclose(paper.theta, exact.theta, atol=1e-3)   # about 1e-4 from where it stopped


def test_the_local_minima_lesson_one_start_is_trapped_and_sixteen_find_the_truth():
    truth = np.array([0.2, 0.5, 0.1])
    at = _on_its_page("local-minima")
    single = _run_identification(at)
    assert single.status == "not_identifiable" and _status_line(at).startswith("not identifiable")
    assert any("backlash never moves" in w.value for w in at.warning)
    assert np.max(np.abs(single.theta - truth)) > 0.5
    at.number_input(key="w_starts").set_value(16).run()
    multi = _run_identification(at)
    assert multi.status == "converged" and "best of 16 starts" in _status_line(at)
    np.testing.assert_allclose(multi.theta, truth, atol=1e-8)
    np.testing.assert_allclose(at.dataframe[0].value["error"], 0.0, atol=1e-8)
    minima = at.dataframe[1].value                             # the end points of the starts
    failed = re.search(r"(\d+) could not be run", _status_line(at))  # ψ overflows at a start
    assert minima["starts"].sum() + (int(failed.group(1)) if failed else 0) == 16
    assert len(minima) > 2 and minima["status"].iloc[0] == "converged"


def test_the_shared_link_of_a_loaded_lesson_opens_on_that_lesson():
    at = _loaded("servo")
    link = dict(at.query_params)
    assert link["lesson"] == "servo"
    fresh = AppTest.from_file(APP, default_timeout=60)
    for k, v in link.items():
        fresh.query_params[k] = v
    fresh.run()
    assert not fresh.exception
    assert fresh.selectbox(key="lesson_pick").value == "servo"
    assert any(s.value.startswith(f"Loaded: {LESSONS['servo'].title}") for s in fresh.success)
    assert fresh.session_state["_settings"] == LESSONS["servo"].apply(Settings())


def test_the_lesson_card_begins_with_the_whole_title():
    """Issue 23, item 6: on a phone the select box cuts 4 of the 9 titles; the card below it
    says the whole title of the lesson chosen."""
    at = AppTest.from_file(APP, default_timeout=60).run()
    for key, chosen in LESSONS.items():
        at.selectbox(key="lesson_pick").set_value(key).run()
        assert not at.exception
        titles = [m.value for m in at.markdown if m.value == f"**{chosen.title}**"]
        assert titles, f"no title in the card of {key}"
