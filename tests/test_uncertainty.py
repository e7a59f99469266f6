"""Tests of hansen_core.uncertainty: the re-simulated loop (HansenProblem.resampled), the
antithetic linear response of θ̂ to the noise (its bias and covariance against a seeded Monte
Carlo of the paper's example), the pooled variance and the smoothed Hessian of V_N."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from hansen_core import (DataSet, ExperimentSettings, ModelStructure, Plant, TransferFunction,
                         coprime_factors, gauss_newton, make_problem, simulate)
from hansen_core.uncertainty import (LARGE_N_PAIRS, PAIRS, SANDWICH_WEIGHT, SEED, linear_response, pairs_for,
                                     pooled_variance, smoothed_hessian)

TRUTH = np.array([0.2, 0.5, 0.1])
ALL_FREE = np.ones(3, dtype=bool)
PAPER_SIGMA2 = 5e-5                                 # section 6's noise level (about 15 dB)
SERVO_C = TransferFunction((0.8,), (1.0,))          # the servo lesson's proportional control
SERVO_PLANT = Plant.first_order(-1.0, 0.5, 0.1)     # 0.5/(z − 1) ∘ backlash(0.1): an integrator
SERVO_P0 = TransferFunction((0.4,), (1.0, -1.0))

#: The Monte Carlo of the paper's example: M data sets, each fitted from the truth.
MC_SEEDS = range(1000, 1160)
#: Data sets of the Monte Carlo on which the linear response's standard errors are averaged.
LR_SETS = 12


@dataclass
class MonteCarlo:
    theta: np.ndarray   # (M, 3) estimates
    fits: list          # (problem, result) of the first LR_SETS data sets

    @property
    def bias(self) -> np.ndarray:
        return self.theta.mean(axis=0) - TRUTH

    @property
    def spread(self) -> np.ndarray:
        return self.theta.std(axis=0, ddof=1)


def _fit(sigma2: float, seed: int, factors):
    data = simulate(ExperimentSettings(sigma2=sigma2, seed=seed))
    problem = make_problem(data, "hansen-exact", factors=factors)
    return problem, gauss_newton(problem, TRUTH, check=False, confirm=False)


@pytest.fixture(scope="module")
def monte_carlo(paper_factors) -> MonteCarlo:
    """160 seeded data sets at σ² = 5·10⁻⁵ (about 3 s), the estimates of the converged runs (a
    run from the truth stalls on V_N's kinks in about 2 % of the data sets)."""
    thetas, fits = [], []
    for seed in MC_SEEDS:
        problem, result = _fit(PAPER_SIGMA2, seed, paper_factors)
        if not result.success:
            continue
        thetas.append(result.theta)
        if len(fits) < LR_SETS:
            fits.append((problem, result))
    assert len(thetas) >= 0.95 * len(MC_SEEDS)
    return MonteCarlo(np.array(thetas), fits)


def _response(problem, result, hessian: str = "gauss-newton", **kw):
    res = problem.residual(result.theta, jacobian=True)
    h = None
    if hessian == "smoothed":
        h = smoothed_hessian(problem, result.theta, ALL_FREE, result.std_errors)
        assert h is not None
    return linear_response(problem, result.theta, res.jac, ALL_FREE, hessian=h, **kw)


# ----------------------------------------------------------------- the re-simulated loop

RESAMPLE_CASES = {
    "hansen-paper": ({}, coprime_factors, "hansen-exact"),
    "hansen-integrator-servo": ({"plant": SERVO_PLANT, "controller": SERVO_C},
                                lambda: coprime_factors(SERVO_C, SERVO_P0), "hansen-exact"),
    "direct-with-controller": ({}, coprime_factors, "direct"),
}


@pytest.mark.parametrize("case", list(RESAMPLE_CASES), ids=list(RESAMPLE_CASES))
def test_resampled_at_the_truth_reproduces_the_data(case):
    # simulate draws r and e from two streams of one seed, so the noise-free and the noisy
    # experiment of a seed share r: the loop re-run at the true θ with v = 0 is the first, with
    # the true v the second — to rounding, as both run the same loop from rest.
    kw, factors, method = RESAMPLE_CASES[case]
    f = factors()
    noisy = simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=7, **kw))
    clean = simulate(ExperimentSettings(sigma2=0.0, seed=7, **kw))
    theta = np.array(noisy.settings.plant.theta)
    problem = make_problem(noisy, method, factors=f)
    assert problem.can_resample
    for v, ref in ((np.zeros(noisy.n), clean), (noisy.v, noisy)):
        other = problem.resampled(theta, v)
        ref_problem = make_problem(ref, method, factors=f)
        scale = np.max(np.abs(ref_problem.target))
        assert np.max(np.abs(other.target - ref_problem.target)) <= 1e-12 * scale
        assert np.max(np.abs(other.data.u - ref.u)) <= 1e-12 * np.max(np.abs(ref.u))
        if method.startswith("hansen"):  # α depends on r1, r2 only: shared, not recomputed
            assert other.alpha is problem.alpha


