"""Honest results: a status that never calls a stall a success, standard errors that hold
for a coloured ε, multi-start, unreliable-gradient warnings and model validation."""

from __future__ import annotations

import itertools
import json
import re

import numpy as np
import pytest

from hansen_core import (ExperimentSettings, HansenError, ModelStructure, Plant, coprime_factors,
                         gauss_newton, identify, make_problem, simulate, validate)
from hansen_core import diagnostics
from hansen_core.cli import main
from hansen_core.multistart import start_points

PAPER = np.array([0.2, 0.5, 0.1])


def _data(a, b, w, **kw):
    return simulate(ExperimentSettings(plant=Plant.first_order(a, b, w), **kw))


# ---------------------------------------------------------------- no false success

LOOPS = {  # noise free; the last two are hard: a wide backlash, and a loop gain of 2
    "paper": dict(a=0.2, b=0.5, w=0.1),
    "wide-backlash": dict(a=0.2, b=0.5, w=0.3, r_std=0.05),
    "gain-2": dict(a=-0.5, b=1.0, w=0.3),
    "fast": dict(a=0.5, b=0.3, w=0.05),
    "unstable": dict(a=-1.2, b=0.5, w=0.1),
    "integrator": dict(a=-1.0, b=0.5, w=0.1),
}
POOR_STARTS = [(0.1, 0.4, 0.0), (-0.5, 1.0, 0.3), (0.0, 0.8, 0.1), (0.5, 0.2, 0.05), (-0.9, 0.3, 0.2)]


@pytest.mark.parametrize("loop", LOOPS, ids=LOOPS.keys())
def test_noise_free_success_only_at_the_truth(loop):
    kw = dict(LOOPS[loop])
    truth = np.array([kw.pop("a"), kw.pop("b"), kw.pop("w")])
    data = _data(*truth, **kw)
    problem = make_problem(data, "hansen-exact", factors=coprime_factors())
    for theta0 in POOR_STARTS:
        if problem.infeasibility(np.array(theta0)):
            continue
        try:
            result = gauss_newton(problem, theta0, iterations=100)
        except HansenError:
            continue  # the model loop diverges at this start: refused, not a result
        error = float(np.abs(result.theta - truth).max())
        assert not result.success or error < 1e-6, (loop, theta0, result.message, error)
        assert result.message.startswith(result.status.replace("_", " ")) or \
            result.status in ("max_iterations", "stopped")
    at_truth = gauss_newton(problem, truth)
    if loop != "gain-2":  # there ψ is 1e22: H is numerically singular even at the truth
        assert at_truth.success and np.abs(at_truth.theta - truth).max() < 1e-12, at_truth.message


def test_the_two_false_successes_of_the_issue_are_now_said_for_what_they_are():
    data = simulate(ExperimentSettings())
    # From ŵ = 0.3 the model's backlash never moves: V_N does not depend on θ there. The run
    # either says so or, once the probes have found a way out of the plateau, runs out of
    # iterations on its way down — never a success away from the truth.
    wide = identify(data, theta0=(-0.5, 1.0, 0.3))
    assert not wide.success and wide.status in ("not_identifiable", "max_iterations", "stalled")
    flat = identify(data, theta0=(-0.5, 1.0, 0.3), iterations=1, confirm=False, check=False)
    at_start = make_problem(data, factors=coprime_factors())
    from hansen_core import diagnostics
    res = at_start.residual(np.array([-0.5, 1.0, 0.3]), True)
    assert diagnostics.rank_deficiency(res.jac, "abw") == ("a", "b", "w")  # nothing moves V_N
    assert not flat.success
    narrow = identify(_data(0.2, 0.5, 0.3, r_std=0.05))  # was "converged" 0.008 away
    assert narrow.success and np.abs(narrow.theta - [0.2, 0.5, 0.3]).max() < 1e-8


def test_noisy_minima_are_successes():
    # At σ² = 5e-6 and 5e-5 the run ends at the noise floor: success in every seed here
    # (it was "stalled" in up to a third of them before the probe and noise tests).
    for sigma2, seed in itertools.product((5e-6, 5e-5), range(10)):
        result = identify(simulate(ExperimentSettings(sigma2=sigma2, seed=seed)))
        assert result.success, (sigma2, seed, result.message)
        assert result.termination in ("ftol", "xtol", "gtol", "noise")
        assert np.abs(result.theta - PAPER).max() < 0.05


