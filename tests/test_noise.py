"""Tests of hansen_core.noise: the noise estimate v̂ = (A y − B φ(u)) / A_s, the Yule–Walker
autoregression chosen by BIC, the noise model's stationary realizations and the kurtosis of
the innovations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from hansen_core import ExperimentSettings, ModelStructure, NoiseModel, Plant, TransferFunction, simulate
from hansen_core.lti import ONE
from hansen_core.noise import (NOISE_RADIUS, estimate_noise, fit_autoregression, innovation_kurtosis,
                               noise_estimate)

AR1_H = TransferFunction((1.0, 0.0), (1.0, -0.9))   # v = e / (1 − 0.9 q⁻¹): F = 1 + f1 q⁻¹, f1 = −0.9
SERVO_C = TransferFunction((0.8,), (1.0,))          # the servo lesson's proportional control

# name -> (true plant, noise filter H): every plant here has the roots of A inside NOISE_RADIUS
STABLE_CASES = {
    "paper-white": (Plant(), ONE),
    "paper-ar1": (Plant(), AR1_H),
    # na = 2, nb = 2 (B = [0, b1, b2] in powers of q⁻¹); χ = z² − 0.1 z + 0.5 with C = 1
    "second-order-deadzone-white": (Plant(ModelStructure(2, 2, "deadzone"), (-0.5, 0.3, 0.4, 0.2, 0.05)),
                                    ONE),
    # na = 2, nb = 1 (B = [0, b1, 0]); χ = z² − 0.1 z + 0.3
    "second-order-nb1-saturation-ar1": (Plant(ModelStructure(2, 1, "saturation"), (-0.5, 0.3, 0.4, 0.5)),
                                        AR1_H),
}


@pytest.mark.parametrize("case", list(STABLE_CASES), ids=list(STABLE_CASES))
def test_noise_estimate_is_the_true_noise_for_a_stable_plant(case):
    # y = P(θ) u + v with P = B/A ∘ φ, all filters from rest: A y − B φ(u) = A v, and A_s = A when
    # A's roots are inside NOISE_RADIUS, so v̂ = v to rounding (the module docstring).
    plant, noise = STABLE_CASES[case]
    d = simulate(ExperimentSettings(plant=plant, sigma2=5e-5, seed=3, noise=noise))
    v_hat = noise_estimate(d, plant.structure, np.array(plant.theta))
    assert np.max(np.abs(v_hat - d.v)) <= 1e-12 * np.max(np.abs(d.v))


@pytest.mark.parametrize("pole", [1.0, 0.99], ids=["integrator", "stable-pole-0.99"])
def test_noise_estimate_is_v_through_A_over_A_s_for_a_root_beyond_the_radius(pole):
    # A = 1 − p q⁻¹ with p at or beyond NOISE_RADIUS = ρ: A_s = 1 − ρ q⁻¹, so v̂ = (A / A_s) v
    # exactly (the module docstring): every frequency of v kept but the lowest. (So a stable
    # plant with a pole in [ρ, 1) is not "v̂ = y − P(θ) u" either.)
    plant = Plant.first_order(-pole, 0.5, 0.1)
    d = simulate(ExperimentSettings(plant=plant, controller=SERVO_C, sigma2=5e-5, seed=3))
    v_hat = noise_estimate(d, plant.structure, np.array(plant.theta))
    assert np.isfinite(v_hat).all()
    ref = lfilter([1.0, -pole], [1.0, -NOISE_RADIUS], d.v)
    assert np.max(np.abs(v_hat - ref)) <= 1e-12 * np.max(np.abs(d.v))
    # For white v the power gain of that filter is Σ h_k² = 1 + (ρ − p)²/(1 − ρ²) (h_0 = 1,
    # h_k = (ρ − p) ρ^(k−1)): 1.0101 for the integrator. On one realization of N = 2000 the
    # variance ratio is that to within the ~3 % scatter of a sample variance (√(2/N)), so 5 %
    # is "about the right variance".
    gain = 1.0 + (NOISE_RADIUS - pole) ** 2 / (1.0 - NOISE_RADIUS ** 2)
    assert np.var(v_hat) / np.var(d.v) == pytest.approx(gain, rel=0.05)


def test_estimate_noise_of_white_noise_is_white_with_its_variance():
    n, sigma2 = 5000, 1e-4
    d = simulate(ExperimentSettings(sigma2=sigma2, seed=4, n=n))
    theta = np.array(Plant().theta)
    model = estimate_noise(d, ModelStructure(), theta)
    assert model == fit_autoregression(noise_estimate(d, ModelStructure(), theta))
    # BIC's log N penalty picks order 0 for white noise almost always; if it does not, the
    # Yule–Walker coefficients of white noise scatter by 1/√N, so 4/√N bounds them.
    assert all(abs(f) < 4 / math.sqrt(n) for f in model.ar)
    # A sample variance of N Gaussian samples scatters by σ² √(2/N) (2 % here): 3 of those.
    assert model.sigma2 == pytest.approx(sigma2, rel=3 * math.sqrt(2 / n))


def test_estimate_noise_finds_the_ar1_coefficient():
    n, sigma2 = 5000, 1e-4
    d = simulate(ExperimentSettings(sigma2=sigma2, seed=4, n=n, noise=AR1_H))
    model = estimate_noise(d, ModelStructure(), np.array(Plant().theta))
    assert model.order >= 1
    # Yule–Walker's f1 scatters by √((1 − 0.81)/N) = 0.006 (Box & Jenkins, Time Series Analysis,
    # the large-sample variance of an AR(1) estimate); 0.03 also covers its O(1/N) bias and the
    # start of v from rest.
    assert model.ar[0] == pytest.approx(-0.9, abs=0.03)
    assert all(abs(f) < 4 / math.sqrt(n) for f in model.ar[1:])  # higher orders: as for white noise
    assert model.sigma2 == pytest.approx(sigma2, rel=3 * math.sqrt(2 / n))


def test_fit_autoregression_of_order_one_solves_the_yule_walker_equation(rng):
    # Yule–Walker for order 1: φ = r1/r0 with r_k = (1/n) Σ x_t x_{t+k} of the demeaned x, and the
    # innovation variance r0 (1 − φ²) = r0 − φ r1; F = 1 − φ q⁻¹.
    x = lfilter([1.0], [1.0, -0.6], rng.standard_normal(3000)) + 2.0
    model = fit_autoregression(x)
    assert model.order == 1
    z = x - x.mean()
    r0, r1 = z @ z / z.size, z[:-1] @ z[1:] / z.size
    assert model.ar[0] == pytest.approx(-r1 / r0, rel=1e-12)
    assert model.sigma2 == pytest.approx(r0 - r1 * r1 / r0, rel=1e-12)


def test_fit_autoregression_orders_are_bounded(rng):
    x = lfilter([1.0], [1.0, -1.5, 0.7], rng.standard_normal(400))
    white = fit_autoregression(x, max_order=0)
    assert white.ar == ()
    assert white.sigma2 == pytest.approx(float(np.mean((x - x.mean()) ** 2)), rel=1e-12)
    assert fit_autoregression(x, max_order=1).order == 1
    # At most n // 10 coefficients: 15 samples allow one.
    assert fit_autoregression(x[:15]).order <= 1
    assert fit_autoregression(x).order == 2  # all 400: BIC finds the AR(2)


def test_fit_autoregression_keeps_F_stable_for_a_random_walk(rng):
    # Yule–Walker's F is stable; the fit also pulls its roots inside 0.999, so a drifting signal
    # still gives a model whose realizations stay bounded.
    walk = np.cumsum(rng.standard_normal(2000))
    model = fit_autoregression(walk)
    assert model.order >= 1
    assert np.max(np.abs(np.roots((1.0, *model.ar)))) <= 0.999 + 1e-9
    assert np.isfinite(model.variance) and np.isfinite(model.sample(rng, 2000)).all()


def test_a_constant_is_white_with_zero_variance():
    model = fit_autoregression(np.full(200, 3.0))
    assert model == NoiseModel((), 0.0)
    assert model.variance == 0.0
    assert math.isnan(innovation_kurtosis(np.full(200, 3.0)))


@pytest.mark.parametrize("x, max_order, message", [
    (np.arange(100.0), -1, r"`max_order` must be >= 0, got -1"),
    (np.full(100, np.nan), 8, r"must be finite"),
], ids=["negative-max-order", "nan-signal"])
def test_fit_autoregression_refuses_bad_input(x, max_order, message):
    with pytest.raises(ValueError, match=message):
        fit_autoregression(x, max_order)


# The stationary variance of v = e / F: white σ²; AR(1) σ²/(1 − φ²); AR(2) with
# v_t = φ1 v_{t−1} + φ2 v_{t−2} + e_t: (1 − φ2) σ² / ((1 + φ2)((1 − φ2)² − φ1²))
# (Box & Jenkins, Time Series Analysis, the variance of the AR(1) and AR(2) processes).
VARIANCE_CASES = {
    "white": (NoiseModel((), 2.0), 2.0),
    "ar1": (NoiseModel((-0.9,), 1.0), 1.0 / (1.0 - 0.81)),
    "ar2": (NoiseModel((-1.5, 0.7), 0.5), 0.5 * 1.7 / (0.3 * (1.7 ** 2 - 1.5 ** 2))),
}


@pytest.mark.parametrize("case", list(VARIANCE_CASES), ids=list(VARIANCE_CASES))
def test_variance_is_the_closed_form_stationary_variance(case):
    model, expected = VARIANCE_CASES[case]
    # The impulse response is summed over 4096 samples: 0.9^8192 of the tail is far below 1e-10.
    assert model.variance == pytest.approx(expected, rel=1e-10)


def _first_and_last_variance(model: NoiseModel, rng: np.random.Generator, draws: int, n: int):
    x = np.array([model.sample(rng, n) for _ in range(draws)])
    assert x.shape == (draws, n)
    return np.mean(x[:, 0] ** 2), np.mean(x[:, -1] ** 2)


@pytest.mark.parametrize("case", list(VARIANCE_CASES), ids=list(VARIANCE_CASES))
def test_sample_is_stationary_from_its_first_sample(case, rng):
    # Over M independent realizations the mean square of sample t estimates var v_t with the
    # standard error var v √(2/M) (Gaussian v, zero mean): 4 of those, 9 % at M = 4000. Without
    # the burn-in the first sample of the AR(1) would have variance σ² = 1, not 5.26.
    model, _ = VARIANCE_CASES[case]
    draws = 4000
    first, last = _first_and_last_variance(model, rng, draws, 8)
    for value in (first, last):
        assert value == pytest.approx(model.variance, rel=4 * math.sqrt(2 / draws))


def test_sample_is_stationary_with_the_slowest_pole_the_fit_allows(rng):
    # The same standard error as above; fit_autoregression pulls F's roots to at most 0.999.
    model = NoiseModel((-0.999,), 1.0)
    draws = 4000
    first, _ = _first_and_last_variance(model, rng, draws, 2)
    assert first == pytest.approx(model.variance, rel=4 * math.sqrt(2 / draws))


@pytest.mark.parametrize("ar", [(), (-0.9,)], ids=["white", "ar1"])
def test_sample_is_reproducible_for_the_same_seed(ar):
    model = NoiseModel(ar, 1.0)
    one = model.sample(np.random.default_rng(11), 300)
    assert one.shape == (300,)
    np.testing.assert_array_equal(one, model.sample(np.random.default_rng(11), 300))
    assert not np.array_equal(one, model.sample(np.random.default_rng(12), 300))


def test_innovation_kurtosis_is_three_for_gaussian_ar2_noise(rng):
    # The sample kurtosis of N Gaussian innovations scatters by √(24/N) = 0.035 at N = 20 000;
    # 0.15 is four of those and the little the AR fit leaves coloured.
    x = lfilter([1.0], [1.0, -1.5, 0.7], rng.standard_normal(20_000))
    assert innovation_kurtosis(x) == pytest.approx(3.0, abs=0.15)


def test_innovation_kurtosis_is_far_above_three_for_rare_jumps(rng):
    # A step-like random walk that jumps in 0.5 % of the samples: the prewhitened innovations
    # are the jumps, whose kurtosis is about 3 / 0.005 = 600 (a Bernoulli–Gaussian mixture).
    n = 20_000
    jumps = rng.standard_normal(n) * (rng.random(n) < 0.005)
    x = np.cumsum(jumps) + 0.01 * rng.standard_normal(n)
    assert innovation_kurtosis(x) > 30.0


@pytest.mark.parametrize("model, text", [
    (NoiseModel((), 2.0), "white, σ² = 2"),
    (NoiseModel((-0.9,), 1.0), "AR(1) 1/F(q), σ²_e = 1 (var v = 5.26)"),
], ids=["white", "ar1"])
def test_describe_and_to_dict_agree(model, text):
    assert model.describe() == text
    d = json.loads(json.dumps(model.to_dict()))  # JSON-ready
    assert d == {"ar": list(model.ar), "sigma2": model.sigma2, "variance": model.variance}
    assert NoiseModel(tuple(d["ar"]), d["sigma2"]) == model
    assert f"{d['sigma2']:.3g}" in text
    assert model.order == len(d["ar"])
