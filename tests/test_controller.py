"""Nonlinear feedback (issue 22): C = C_lin ∘ φ_c, U_l = U_lin ∘ φ_c, in every layer.

The scheme with a nonlinear U_l: α of section 4.2 from the data, the model loop (5.4) and its
sensitivity (5.6) with ΔU_l, the experiment's loop, the factor check of section 2, the CLI,
and the bias the noise causes by entering α (4.3).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hansen_core import (DirectProblem, ExperimentSettings, HansenError, HansenProblem, coprime_factors,
                         fit, read_data_csv, simulate)
from hansen_core import kernels
from hansen_core.cli import main
from hansen_core.controller import CONTROLLER_NONLINEARITIES, Controller, controller_nonlinearity
from hansen_core.coprimeness import UNIT_FLOOR, differential_coprimeness
from hansen_core.data import DataSet
from hansen_core.lti import TransferFunction as TF
from hansen_core.nonlinear import NONLINEARITY, static_nonlinearity
from hansen_core.validation import validate
from hansen_core.youla import HansenPredictor, alpha_beta, alpha_linear

TRUTH = np.array([0.2, 0.5, 0.1])
THETA0 = (0.1, 0.4, 0.0)
#: The issue's two controllers: an error limiter and a controller that ignores small errors.
CONTROLLERS = {"saturation 0.05": ("saturation", 0.05), "deadzone 0.02": ("deadzone", 0.02)}
C_DYNAMIC = TF((0.8, -0.4), (1.0, -0.2), "C")


def _factors(nl, controller=None):
    f = coprime_factors() if controller is None else coprime_factors(controller)
    return f if nl is None else f.with_controller_nonlinearity(*nl)


# --- the controller object ---------------------------------------------------------------

def test_the_controller_applies_phi_c_then_the_linear_part():
    C = Controller(C_DYNAMIC, ("saturation", 0.05))
    e = np.array([0.01, 0.2, -0.2, 0.03, 0.0])
    assert np.array_equal(C.error_map(e), np.clip(e, -0.05, 0.05))
    assert np.allclose(C(e), C_DYNAMIC.filter(np.clip(e, -0.05, 0.05)), rtol=0, atol=1e-15)
    assert C.slope(e).tolist() == [1.0, 0.0, 0.0, 1.0, 1.0]
    assert str(C) == f"{C_DYNAMIC} ∘ saturation(c = 0.05)"
    assert C.to_dict()["nonlinearity"] == {"kind": "saturation", "parameter": [0.05]}
    assert Controller(C_DYNAMIC).is_linear and "nonlinearity" not in Controller(C_DYNAMIC).to_dict()
    dz = Controller(TF((1.0,), (1.0,)), ("deadzone", 0.02))
    assert dz.error_map(np.array([0.005, 0.03, -0.03])).tolist() == pytest.approx([0.0, 0.02, -0.02])


@pytest.mark.parametrize("kind, par, words", [
    ("backlash", 0.1, ["controller nonlinearity", "deadzone, saturation, none"]),
    ("saturation", 0.0, ["controller nonlinearity c", "> 0"]),
    ("deadzone", -0.1, ["controller nonlinearity w", ">= 0"]),
    ("saturation", float("nan"), ["controller nonlinearity c", "finite"]),
])
def test_a_bad_controller_nonlinearity_is_refused_by_name(kind, par, words):
    with pytest.raises(ValueError) as info:
        controller_nonlinearity(kind, par)
    for w in words:
        assert w in str(info.value)
    with pytest.raises(HansenError):
        ExperimentSettings(controller_nonlinearity=(kind, par))


def test_the_controller_nonlinearities_are_the_registrys_static_kinds():
    for kind in CONTROLLER_NONLINEARITIES:
        assert kind == "none" or (NONLINEARITY[kind].static and NONLINEARITY[kind].parameters)


# --- the loop, α, the predictor ------------------------------------------------------------

def _plain_loop(r1, r2, v, kind, par, a=0.2, b=0.5, w=0.1, nc=(1.0,), dc=(1.0,)):
    """The closed loop u = r2 + C_lin φ_c(r1 − y), y = b/(z + a) backlash(u) + v, sample by
    sample in plain Python, nothing of hansen_core: the "other program" of the issue.
    C_lin = nc/dc in powers of z⁻¹ after alignment (equal lengths, dc[0] = 1)."""
    def phi(e):
        if kind == "saturation":
            return min(max(e, -par), par)
        if kind == "deadzone":
            return e - par / 2 if e > par / 2 else (e + par / 2 if e < -par / 2 else 0.0)
        return e
    n = len(r1)
    u, y, ec, uc = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
    edge, p_prev, yhat_prev = w / 2, 0.0, 0.0
    for t in range(n):
        yhat = -a * yhat_prev + b * p_prev           # strictly proper: p up to t − 1
        y[t] = yhat + v[t]
        ec[t] = phi(r1[t] - y[t])
        acc = sum(nc[k] * ec[t - k] for k in range(len(nc)) if t - k >= 0)
        acc -= sum(dc[k] * uc[t - k] for k in range(1, len(dc)) if t - k >= 0)
        uc[t] = acc / dc[0]
        u[t] = r2[t] + uc[t]
        if u[t] > edge:                               # backlash (6.2)-(6.3)
            edge = u[t]
        elif u[t] < edge - w:
            edge = u[t] + w
        p_prev, yhat_prev = edge - w / 2, yhat
    return np.array(u), np.array(y)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_the_simulator_agrees_with_a_plain_loop(name):
    nl = CONTROLLERS[name]
    data = simulate(ExperimentSettings(controller_nonlinearity=nl, sigma2=1e-5, n=600, seed=3))
    u, y = _plain_loop(data.r1, data.r2, data.v, *nl)
    assert np.max(np.abs(u - data.u)) <= 1e-14 and np.max(np.abs(y - data.y)) <= 1e-14
    dyn = simulate(ExperimentSettings(controller=C_DYNAMIC, controller_nonlinearity=nl, n=600, seed=3))
    u, y = _plain_loop(dyn.r1, dyn.r2, dyn.v, *nl, nc=(0.8, -0.4), dc=(1.0, -0.2))
    assert np.max(np.abs(u - dyn.u)) <= 1e-14 and np.max(np.abs(y - dyn.y)) <= 1e-14


@pytest.mark.parametrize("name", CONTROLLERS)
def test_alpha_is_the_first_line_of_section_4_2(name):
    # α = V_l u − U_l(−y) = ∂U_l(−y) r1 + V_l r2, with ∂U_l(x)(r) = U_lin[φ_c(x + r) − φ_c(x)].
    nl = CONTROLLERS[name]
    for controller in (None, C_DYNAMIC):
        f = _factors(nl, controller)
        s = ExperimentSettings(controller_nonlinearity=nl, sigma2=1e-5, seed=2,
                               **({} if controller is None else {"controller": controller}))
        data = simulate(s)
        alpha, beta = alpha_beta(data, f)
        phi = lambda q: static_nonlinearity(*nl, q)[0]  # noqa: E731
        increment = f.U_l.filter(phi(data.r1 - data.y) - phi(-data.y)) + f.V_l.filter(data.r2)
        assert np.max(np.abs(alpha - increment)) <= 1e-13 * np.max(np.abs(alpha))
        assert np.array_equal(beta, f.D_l.filter(data.y) - f.N_l.filter(data.u))


def test_the_noise_enters_alpha_only_with_a_nonlinear_controller():
    # (4.3): α_v = α − ∂U_l(−y) v. A linear C gives the same α with and without noise (it
    # depends on r1, r2 only); a saturating one does not — the noise's second way in.
    for nl, same in ((None, True), (("saturation", 0.05), False)):
        f = _factors(nl)
        clean = simulate(ExperimentSettings(controller_nonlinearity=nl, seed=4))
        noisy = simulate(ExperimentSettings(controller_nonlinearity=nl, seed=4, sigma2=5e-5))
        a0, a1 = alpha_beta(clean, f)[0], alpha_beta(noisy, f)[0]
        gap = np.max(np.abs(a1 - a0)) / np.max(np.abs(a0))
        assert (gap <= 1e-12) if same else (gap >= 1e-2), (nl, gap)
    f = _factors(("saturation", 0.05))
    assert np.max(np.abs(alpha_linear(noisy, f) - alpha_beta(noisy, f)[0])) > 1e-3


@pytest.mark.parametrize("name", CONTROLLERS)
def test_the_predictor_at_the_truth_reproduces_beta(name):
    nl = CONTROLLERS[name]
    for controller in (None, C_DYNAMIC):
        f = _factors(nl, controller)
        data = simulate(ExperimentSettings(controller_nonlinearity=nl,
                                           **({} if controller is None else {"controller": controller})))
        alpha, beta = alpha_beta(data, f)
        pred = HansenPredictor(alpha, f)(TRUTH, jacobian=False)
        assert np.max(np.abs(pred.beta - beta)) <= 1e-13 * np.max(np.abs(beta))
        assert np.max(np.abs(pred.z - data.u)) <= 1e-13 * np.max(np.abs(data.u))


def _active_predictor(nl, theta, n=1500, seed=5):
    f = _factors(nl)
    data = simulate(ExperimentSettings(controller_nonlinearity=nl, n=n, seed=seed, r_std=0.2))
    pred = HansenPredictor(alpha_beta(data, f)[0], f)
    out = pred._loop(np.asarray(theta, float), jacobian=False)
    return pred, float(np.mean(out.g != 1.0))


@pytest.mark.parametrize("nl", [("saturation", 0.03), ("deadzone", 0.06)])
@pytest.mark.parametrize("theta", [TRUTH, (0.25, 0.45, 0.08), (0.1, 0.6, 0.0), (-0.3, 0.3, 0.15)])
def test_exact_psi_with_delta_U_l_matches_central_differences(nl, theta, central_difference):
    # (5.6) with ΔU_l = U_lin φ_c': ψ against central differences of β(θ), with φ_c acting
    # (slope ≠ 1: clipped, or inside the dead band) on at least 20 % of the samples.
    pred, active = _active_predictor(nl, theta)
    assert active >= 0.2, active
    theta = np.asarray(theta, float)
    psi = pred(theta).psi
    fd = central_difference(lambda th: pred(th, jacobian=False).beta, theta, rel_step=1e-7)
    err = np.linalg.norm(psi - fd, axis=0) / np.linalg.norm(fd, axis=0)
    assert np.all(err <= 1e-6), err


@pytest.mark.parametrize("kind, par", [("saturation", 0.05), ("deadzone", 0.02)])
def test_phi_c_slope_at_and_around_its_breakpoints(kind, par):
    # Around each breakpoint the slope is the central difference of φ_c (a step smaller than
    # the distance to the kink); exactly on it, the one inside (the registry's convention).
    record = NONLINEARITY[kind]
    for bp in record.breakpoints(np.array([par])):
        for delta in (1e-3, 1e-6, 1e-9):
            for q in (bp - delta, bp + delta):
                h = delta / 4
                fd = (static_nonlinearity(kind, par, np.array([q + h]))[0]
                      - static_nonlinearity(kind, par, np.array([q - h]))[0]) / (2 * h)
                assert static_nonlinearity(kind, par, np.array([q]))[1][0] == pytest.approx(fd[0], abs=1e-6)
        inside = 1.0 if kind == "saturation" else 0.0
        assert static_nonlinearity(kind, par, np.array([bp]))[1][0] == inside


def test_compiled_and_plain_kernels_agree_with_a_nonlinear_controller():
    nl = ("saturation", 0.03)
    f = _factors(nl, C_DYNAMIC)
    data = simulate(ExperimentSettings(controller=C_DYNAMIC, controller_nonlinearity=nl, n=300, seed=1,
                                       sigma2=1e-5))
    alpha = alpha_beta(data, f)[0]
    theta = np.array([0.25, 0.45, 0.08])
    compiled = HansenPredictor(alpha, f)(theta)
    with kernels.uncompiled():
        plain = HansenPredictor(alpha, f)(theta)
        u, y, _ = __import__("hansen_core.experiment", fromlist=["closed_loop"]).closed_loop(
            data.r1, data.r2, data.v, data.settings.control_law, data.settings.plant.structure,
            np.array(data.settings.plant.theta))
    assert np.array_equal(compiled.beta, plain.beta) and np.array_equal(compiled.psi, plain.psi)
    assert np.array_equal(u, data.u) and np.array_equal(y, data.y)


def test_a_linear_controller_runs_the_very_same_numbers_as_before():
    # φ_c the identity with e = 0 gives h = y exactly: the linear loop is unchanged to the bit.
    data = simulate(ExperimentSettings(sigma2=1e-5, seed=3))
    f = coprime_factors()
    alpha = alpha_beta(data, f)[0]
    a = HansenPredictor(alpha, f)(np.array([0.25, 0.45, 0.08]))
    b = HansenPredictor(alpha, f.with_controller_nonlinearity("none"))(np.array([0.25, 0.45, 0.08]))
    assert np.array_equal(a.beta, b.beta) and np.array_equal(a.psi, b.psi)
    assert f.with_controller_nonlinearity("none") == f


# --- identification ------------------------------------------------------------------------

@pytest.mark.parametrize("name", CONTROLLERS)
def test_noise_free_identification_recovers_the_truth(name):
    nl = CONTROLLERS[name]
    data = simulate(ExperimentSettings(controller_nonlinearity=nl))
    fitted = fit(data, "hansen", factors=_factors(nl), theta0=THETA0)
    result = fitted.result
    assert result.status == "converged", result.message
    assert np.max(np.abs(result.theta - TRUTH)) <= 1e-8
    checked = validate(fitted.problem, result)
    assert checked.adequate and checked.exact_fit
    # the direct method needs no factors: it runs as it is under the nonlinear controller
    direct = fit(data, "direct", factors=_factors(nl), theta0=THETA0).result
    assert direct.status == "converged" and np.max(np.abs(direct.theta - TRUTH)) <= 1e-8


@pytest.mark.parametrize("name", CONTROLLERS)
def test_ignoring_the_controllers_nonlinearity_is_not_a_success(name):
    # Linear factors on data of a nonlinear loop: α is wrong, and the result says so.
    data = simulate(ExperimentSettings(controller_nonlinearity=CONTROLLERS[name]))
    result = fit(data, "hansen", theta0=THETA0).result
    assert not result.success and result.status == "inadequate", result.message
    assert np.max(np.abs(result.theta - TRUTH)) > 1e-3


@pytest.mark.parametrize("name", CONTROLLERS)
def test_data_of_another_program_identified_from_the_command_line(name, tmp_path, capsys):
    kind, par = CONTROLLERS[name]
    rng = np.random.default_rng(11)
    r = 0.1 * rng.standard_normal(2000)
    r1 = r2 = r / 2
    u, y = _plain_loop(r1, r2, np.zeros(r.size), kind, par)
    path = tmp_path / "loop.csv"
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["r1", "r2", "u", "y"])
        out.writerows(zip(*([repr(float(x)) for x in col] for col in (r1, r2, u, y))))
    code = main(["identify", "--data", str(path), "--controller-nonlinearity", kind, str(par),
                 "--theta0", *map(str, THETA0), "--json"])
    assert code == 0
    got = json.loads(capsys.readouterr().out)
    assert got["status"] == "converged"
    assert max(abs(got["theta"][k] - v) for k, v in zip("abw", TRUTH)) <= 1e-8
    assert got["controller"]["nonlinearity"] == {"kind": kind, "parameter": [par]}
    assert got["coprimeness"]["holds"] is True
    data = read_data_csv(str(path))
    assert fit(data, "hansen", factors=_factors((kind, par)), theta0=THETA0).result.success


def test_resampling_a_nonlinear_loop_recomputes_alpha():
    nl = ("saturation", 0.05)
    data = simulate(ExperimentSettings(controller_nonlinearity=nl, sigma2=1e-5, seed=1))
    problem = HansenProblem(data, _factors(nl))
    v = 3e-3 * np.random.default_rng(0).standard_normal(data.n)
    again = problem.resampled(TRUTH, v)
    truth = simulate(ExperimentSettings(controller_nonlinearity=nl, sigma2=0.0, seed=1))
    u, y = _plain_loop(data.r1, data.r2, v, *nl)
    assert np.max(np.abs(again.data.y - y)) <= 1e-14
    assert np.array_equal(again.alpha, alpha_beta(again.data, _factors(nl))[0])
    assert not np.array_equal(again.alpha, alpha_beta(truth, _factors(nl))[0])
    direct = DirectProblem(data, controller=_factors(nl).control_law).resampled(TRUTH, v)
    assert np.max(np.abs(direct.data.u - u)) <= 1e-14


def test_a_study_refuses_factors_of_another_controller_nonlinearity():
    from hansen_core import StudySettings
    base = ExperimentSettings(controller_nonlinearity=("saturation", 0.05))
    with pytest.raises(HansenError, match="nonlinearity included"):
        StudySettings(base=base, sigma2=(1e-5,), runs=2, factors=coprime_factors())


# --- the factor check of section 2 ----------------------------------------------------------

def test_saturation_keeps_the_bezout_identity_at_zero_and_a_unit_along_the_data():
    nl = ("saturation", 0.05)
    data = simulate(ExperimentSettings(controller_nonlinearity=nl))
    c = differential_coprimeness(_factors(nl), data)
    assert c.slope_at_zero == 1.0 and c.bezout_at_zero <= 1e-12 and c.unit_at_zero
    assert c.unit_along_data and c.holds and 0.3 < c.sigma_min <= c.sigma_max < 5
    assert c.active > 0.2 and "a unit" in c.describe()


def test_a_dead_zone_has_W_0_equal_to_D_l_V_l():
    nl = ("deadzone", 0.02)
    f = _factors(nl)
    c = differential_coprimeness(f)
    zz = np.exp(1j * np.linspace(0, np.pi, 50))
    assert c.slope_at_zero == 0.0
    assert c.bezout_at_zero == pytest.approx(np.max(np.abs((f.D_l * f.V_l)(zz) - 1)), rel=1e-2)
    assert c.unit_at_zero and c.sigma_min is None and "W_0 = D_l V_l is a unit" in c.describe()
    pi = TF((0.5, -0.3), (1.0, -1.0), "C")  # an integrator in C_lin: V_l(1) = 0, no unit at zero
    c = differential_coprimeness(_factors(nl, pi))
    assert not c.unit_at_zero and not c.holds and "is not a unit" in c.describe()


def test_the_check_along_the_data_rejects_a_trajectory_where_W_is_not_a_unit():
    # An unstable P0 under a dead-zone controller: on data that never leave the dead band
    # (y ≡ 0, slope 0 throughout) W_x = D_l V_l, whose inverse grows like 1.2^t.
    nl = ("deadzone", 0.02)
    f = _factors(nl, None).__class__  # noqa: F841 - the class only, for the type
    unstable = coprime_factors(TF((1.0,), (1.0,)), TF((0.6,), (1.0, -1.2))).with_controller_nonlinearity(*nl)
    n = 1200
    flat = DataSet(r1=np.zeros(n), r2=np.zeros(n), u=np.zeros(n), y=np.zeros(n))
    c = differential_coprimeness(unstable, flat)
    assert c.unit_along_data is False and c.sigma_min < UNIT_FLOOR * c.sigma_max
    assert "not uniformly a unit" in c.describe() and not c.holds
    # the same factors along data that do leave the band: a unit there
    moving = DataSet(r1=np.zeros(n), r2=np.zeros(n), u=np.zeros(n),
                     y=0.5 * np.sign(np.sin(np.arange(n) / 3.0)) + 1e-3)
    assert differential_coprimeness(unstable, moving).unit_along_data is True


# --- the command line ----------------------------------------------------------------------

def test_the_cli_simulates_and_studies_a_nonlinear_loop(tmp_path, capsys):
    out = tmp_path / "d.csv"
    assert main(["simulate", "--controller-nonlinearity", "saturation", "0.05", "--n", "500",
                 "--out", str(out)]) == 0
    data = read_data_csv(str(out))
    ref = simulate(ExperimentSettings(controller_nonlinearity=("saturation", 0.05), n=500))
    assert np.allclose(data.u, ref.u, rtol=0, atol=1e-15)
    runs = tmp_path / "runs.csv"
    assert main(["study", "--controller-nonlinearity", "deadzone", "0.02", "--runs", "2", "--jobs", "1",
                 "--sigma2", "1e-5", "--out", str(runs)]) == 0
    text = runs.read_text()
    assert "1 ∘ deadzone(w = 0.02)" in text
    capsys.readouterr()
    assert main(["study", "--controller-nonlinearity", "deadzone", "0.02", "--runs", "2", "--jobs", "1",
                 "--sigma2", "1e-5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"]["nonlinearity"]["kind"] == "deadzone"


@pytest.mark.parametrize("args, words", [
    (["--controller-nonlinearity", "backlash", "0.1"], "must be one of deadzone, saturation, none"),
    (["--controller-nonlinearity", "saturation", "abc"], "--controller-nonlinearity expects KIND NUMBER"),
    (["--controller-nonlinearity", "saturation", "0"], "must be > 0"),
])
def test_the_cli_refuses_a_bad_controller_nonlinearity_in_one_line(args, words, capsys):
    for command in ("simulate", "identify"):
        assert main([command, *args, "--n", "200"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and words in err and err.count("\n") == 1


def test_the_text_report_states_the_controller_and_the_factor_check(capsys):
    assert main(["identify", "--controller-nonlinearity", "saturation", "0.05"]) == 0
    text = capsys.readouterr().out
    assert "controller: C = 1 ∘ saturation(c = 0.05)" in text
    assert "factors: at zero φ_c'(0) = 1" in text and "a unit" in text


def test_the_html_report_records_the_controller(tmp_path):
    out = tmp_path / "r.html"
    assert main(["report", "--controller-nonlinearity", "deadzone", "0.02", "--out", str(out), "--grid", "9"]) == 0
    html = out.read_text()
    assert "--controller-nonlinearity" in html and "deadzone" in html
    assert "differential coprimeness" in html