def test_resampled_is_none_when_the_loop_diverges(paper_data, paper_factors):
    # a = −2 with C = 1: the closed-loop pole is 2 − 0.5 = 1.5.
    problem = make_problem(paper_data, factors=paper_factors)
    assert problem.resampled(np.array([-2.0, 0.5, 0.1]), np.zeros(paper_data.n)) is None


@pytest.mark.parametrize("case", ["direct-without-controller", "every-loop-diverges"])
def test_linear_response_is_none_when_the_loop_cannot_be_resimulated(case, paper_factors):
    data = simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=7))
    if case == "direct-without-controller":  # measured data: no controller is known
        measured = DataSet(r1=data.r1, r2=data.r2, u=data.u, y=data.y)
        problem, theta = make_problem(measured, "direct"), TRUTH
        assert not problem.can_resample
    else:
        problem, theta = make_problem(data, factors=paper_factors), np.array([-2.0, 0.5, 0.1])
    jac = make_problem(data, factors=paper_factors).residual(TRUTH).jac
    assert linear_response(problem, theta, jac, ALL_FREE, pairs=4) is None


# ------------------------------------------------------------------------ bias and spread

def test_monte_carlo_sees_the_bias_it_is_compared_with(monte_carlo):
    # The bias tests below can fail only if the bias stands out of the Monte Carlo's error
    # σ/√M: it does, by about nine of those for b̂ and ŵ (0.77 σ each, measured over 600 seeds).
    se = monte_carlo.spread / math.sqrt(monte_carlo.theta.shape[0])
    assert np.all(np.abs(monte_carlo.bias[1:]) > 4 * se[1:])
    assert np.all(monte_carlo.bias[1:] < 0)


def test_linear_response_bias_matches_the_monte_carlo_bias(monte_carlo):
    # One data set's estimate of the bias against the bias over M runs, in units of the spread σ
    # of θ̂: their difference has the Monte Carlo's error (σ/√160 = 0.08 σ), the scatter of the
    # linear response from data set to data set (measured over 20 data sets: 0.10 σ for ŵ,
    # 0.08 σ for b̂, 0.09 σ for â), and a systematic part (one Gauss–Newton step at θ̂; 0.15 σ for
    # ŵ, 0.06 σ for b̂ against a 600-seed Monte Carlo). 0.5 σ is about three combined standard
    # deviations beyond that; a response without bias would be 0.77 σ off for ŵ and b̂.
    problem, result = monte_carlo.fits[0]
    lr = _response(problem, result)
    assert lr.pairs == PAIRS  # N = 2000: 64 pairs
    sigma = monte_carlo.spread
    assert np.all(np.abs(lr.bias - monte_carlo.bias) < 0.5 * sigma)
    assert np.all(lr.bias[1:] < 0)
    # The antithetic pairs resolve the bias: their Monte Carlo error is a few % of it.
    assert np.all(lr.bias_sd[1:] < 0.1 * np.abs(lr.bias[1:]))


def test_linear_response_bias_scales_with_the_noise_variance(monte_carlo, paper_factors):
    # The bias is of order σ² (the module docstring): the same data sets (the same r and e) with
    # ten times less noise variance have a bias about ten times smaller. Measured per data set
    # over 20 seeds the ratio is 6–12 for ŵ and 6–10 for b̂, and 8.4 and 7.9 for the means;
    # for the mean over four data sets 5–20 holds that and excludes a bias of order σ (ratio
    # 3.2) or one that does not shrink (1).
    high, low = [], []
    for problem, result in monte_carlo.fits[:4]:
        seed = problem.data.settings.seed
        high.append(_response(problem, result).bias)
        quiet = _response(*_fit(PAPER_SIGMA2 / 10, seed, paper_factors))
        # resolved by the pairs still (measured: their error is 2–8 % of the bias)
        assert np.all(quiet.bias_sd[1:] < 0.2 * np.abs(quiet.bias[1:]))
        low.append(quiet.bias)
    ratio = np.mean(high, axis=0)[1:] / np.mean(low, axis=0)[1:]
    assert np.all((ratio > 5) & (ratio < 20)), ratio


