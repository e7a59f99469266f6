"""Tests of hansen_core.experiment: the closed loop of Figure 1.1, (6.1)-(6.4)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hansen_core.errors import DataError, HansenError, StabilityError
from hansen_core.experiment import MAX_SAMPLES, DataSet, ExperimentSettings, as_dataset, simulate
from hansen_core.lti import TransferFunction as TF
from hansen_core.model import Plant
from hansen_core.nonlinear import backlash

C_FIRST = TF((0.8, -0.4), (1.0, -0.2), "C")
C_INT = TF((0.3, -0.2), (1.0, -1.0), "C")
H_AR1 = TF((1.0, 0.0), (1.0, -0.5), "H")      # v_t = 0.5 v_{t−1} + e_t, Σ h_k² = 4/3


@pytest.mark.parametrize("settings", [
    ExperimentSettings(),
    ExperimentSettings(sigma2=5e-6, seed=3),
    ExperimentSettings(sigma2=1e-5, controller=C_FIRST, noise=H_AR1, seed=4),
    ExperimentSettings(sigma2=1e-6, controller=C_INT, seed=5, r1_share=0.3, r_pole=0.5),
], ids=["paper-noise-free", "paper-noisy", "first-order-C-coloured-noise", "integrating-C"])
def test_signals_satisfy_the_loop_equations(settings):
    # Figure 1.1 / DESIGN.md: u = r2 + C(r1 − y), y = b/(z+a) φ_w(u) + v, v = H e,
    # all filters at rest and the backlash centred; rebuilt here from lti and backlash.
    d = simulate(settings)
    C = settings.controller
    np.testing.assert_allclose(d.u, d.r2 + C.filter(d.r1 - d.y), rtol=1e-12, atol=1e-14)
    a, b, w = settings.plant.theta
    bl = backlash(d.u, w)
    np.testing.assert_allclose(d.p, bl.p, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(d.mode, bl.mode)
    np.testing.assert_allclose(d.y - d.v, TF((b,), (1.0, a)).filter(bl.p), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d.v, settings.noise.filter(d.e), rtol=1e-13, atol=1e-17)
    np.testing.assert_allclose(d.r1, settings.r1_share * d.r, rtol=0, atol=0)
    np.testing.assert_allclose(d.r2, (1 - settings.r1_share) * d.r, rtol=0, atol=0)
    assert np.any(d.mode == 0)  # the backlash is exercised, not always moving


@pytest.mark.parametrize("seed", [0, 1, 2], ids=["seed0", "seed1", "seed2"])
def test_default_output_level_is_the_papers_typical_level(seed):
    # Section 6: "A typical output level was 0.04" (DESIGN.md: r std 0.1 gives rms(y) ≈ 0.04).
    y = simulate(ExperimentSettings(seed=seed)).y
    assert 0.035 < np.sqrt(np.mean(y ** 2)) < 0.045


def test_reproducible_and_seed_dependent():
    settings = ExperimentSettings(sigma2=1e-6, seed=7)
    a, b = simulate(settings), simulate(settings)
    for name in ("r", "e", "u", "y"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = simulate(ExperimentSettings(sigma2=1e-6, seed=8))
    assert not np.allclose(a.r, c.r) and not np.allclose(a.e, c.e)


def test_noise_variance_changes_only_the_noise_amplitude():
    # reference and noise come from two independent streams of one seed
    small = simulate(ExperimentSettings(sigma2=1e-6, seed=11))
    large = simulate(ExperimentSettings(sigma2=4e-6, seed=11))
    clean = simulate(ExperimentSettings(sigma2=0.0, seed=11))
    np.testing.assert_array_equal(small.r, large.r)
    np.testing.assert_array_equal(small.r, clean.r)
    np.testing.assert_allclose(large.e, 2.0 * small.e, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(clean.e, 0.0)
    np.testing.assert_array_equal(clean.v, 0.0)


def test_white_noise_has_the_requested_variance():
    sigma2, n = 5e-6, 20000
    e = simulate(ExperimentSettings(sigma2=sigma2, n=n, seed=2)).e
    # sample variance of Gaussian noise: relative standard error sqrt(2/n) ≈ 1 %; allow 4 SE
    assert np.var(e) == pytest.approx(sigma2, rel=4 * np.sqrt(2 / n))
    assert abs(np.mean(e)) < 4 * np.sqrt(sigma2 / n)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8], ids=["white", "rho0.5", "rho0.8"])
def test_reference_low_pass_keeps_the_standard_deviation(rho):
    # r = sqrt(1 − ρ²)/(1 − ρ z⁻¹) applied to white noise of std 0.1: stationary std 0.1
    # and lag-1 autocorrelation ρ (AR(1) closed form). n = 20000: the SE of the std is about
    # 1 % and that of the autocorrelation (1 − ρ²)/sqrt(n) <= 0.007.
    r = simulate(ExperimentSettings(n=20000, r_pole=rho, seed=3)).r
    assert np.std(r) == pytest.approx(0.1, rel=0.05)
    assert np.corrcoef(r[1:], r[:-1])[0, 1] == pytest.approx(rho, abs=0.03)


#: C = 0: u = r2 whatever y is, so the noise never reaches the plant input (open loop).
C_OPEN = TF((0.0,), (1.0,), "C")
SNR_RHO = (0.0, 0.5, 0.9)


@pytest.mark.parametrize("rho", SNR_RHO, ids=[f"rho={r:g}" for r in SNR_RHO])
def test_snr_db_in_open_loop_is_the_closed_form(rho):
    # Open loop (C = 0), the plant output y − v is the noise-free run's y for the same seed.
    # H = 1/(1 − ρ z⁻¹): v_t = ρ v_{t−1} + e_t, whose stationary variance solves
    # var v = ρ² var v + σ², i.e. σ²/(1 − ρ²) (1, 4/3, 1/0.19). Hence
    # SNR = 10 log10(mean(y_clean²) (1 − ρ²) / σ²), and since the noise is σ times one
    # standard-normal sequence, each factor 10 in σ² lowers the SNR by exactly 10 dB.
    base = ExperimentSettings(controller=C_OPEN, noise=TF((1.0, 0.0), (1.0, -rho), "H"), seed=4)
    power = np.mean(simulate(base).y ** 2)
    sigma2 = np.array([5e-8, 5e-7, 5e-6, 5e-5, 5e-4])
    snr = np.array([simulate(dataclasses.replace(base, sigma2=s)).snr_db for s in sigma2])
    np.testing.assert_allclose(snr, 10 * np.log10(power * (1 - rho ** 2) / sigma2), rtol=1e-10)
    np.testing.assert_allclose(np.diff(snr), -10.0, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2], ids=["seed0", "seed1", "seed2"])
def test_snr_db_at_the_papers_noise_level(seed):
    # Section 6: σ² = 5e-6 with "a typical output level 0.04" is "approximately 24dB":
    # 10 log10(0.04² / 5e-6) = 25.05 dB, and the level test above allows rms(y) in
    # (0.035, 0.045), i.e. 23.9–26.1 dB.
    d = simulate(ExperimentSettings(sigma2=5e-6, seed=seed))
    assert 10 * np.log10(0.035 ** 2 / 5e-6) < d.snr_db < 10 * np.log10(0.045 ** 2 / 5e-6)
    # Under C = 1 the noise is fed back (u = r − y) and perturbs the plant output. Linearized
    # (backlash gain 1), y − v = T(r − v) with T = P/(1 + P) = 0.5/(z + 0.7), ‖T‖² = 0.25/0.51:
    # the power grows by ‖T‖²σ²/P_y ≈ 0.49 · 5e-6 / 0.04² ≈ 0.15 % (0.007 dB), and the cross
    # term 2 mean(Tr · Tv) has a standard deviation ≈ 2 sqrt(‖T‖²σ² / (P_y N)) ≈ 0.18 %
    # (0.008 dB). So the SNR is that of the noise-free output, 10 log10(mean(y_clean²)/σ²),
    # within 0.1 dB (over ten standard deviations, room for the backlash's nonlinearity).
    clean = simulate(ExperimentSettings(seed=seed)).y
    assert d.snr_db == pytest.approx(10 * np.log10(np.mean(clean ** 2) / 5e-6), abs=0.1)


def test_snr_db_without_noise_or_without_plant_output():
    # σ² = 0: no noise power, the SNR is +inf.
    assert simulate().snr_db == float("inf")
    # w = 0.3 against a reference of std 0.011 over 10 samples: the centred backlash never
    # leaves its dead band (|u| < 0.15), so p ≡ 0, the plant output is zero and SNR = −inf.
    d = simulate(ExperimentSettings(plant=Plant.first_order(0.0, 0.5, 0.3), sigma2=1e-3, n=10,
                                    r_std=0.011))
    assert np.all(d.p == 0.0) and np.all(d.y == d.v)
    assert d.snr_db == float("-inf")


def test_frames_have_the_documented_columns(paper_data):
    assert list(paper_data.to_frame().columns) == ["t", "r1", "r2", "u", "y"]
    assert list(paper_data.truth_frame().columns) == ["t", "r", "r1", "r2", "u", "y", "v", "p"]
    a = np.zeros(paper_data.n)
    assert list(paper_data.to_frame(a, a).columns) == ["t", "r1", "r2", "u", "y", "alpha", "beta"]


def test_settings_and_data_are_immutable(paper_data):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_data.settings.sigma2 = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        paper_data.y[0] = 1.0


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(sigma2=-1.0), HansenError, r"`sigma2` must be >= 0, got -1"),
    (dict(sigma2=np.nan), HansenError, r"`sigma2` must be finite"),
    (dict(sigma2="a"), HansenError, r"`sigma2` must be a real number, got 'a'"),
    (dict(n=5), HansenError, r"`n` must be >= 10, got 5"),
    (dict(n=10.5), HansenError, r"`n` must be an integer, got 10.5"),
    (dict(n=True), HansenError, r"`n` must be an integer, got True"),
    (dict(n=MAX_SAMPLES + 1), HansenError, r"`n` must be <= 1000000, got 1000001"),
    (dict(n=10**12), HansenError, r"`n` must be <= 1000000, got 1000000000000"),
    (dict(seed=-1), HansenError, r"`seed` must be >= 0, got -1"),
    (dict(r_std=0.0), HansenError, r"`r_std` must be >= 1e-09, got 0"),
    (dict(r_pole=1.0), HansenError, r"`r_pole` must be < 1, got 1"),
    (dict(r1_share=1.5), HansenError, r"`r1_share` must be <= 1, got 1.5"),
    (dict(controller=((1.0, 2.0), (1.0,))), HansenError, r"`C` must be proper"),
    (dict(controller=2.5), StabilityError,
     r"C = 2.5 does not stabilize the plant's linear part.*\|z\| = 1\.45"),
    (dict(noise=TF((1.0,), (1.0, -1.5))), StabilityError, r"`H` must be stable.*z = 1\.5"),
    (dict(plant="x"), HansenError, r"`plant` must be a Plant, got str"),
], ids=["negative-sigma2", "nan-sigma2", "text-sigma2", "short-n", "fractional-n", "bool-n",
        "n-above-MAX_SAMPLES", "n-10^12", "negative-seed", "zero-r_std", "r_pole-1", "r1_share>1", "improper-C", "unstabilizing-C",
        "unstable-H", "plant-not-Plant"])
def test_settings_refuse_bad_values(kwargs, error, match):
    with pytest.raises(error, match=match):
        ExperimentSettings(**kwargs)


@pytest.mark.parametrize("theta, match", [
    ((0.2, 0.5, -0.1), r"`plant.w` must be >= 0, got -0.1"),
    ((0.2, 0.5), r"`plant` must have 3 values \(a, b, w\), got 2"),
], ids=["negative-w", "too-few"])
def test_plant_refuses_bad_parameters(theta, match):
    with pytest.raises(HansenError, match=match):
        Plant(theta=theta)


@pytest.mark.parametrize("signals, match", [
    ((np.zeros(10), np.zeros(10), np.zeros(9), np.zeros(10)), r"`u` must have 10 samples like the other"),
    ((np.zeros(5),) * 4, r"`r1` must have at least 10 samples, got 5"),
    ((np.zeros(10), np.zeros(10), np.r_[np.zeros(9), np.nan], np.zeros(10)),
     r"`u` must be finite, got nan at sample 9"),
], ids=["length-mismatch", "too-short", "nan"])
def test_dataset_refuses_bad_signals(signals, match):
    with pytest.raises(DataError, match=match):
        DataSet(*signals)


def test_as_dataset_accepts_frames_and_names_a_missing_column(paper_data):
    d = as_dataset(paper_data.to_frame())
    np.testing.assert_array_equal(d.y, paper_data.y)
    with pytest.raises(DataError, match=r"missing 'r2'"):
        as_dataset({"r1": np.zeros(10)})



@pytest.mark.parametrize("a, b, ok", [(-1.2, 0.5, True), (-1.0, 0.5, True), (1.2, 0.5, False),
                                      (-1.2, 0.1, False)],
                         ids=["unstable-stabilized", "integrator", "C-fails", "C-fails-slow"])
def test_an_open_loop_unstable_plant_is_simulated_when_C_stabilizes_it(a, b, ok):
    # With C = 1 the closed-loop pole of b/(z + a) is at z = −(a + b): 0.7, 0.5, −1.7, 1.1.
    plant = Plant.first_order(a, b, 0.1)
    if ok:
        data = simulate(ExperimentSettings(plant=plant, n=500))
        assert np.all(np.isfinite(data.y)) and np.max(np.abs(data.y)) < 10
    else:
        pole = -(a + b)
        with pytest.raises(StabilityError, match=rf"does not stabilize the plant's linear part.*"
                                                  rf"closed-loop pole at z = {pole:.4g} "):
            ExperimentSettings(plant=plant)


def test_the_largest_experiment_is_allowed():
    # MAX_SAMPLES is the one bound on N of every entry point (one more: test_settings_refuse_bad_values).
    assert ExperimentSettings(n=MAX_SAMPLES).n == MAX_SAMPLES