def test_a_stall_says_stalled_with_numbers_and_advice():
    result = identify(_data(-0.5, 1.0, 0.3), theta0=(0.1, 0.4, 0.0), iterations=100)
    assert result.status in ("stalled", "max_iterations") and not result.success
    assert result.warnings and "gradient may be unreliable" in result.warnings[0]
    assert "static gain |" in result.warnings[0]
    # where ψ does explode (at the truth, ψ reaches 1e22) the warning says so
    problem = make_problem(_data(-0.5, 1.0, 0.3), "hansen-exact", factors=coprime_factors())
    at = gauss_newton(problem, (-0.5, 1.0, 0.3))
    assert any(w.startswith("unreliable gradient: ψ") for w in at.warnings)


def test_tolerances_are_validated_and_settable():
    data = simulate(ExperimentSettings(sigma2=5e-6))
    strict = identify(data, ftol=0.0, gtol=0.0, tol=1e-13, iterations=200)
    loose = identify(data, ftol=1e-3)
    assert loose.n_iter <= strict.n_iter
    with pytest.raises(ValueError, match="gtol"):
        identify(data, gtol=-1)


def test_optimality_is_zero_at_a_stationary_point_and_scale_free():
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(200, 3))
    eps = rng.normal(size=200)
    eps -= jac @ np.linalg.lstsq(jac, eps, rcond=None)[0]  # orthogonal to the columns
    assert diagnostics.optimality(jac, eps) < 1e-12
    e2 = rng.normal(size=200)
    assert diagnostics.optimality(jac * [1, 1e6, 1e-6], 1e3 * e2) == pytest.approx(
        diagnostics.optimality(jac, e2), rel=1e-12)


def test_rank_deficiency_names_a_zero_column_and_a_dependent_pair():
    rng = np.random.default_rng(2)
    jac = rng.normal(size=(100, 3))
    assert diagnostics.rank_deficiency(jac, "abw") == ()
    zero = jac.copy()
    zero[:, 2] = 0
    assert diagnostics.rank_deficiency(zero, "abw") == ("w",)
    pair = jac.copy()
    pair[:, 1] = 2 * pair[:, 0]
    assert set(diagnostics.rank_deficiency(pair, "abw")) == {"a", "b"}


# ---------------------------------------------------------------- standard errors

def test_covariance_by_fft_equals_the_lag_sum():
    rng = np.random.default_rng(3)
    jac = rng.normal(size=(400, 3))
    eps = np.convolve(rng.normal(size=400), [1, -0.5, 0.2])[:400]
    g = jac * eps[:, None]
    m = diagnostics.covariance_lags(400)
    middle = g.T @ g
    for t in range(1, m + 1):
        c = g[:-t].T @ g[t:]
        middle += (1 - t / (m + 1)) * (c + c.T)
    bread = np.linalg.inv(jac.T @ jac)
    want = bread @ middle @ bread * 400 / 397
    assert np.allclose(diagnostics.covariance(jac, eps), want, rtol=1e-10, atol=0)


def test_standard_errors_are_calibrated_over_seeded_runs():
    # A looser version of benchmarks/calibration.py (200 runs: spread/std.err 1.07-1.10 and
    # 95 % coverage 0.91-0.95 at σ² = 5e-6): 60 runs, spread/std.err within [0.75, 1.35]
    # (the sampling error of a 60-run std is about 9 %), coverage at least 0.8.
    est, sig = [], []
    for seed in range(60):
        r = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=seed)))
        est.append(r.theta)
        sig.append(r.std_errors)
    est, sig = np.array(est), np.array(sig)
    ratio = est.std(axis=0, ddof=1) / sig.mean(axis=0)
    coverage = (np.abs(est - PAPER) <= 1.96 * sig).mean(axis=0)
    assert np.all((0.75 <= ratio) & (ratio <= 1.35)), ratio
    assert np.all(coverage >= 0.8), coverage


def test_intervals_and_json_have_no_null_where_a_number_belongs():
    r = identify(simulate(ExperimentSettings(sigma2=5e-6)), fixed=["w"])
    obj = r.to_json_dict()
    assert set(obj["std_errors"]) == {"a", "b"} and obj["std_error_notes"] == {"w": "held fixed"}
    lo, hi = r.intervals()["a"]
    assert lo < r.theta[0] < hi and hi - lo == pytest.approx(2 * 1.959964 * r.std_errors[0])
    json.dumps(obj, allow_nan=False)


# ---------------------------------------------------------------- multi-start

def test_multi_start_recovers_from_the_poor_start():
    data = simulate(ExperimentSettings())
    result = identify(data, theta0=(-0.5, 1.0, 0.3), starts=16)
    assert result.success and np.abs(result.theta - PAPER).max() < 1e-8
    assert result.minima[0].cost == result.cost and result.minima[0].count >= 2
    # a start where ψ overflows cannot be run: it is counted, not an exception
    failed = re.search(r"(\d+) could not be run", result.message)
    assert sum(m.count for m in result.minima) + (int(failed.group(1)) if failed else 0) == 16
    assert "best of 16 starts" in result.message