@pytest.mark.parametrize("hessian", ["gauss-newton", "smoothed"], ids=["psi-psi", "smoothed-hessian"])
def test_linear_response_standard_errors_match_the_monte_carlo_spread(monte_carlo, hessian):
    # The standard errors of the linear response, averaged over LR_SETS = 12 data sets, against
    # the spread of θ̂ over the M runs, within 35 %. The spread's own error is 1/√(2M) = 5.6 %.
    # Measured per data set over 40 data sets against a 600-seed spread:
    # * with ψᵀψ/N (the first-order response) the ratio is 0.87, 0.89, 0.79 (â, b̂, ŵ), each
    #   scattering by 9 %: the first-order response misses that V_N's kinks flatten its
    #   curvature. The mean of 12 then scatters by 6 % with the spread's error, and ŵ's 0.79 is
    #   2.3 of those inside the bound;
    # * with the smoothed Hessian (as assess_uncertainty uses it) 0.93, 0.99, 1.04, scattering by
    #   13, 16 and 32 %: the mean of 12 scatters by up to 11 %, 2.8 of those inside the bound.
    se = np.mean([_response(p, r, hessian).std_errors for p, r in monte_carlo.fits], axis=0)
    ratio = se / monte_carlo.spread
    assert np.all(np.abs(ratio - 1) < 0.35), ratio


def test_snr_of_the_response_is_the_experiment_snr(monte_carlo):
    # snr_db is 10 log10(mean y₀² / var v) with y₀ the loop re-run at θ̂ without noise and var v
    # the noise model's; ExperimentData.snr_db is the same with the true θ and σ². θ̂ is within
    # a few standard errors (0.2 % of y₀) and σ̂² within √(2/N) = 3 % of σ²: 0.5 dB holds both.
    problem, result = monte_carlo.fits[0]
    lr = _response(problem, result, pairs=2)
    assert lr.snr_db == pytest.approx(problem.data.snr_db, abs=0.5)
    assert lr.noise.sigma2 == pytest.approx(PAPER_SIGMA2, rel=3 * math.sqrt(2 / problem.data.n))


def test_linear_plant_and_model_have_no_bias(paper_factors):
    # A linear plant in a linear loop with a linear model: β* of the re-simulated loop is affine
    # in v and equals β(θ) at v = 0, so ε*(v) is linear in v and the antithetic pair's even part
    # (δ+ + δ−)/2 vanishes to rounding — the linear case of the small-noise theory (4.2 b).
    plant, structure = Plant.first_order(0.2, 0.5, 0.0, "none"), ModelStructure(1, 1, "none")
    data = simulate(ExperimentSettings(plant=plant, sigma2=PAPER_SIGMA2, seed=5))
    problem = make_problem(data, factors=paper_factors, structure=structure)
    result = gauss_newton(problem, (0.2, 0.5), check=False, confirm=False)
    res = problem.residual(result.theta)
    lr = linear_response(problem, result.theta, res.jac, np.ones(2, dtype=bool), pairs=8)
    assert np.all(lr.std_errors > 0)
    assert np.all(np.abs(lr.bias) < 1e-9 * lr.std_errors)
    assert np.all(lr.second_order < 1e-9 * lr.std_errors)


def test_noise_free_data_give_no_bias_and_no_covariance(paper_data, paper_factors):
    # Without noise v̂ is y − P(θ)u, zero to rounding (1e-17): the noise model's variance is of
    # order 1e-35, and so are the re-simulations' responses.
    problem = make_problem(paper_data, factors=paper_factors)
    lr = linear_response(problem, TRUTH, problem.residual(TRUTH).jac, ALL_FREE, pairs=4)
    assert lr.noise.sigma2 < 1e-30
    assert np.max(np.abs(lr.bias)) < 1e-12
    assert np.max(np.abs(lr.covariance)) < 1e-24


