"""Tests of hansen_core.bootstrap: the parametric bootstrap of the identified loop against a
seeded Monte Carlo of the paper's example, its reproducibility, progress and stop, the basic
intervals at the model set's bounds, and its argument checks."""

from __future__ import annotations

import math
import itertools
from dataclasses import dataclass, replace

import numpy as np
import pytest

from hansen_core.data import DataSet

from hansen_core import (BootstrapResult, ExperimentSettings, NoiseModel, Plant, bootstrap, estimate_noise,
                         gauss_newton, make_problem, simulate)
from hansen_core.bootstrap import MAX_RESAMPLES, MIN_CONVERGED_SHARE

TRUTH = np.array([0.2, 0.5, 0.1])
NAMES = ("a", "b", "w")
PAPER_SIGMA2 = 5e-5                 # section 6's noise level (about 15 dB)
#: The Monte Carlo of the paper's example: M data sets, each fitted from the truth.
MC_SEEDS = range(2000, 2120)
#: Resamples of the bootstrap compared with the Monte Carlo.
RESAMPLES = 100


@dataclass
class MonteCarlo:
    theta: np.ndarray     # (M, 3) estimates of the converged runs
    problem: object       # the problem of the first converged data set
    result: object        # its estimate

    @property
    def bias(self) -> np.ndarray:
        return self.theta.mean(axis=0) - TRUTH

    @property
    def spread(self) -> np.ndarray:
        return self.theta.std(axis=0, ddof=1)


@pytest.fixture(scope="module")
def monte_carlo(paper_factors) -> MonteCarlo:
    """120 seeded data sets at σ² = 5·10⁻⁵ (about 2 s); a run from the truth stalls on V_N's
    kinks in about 2 % of them, and only converged runs count (as in the bootstrap)."""
    thetas, first = [], None
    for seed in MC_SEEDS:
        data = simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=seed))
        problem = make_problem(data, factors=paper_factors)
        result = gauss_newton(problem, TRUTH, check=False, confirm=False)
        if result.success:
            thetas.append(result.theta)
            first = first or (problem, result)
    assert len(thetas) >= 0.95 * len(MC_SEEDS)
    return MonteCarlo(np.array(thetas), *first)


@pytest.fixture(scope="module")
def paper_bootstrap(monte_carlo) -> BootstrapResult:
    """The bootstrap of one data set of the Monte Carlo, B = 100 (about 1.5 s)."""
    return bootstrap(monte_carlo.problem, monte_carlo.result, RESAMPLES, seed=0)


@pytest.fixture(scope="module")
def small_problem(paper_factors):
    """A problem and its estimate for the cheap tests (N = 2000, σ² = 5·10⁻⁵)."""
    problem = make_problem(simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=11)), factors=paper_factors)
    result = gauss_newton(problem, TRUTH, check=False, confirm=False)
    assert result.success
    return problem, result


# ------------------------------------------------------------- reproducibility and control

def test_bootstrap_is_reproducible_and_independent_of_jobs(small_problem):
    # One seed stream per resample, spawned from the seed: the same numbers for any jobs.
    problem, result = small_problem
    one = bootstrap(problem, result, 6, seed=3)
    np.testing.assert_array_equal(one.samples, bootstrap(problem, result, 6, seed=3).samples)
    two_jobs = bootstrap(problem, result, 6, seed=3, jobs=2)
    np.testing.assert_array_equal(one.samples, two_jobs.samples)
    assert (one.resamples, one.failed) == (two_jobs.resamples, two_jobs.failed)
    assert not np.array_equal(one.samples, bootstrap(problem, result, 6, seed=4).samples)


