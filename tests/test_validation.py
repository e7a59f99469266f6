"""Validation that can say no: ε against the input's *past*, the higher-order tests that see a
wrong nonlinearity, bands that account for the fit — shown to reject wrong models and to pass
right ones (issue "Honest at scale"; the full table is benchmarks/honesty.py --part validation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hansen_core import (ExperimentSettings, ModelStructure, Plant, TransferFunction, coprime_factors,
                         gauss_newton, identify, make_problem, simulate, validate)
from hansen_core.diagnostics import input_dependence
from hansen_core.study import sigma2_for_snr

PI = TransferFunction((0.4, -0.25), (1.0, -1.0))
SECOND_ORDER = Plant(ModelStructure(2, 2), (-0.5, 0.3, 0.5, 0.2, 0.1))


def _data(plant=Plant(), controller=TransferFunction((1.0,), (1.0,)), snr_db=25.0, seed=0):
    base = ExperimentSettings(plant=plant, controller=controller)
    return simulate(ExperimentSettings(plant=plant, controller=controller,
                                       sigma2=sigma2_for_snr(base, snr_db)[0], seed=seed))


def _right(data, controller=TransferFunction((1.0,), (1.0,)), structure=ModelStructure(), truth=(0.2, 0.5, 0.1)):
    problem = make_problem(data, "hansen-exact", factors=coprime_factors(controller), structure=structure)
    return problem, gauss_newton(problem, truth, check=False, confirm=False)


def _wrong(data, structure):
    problem = make_problem(data, "hansen-exact", factors=coprime_factors(), structure=structure)
    return problem, identify(data, coprime_factors(), structure=structure, starts=8, check=False)


def _future_linear_test(eps: np.ndarray, alpha: np.ndarray, lags: int = 25) -> bool:
    """The old verdict's statistic, Σ ε_t α_{t+τ} (α's *future*), for comparison: True = passes."""
    e, a = eps - eps.mean(), alpha - alpha.mean()
    n = e.size
    r = np.array([e[: n - k] @ a[k:] for k in range(lags + 1)]) / n
    ree = np.array([e[: n - k] @ e[k:] for k in range(lags + 1)]) / n
    raa = np.array([a[: n - k] @ a[k:] for k in range(lags + 1)]) / n
    var = (ree[0] * raa[0] + 2 * ree[1:] @ raa[1:]) / n
    from scipy.special import ndtri
    return bool(np.all(np.abs(r) <= float(ndtri(1 - 0.005 / (lags + 1))) * math.sqrt(var)))


CASES = {  # wrong models of the honesty benchmark, 25 dB
    "dead-zone plant, backlash model": (Plant.first_order(0.2, 0.5, 0.1, "deadzone"), ModelStructure()),
    "2nd-order plant, 1st-order model": (SECOND_ORDER, ModelStructure()),
    "backlash plant, linear model": (Plant(), ModelStructure(1, 1, "none")),
    "saturation plant, backlash model": (Plant.first_order(0.2, 0.5, 0.04, "saturation"), ModelStructure()),
}


@pytest.mark.parametrize("plant, model", CASES.values(), ids=CASES.keys())
def test_wrong_models_are_rejected(plant, model):
    # 8 seeds each: the benchmark rejects 40 of 40 of each; here every one of 8.
    for seed in range(8):
        problem, result = _wrong(_data(plant, seed=seed), model)
        v = validate(problem, result)
        assert not v.adequate, (seed, v.summary())
        assert "not adequate" in v.summary() and v.outside_tests()


def test_the_old_future_lag_statistic_passed_the_wrong_models_the_past_one_rejects():
    # The lag slip of the issue: Σ ε_t α_{t+τ} looks at the input's future, where a causal model
    # error leaves nothing; the past is where it shows.
    problem, result = _wrong(_data(SECOND_ORDER, seed=1), ModelStructure())
    eps = problem.residual(result.theta, jacobian=False).eps
    assert _future_linear_test(eps, problem.alpha)
    assert not validate(problem, result).independent


def test_a_wrong_nonlinearity_is_seen_by_the_cubic_test_only():
    # Saturation fitted by a backlash: both odd, so the linear test sees nothing; x³ − 3x does.
    problem, result = _wrong(_data(Plant.first_order(0.2, 0.5, 0.04, "saturation"), seed=2), ModelStructure())
    v = validate(problem, result)
    assert v.independent and not v.adequate
    assert {t for t, _ in v.outside_tests()} == {"cubic"}


RIGHT = {
    "paper": (Plant(), TransferFunction((1.0,), (1.0,)), ModelStructure()),
    "PI controller": (Plant(), PI, ModelStructure()),
    "2nd-order": (SECOND_ORDER, TransferFunction((1.0,), (1.0,)), ModelStructure(2, 2)),
}


@pytest.mark.parametrize("plant, controller, model", RIGHT.values(), ids=RIGHT.keys())
def test_right_models_pass_about_99_percent_of_the_time(plant, controller, model):
    # 30 seeds at a joint level of 99 %: 3 or more rejections has probability below 0.4 %. Before
    # the band accounted for the fit, the PI loop's right model was rejected in 60 % of data sets.
    rejected = 0
    for seed in range(30):
        problem, result = _right(_data(plant, controller, seed=seed), controller, model, plant.theta)
        rejected += not validate(problem, result).adequate
    assert rejected <= 2


def test_the_band_accounts_for_the_fit_as_the_explicit_projection_does(rng):
    # input_dependence computes the variance of Σ ε_t f_{t−τ} from FFTs; here it is checked
    # against the definition: f_τ lagged, its projection on the columns of ψ removed, and the
    # Bartlett sum Σ_k w_k r_ε(k) r_f̃(k) / N over W = max(2M, ⌈√N⌉) lags.
    data = _data(Plant(), PI, seed=3)
    problem, result = _right(data, PI)
    res = problem.residual(result.theta, jacobian=True)
    dep = input_dependence(res.eps, res.jac, problem.alpha, 25)
    n, m = data.n, 25
    w_lags = max(2 * m, math.ceil(math.sqrt(n)))
    a = problem.alpha - problem.alpha.mean()
    a /= math.sqrt(np.mean(a ** 2))
    e0 = res.eps - res.eps.mean()
    r_e = np.array([e0[: n - k] @ e0[k:] for k in range(w_lags + 1)]) / n
    window = 1 - np.arange(w_lags + 1) / (w_lags + 1)
    for i, f in enumerate((a, a * a - 1, a ** 3 - 3 * a)):
        f = f - f.mean()
        scale = math.sqrt(r_e[0] * np.mean(f * f))
        for tau in (0, 1, 7, 25):
            x = np.concatenate([np.zeros(tau), f[: n - tau]])
            xt = x - res.jac @ np.linalg.lstsq(res.jac, x, rcond=None)[0]
            r_x = np.array([xt[: n - k] @ xt[k:] for k in range(w_lags + 1)]) / n
            var = (r_e[0] * r_x[0] + 2 * np.sum(window[1:] * r_e[1:] * r_x[1:])) / n
            assert dep.correlation[i, tau] == pytest.approx((e0 @ x / n) / scale, rel=1e-9, abs=1e-15)
            assert dep.sigma[i, tau] == pytest.approx(math.sqrt(var) / scale, rel=0.03)  # end effects of the lag


def test_an_exact_fit_is_adequate_and_says_so(paper_data, paper_factors):
    problem = make_problem(paper_data, "hansen-exact", factors=paper_factors)
    v = validate(problem, (0.2, 0.5, 0.1))
    assert v.exact_fit and v.adequate and "zero to rounding" in v.summary()


def test_the_verdict_is_in_the_json():
    problem, result = _wrong(_data(SECOND_ORDER, seed=4), ModelStructure())
    obj = validate(problem, result).to_json_dict()
    assert obj["adequate"] is False and obj["outside"] and set(obj["tests"]) == {"linear", "quadratic", "cubic"}
    assert len(obj["crosscorr"]["band"]) == len(obj["crosscorr"]["lags"]) == 26
