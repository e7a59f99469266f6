"""The cost surface (hansen_core.surface): V_N (5.7) on a grid of two parameters, its mask of
points without V_N, and the exact and paper Gauss–Newton directions (5.9), (6.11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hansen_core import ExperimentSettings, HansenError, cost_surface, make_problem, simulate, step_directions
from hansen_core.problems import Residual

TRUTH = np.array([0.2, 0.5, 0.1])


@pytest.fixture(scope="module")
def problem(paper_data):
    return make_problem(paper_data, "hansen-exact")


@pytest.fixture(scope="module")
def noisy():
    return make_problem(simulate(ExperimentSettings(sigma2=5e-6)), "hansen-exact")


def _direct_cost(problem, theta) -> float:
    """V_N (5.7) through the predictor's other path (copies of the model's signals)."""
    eps = problem.prediction(np.asarray(theta, float))[1]
    return 0.5 * float(np.mean(eps ** 2))


def test_shape_axes_and_the_default_range_cut_at_the_bound(problem):
    s = cost_surface(problem, TRUTH, ("b", "w"), size=(7, 5))
    assert s.names == ("b", "w") and s.cost.shape == (5, 7) == s.feasible.shape == s.diverged.shape
    np.testing.assert_allclose(s.x, np.linspace(0.3, 0.7, 7))
    np.testing.assert_allclose(s.y, np.linspace(0.0, 0.3, 5))  # 0.1 − 0.2 is cut at ŵ >= 0
    assert s.feasible.all() and np.isfinite(s.cost).all()
    assert list(s.to_frame().columns) == ["b", "w", "cost", "feasible"] and len(s.to_frame()) == 35


@pytest.mark.parametrize("i, j", [(0, 0), (2, 3), (4, 6), (1, 5)], ids=["corner", "inner", "far corner", "edge"])
def test_values_equal_v_n_computed_directly(noisy, i, j):
    s = cost_surface(noisy, TRUTH, ("a", "w"), size=(7, 5), span=0.15)
    theta = s.theta_at(i, j)
    assert theta[0] == s.x[j] and theta[2] == s.y[i] and theta[1] == TRUTH[1]
    assert s.cost[i, j] == pytest.approx(_direct_cost(noisy, theta), rel=1e-12)


def test_noise_free_minimum_is_the_truth_with_zero_cost(problem):
    s = cost_surface(problem, TRUTH, ("a", "b"), size=5, bounds={"a": (0.1, 0.3), "b": (0.4, 0.6)})
    x, y, c = s.minimum()
    assert (x, y) == pytest.approx((0.2, 0.5)) and c < 1e-25
    assert (s.cost[s.feasible] >= 0).all()


def test_points_outside_the_model_set_are_masked_not_nan(problem):
    # ŵ < 0 is outside the box; with C = 1 the closed-loop pole of b/(z + a) is −(a + b),
    # so |a + b| >= 1 is outside the model set of the Hansen scheme (Assumption 3.3).
    s = cost_surface(problem, TRUTH, ("a", "w"), size=(9, 5),
                     bounds={"a": (-2.0, 2.0), "w": (-0.1, 0.1)})
    expected = np.array([[problem.infeasibility(s.theta_at(i, j)) is None for j in range(9)]
                         for i in range(5)])
    np.testing.assert_array_equal(s.feasible, expected)
    assert not s.feasible[s.y < 0].any() and not s.feasible[:, np.abs(s.x + 0.5) >= 1].any()
    assert s.feasible.any() and not np.isnan(s.cost).any()
    assert np.isinf(s.cost[~s.feasible]).all() and np.isfinite(s.cost[s.feasible]).all()
    assert (s.outside == ~s.feasible).all() and not s.diverged.any()
    assert s.masked().count() == s.feasible.sum()


class _DivergesRightOfZero:
    """The paper's problem whose model loop "diverges" for b > 0.5: the diverged mask."""

    def __init__(self, problem):
        self.problem, self.structure = problem, problem.structure

    def infeasibility(self, theta):
        return self.problem.infeasibility(theta)

    def residual(self, theta, jacobian=True):
        if theta[1] > 0.5:
            return Residual(np.full(2000, np.nan), None, 17)
        return self.problem.residual(theta, jacobian)


def test_a_diverging_model_loop_is_masked_as_diverged(problem):
    s = cost_surface(_DivergesRightOfZero(problem), TRUTH, ("b", "w"), size=5)
    right = s.x > 0.5
    assert s.diverged[:, right].all() and not s.diverged[:, ~right].any()
    assert not s.feasible[:, right].any() and s.feasible[:, ~right].all()
    assert not s.outside.any() and not np.isnan(s.cost).any()