def test_progress_is_called_with_done_and_total(small_problem):
    problem, result = small_problem
    calls = []
    boot = bootstrap(problem, result, 4, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert boot.resamples == 4


@pytest.mark.parametrize("jobs", [1, 2], ids=["serial", "two-jobs"])
def test_stop_ends_early_with_the_resamples_done(small_problem, jobs):
    # stop is asked before each resample; with two jobs each thread asks for its own share
    # (next() of a count is atomic: exactly the first two questions are answered False).
    problem, result = small_problem
    asked = itertools.count()

    def stop() -> bool:
        return next(asked) >= 2

    boot = bootstrap(problem, result, 10, jobs=jobs, stop=stop)
    assert boot.resamples == 2
    assert boot.converged + boot.failed == 2
    assert not boot.trusted  # fewer than 20 refits


def test_stop_before_the_first_resample_gives_an_empty_result(small_problem):
    problem, result = small_problem
    boot = bootstrap(problem, result, 10, stop=lambda: True)
    assert (boot.resamples, boot.converged, boot.failed) == (0, 0, 0)
    assert boot.samples.shape == (0, 3)
    assert np.isnan(boot.bias).all() and np.isnan(boot.std_errors).all()
    assert boot.intervals() == {}
    np.testing.assert_array_equal(boot.corrected(), boot.theta)
    assert not boot.trusted and boot.note.startswith("only 0 of 0 refits converged")


def test_bootstrap_uses_the_results_noise_model_or_estimates_it(small_problem):
    problem, result = small_problem
    assert result.noise is None  # check=False: no bias check, no noise model
    estimated = estimate_noise(problem.data, problem.structure, result.theta)
    assert bootstrap(problem, result, 1).noise == estimated
    given = NoiseModel((-0.5,), 2e-5)
    assert bootstrap(problem, replace(result, noise=given), 1).noise is given


def test_fixed_parameters_are_not_resampled(paper_factors):
    problem = make_problem(simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=11)), factors=paper_factors)
    result = gauss_newton(problem, TRUTH, fixed=("w",), check=False, confirm=False)
    boot = bootstrap(problem, result, 5, seed=1)
    assert boot.fixed == ("w",)
    assert np.all(boot.samples[:, 2] == result.theta[2])
    assert np.isnan(boot.std_errors[2]) and np.all(np.isfinite(boot.std_errors[:2]))
    assert set(boot.intervals()) == {"a", "b"}


def test_the_direct_method_with_its_controller_can_be_bootstrapped(paper_factors):
    data = simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=11))
    problem = make_problem(data, "direct", factors=paper_factors)
    result = gauss_newton(problem, TRUTH, check=False, confirm=False)
    boot = bootstrap(problem, result, 3, seed=1)
    assert boot.resamples == 3 and boot.samples.shape[1] == 3


# ------------------------------------------------------------- against the Monte Carlo

def test_monte_carlo_sees_the_bias_it_is_compared_with(monte_carlo):
    # The bias of b̂ and ŵ is 0.77 σ each (600 seeds), about eight times the Monte Carlo's error
    # σ/√M: a bootstrap without bias would fail the bias test below.
    se = monte_carlo.spread / math.sqrt(monte_carlo.theta.shape[0])
    assert np.all(np.abs(monte_carlo.bias[1:]) > 4 * se[1:])
    assert np.all(monte_carlo.bias[1:] < 0)


def test_bootstrap_of_the_paper_example_converges(paper_bootstrap, monte_carlo):
    boot = paper_bootstrap
    assert boot.resamples == RESAMPLES and boot.converged + boot.failed == RESAMPLES
    assert boot.trusted and boot.note == ""
    assert boot.samples.shape == (boot.converged, 3)
    np.testing.assert_array_equal(boot.theta, monte_carlo.result.theta)
    assert boot.param_names == NAMES


def test_bootstrap_standard_errors_match_the_monte_carlo_spread(paper_bootstrap, monte_carlo):
    # The bootstrap's standard deviation of θ̂* estimates the spread of θ̂ over repeated
    # experiments. Its own error is 1/√(2B) = 7 %, the Monte Carlo's 1/√(2M) = 6.5 %, and it is
    # the spread at θ̂ given the measured r, not at θ over every r, which moved it by less than
    # 6 % on four data sets (against a 600-seed spread). Together about 11 %: 35 % is three of
    # those. (The first-order standard errors fall 20 % short for ŵ here; the bootstrap does not.)
    ratio = paper_bootstrap.std_errors / monte_carlo.spread
    assert np.all(np.abs(ratio - 1) < 0.35), ratio