def test_start_points_are_inside_the_model_set_and_keep_fixed_parameters():
    problem = make_problem(simulate(ExperimentSettings()), "hansen-exact", factors=coprime_factors())
    points = start_points(problem, (0.1, 0.4, 0.05), 12, fixed=("w",))
    assert points.shape == (12, 3) and np.array_equal(points[0], [0.1, 0.4, 0.05])
    assert np.all(points[:, 2] == 0.05)
    assert all(problem.infeasibility(p) is None for p in points)
    with pytest.raises(ValueError, match="starts"):
        start_points(problem, (0.1, 0.4, 0.0), 0)


def test_cli_starts_and_validate_in_json(capsys):
    code = main(["identify", "--theta0", "-0.5", "1.0", "0.3", "--starts", "8", "--validate",
                 "--sigma2", "5e-6", "--json"])
    obj = json.loads(capsys.readouterr().out)
    assert code == 0 and obj["converged"] and len(obj["starts"]) >= 1
    assert obj["starts"][0]["cost"] == obj["cost"]
    assert obj["validation"]["independent"] and obj["validation"]["fit_y"] > 90


@pytest.mark.parametrize("argv", [["--ftol", "-1"], ["--gtol", "x"], ["--starts", "0"]])
def test_cli_bad_tolerances_are_one_line_errors(capsys, argv):
    try:
        code = main(["identify", *argv])
    except SystemExit as exc:  # argparse's own errors exit from parse_args
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and err.count("\n") == 1


# ---------------------------------------------------------------- validation

def test_validation_passes_the_true_model_and_flags_a_linear_one_by_its_fit():
    data = simulate(ExperimentSettings(sigma2=5e-6))
    problem = make_problem(data, "hansen-exact", factors=coprime_factors())
    good = validate(problem, gauss_newton(problem, (0.1, 0.4, 0.0)))
    assert good.independent and good.fit_y > 90 and good.fit_beta > 90
    linear = make_problem(data, "hansen-exact", factors=coprime_factors(),
                          structure=ModelStructure(1, 1, "none"))
    bad = validate(linear, gauss_newton(linear, (0.1, 0.4)))
    assert bad.fit_y < good.fit_y - 15
    assert good.autocorr[0] == 1.0 and good.lags.size == 26 and good.cross_lags.size == 26  # the input's past
    assert good.adequate and not bad.adequate


def test_validation_false_alarm_rate_is_about_one_percent():
    flagged = 0
    for seed in range(30):
        problem = make_problem(simulate(ExperimentSettings(sigma2=5e-5, seed=seed)), "hansen-exact",
                               factors=coprime_factors())
        flagged += not validate(problem, gauss_newton(problem, (0.1, 0.4, 0.0))).independent
    assert flagged <= 3  # 30 runs at a 1 % joint level: 3 or more has probability 0.3 %


def test_validation_of_the_direct_method_and_bad_lags():
    data = simulate(ExperimentSettings(sigma2=5e-6))
    problem = make_problem(data, "direct")
    v = validate(problem, (0.2, 0.5, 0.1))
    assert v.input_name == "u" and v.fit_y == v.fit_beta
    with pytest.raises(ValueError, match="lags"):
        validate(problem, (0.2, 0.5, 0.1), lags=0)


def test_multi_start_finds_the_global_minimum_past_a_converged_local_one():
    # A backlash plant with a narrow excitation: from θ0 = (−0.25, −0.05, 0.05) one run
    # converges — genuinely, to a local minimum of V_N (b̂ ≈ 0.017) three times higher than
    # the global one near the truth; 16 starts find the global minimum and list both.
    data = _data(0.2, 0.3, 0.2, sigma2=1e-5, r_std=0.05)
    single = identify(data, theta0=(-0.25, -0.05, 0.05))
    # Gauss–Newton converges there, but it is not a success: ε still depends on α, or a start
    # near θ̂ goes lower
    assert not single.success and single.status in ("inadequate", "local_minimum"), single.message
    assert single.theta[1] < 0.05 and single.termination in ("ftol", "xtol", "gtol", "noise", "")
    best = identify(data, theta0=(-0.25, -0.05, 0.05), starts=16)
    assert best.success and np.abs(best.theta - [0.2, 0.3, 0.2]).max() < 0.01
    assert best.cost < single.cost / 2
    local = [m for m in best.minima if m.cost > 2 * best.cost]
    assert local and min(abs(m.cost - single.cost) for m in local) < 1e-3 * single.cost
