"""Tests of hansen_core.youla: α, β (4.2), (6.8), (6.9) and the predictor (5.2)-(5.6)."""

from __future__ import annotations

import numpy as np
import pytest

from hansen_core.errors import HansenError
from hansen_core.experiment import ExperimentSettings, simulate
from hansen_core.factors import coprime_factors, explicit_factors
from hansen_core.lti import TransferFunction as TF
from hansen_core.model import Plant
from hansen_core.youla import HansenPredictor, alpha_beta

TRUTH = np.array([0.2, 0.5, 0.1])
C_FIRST = TF((0.8, -0.4), (1.0, -0.2), "C")
C_INT = TF((0.3, -0.2), (1.0, -1.0), "C")
C_COMPLEX = TF((0.5, 0.5), (1.0, -0.5), "C")     # χ with P0 has only a complex pair
C_SERVO = TF((0.8,), (1.0,), "C")                # the servo lesson's proportional control
C_PI = TF((0.8, -0.6), (1.0, -1.0), "C")         # PI control
UNIT = TF((1.0, 0.5), (1.0, 0.2))                # a unit: stable with a stable inverse


def _scaled(f):
    """The same factorization multiplied by a unit, so U_l, V_l no longer share D_l's
    denominator pattern (the general branch of ``loop_polynomials``)."""
    return explicit_factors(f.N_l * UNIT, f.D_l * UNIT, f.U_l * UNIT.inverse(), f.V_l * UNIT.inverse())


def _own_denominators(f):
    """N_l written over a denominator of its own, (z + 0.5) times D_l's: β = D_l y − N_l z
    then needs the product denominator (the general branch of ``beta_polynomials``)."""
    same = TF((1.0, 0.5), (1.0, 0.5))
    return explicit_factors(f.N_l * same, f.D_l, f.U_l, f.V_l)


# name -> (controller used in the experiment, factors used by the predictor)
FACTOR_CASES = {
    "paper-6.7": (None, lambda: coprime_factors()),
    "first-order-C": (C_FIRST, lambda: coprime_factors(C_FIRST)),
    "integrating-C": (C_INT, lambda: coprime_factors(C_INT)),
    "complex-only-padding": (C_COMPLEX, lambda: coprime_factors(C_COMPLEX)),
    "explicit-scaled-by-unit": (C_FIRST, lambda: _scaled(coprime_factors(C_FIRST))),
    "explicit-own-denominators": (None, lambda: _own_denominators(coprime_factors())),
    "explicit-non-monic-D_l": (None, lambda: explicit_factors(TF((0.6,), (1.0, 0.7)),
                                                              TF((0.5, 0.05), (0.5, 0.35)), 1.0, 1.0)),
    "second-order-P0": (None, lambda: coprime_factors(1.0, TF((0.1, 0.05), (1.0, -1.2, 0.5)))),
    "unstable-P0": (None, lambda: coprime_factors(1.0, TF((0.6,), (1.0, -1.2)))),
    # open-loop unstable nominal models (issue 13): an integrator under P, a pole at 1.2 under PI
    "servo-integrating-P0": (C_SERVO, lambda: coprime_factors(C_SERVO, TF((0.4,), (1.0, -1.0)))),
    "unstable-P0-PI": (C_PI, lambda: coprime_factors(C_PI, TF((0.6,), (1.0, -1.2)))),
}


def _settings(controller, **kw):
    return ExperimentSettings(**kw) if controller is None else ExperimentSettings(controller=controller, **kw)