def test_bootstrap_bias_has_the_sign_and_size_of_the_monte_carlo_bias(paper_bootstrap, monte_carlo):
    # Mean of θ̂* − θ̂ against the mean of θ̂ − θ, in units of the spread σ: the bootstrap's mean
    # has the error σ/√B = 0.1 σ, the Monte Carlo's σ/√M = 0.09 σ, and the bias at θ̂ differs from
    # the bias at θ from data set to data set (about 0.1 σ, as for the linear response). 0.5 σ is
    # about three combined standard deviations; no bias would be 0.77 σ off.
    boot, sigma = paper_bootstrap, monte_carlo.spread
    assert np.all(boot.bias[1:] < 0)
    assert np.all(np.abs(boot.bias - monte_carlo.bias) < 0.5 * sigma)


def test_corrected_is_theta_minus_the_bias(paper_bootstrap):
    boot = paper_bootstrap
    np.testing.assert_allclose(boot.corrected(), boot.theta - (boot.samples.mean(axis=0) - boot.theta),
                               rtol=1e-14)


def test_to_json_dict_reports_the_properties(paper_bootstrap):
    boot = paper_bootstrap
    d = boot.to_json_dict()
    assert (d["resamples"], d["converged"], d["failed"], d["trusted"], d["note"]) == (
        boot.resamples, boot.converged, boot.failed, boot.trusted, boot.note)
    assert d["noise"] == boot.noise.to_dict()
    assert d["bias"] == dict(zip(NAMES, boot.bias.tolist()))
    assert d["std_errors"] == dict(zip(NAMES, boot.std_errors.tolist()))
    assert d["intervals_95"] == {k: list(v) for k, v in boot.intervals(0.95).items()}


# ---------------------------------------------------------------------------- intervals

def test_intervals_are_the_basic_bootstrap_intervals(rng):
    # [2θ̂ − q*_{1−α/2}, 2θ̂ − q*_{α/2}] (Efron & Tibshirani, An Introduction to the Bootstrap,
    # ch. 13, the basic interval); a fixed parameter has none.
    theta = np.array([0.2, 0.5, 0.1])
    samples = theta + rng.standard_normal((400, 3)) * [0.01, 0.02, 0.001] + [0.0, 0.003, 0.0]
    boot = BootstrapResult(theta, NAMES, samples, 400, 0, NoiseModel((), 1e-5), fixed=("a",),
                           lower_bounds=np.array([-np.inf, -np.inf, 0.0]))
    for level in (0.9, 0.95):
        lo_q, hi_q = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2], axis=0)
        iv = boot.intervals(level)
        assert set(iv) == {"b", "w"}
        for j, name in ((1, "b"), (2, "w")):
            assert iv[name] == pytest.approx((2 * theta[j] - hi_q[j], 2 * theta[j] - lo_q[j]), rel=1e-14)
    # the bias moves the interval the other way: its centre is below θ̂ for a positive bias
    assert sum(boot.intervals()["b"]) / 2 < theta[1]
    assert np.isnan(boot.std_errors[0]) and boot.std_errors[1] == pytest.approx(np.std(samples[:, 1], ddof=1))


@pytest.fixture(scope="module")
def linear_plant_bootstrap(paper_factors):
    """A linear plant fitted with the backlash model: ŵ ≈ 0 (0.0005), bootstrapped (B = 40)."""
    plant = Plant.first_order(0.2, 0.5, 0.0, "none")
    data = simulate(ExperimentSettings(sigma2=PAPER_SIGMA2, seed=0, plant=plant))
    problem = make_problem(data, factors=paper_factors)
    result = gauss_newton(problem, (0.2, 0.5, 0.0), check=False, confirm=False)
    assert result.success and 0 < result.theta[2] < 0.002
    return bootstrap(problem, result, 40, seed=1)


def test_intervals_respect_the_lower_bound(linear_plant_bootstrap):
    boot = linear_plant_bootstrap
    np.testing.assert_array_equal(boot.lower_bounds, [-np.inf, -np.inf, 0.0])
    assert np.all(boot.samples[:, 2] >= 0.0)  # the refits stay in the model set
    hi_q = np.quantile(boot.samples[:, 2], 0.975)
    assert 2 * boot.theta[2] - hi_q < 0  # the uncut interval would reach below ŵ = 0 ...
    lo, hi = boot.intervals()["w"]
    assert lo == 0.0 and hi > 0.0         # ... and is cut at the bound
    assert boot.corrected()[2] >= 0.0


