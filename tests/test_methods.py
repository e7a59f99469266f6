"""The classical closed-loop methods (issue 25): direct PEM, indirect, two-stage, projection.

Each: exact on noise-free data where the method is exact, its gradient against central
differences, its refusals, and — over seeded Monte Carlo runs — the textbook consistency on a
linear plant under coloured noise (Forssell & Ljung 1999).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hansen_core import (ESTIMATORS, ExperimentSettings, ModelStructure, Plant, StudySettings, fit,
                         make_problem, run_study, simulate)
from hansen_core.cli import main
from hansen_core.lti import TransferFunction as TF
from hansen_core.pem import arma_fit
from hansen_core.twostage import first_stage

LINEAR = ModelStructure(1, 1, "none")
LINEAR_PLANT = Plant(LINEAR, (0.2, 0.5))
COLOURED = TF((1.0, 0.0), (1.0, -0.9), "H")       # v = e / (1 − 0.9 q⁻¹)
NEW = ("direct-pem", "direct-pem2", "indirect", "two-stage", "projection")


def _linear(**kw) -> ExperimentSettings:
    return ExperimentSettings(plant=LINEAR_PLANT, **kw)


# --- noise-free data -------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["direct-pem", "direct-pem2", "indirect"])
def test_exact_methods_recover_a_linear_plant_without_noise(method):
    data = simulate(_linear())
    result = fit(data, method, structure=LINEAR, theta0=(0.1, 0.4)).result
    assert result.success, result.message
    assert np.max(np.abs(result.theta - [0.2, 0.5])) <= 1e-8


def test_the_indirect_method_recovers_the_backlash_plant_and_an_unstable_one_exactly():
    data = simulate(ExperimentSettings())
    result = fit(data, "indirect", theta0=(0.1, 0.4, 0.0)).result
    assert result.success and np.max(np.abs(result.theta - [0.2, 0.5, 0.1])) <= 1e-8
    servo = ExperimentSettings(plant=Plant.first_order(-1.0, 0.5, 0.1), controller=TF((0.8,), (1.0,)))
    result = fit(simulate(servo), "indirect", theta0=(0.1, 0.4, 0.0)).result  # through the stable loop
    assert result.success and np.max(np.abs(result.theta - [-1.0, 0.5, 0.1])) <= 1e-8


@pytest.mark.parametrize("method", ["two-stage", "projection"])
def test_two_stage_methods_are_close_on_a_noise_free_linear_loop(method):
    # û is u up to the FIR's truncation: S = (z + 0.2)/(z + 0.7) decays as 0.7^k
    data = simulate(_linear())
    result = fit(data, method, structure=LINEAR, theta0=(0.1, 0.4)).result
    assert result.success, result.message
    assert np.max(np.abs(result.theta - [0.2, 0.5])) <= 1e-4


@pytest.mark.parametrize("method", ["two-stage", "projection"])
def test_two_stage_methods_are_biased_on_a_nonlinear_plant_even_without_noise(method):
    # the noise-free u is a nonlinear function of r (the backlash is in the loop): û is only
    # its best linear approximation, and P(θ) û is not P(θ) u
    data = simulate(ExperimentSettings())
    result = fit(data, method, theta0=(0.1, 0.4, 0.0)).result
    assert np.max(np.abs(result.theta - [0.2, 0.5, 0.1])) > 1e-3


# --- gradients -------------------------------------------------------------------------------

THETAS = [(0.25, 0.45, 0.08), (-0.3, 0.7, 0.03)]


@pytest.mark.parametrize("theta", THETAS)
@pytest.mark.parametrize("method", ["indirect", "two-stage", "projection"])
def test_psi_matches_central_differences_of_the_prediction(method, theta, central_difference):
    data = simulate(ExperimentSettings(sigma2=1e-5, seed=2, n=800))
    problem = make_problem(data, method)
    theta = np.asarray(theta, float)
    psi = problem.residual(theta).jac
    fd = central_difference(lambda th: problem.prediction(th)[0], theta)
    err = np.linalg.norm(psi - fd, axis=0) / np.linalg.norm(fd, axis=0)
    assert np.all(err <= 1e-6), err


@pytest.mark.parametrize("method", ["direct-pem", "direct-pem2"])
def test_pem_gradient_of_the_concentrated_criterion_matches_central_differences(method):
    # The noise model is concentrated out: ψ = (D/C) ∂ŷ/∂θ is the partial derivative with it
    # held, and by the envelope theorem −ψᵀε/N is the gradient of the concentrated V_N.
    data = simulate(_linear(noise=COLOURED, sigma2=5e-5, seed=4, n=1500))
    problem = make_problem(data, method, structure=LINEAR)
    for theta in ((0.25, 0.45), (0.15, 0.55)):
        theta = np.asarray(theta, float)
        res = problem.residual(theta)
        grad = -(res.jac.T @ res.eps) / res.eps.size

        def cost(th):
            fresh = make_problem(data, method, structure=LINEAR)  # no warm start: V_N(θ) alone
            e = fresh.residual(th, jacobian=False).eps
            return 0.5 * float(e @ e) / e.size
        h = 1e-5
        fd = np.array([(cost(theta + h * e) - cost(theta - h * e)) / (2 * h) for e in np.eye(2)])
        assert np.allclose(grad, fd, rtol=1e-4, atol=1e-9 * np.abs(fd).max()), (grad, fd)


def test_arma_fit_recovers_a_known_noise_model():
    rng = np.random.default_rng(3)
    e = rng.standard_normal(20000)
    from scipy.signal import lfilter
    w = lfilter([1.0, 0.4], [1.0, -0.8], e)        # C = 1 + 0.4 q⁻¹, D = 1 − 0.8 q⁻¹
    c, d, eps = arma_fit(w, 1)
    assert c[0] == pytest.approx(0.4, abs=0.03) and d[0] == pytest.approx(-0.8, abs=0.02)
    assert np.var(eps) == pytest.approx(1.0, rel=0.03)
    assert arma_fit(np.zeros(50), 2)[2].tolist() == [0.0] * 50


# --- the first stage -------------------------------------------------------------------------

def test_the_first_stage_uses_a_proportional_reference_once_and_picks_its_order_by_bic():
    data = simulate(_linear(noise=COLOURED, sigma2=5e-5))      # r1 = r2 = r/2
    causal = first_stage(data)
    assert len(causal.coefficients) == 1 and causal.order in (5, 10, 20, 40)
    assert causal.order == min(causal.bic, key=causal.bic.get)
    assert 80 < causal.fit_percent < 100
    two = first_stage(simulate(_linear(noise=COLOURED, sigma2=5e-5, r1_share=0.3)))
    assert len(two.coefficients) == 1          # still proportional (0.3 r and 0.7 r)
    noncausal = first_stage(data, noncausal=True, order=10)
    assert noncausal.coefficients[0].size == 21 and noncausal.noncausal
    assert "non-causal FIR" in noncausal.describe() and "lags −10…10" in noncausal.describe()


def test_the_first_stage_is_the_same_in_blocks(monkeypatch):
    from hansen_core import twostage
    data = simulate(_linear(noise=COLOURED, sigma2=5e-5, n=3000))
    whole = first_stage(data, noncausal=True)
    monkeypatch.setattr(twostage, "BLOCK", 257)
    blocks = first_stage(data, noncausal=True)
    assert whole.order == blocks.order
    assert np.allclose(whole.u_hat, blocks.u_hat, rtol=0, atol=1e-12)


# --- refusals, the registry, the command line -------------------------------------------------

@pytest.mark.parametrize("method", ["direct-pem", "direct-pem2", "two-stage", "projection"])
def test_open_loop_predictors_refuse_an_unstable_plant_and_indirect_does_not(method):
    servo = Plant.first_order(-1.0, 0.5, 0.1)
    assert "open-loop unstable" in ESTIMATORS[method].refusal(servo)
    assert ESTIMATORS["indirect"].refusal(servo) is None


def test_every_new_method_is_registered_with_its_labels():
    for name in NEW:
        record = ESTIMATORS[name]
        assert record.name == name and record.label and record.summary and not record.needs_factors
        problem = make_problem(simulate(ExperimentSettings(n=200)), name)
        assert problem.estimator is record and problem.scheme == name
        assert problem.kernel_orders()


def test_the_cli_identifies_with_each_method(capsys):
    for name in NEW:
        assert main(["identify", "--plant-nonlinearity", "none", "--model-nonlinearity", "none",
                     "--theta0", "0.1", "0.4", "--method", name, "--json", "--n", "1000"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["status"] in ("converged", "inadequate"), (name, out["status"])


# --- consistency on a linear plant under coloured noise (the textbook result) ------------------

@pytest.fixture(scope="module")
def coloured_study():
    settings = StudySettings(base=_linear(noise=COLOURED), sigma2=(5e-5,), runs=24,
                             methods=("hansen-exact", "direct", "direct-pem", "indirect", "two-stage",
                                      "projection"), structure=LINEAR, theta0=(0.1, 0.4), seed=5)
    return run_study(settings)


def test_textbook_consistency_under_coloured_noise(coloured_study):
    # Forssell & Ljung: the direct method with the output-error noise model is biased; with
    # the right noise model (direct PEM), and the indirect, two-stage and projection methods
    # and the Hansen scheme are consistent. Measured over 24 seeded runs: each consistent
    # method's |bias| within 3.5 standard errors of the mean, the direct OE â by more than 10.
    s = coloured_study.summary
    se = s["std"] / np.sqrt(s["n"])
    z = (s["bias"] / se).abs()
    for method in ("hansen-exact", "direct-pem", "indirect", "two-stage", "projection"):
        assert np.all(z[s["method"] == method] < 3.5), s[s["method"] == method]
    direct_a = s[(s["method"] == "direct") & (s["param"] == "a")]
    assert float(z[direct_a.index[0]]) > 10 and float(direct_a["bias"].iloc[0]) > 0.02
