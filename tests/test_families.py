"""Beyond the paper's example (issue 6): model families, second-order linear parts,
dynamic controllers and a nonlinear nominal model P0 = (n/d) ∘ φ0.

For every family the exact sensitivities (5.5)-(5.6) are checked against central finite
differences, and noise-free identification from a perturbed θ0 must recover the truth.
"""

from __future__ import annotations

import numpy as np
import pytest

from hansen_core import ExperimentSettings, ModelStructure, Plant, coprime_factors, simulate
from hansen_core.identify import HansenProblem, gauss_newton
from hansen_core.lti import TransferFunction as TF
from hansen_core.youla import HansenPredictor, alpha_beta

C_DYNAMIC = TF((0.8, -0.4), (1.0, -0.2), "C")

# name -> (plant structure, true θ, θ0 perturbed from it, controller)
FAMILIES = {
    "backlash-1st": (ModelStructure(1, 1, "backlash"), (0.2, 0.5, 0.1), (0.1, 0.4, 0.02), None),
    "deadzone-1st": (ModelStructure(1, 1, "deadzone"), (0.2, 0.5, 0.08), (0.1, 0.4, 0.02), None),
    "saturation-1st": (ModelStructure(1, 1, "saturation"), (0.2, 0.5, 0.12), (0.15, 0.45, 0.2), None),
    "linear-1st": (ModelStructure(1, 1, "none"), (0.2, 0.5), (0.1, 0.4), None),
    "backlash-2nd": (ModelStructure(2, 2, "backlash"), (-0.5, 0.3, 0.5, 0.2, 0.1),
                     (-0.4, 0.2, 0.4, 0.1, 0.05), None),
    "deadzone-2nd-dynamic-C": (ModelStructure(2, 2, "deadzone"), (-0.5, 0.3, 0.5, 0.2, 0.06),
                               (-0.4, 0.25, 0.45, 0.15, 0.03), C_DYNAMIC),
    "saturation-2nd": (ModelStructure(2, 1, "saturation"), (-0.3, 0.1, 0.6, 0.15),
                       (-0.25, 0.05, 0.5, 0.2), None),
}


def _experiment(structure, theta, controller, n=800, **kw):
    base = {} if controller is None else {"controller": controller}
    settings = ExperimentSettings(plant=Plant(structure, theta), n=n, **base, **kw)
    return simulate(settings), coprime_factors(settings.controller)


@pytest.mark.parametrize("name", FAMILIES, ids=FAMILIES.keys())
def test_exact_sensitivities_match_central_differences(name, central_difference):
    structure, truth, theta0, controller = FAMILIES[name]
    data, factors = _experiment(structure, truth, controller, n=400)
    alpha, _ = alpha_beta(data, factors)
    predictor = HansenPredictor(alpha, factors, structure, "exact")
    theta = 0.5 * (np.array(truth) + np.array(theta0))  # generic: between θ0 and the truth
    psi = predictor(theta).psi
    fd = central_difference(lambda th: predictor(th, jacobian=False).beta, theta)
    # a mode switch inside ±h would break the comparison; check there is none
    h = 1e-6 * np.maximum(1.0, np.abs(theta))
    for j in range(theta.size):
        e = np.zeros_like(theta)
        e[j] = h[j]
        assert np.array_equal(predictor(theta + e, False).mode, predictor(theta, False).mode)
    err = np.max(np.abs(psi - fd), axis=0) / np.max(np.abs(fd), axis=0)
    assert np.all(err < 1e-6), err


@pytest.mark.parametrize("name", FAMILIES, ids=FAMILIES.keys())
def test_noise_free_identification_recovers_the_truth(name):
    structure, truth, theta0, controller = FAMILIES[name]
    data, factors = _experiment(structure, truth, controller)
    result = gauss_newton(HansenProblem(data, factors, structure), theta0, iterations=60)
    assert result.success, result.message
    np.testing.assert_allclose(result.theta, truth, atol=1e-6)


