"""Tests of hansen_core.experiment: the closed loop of Figure 1.1, (6.1)-(6.4)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hansen_core.errors import DataError, HansenError, StabilityError
from hansen_core.experiment import DataSet, ExperimentSettings, as_dataset, simulate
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


def test_snr_db_definition_and_paper_level():
    # σ² = 5e-6 with H = 1: the paper reports "the SNR was approximately 24dB" (section 6).
    d = simulate(ExperimentSettings(sigma2=5e-6))
    assert d.snr_db == pytest.approx(10 * np.log10(np.mean((d.y - d.v) ** 2) / 5e-6), rel=1e-12)
    assert 23.0 < d.snr_db < 26.0
    # coloured noise: var(v) = σ² Σ h_k² = σ² · 4/3 for H = 1/(1 − 0.5 z⁻¹)
    dc = simulate(ExperimentSettings(sigma2=5e-6, noise=H_AR1))
    assert dc.snr_db == pytest.approx(10 * np.log10(np.mean((dc.y - dc.v) ** 2) / (5e-6 * 4 / 3)),
                                      rel=1e-9)
    assert simulate().snr_db == float("inf")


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
        "negative-seed", "zero-r_std", "r_pole-1", "r1_share>1", "improper-C", "unstabilizing-C",
        "unstable-H", "plant-not-Plant"])
def test_settings_refuse_bad_values(kwargs, error, match):
    with pytest.raises(error, match=match):
        ExperimentSettings(**kwargs)


@pytest.mark.parametrize("theta, match", [
    ((0.2, 0.5, -0.1), r"`plant.w` must be >= 0, got -0.1"),
    ((1.2, 0.5, 0.1), r"`plant`: the model's linear part is unstable \(pole radius 1.2\)"),
    ((0.2, 0.5), r"`plant` must have 3 values \(a, b, w\), got 2"),
], ids=["negative-w", "unstable", "too-few"])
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
