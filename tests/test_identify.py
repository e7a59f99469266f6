"""Tests of hansen_core.identify: criterion (5.7) and Gauss–Newton (5.8)-(5.10)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hansen_core.errors import HansenError, StabilityError
from hansen_core.experiment import ExperimentSettings, simulate
from hansen_core.factors import coprime_factors
from hansen_core.identify import (STATUS_MESSAGES, HansenProblem, IdentificationResult, gauss_newton,
                                  identify)
from hansen_core.lti import TransferFunction as TF
from hansen_core.model import Plant
from hansen_core.youla import HansenPredictor, alpha_beta

TRUTH = np.array([0.2, 0.5, 0.1])   # section 6
THETA0 = [0.1, 0.4, 0.0]            # (6.12)
SUCCESS = {"converged"}


def _assert_finite(result: IdentificationResult) -> None:
    """Divergence or a stall is a status, never a NaN (STYLE.md point 5)."""
    assert np.all(np.isfinite(result.theta)) and np.isfinite(result.cost)
    for rec in result.history:
        assert np.all(np.isfinite(rec.theta)) and np.isfinite(rec.cost) and np.isfinite(rec.step)
    free = [k not in result.fixed for k in result.param_names]
    assert np.all(np.isfinite(result.std_errors[free]))
    json.dumps(result.to_json_dict(), allow_nan=False)


def _assert_history_consistent(result: IdentificationResult, theta0) -> None:
    hist = result.history
    assert hist[0].iteration == 0 and hist[0].theta == tuple(theta0)
    assert [r.iteration for r in hist] == list(range(len(hist)))
    costs = np.array([r.cost for r in hist])
    assert np.all(np.diff(costs) <= 0.0)                     # the line search never goes up
    assert result.n_iter == len(hist) - 1 and result.nfev >= result.n_iter + 1
    np.testing.assert_array_equal(result.theta, hist[-1].theta)
    assert result.cost == hist[-1].cost
    assert result.message.startswith(STATUS_MESSAGES[result.status])
    assert result.success is (result.status in SUCCESS) and result.converged is result.success


@pytest.mark.parametrize("gradient", ["exact", "paper"])
def test_paper_example_noise_free_converges_to_the_truth(paper_data, gradient):
    # Section 6: "When the simulation was run in a noise free situation the parameter
    # estimates converged to the true values" — here within 1e-8 in at most 20 iterations.
    result = identify(paper_data, theta0=THETA0, gradient=gradient, iterations=20)
    assert result.success and result.status in SUCCESS
    np.testing.assert_allclose(result.theta, TRUTH, rtol=0, atol=1e-8)
    assert result.n_iter <= 20
    assert result.cost <= 1e-20
    _assert_history_consistent(result, THETA0)
    _assert_finite(result)
    assert result.history[0].cost > 1e-5                    # it really started away from θ


def test_initial_cost_is_the_criterion_5_7(paper_data, paper_factors):
    # V_N(θ0) = (1/2N) Σ (β − β(θ0))² with L = 1, computed here from the predictor itself.
    alpha, beta = alpha_beta(paper_data, paper_factors)
    eps = beta - HansenPredictor(alpha, paper_factors)(np.array(THETA0), jacobian=False).beta
    result = identify(paper_data, theta0=THETA0, iterations=1)
    assert result.history[0].cost == pytest.approx(0.5 * np.mean(eps ** 2), rel=1e-12)


def test_noise_accuracy_over_seeds():
    # σ² = 5e-6 (the paper's second case, SNR about 24 dB): "the accuracy of the final
    # parameter estimates decreases with σ²". Over 24 seeds the mean is within 0.005 of
    # the truth; a single run is close but not exact.
    thetas, spreads = [], []
    for seed in range(24):
        result = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=seed)), theta0=THETA0)
        assert result.success, (seed, result.message)
        _assert_finite(result)
        thetas.append(result.theta)
        spreads.append(result.std_errors)
    thetas = np.array(thetas)
    assert np.all(np.abs(thetas.mean(axis=0) - TRUTH) < 0.005)
    single = np.abs(thetas[0] - TRUTH)
    assert np.all(single < 0.02) and np.max(single) > 1e-6
    assert np.all(np.abs(thetas - TRUTH).max(axis=0) > 1e-6)
    # the reported standard errors are the right order of magnitude of the seed-to-seed spread
    ratio = thetas.std(axis=0, ddof=1) / np.mean(spreads, axis=0)
    assert np.all((ratio > 1 / 3) & (ratio < 3)), ratio


LINEAR_NOISE = {
    "white": dict(sigma2=5e-6),
    "coloured": dict(sigma2=2e-5, noise=TF((1.0, 0.0), (1.0, -0.9))),
}


@pytest.mark.parametrize("noise", LINEAR_NOISE.values(), ids=LINEAR_NOISE.keys())
def test_linear_case_is_consistent(noise):
    # w = 0 in plant and model: the Hansen scheme is then the linear one, whose estimate of
    # [a, b] is consistent also for coloured noise (α depends on r only). Seeded Monte Carlo:
    # the mean of 100 runs is within 3 standard errors of the truth for each parameter.
    runs = []
    for seed in range(100):
        data = simulate(ExperimentSettings(plant=Plant.first_order(0.2, 0.5, 0.0), seed=seed, **noise))
        result = identify(data, theta0=THETA0, fixed=("w",))
        assert result.success and result.theta[2] == 0.0
        runs.append(result.theta[:2])
    runs = np.array(runs)
    se = runs.std(axis=0, ddof=1) / np.sqrt(len(runs))
    z = (runs.mean(axis=0) - [0.2, 0.5]) / se
    assert np.all(np.abs(z) < 3), z
    assert np.all(runs.std(axis=0) > 1e-4)  # the noise is really there


def test_direct_method_is_biased_under_coloured_noise():
    # The contrast that makes the consistency test above meaningful: the direct method
    # (output error on u → y, ignoring the feedback) is biased when u is correlated with
    # coloured noise; here by many standard errors.
    runs = []
    for seed in range(20):
        data = simulate(ExperimentSettings(plant=Plant.first_order(0.2, 0.5, 0.0), seed=seed,
                                           **LINEAR_NOISE["coloured"]))
        runs.append(identify(data, theta0=THETA0, fixed=("w",), method="direct").theta[:2])
    runs = np.array(runs)
    z = (runs.mean(axis=0) - [0.2, 0.5]) / (runs.std(axis=0, ddof=1) / np.sqrt(len(runs)))
    assert np.all(np.abs(z) > 5), z


@pytest.mark.parametrize("gradient", ["exact", "paper"])
def test_direct_method_recovers_the_truth_from_noise_free_data(paper_data, gradient):
    result = identify(paper_data, theta0=THETA0, method="direct", gradient=gradient)
    assert result.success
    np.testing.assert_allclose(result.theta, TRUTH, rtol=0, atol=1e-8)
    _assert_history_consistent(result, THETA0)
    _assert_finite(result)


@pytest.mark.parametrize("fixed, index", [(("w",), 2), (("a",), 0), (("a", "b"), slice(0, 2))],
                         ids=["w", "a", "a-b"])
def test_fixed_parameters_stay_at_their_initial_value(paper_data, fixed, index):
    theta0 = np.array([0.15, 0.45, 0.05])
    result = identify(paper_data, theta0=theta0, fixed=fixed)
    for rec in result.history:
        np.testing.assert_array_equal(np.array(rec.theta)[index], theta0[index])
    free = [k not in fixed for k in "abw"]
    assert np.any(result.theta[free] != theta0[free])     # the others did move
    assert np.all(np.isnan(result.std_errors[~np.array(free)]))
    _assert_finite(result)


def test_fixed_accepts_a_single_name(paper_data):
    result = identify(paper_data, theta0=THETA0, fixed="w")
    assert result.fixed == ("w",) and result.theta[2] == 0.0


def test_width_never_negative_when_the_step_points_below_zero():
    # A plant without backlash (w = 0) and noise: the free ŵ is pushed to its bound.
    # At iteration 1 the Gauss–Newton direction points below ŵ = 0, so the projection
    # ŵ ≥ 0 is exercised; ŵ stays >= 0 in the whole history.
    data = simulate(ExperimentSettings(plant=Plant.first_order(0.2, 0.5, 0.0), sigma2=1e-5, seed=2))
    problem = HansenProblem(data, coprime_factors())
    result = gauss_newton(problem, THETA0)
    w = np.array([rec.theta[2] for rec in result.history])
    assert np.all(w >= 0.0)
    res = problem.residual(np.array(result.history[1].theta))
    direction = np.linalg.lstsq(res.jac, res.eps, rcond=None)[0]
    assert w[1] + direction[2] < 0.0                       # the unprojected step would be < 0
    assert np.any(w[2:] == 0.0)
    _assert_finite(result)


def test_minimum_on_the_width_bound_is_reached():
    data = simulate(ExperimentSettings(plant=Plant.first_order(0.2, 0.5, 0.0), sigma2=1e-5, seed=28))
    free_w = identify(data, theta0=THETA0)
    on_bound = identify(data, theta0=THETA0, fixed=("w",))   # the constrained minimum, w = 0
    assert free_w.success, free_w.message
    assert free_w.cost <= on_bound.cost * (1 + 1e-6)


def test_half_step_still_converges(paper_data):
    result = identify(paper_data, theta0=THETA0, step=0.5, iterations=100)
    assert result.success
    np.testing.assert_allclose(result.theta, TRUTH, rtol=0, atol=1e-8)
    steps = [rec.step for rec in result.history[1:]]
    assert max(steps) <= 0.5 and result.n_iter > 20        # really damped: linear convergence


def test_iteration_cap_is_a_status(paper_data):
    result = identify(paper_data, theta0=THETA0, iterations=1)
    assert result.status == "max_iterations" and result.success is False
    assert result.n_iter == 1 and len(result.history) == 2
    assert result.message.startswith(STATUS_MESSAGES["max_iterations"])
    _assert_finite(result)


@pytest.mark.parametrize("stop_at", [0, 2], ids=["at-theta0", "at-iteration-2"])
def test_callback_returning_true_stops_and_keeps_the_history(paper_data, stop_at):
    seen = []

    def callback(record):
        seen.append(record)
        return record.iteration == stop_at

    result = identify(paper_data, theta0=THETA0, callback=callback)
    assert result.status == "stopped" and result.success is False
    assert [r.iteration for r in result.history] == list(range(stop_at + 1))
    assert seen == list(result.history)
    _assert_finite(result)


def test_callback_sees_every_iterate_of_a_converged_run(paper_data):
    # "called with each IterationRecord (iteration 0 included)": a live plot must also get
    # the final, converged iterate.
    seen = []
    result = identify(paper_data, theta0=THETA0, callback=seen.append)
    assert result.success
    assert seen == list(result.history)


@pytest.mark.parametrize("method", ["hansen", "direct"])
def test_residuals_do_not_alias_each_other(paper_data, paper_factors, method):
    # Gauss–Newton keeps the accepted iterate's residual while it evaluates trial steps:
    # a later call must not change an earlier result (the loop reuses its work arrays).
    from hansen_core.identify import DirectProblem
    problem = (HansenProblem(paper_data, paper_factors) if method == "hansen"
               else DirectProblem(paper_data))
    first = problem.residual(TRUTH)
    kept = first.eps.copy(), first.jac.copy()
    problem.residual(np.array(THETA0))
    np.testing.assert_array_equal(first.eps, kept[0])
    np.testing.assert_array_equal(first.jac, kept[1])


def test_criterion_is_half_the_mean_square():
    # V_N = (1/2N) Σ ε² (5.7): for ε = (3, 4), (9 + 16)/(2·2) = 6.25.
    from hansen_core.optimizer import criterion
    assert criterion(np.array([3.0, 4.0])) == 6.25


@pytest.mark.parametrize("method", ["hansen", "direct"])
def test_with_gradient_is_the_same_problem_with_the_other_gradient(paper_data, method):
    # The same data, factors, model and filter L; the result equals the problem that
    # make_problem builds with that gradient, and asking for its own gradient is itself.
    from hansen_core.model import ModelStructure
    from hansen_core.estimators import make_problem
    options = dict(factors=coprime_factors(), structure=ModelStructure(), data_filter=TF((1.0,), (1.0, -0.5)))
    exact = make_problem(paper_data, method, gradient="exact", **options)
    assert exact.with_gradient("exact") is exact
    paper = exact.with_gradient("paper")
    assert type(paper) is type(exact) and paper.gradient == "paper"
    assert paper.data is exact.data and paper.structure == exact.structure
    assert paper.data_filter.same_response(exact.data_filter)
    reference = make_problem(paper_data, method, gradient="paper", **options)
    theta = np.array([0.1, 0.4, 0.05])  # ŵ > 0: the backlash sticks, the gradients differ
    got, want = paper.residual(theta), reference.residual(theta)
    np.testing.assert_array_equal(got.eps, want.eps)
    np.testing.assert_array_equal(got.jac, want.jac)
    assert not np.array_equal(got.jac, exact.residual(theta).jac)
    with pytest.raises(ValueError, match=r"`gradient` must be one of exact, paper; got 'fast'"):
        exact.with_gradient("fast")


@pytest.mark.parametrize("rank", [3, 2], ids=["full-rank", "rank-deficient"])
def test_gauss_newton_step_is_the_minimum_norm_least_squares_solution(rng, rank):
    # The step of (5.9)-(5.10) solves min ‖J d − ε‖ (minimum norm when J is rank deficient),
    # and the decrease of V_N it predicts is ½ dᵀ H d with H = JᵀJ / N.
    from hansen_core.optimizer import gauss_newton_direction
    n = 500
    J = rng.standard_normal((n, 3))
    if rank == 2:
        J[:, 2] = J[:, 0] - 0.5 * J[:, 1]
    eps = rng.standard_normal(n)
    d, predicted, singular = gauss_newton_direction(np.asfortranarray(J), eps)
    expected = np.linalg.lstsq(J, eps, rcond=None)[0]
    np.testing.assert_allclose(d, expected, rtol=1e-9, atol=1e-12)
    assert predicted == pytest.approx(0.5 * d @ (J.T @ J / n) @ d, rel=1e-10)
    assert singular == (rank < 3)


def test_singular_hessian_is_handled(paper_data):
    # b̂ = 0 makes ψ_a = ψ_w = 0 at θ0 (no model output), so H (5.10) is singular; a
    # minimum-norm step is taken and the run still reaches the truth.
    result = identify(paper_data, theta0=[0.1, 0.0, 0.0])
    assert result.success and "H was singular" in result.message
    np.testing.assert_allclose(result.theta, TRUTH, rtol=0, atol=1e-8)
    _assert_finite(result)
    assert result.history[1].singular


@pytest.mark.parametrize("gradient", ["exact", "paper"])
@pytest.mark.parametrize("seed", [0, 1, 3], ids=["seed0", "seed1", "seed3"])
def test_noisy_runs_end_in_a_status_without_nan(gradient, seed):
    result = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=seed)), theta0=THETA0,
                      gradient=gradient)
    assert result.status in STATUS_MESSAGES
    _assert_history_consistent(result, THETA0)
    _assert_finite(result)
    assert np.all(np.abs(result.theta - TRUTH) < 0.02)


def test_data_filter_L(paper_data):
    # (5.7) with a stable L: noise free, the minimum is still the truth
    result = identify(paper_data, theta0=THETA0, data_filter=TF((1.0, -0.5), (1.0, 0.0)))
    assert result.success
    np.testing.assert_allclose(result.theta, TRUTH, rtol=0, atol=1e-8)


def test_nontrivial_factors_and_controller():
    C = TF((0.8, -0.4), (1.0, -0.2), "C")
    data = simulate(ExperimentSettings(controller=C))
    result = identify(data, coprime_factors(C), theta0=THETA0)
    assert result.success
    np.testing.assert_allclose(result.theta, TRUTH, rtol=0, atol=1e-8)


def test_result_tables(paper_data):
    result = identify(paper_data, theta0=THETA0)
    frame = result.to_frame()
    assert list(frame.columns) == ["iteration", "a", "b", "w", "cost"]
    np.testing.assert_array_equal(frame[["a", "b", "w"]].to_numpy(), [r.theta for r in result.history])
    out = result.to_json_dict()
    assert {"theta", "history", "status", "converged"} <= set(out)
    assert out["theta"] == result.theta_dict() == dict(zip("abw", map(float, result.theta)))
    assert out["history"][0] == {"iteration": 0, "a": 0.1, "b": 0.4, "w": 0.0,
                                 "cost": result.history[0].cost}


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(theta0=[1.0, 0.4, 0.0]), HansenError,
     r"`theta0` is outside the model set: C does not stabilize the model's linear part "
     r"\(closed-loop pole radius 1.4\)"),
    (dict(theta0=[-1.2, 0.4, 0.0], method="direct"), HansenError,
     r"`theta0` is outside the model set.*pole radius 1.2.*direct output-error predictor.*needs a "
     r"stable model; the Hansen scheme does not"),
    (dict(theta0=[0.2, 3.0, 0.0]), HansenError, r"C does not stabilize the model's linear part"),
    (dict(theta0=[0.2, 0.4, -0.1]), HansenError, r"`theta0.w` must be >= 0, got -0.1"),
    (dict(theta0=[0.2, 0.4]), HansenError, r"`theta0` must have 3 values \(a, b, w\), got 2"),
    (dict(theta0=[0.2, np.nan, 0.0]), HansenError, r"`theta0.b` must be finite"),
    (dict(fixed=("a", "b", "w")), HansenError, r"`fixed` holds every parameter"),
    (dict(fixed=("x",)), HansenError, r"`fixed` names unknown parameter\(s\) x; the parameters are a, b, w"),
    (dict(step=0.0), HansenError, r"`step` must be > 0, got 0"),
    (dict(step=1.5), HansenError, r"`step` must be <= 1, got 1.5"),
    (dict(iterations=0), HansenError, r"`iterations` must be >= 1, got 0"),
    (dict(tol=-1.0), HansenError, r"`tol` must be >= 0, got -1"),
    (dict(method="joint-io"), HansenError, r"`method` must be one of hansen, direct, direct-pem, direct-pem2, indirect, "
                                           r"two-stage, projection, hansen-exact, hansen-paper; got 'joint-io'"),
    (dict(gradient="numeric"), HansenError, r"`gradient` must be one of exact, paper; got 'numeric'"),
    (dict(data_filter=TF((1.0,), (1.0, -1.5))), StabilityError,
     r"`L` must be stable \(the data filter of \(5.7\)\)"),
    (dict(data_filter=TF((0.0,), (1.0,))), HansenError, r"`L` must not be zero .*use L = 1 for no filter"),
    (dict(data_filter=TF((0.0, 0.0), (1.0, 0.5)), method="direct"), HansenError, r"`L` must not be zero"),
], ids=["a=1", "a=-1.2", "C-does-not-stabilize-model", "negative-w", "short-theta0", "nan-theta0",
        "all-fixed", "unknown-fixed", "zero-step", "step>1", "zero-iterations", "negative-tol",
        "bad-method", "bad-gradient", "unstable-L", "zero-L", "zero-L-direct"])
def test_bad_arguments_are_refused(paper_data, kwargs, error, match):
    kwargs = {"theta0": THETA0, **kwargs}
    with pytest.raises(error, match=match):
        identify(paper_data, **kwargs)



@pytest.mark.parametrize("a, b, theta0", [
    (-1.2, 0.5, (-1.0, 0.4, 0.05)),   # a pole at z = 1.2; with C = 1 the loop's pole is at 0.7
    (-1.0, 0.5, (-0.9, 0.4, 0.05)),   # an integrator: a position servo with gear backlash
], ids=["unstable-pole", "integrator"])
def test_the_hansen_scheme_identifies_an_open_loop_unstable_plant(a, b, theta0):
    # The Hansen model set is "C stabilises the model's linear part", nothing more (issue 13):
    # the predictor (5.4) runs the model in closed loop with C, so it stays stable.
    data = simulate(ExperimentSettings(plant=Plant.first_order(a, b, 0.1)))
    result = identify(data, theta0=theta0)
    assert result.success, result.message
    np.testing.assert_allclose(result.theta, [a, b, 0.1], atol=1e-8)


def test_the_direct_method_says_why_it_cannot_run_on_an_unstable_model():
    data = simulate(ExperimentSettings(plant=Plant.first_order(-1.2, 0.5, 0.1)))
    with pytest.raises(HansenError, match="needs a stable model; the Hansen scheme does not"):
        identify(data, method="direct", theta0=(-1.1, 0.4, 0.05))