def test_wrong_structure_fits_with_a_residual():
    """A linear model for the backlash plant: it converges, but β − β(θ̂) stays large."""
    data, factors = _experiment(ModelStructure(), (0.2, 0.5, 0.1), None)
    linear = gauss_newton(HansenProblem(data, factors, ModelStructure(1, 1, "none")), (0.1, 0.4))
    right = gauss_newton(HansenProblem(data, factors, ModelStructure()), (0.1, 0.4, 0.0))
    assert linear.param_names == ("a", "b")
    assert linear.cost > 1e6 * max(right.cost, 1e-30)
    assert np.all(np.isfinite(linear.theta))


NOMINAL_NL = {"deadzone": 0.05, "saturation": 0.15}


@pytest.mark.parametrize("kind", NOMINAL_NL, ids=NOMINAL_NL.keys())
def test_nonlinear_nominal_model_reproduces_beta_at_the_truth(kind):
    data, _ = _experiment(ModelStructure(), (0.2, 0.5, 0.1), None)
    factors = coprime_factors().with_nominal_nonlinearity(kind, NOMINAL_NL[kind])
    alpha, beta = alpha_beta(data, factors)
    pred = HansenPredictor(alpha, factors)(np.array([0.2, 0.5, 0.1]))
    assert np.max(np.abs(pred.beta - beta)) <= 1e-12 * np.max(np.abs(beta))
    # and N_l really is nonlinear: β differs from the linear nominal model's
    assert np.max(np.abs(beta - alpha_beta(data, coprime_factors())[1])) > 1e-3


@pytest.mark.parametrize("kind", NOMINAL_NL, ids=NOMINAL_NL.keys())
def test_linearized_N_l_matches_central_differences(kind, central_difference):
    """ψ with ΔN_l = (n/f) φ0'(z) in (5.5) against differences of β(θ)."""
    data, _ = _experiment(ModelStructure(), (0.2, 0.5, 0.1), None, n=400)
    factors = coprime_factors().with_nominal_nonlinearity(kind, NOMINAL_NL[kind])
    alpha, _ = alpha_beta(data, factors)
    predictor = HansenPredictor(alpha, factors)
    theta = np.array([0.15, 0.45, 0.06])
    fd = central_difference(lambda th: predictor(th, jacobian=False).beta, theta)
    psi = predictor(theta).psi
    err = np.max(np.abs(psi - fd), axis=0) / np.max(np.abs(fd), axis=0)
    assert np.all(err < 1e-6), err
    # the ΔN_l term matters: dropping φ0' (treating N_l as linear) gives a different ψ
    linear = HansenPredictor(alpha, coprime_factors())(theta).psi
    assert np.max(np.abs(linear - psi)) > 1e-3 * np.max(np.abs(psi))


@pytest.mark.parametrize("kind", NOMINAL_NL, ids=NOMINAL_NL.keys())
def test_nonlinear_nominal_model_identification_recovers_the_truth(kind):
    data, _ = _experiment(ModelStructure(), (0.2, 0.5, 0.1), None)
    factors = coprime_factors().with_nominal_nonlinearity(kind, NOMINAL_NL[kind])
    result = gauss_newton(HansenProblem(data, factors), (0.1, 0.4, 0.0))
    assert result.success
    np.testing.assert_allclose(result.theta, [0.2, 0.5, 0.1], atol=1e-6)


def test_data_filter_keeps_the_noise_free_solution():
    data, factors = _experiment(ModelStructure(), (0.2, 0.5, 0.1), None)
    L = TF((1.0, -0.5), (1.0, 0.0), "L")
    result = gauss_newton(HansenProblem(data, factors, data_filter=L), (0.1, 0.4, 0.0))
    np.testing.assert_allclose(result.theta, [0.2, 0.5, 0.1], atol=1e-8)


@pytest.mark.parametrize("controller", [C_DYNAMIC, TF((0.3, -0.2), (1.0, -1.0), "C")],
                         ids=["dynamic", "integrating-PI"])
def test_dynamic_and_integrating_controllers_identify_the_paper_plant(controller):
    """An integrator in C makes no factor unstable with the root-splitting rule: V_l = dc/g."""
    data, factors = _experiment(ModelStructure(), (0.2, 0.5, 0.1), controller, n=2000)
    assert factors.V_l.is_stable and factors.U_l.is_stable
    result = gauss_newton(HansenProblem(data, factors), (0.1, 0.4, 0.0))
    np.testing.assert_allclose(result.theta, [0.2, 0.5, 0.1], atol=1e-8)