def test_exactly_zero_noise_estimate_gives_an_exactly_zero_response(paper_data, paper_factors):
    # A record with u = y = 0 is explained exactly by any θ (A·0 − B φ(0) = 0): v̂ ≡ 0, the noise
    # model is white with σ² = 0 and the response is zero without any re-simulation.
    zero = np.zeros(paper_data.n)
    data = DataSet(paper_data.r1, paper_data.r2, zero, zero)
    problem = make_problem(data, factors=paper_factors)
    lr = linear_response(problem, TRUTH, problem.residual(TRUTH).jac, ALL_FREE)
    assert lr.pairs == 0 and lr.noise.sigma2 == 0.0
    assert not np.any(lr.bias) and not np.any(lr.bias_sd) and not np.any(lr.covariance)


def test_antithetic_pairs_are_reproducible(monte_carlo):
    problem, result = monte_carlo.fits[0]
    one = _response(problem, result, pairs=8, seed=3)
    two = _response(problem, result, pairs=8, seed=3)
    assert one.pairs == 8
    for name in ("bias", "bias_sd", "covariance", "second_order"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))
    assert one.snr_db == two.snr_db
    other = _response(problem, result, pairs=8, seed=4)
    assert not np.array_equal(one.bias, other.bias)
    # Two seeds estimate one bias: they differ by their Monte Carlo errors (5 of those bounds it).
    assert np.all(np.abs(one.bias - other.bias) < 5 * np.hypot(one.bias_sd, other.bias_sd))
    # The default seed is SEED.
    np.testing.assert_array_equal(_response(problem, result, pairs=2).bias,
                                  _response(problem, result, pairs=2, seed=SEED).bias)


def test_fixed_parameters_have_no_response(monte_carlo):
    problem, result = monte_carlo.fits[0]
    free = np.array([True, True, False])
    lr = linear_response(problem, result.theta, problem.residual(result.theta).jac, free, pairs=4)
    assert lr.bias[2] == 0.0 and lr.bias_sd[2] == 0.0 and lr.second_order[2] == 0.0
    assert not np.any(lr.covariance[2]) and not np.any(lr.covariance[:, 2])
    assert np.all(lr.std_errors[:2] > 0)


@pytest.mark.parametrize("n, pairs", [(2000, PAIRS), (4000, 64), (4001, 16), (50_000, 16),
                                      (50_001, LARGE_N_PAIRS)],
                         ids=["paper", "4000", "4001", "50000", "50001"])
def test_pairs_for_record_lengths(n, pairs):
    assert pairs_for(n) == pairs


# --------------------------------------------------------------------------- pooling

@pytest.mark.parametrize("pairs, weight", [(64, 0.8), (16, 0.5), (4, 0.2), (0, 0.0)],
                         ids=["64-four-fifths", "16-half", "4-one-fifth", "none"])
def test_pooled_variance_weights_the_simulated_variance_by_its_pairs(pairs, weight):
    # (K var_sim + K0 var_sandwich) / (K + K0) with K0 = 16 (the docstring): the share of the
    # re-simulation is K / (K + 16).
    assert SANDWICH_WEIGHT == 16
    sandwich, simulated = np.array([1.0, 4.0, 0.0]), np.array([3.0, 2.0, 5.0])
    np.testing.assert_allclose(pooled_variance(sandwich, simulated, pairs),
                               weight * simulated + (1 - weight) * sandwich, rtol=1e-15)


def test_pooled_variance_limits():
    sandwich, simulated = np.array([1.0, 4.0]), np.array([3.0, 2.0])
    np.testing.assert_allclose(pooled_variance(sandwich, simulated, 10**9), simulated, rtol=1e-7)
    np.testing.assert_array_equal(pooled_variance(sandwich, sandwich, 37), sandwich)
    pooled = pooled_variance(sandwich, simulated, 7)
    assert np.all((pooled >= np.minimum(sandwich, simulated)) & (pooled <= np.maximum(sandwich, simulated)))


# ------------------------------------------------------------------ the smoothed Hessian

@pytest.fixture(scope="module")
def linear_problem(paper_factors):
    """A linear model of a linear plant, noise-free, and its true θ."""
    plant = Plant.first_order(0.2, 0.5, 0.0, "none")
    assert plant.structure == ModelStructure(1, 1, "none") and plant.theta == (0.2, 0.5)
    data = simulate(ExperimentSettings(plant=plant, seed=3))
    return make_problem(data, factors=paper_factors, structure=plant.structure), np.array(plant.theta)