def test_alpha_beta_closed_form_for_the_paper_factors(paper_data, paper_factors):
    # (6.8) with U_l = V_l = 1: α = r1 + r2 = r. (6.9) with (6.7):
    # (z + 0.7) β = (z + 0.1) y − 0.6 u, i.e. β_t = −0.7 β_{t−1} + y_t + 0.1 y_{t−1} − 0.6 u_{t−1}.
    alpha, beta = alpha_beta(paper_data, paper_factors)
    np.testing.assert_allclose(alpha, paper_data.r, rtol=1e-15, atol=0)
    y, u = paper_data.y, paper_data.u
    ref = np.zeros_like(y)
    for t in range(y.size):
        ref[t] = y[t] + (-0.7 * ref[t - 1] + 0.1 * y[t - 1] - 0.6 * u[t - 1] if t else 0.0)
    np.testing.assert_allclose(beta, ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("case", ["paper-6.7", "first-order-C", "integrating-C"])
def test_alpha_also_equals_V_l_u_plus_U_l_y_with_noise(case):
    # C linear: u = r2 + C(r1 − y) gives V_l u + U_l y = V_l r2 + U_l r1 = α (section 4),
    # with y the measured, noisy output; r1 ≠ r2 so that U_l and V_l are told apart.
    controller, make = FACTOR_CASES[case]
    f = make()
    d = simulate(_settings(controller, sigma2=1e-5, seed=1, r1_share=0.3))
    alpha, _ = alpha_beta(d, f)
    np.testing.assert_allclose(f.V_l.filter(d.u) + f.U_l.filter(d.y), alpha, rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("case", FACTOR_CASES, ids=FACTOR_CASES.keys())
def test_predictor_at_the_truth_reproduces_beta(case, max_rel_diff):
    # Noise free, β = R α (section 4.1); with P(θ) the true plant, (5.3)-(5.4) solve the
    # same loop as the experiment, so z(θ) = u, P(θ) z = y and β(θ) = β to rounding.
    controller, make = FACTOR_CASES[case]
    f = make()
    d = simulate(_settings(controller))
    alpha, beta = alpha_beta(d, f)
    pred = HansenPredictor(alpha, f)(TRUTH)
    assert pred.diverged_at is None
    assert max_rel_diff(pred.beta, beta) <= 1e-12
    assert max_rel_diff(pred.z, d.u) <= 1e-12
    assert max_rel_diff(pred.y, d.y) <= 1e-12
    np.testing.assert_array_equal(pred.mode, d.mode)
    # and it can fail: a slightly wrong θ does not reproduce β
    assert max_rel_diff(HansenPredictor(alpha, f)(TRUTH + [0.0, 0.0, 0.01]).beta, beta) > 1e-3


# generic θ (ŵ > 0, with stuck intervals), for the paper's factors and a dynamic controller
FD_CASES = {
    "paper-truth": ("paper-6.7", [0.2, 0.5, 0.1]),
    "paper-offset": ("paper-6.7", [0.15, 0.45, 0.06]),
    "paper-negative-a": ("paper-6.7", [-0.3, 0.7, 0.15]),
    "paper-wide": ("paper-6.7", [0.5, 0.3, 0.2]),
    "first-order-C": ("first-order-C", [0.25, 0.55, 0.08]),
    "integrating-C": ("integrating-C", [0.1, 0.45, 0.12]),
}


# Open-loop unstable plants and models (issue 13), each with its true plant (a, b, w): the
# predictor (5.4) runs the model in closed loop with C, so ψ stays bounded although the
# model's own pole is on or outside the unit circle. With â = −1 the model output drifts
# while the backlash is stuck (y_t − y_{t−1} = b̂ p_{t−1} with p frozen).
UNSTABLE_FD_CASES = {
    "integrator-truth": ("servo-integrating-P0", [-1.0, 0.5, 0.1], (-1.0, 0.5, 0.1)),
    "integrator-stable-model": ("servo-integrating-P0", [-0.95, 0.45, 0.07], (-1.0, 0.5, 0.1)),
    "integrator-unstable-model": ("servo-integrating-P0", [-1.05, 0.55, 0.12], (-1.0, 0.5, 0.1)),
    "pole-1.2-truth": ("unstable-P0", [-1.2, 0.5, 0.1], (-1.2, 0.5, 0.1)),
    "pole-1.2-offset": ("unstable-P0", [-1.15, 0.55, 0.08], (-1.2, 0.5, 0.1)),
    "pole-1.2-PI": ("unstable-P0-PI", [-1.2, 0.5, 0.1], (-1.2, 0.5, 0.1)),
}
PAPER_PLANT = (0.2, 0.5, 0.1)


def _predictor(case, gradient="exact", n=400, seed=7, plant=PAPER_PLANT):
    controller, make = FACTOR_CASES[case]
    f = make()
    d = simulate(_settings(controller, n=n, seed=seed, sigma2=1e-6, plant=Plant.first_order(*plant)))
    alpha, _ = alpha_beta(d, f)
    return HansenPredictor(alpha, f, gradient=gradient)


@pytest.mark.parametrize("case, theta, plant",
                         [(*c, PAPER_PLANT) for c in FD_CASES.values()] + list(UNSTABLE_FD_CASES.values()),
                         ids=[*FD_CASES, *UNSTABLE_FD_CASES])
def test_exact_psi_matches_central_differences(case, theta, plant, central_difference):
    predictor = _predictor(case, plant=plant)
    theta = np.array(theta)
    base = predictor(theta)
    psi, mode = base.psi.copy(), base.mode.copy()
    assert np.mean(mode == 0) > 0.05          # the backlash is stuck on part of the record
    modes = []

    def beta_of(th):
        pred = predictor(th, jacobian=False)
        modes.append(pred.mode.copy())
        return pred.beta.copy()

    fd = central_difference(beta_of, theta)
    # β(θ) is smooth only while the mode sequence is fixed: check that no perturbation
    # switched a mode, so the difference quotients are legitimate references.
    assert all(np.array_equal(m, mode) for m in modes)
    # Measure: relative error per parameter in the 2-norm over the record, ‖ψ_j − fd_j‖/‖fd_j‖.
    # Per-sample relative errors are meaningless where ψ_j crosses zero; a column norm is
    # invariant to the scale of each parameter. O(h²) truncation and O(eps/h) rounding
    # leave about 1e-10, so 1e-6 is a wide margin that a wrong term would not meet.
    err = np.linalg.norm(psi - fd, axis=0) / np.linalg.norm(fd, axis=0)
    assert np.all(err <= 1e-6), err  # measured: 1e-11 to 6e-10, unstable cases included


@pytest.mark.parametrize("theta", [[-1.0, 0.5, 0.1], [-1.0, 0.45, 0.07]], ids=["truth", "offset"])
def test_an_integrating_model_drifts_while_its_backlash_is_stuck(theta):
    # â = −1: y_{t+1} − y_t = b̂ p_t, and p_t = p_{t−1} while stuck, so on every stuck
    # sample the output keeps the slope it had (a ramp, not a decay towards a constant).
    pred = _predictor("servo-integrating-P0", n=2000, plant=(-1.0, 0.5, 0.1))(np.array(theta))
    dy = np.diff(pred.y)
    stuck = np.flatnonzero(pred.mode[1:-1] == 0) + 1           # samples t with y_{t+1} defined
    assert stuck.size > 0.1 * pred.y.size
    np.testing.assert_allclose(dy[stuck], dy[stuck - 1], rtol=0, atol=1e-13)
    assert np.median(np.abs(dy[stuck])) > 1e-3 * np.max(np.abs(pred.y))  # it does drift
    # and the closed model loop keeps ψ bounded: no growth from the first half to the second
    half = pred.y.size // 2
    growth = np.max(np.abs(pred.psi[half:]), axis=0) / np.max(np.abs(pred.psi[:half]), axis=0)
    assert np.all(growth < 2.0), growth


def test_exact_psi_at_zero_width_matches_one_sided_differences():
    # θ0 of (6.12) has ŵ = 0, the boundary of the model set: compare with the
    # second-order one-sided difference (−3 f(0) + 4 f(h) − f(2h)) / 2h in ŵ (O(h²)).
    predictor = _predictor("paper-6.7")
    theta = np.array([0.1, 0.4, 0.0])
    base = predictor(theta)
    psi_w, mode = base.psi[:, 2].copy(), base.mode.copy()
    h = 1e-6
    f0 = predictor(theta, jacobian=False).beta.copy()
    p1 = predictor(theta + [0, 0, h], jacobian=False)
    f1, m1 = p1.beta.copy(), p1.mode.copy()
    p2 = predictor(theta + [0, 0, 2 * h], jacobian=False)
    assert np.array_equal(m1, mode) and np.array_equal(p2.mode, mode)
    fd = (-3 * f0 + 4 * f1 - p2.beta) / (2 * h)
    assert np.linalg.norm(psi_w - fd) / np.linalg.norm(fd) <= 1e-6


@pytest.mark.parametrize("case, theta", [FD_CASES["paper-truth"], FD_CASES["first-order-C"]],
                         ids=["paper-truth", "first-order-C"])
def test_paper_psi_differs_from_exact_where_the_backlash_is_stuck(case, theta):
    # (6.11) sets ∂p/∂θ = 0 on stuck samples; the exact derivative there is ∂s_{t−1} − e_w/2,
    # which is 0 only while stuck since the centred start. So the two ψ are identical up
    # to the first sample t* that is stuck after a move, and ψ_{t*+1} differs (p enters
    # y one sample later: Δψ_{t*+1} = b̂ Δ(∂p_{t*})); overall they differ substantially.
    theta = np.array(theta)
    exact = _predictor(case, "exact")(theta)
    paper = _predictor(case, "paper")(theta)
    np.testing.assert_array_equal(exact.beta, paper.beta)
    mode = exact.mode
    moved = np.cumsum(mode != 0) > 0
    t_star = int(np.flatnonzero((mode == 0) & np.r_[False, moved[:-1]])[0])
    np.testing.assert_array_equal(exact.psi[: t_star + 1], paper.psi[: t_star + 1])
    assert np.all(exact.psi[t_star + 1] != paper.psi[t_star + 1])
    rel = np.linalg.norm(exact.psi - paper.psi, axis=0) / np.linalg.norm(exact.psi, axis=0)
    assert np.all(rel > 0.1), rel


def test_paper_and_exact_psi_agree_without_stuck_samples():
    # ŵ = 0: the model's backlash is the identity and never stuck (no ties with a
    # continuous signal), so (6.11) and the exact derivative coincide.
    theta = np.array([0.15, 0.45, 0.0])
    exact = _predictor("paper-6.7", "exact")(theta)
    paper = _predictor("paper-6.7", "paper")(theta)
    assert np.all(exact.mode != 0)
    np.testing.assert_array_equal(exact.psi, paper.psi)


def test_prediction_without_jacobian(paper_data, paper_factors):
    alpha, _ = alpha_beta(paper_data, paper_factors)
    predictor = HansenPredictor(alpha, paper_factors)
    theta = np.array([0.1, 0.4, 0.05])
    with_psi = predictor(theta)
    beta = with_psi.beta.copy()
    without = predictor(theta, jacobian=False)
    assert without.psi is None and with_psi.psi.shape == (paper_data.n, 3)
    np.testing.assert_array_equal(without.beta, beta)


def test_predictions_do_not_alias_each_other(paper_data, paper_factors):
    # the loop reuses work arrays; a Prediction must keep its own values
    alpha, _ = alpha_beta(paper_data, paper_factors)
    predictor = HansenPredictor(alpha, paper_factors)
    first = predictor(TRUTH)
    kept = (first.beta.copy(), first.z.copy(), first.psi.copy(), first.mode.copy())
    predictor(np.array([0.1, 0.4, 0.0]))
    for before, now in zip(kept, (first.beta, first.z, first.psi, first.mode)):
        np.testing.assert_array_equal(before, now)


def test_diverging_model_loop_is_reported_not_raised(paper_data, paper_factors):
    # θ = [1.5, 0.5, 0]: with C = 1 the model loop has its pole at z = −2.
    alpha, _ = alpha_beta(paper_data, paper_factors)
    pred = HansenPredictor(alpha, paper_factors)(np.array([1.5, 0.5, 0.0]))
    assert pred.diverged_at is not None and pred.psi is None
    assert np.all(np.isnan(pred.beta))


def test_unknown_gradient_is_refused(paper_data, paper_factors):
    alpha, _ = alpha_beta(paper_data, paper_factors)
    with pytest.raises(HansenError, match=r"`gradient` must be one of exact, paper; got 'numeric'"):
        HansenPredictor(alpha, paper_factors, gradient="numeric")