def test_interval_at_the_bound_has_positive_width(rng):
    # ŵ = 0 exactly (a projected Gauss–Newton step stops there with positive probability) and
    # refits spread over [0, 0.004]: an interval of w must keep some of that width, not claim
    # w = 0 with 95 % confidence.
    theta = np.array([0.2, 0.5, 0.0])
    samples = theta + rng.standard_normal((200, 3)) * [0.004, 0.003, 0.0015]
    samples[:, 2] = np.maximum(samples[:, 2], 0.0)
    boot = BootstrapResult(theta, NAMES, samples, 200, 0, NoiseModel((), 5e-5),
                           lower_bounds=np.array([-np.inf, -np.inf, 0.0]))
    lo, hi = boot.intervals()["w"]
    assert lo == 0.0 and hi > 0.0


@pytest.mark.parametrize("level, message", [
    (1.0, r"`level` must be < 1, got 1"),
    (0.0, r"`level` must be > 0, got 0"),
    (float("nan"), r"`level` must be finite, got nan"),
], ids=["one", "zero", "nan"])
def test_intervals_refuse_a_bad_level(level, message):
    boot = BootstrapResult(TRUTH, NAMES, np.tile(TRUTH, (3, 1)), 3, 0, NoiseModel((), 1e-5))
    with pytest.raises(ValueError, match=message):
        boot.intervals(level)


# ------------------------------------------------------------------- trusted and note

@pytest.mark.parametrize("resamples, converged, trusted", [
    (100, 100, True), (100, 90, True), (100, 89, False), (20, 20, True), (19, 19, False), (22, 19, False),
], ids=["all", "ninety-percent", "below-ninety", "twenty", "nineteen", "ceil-of-share"])
def test_trusted_needs_a_share_and_twenty_converged_refits(resamples, converged, trusted, rng):
    # trusted: converged ≥ max(20, ⌈0.9 B⌉) (the property's docstring).
    assert MIN_CONVERGED_SHARE == 0.9
    samples = TRUTH + 1e-3 * rng.standard_normal((converged, 3))
    boot = BootstrapResult(TRUTH, NAMES, samples, resamples, resamples - converged, NoiseModel((), 1e-5))
    assert boot.converged == converged
    assert boot.trusted is trusted
    if trusted:
        assert boot.note == ""
    else:
        assert boot.note.startswith(f"only {converged} of {resamples} refits converged")


def test_fewer_than_two_refits_have_no_spread_and_no_interval():
    boot = BootstrapResult(TRUTH, NAMES, (TRUTH + 0.01)[None, :], 5, 4, NoiseModel((), 1e-5))
    np.testing.assert_allclose(boot.bias, 0.01, rtol=1e-12)
    assert np.isnan(boot.std_errors).all()
    assert boot.intervals() == {}


# --------------------------------------------------------------------------- arguments

@pytest.mark.parametrize("kwargs, message", [
    ({"resamples": 0}, r"`resamples` must be >= 1, got 0"),
    ({"resamples": MAX_RESAMPLES + 1}, r"`resamples` must be <= 10000, got 10001"),
    ({"resamples": 2.5}, r"`resamples` must be an integer, got 2.5"),
    ({"resamples": True}, r"`resamples` must be an integer, got True"),
    ({"jobs": 0}, r"`jobs` must be >= 1, got 0"),
    ({"jobs": 65}, r"`jobs` must be <= 64, got 65"),
    ({"seed": -1}, r"`seed` must be >= 0, got -1"),
], ids=["zero-resamples", "too-many-resamples", "fractional-resamples", "bool-resamples", "zero-jobs",
        "too-many-jobs", "negative-seed"])
def test_bootstrap_refuses_bad_arguments(small_problem, kwargs, message):
    problem, result = small_problem
    kwargs = {"resamples": 2, **kwargs}
    with pytest.raises(ValueError, match=message):
        bootstrap(problem, result, **kwargs)


def test_bootstrap_refuses_a_problem_that_cannot_resimulate_its_loop(small_problem):
    # The direct method without the controller that ran the loop cannot re-run it (measured
    # data: a simulated experiment would lend its own controller).
    problem, result = small_problem
    d = problem.data
    direct = make_problem(DataSet(r1=d.r1, r2=d.r2, u=d.u, y=d.y), "direct")
    assert not direct.can_resample
    with pytest.raises(ValueError, match=r"needs the controller that ran it; this problem has none"):
        bootstrap(direct, result, 2)