@pytest.mark.parametrize("h", [1e-2, 1e-3, 1e-4], ids=["1e-2", "1e-3", "1e-4"])
def test_smoothed_hessian_of_a_linear_model_is_gauss_newtons(linear_problem, h):
    # Where ε = 0 (noise-free data at the true θ) V_N'' = ψᵀψ/N exactly (the Gauss–Newton
    # Hessian drops only Σ ε ∂²β̂, Nocedal & Wright, Numerical Optimization, ch. 10); central
    # differences of the gradient then err by O(h²) (measured 33 h² relative): 100 h² bounds it
    # and fails for an O(h) error.
    problem, theta = linear_problem
    res = problem.residual(theta)
    gram = res.jac.T @ res.jac / res.eps.size
    hess = smoothed_hessian(problem, theta, np.ones(2, dtype=bool), np.array([h, h]))
    np.testing.assert_array_equal(hess, hess.T)
    assert np.max(np.abs(hess - gram)) / np.max(np.abs(gram)) < 100 * h * h


def test_smoothed_hessian_of_a_noisy_linear_fit_is_close_to_gauss_newtons(paper_factors):
    # At θ̂ of noisy data the residual is the noise, ε ≈ v, and Σ ε ∂²β̂ / N is of the order of
    # the noise relative to β (0.5 % measured at 15 dB); steps of one standard error add
    # O(σ²) ≈ 1e-5. 2 % holds both.
    plant = Plant.first_order(0.2, 0.5, 0.0, "none")
    data = simulate(ExperimentSettings(plant=plant, sigma2=PAPER_SIGMA2, seed=3))
    problem = make_problem(data, factors=paper_factors, structure=plant.structure)
    result = gauss_newton(problem, plant.theta, check=False, confirm=False)
    res = problem.residual(result.theta)
    gram = res.jac.T @ res.jac / res.eps.size
    hess = smoothed_hessian(problem, result.theta, np.ones(2, dtype=bool), result.std_errors)
    assert np.max(np.abs(hess - gram)) / np.max(np.abs(gram)) < 0.02


@pytest.mark.parametrize("steps", [(0.06, 0.01, 0.01), (0.3, 0.01, 0.01), (np.nan, 0.01, 0.01),
                                   (0.01, 0.0, 0.01), (0.01, 0.01, -1.0), (0.01, np.inf, 0.01)],
                         ids=["step-just-outside-model-set", "step-far-outside-model-set", "nan-step",
                              "zero-step", "negative-step", "inf-step"])
def test_smoothed_hessian_is_none_where_a_difference_cannot_be_evaluated(paper_data, paper_factors, steps):
    # a = −1.45 with C = 1: χ = z + a + b = z − 0.95, inside the model set. a − 0.06 gives
    # χ = z − 1.01, which C does not stabilize although the predictor stays bounded over N = 2000
    # (1.01^2000 ≈ 4e8): only the model set's check refuses it; a − 0.3 diverges as well.
    problem = make_problem(paper_data, factors=paper_factors)
    theta = np.array([-1.45, 0.5, 0.1])
    assert problem.infeasibility(theta) is None
    outside = theta - [0.06, 0.0, 0.0]
    assert problem.infeasibility(outside) is not None and problem.residual(outside).usable
    assert smoothed_hessian(problem, theta, ALL_FREE, np.array([0.01, 0.01, 0.01])) is not None
    assert smoothed_hessian(problem, theta, ALL_FREE, np.array(steps)) is None


@pytest.mark.parametrize("h", [1e-4, 1e-5], ids=["1e-4", "1e-5"])
def test_smoothed_hessian_cuts_a_step_at_the_bound(paper_factors, h):
    # A linear plant and the backlash model at ŵ = 0, noise-free: ε = 0 there, so V_N'' on the
    # side ŵ > 0 is ψᵀψ/N. The step below ŵ = 0 is cut at the bound, not refused: a one-sided
    # difference over the width h, whose error is O(h) (measured 2 h relative); 100 h bounds it,
    # and a difference divided by 2h instead of the width would be a quarter off.
    data = simulate(ExperimentSettings(seed=3, plant=Plant.first_order(0.2, 0.5, 0.0, "none")))
    problem = make_problem(data, factors=paper_factors)
    theta = np.array([0.2, 0.5, 0.0])
    res = problem.residual(theta)
    gram = res.jac.T @ res.jac / res.eps.size
    hess = smoothed_hessian(problem, theta, ALL_FREE, np.full(3, h))
    assert np.max(np.abs(hess - gram)) / np.max(np.abs(gram)) < 100 * h
    # a fixed parameter has no row
    assert smoothed_hessian(problem, theta, np.array([True, True, False]), np.full(2, h)).shape == (2, 2)