@pytest.mark.parametrize("kwargs, match", [
    ({"pair": ("a", "q")}, r"`pair` names unknown parameter 'q'; the parameters are a, b, w"),
    ({"pair": ("w", "w")}, r"`pair` must name two different parameters, got 'w' twice"),
    ({"pair": "ab"}, r"`pair` must name two parameters"),
    ({"size": 1}, r"`size` must be >= 2, got 1"),
    ({"size": 1000}, r"`size` must be <= 401, got 1000"),
    ({"size": 4.5}, r"`size` must be an integer, got 4.5"),
    ({"size": (5, 5, 5)}, r"`size` must be one grid size or two"),
    ({"span": 0.0}, r"`span` must be > 0, got 0"),
    ({"bounds": {"a": (0.0, 1.0)}}, r"`bounds` names 'a', which is not one of `pair` \(b, w\)"),
    ({"bounds": {"b": (0.6, 0.4)}}, r"`bounds\['b'\]` must have low < high, got \(0.6, 0.4\)"),
    ({"bounds": {"b": 0.5}}, r"`bounds\['b'\]` must be a pair"),
], ids=["unknown name", "same name", "one string", "size 1", "size too large", "size not integer",
        "three sizes", "span 0", "bounds of another parameter", "bounds reversed", "bounds not a pair"])
def test_bad_arguments_name_the_parameter(problem, kwargs, match):
    kwargs = {"pair": ("b", "w"), **kwargs}
    with pytest.raises(ValueError, match=match):
        cost_surface(problem, TRUTH, **kwargs)


def test_theta_is_validated(problem):
    with pytest.raises(HansenError, match=r"`theta` must have 3 values"):
        cost_surface(problem, [0.2, 0.5], ("a", "b"))


def test_the_direct_method_masks_an_unstable_model(paper_data):
    direct = make_problem(paper_data, "direct")
    s = cost_surface(direct, TRUTH, ("a", "b"), size=5, bounds={"a": (-1.5, 0.5)})
    assert not s.feasible[:, s.x <= -1].any() and s.feasible[:, s.x > -1].all()


def test_step_directions_coincide_when_the_backlash_never_sticks(noisy):
    d = step_directions(noisy, [0.1, 0.4, 0.0])  # ŵ = 0: the paper's θ0 (6.12)
    np.testing.assert_allclose(d["paper"], d["exact"], rtol=1e-12)


def test_step_directions_differ_where_it_sticks_and_the_exact_one_is_finite_differences(
        noisy, central_difference):
    theta = np.array([0.1, 0.4, 0.05])
    d = step_directions(noisy, theta)
    assert np.max(np.abs(d["paper"] - d["exact"])) > 1e-3
    # ψ = ∂β(θ)/∂θ and ε = L[β − β(θ)], so the exact ψ is −∂ε/∂θ
    jac = -central_difference(lambda t: noisy.residual(t, jacobian=False).eps.copy(), theta)
    eps = noisy.residual(theta, jacobian=False).eps
    reference = np.linalg.lstsq(jac, eps, rcond=None)[0]
    np.testing.assert_allclose(d["exact"], reference, rtol=1e-4)


def test_step_directions_hold_fixed_parameters_and_check_theta(noisy):
    d = step_directions(noisy, [0.1, 0.4, 0.05], fixed=("w",))
    assert d["exact"][2] == 0.0 == d["paper"][2] and np.all(d["exact"][:2] != 0)
    with pytest.raises(ValueError, match=r"`fixed` names unknown parameter 'q'"):
        step_directions(noisy, [0.1, 0.4, 0.05], fixed=("q",))
    with pytest.raises(ValueError, match=r"`theta` is outside the model set: .*pole radius"):
        step_directions(noisy, [0.7, 0.5, 0.05])
    assert math.isfinite(float(np.sum(d["exact"])))


def test_step_directions_refuse_a_problem_that_cannot_change_its_gradient(noisy):
    class Plain:  # a problem for the optimizer (residual, infeasibility), no with_gradient
        structure = noisy.structure
        residual = noisy.residual
        infeasibility = noisy.infeasibility

    with pytest.raises(ValueError, match=r"`problem` must be a HansenProblem or a DirectProblem "
                                         r"\(with `with_gradient`\) to change its gradient, got Plain"):
        step_directions(Plain(), [0.1, 0.4, 0.05])
