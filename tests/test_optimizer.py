"""The optimizer's pieces: the pure stopping test, the resumable run, and the checks of the
end point that a success must pass (issue "Honest at scale")."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from hansen_core import (ExperimentSettings, GaussNewtonRun, HansenError, ModelStructure, Plant, RunState,
                         TransferFunction, check_termination, coprime_factors, gauss_newton, hat, identify,
                         make_problem, simulate)
from hansen_core.optimizer import StepOutcome

PAPER = np.array([0.2, 0.5, 0.1])
TOL, FTOL, GTOL = 1e-9, 1e-8, 1e-8


# ---------------------------------------------------------------- check_termination

CASES = {
    # (outcome, expected verdict)
    "gtol before the line search": (StepOutcome(optimality=1e-9), ("converged", "gtol")),
    "no verdict before the line search": (StepOutcome(optimality=1e-3), None),
    "no step, step small": (StepOutcome(1e-3, 1e-12, 1.0, 1.0, 1.0, True, None, True), ("converged", "xtol")),
    "no step, nothing predicted": (StepOutcome(1e-3, 1.0, 1.0, 1e-10, 1.0, True, None, True), ("converged", "ftol")),
    "no step, but predicted: stalled": (StepOutcome(1e-3, 1.0, 1.0, 0.1, 1.0, True, None, True), ("stalled", "")),
    "no step evaluated: diverged": (StepOutcome(1e-3, 1.0, 1.0, 0.1, 1.0, True, None, False), ("diverged", "")),
    "a step to zero cost": (StepOutcome(1e-3, 1.0, 1.0, 0.1, 1.0, True, 0.0, True), ("converged", "zero_cost")),
    "a small step": (StepOutcome(1e-3, 1e-12, 1.0, 0.1, 1.0, True, 0.5, True), ("converged", "xtol")),
    "flat and nothing predicted": (StepOutcome(1e-3, 1.0, 1.0, 1e-10, 1.0, True, 1.0 - 1e-10, True),
                                   ("converged", "ftol")),
    "flat but predicted, fifth time": (StepOutcome(1e-3, 1.0, 1.0, 0.1, 1.0, True, 1.0 - 1e-10, True, 5),
                                       ("stalled", "")),
    "flat but predicted, first time": (StepOutcome(1e-3, 1.0, 1.0, 0.1, 1.0, True, 1.0 - 1e-10, True, 1), None),
    "a good step": (StepOutcome(1e-3, 1.0, 1.0, 0.1, 1.0, True, 0.5, True), None),
}


@pytest.mark.parametrize("outcome, verdict", CASES.values(), ids=CASES.keys())
def test_check_termination_is_a_table(outcome, verdict):
    assert check_termination(outcome, TOL, FTOL, GTOL) == verdict


def test_check_termination_is_pure():
    o = CASES["no step, but predicted: stalled"][0]
    assert [check_termination(o, TOL, FTOL, GTOL) for _ in range(3)] == [("stalled", "")] * 3


# ---------------------------------------------------------------- the resumable run

def _paper_problem(sigma2: float, seed: int):
    return make_problem(simulate(ExperimentSettings(sigma2=sigma2, seed=seed)), "hansen-exact",
                        factors=coprime_factors())


@pytest.mark.parametrize("seed", range(24))
def test_step_by_step_resumed_equals_a_whole_run(seed):
    # The dashboard's step mode keeps RunState between clicks and resumes it: the very iterates of
    # an unbroken run, to the bit, on noisy data (where probes and noise-floor kinks make the
    # run's state matter), and the same result.
    problem = _paper_problem(5e-5 if seed % 2 else 5e-6, seed)
    whole = gauss_newton(problem, (0.1, 0.4, 0.0))
    run = GaussNewtonRun(problem, (0.1, 0.4, 0.0))
    records = [next(run)]
    state = run.state
    while True:
        run = GaussNewtonRun(problem, state=pickle.loads(pickle.dumps(state)))  # as kept in a session
        record = next(run, None)
        run.settle()
        state = run.state
        if record is not None:
            records.append(record)
        if run.done:
            break
    stepped = run.result()
    assert len(records) == len(whole.history)
    np.testing.assert_allclose([r.theta for r in records], [r.theta for r in whole.history], rtol=0, atol=1e-12)
    assert stepped.status == whole.status and stepped.message == whole.message
    np.testing.assert_array_equal(stepped.theta, whole.theta)
    np.testing.assert_allclose(stepped.std_errors, whole.std_errors, rtol=1e-12)


def test_the_run_state_holds_nothing_of_the_data_size():
    problem = _paper_problem(5e-6, 1)
    run = GaussNewtonRun(problem, (0.1, 0.4, 0.0))
    for _ in run:
        pass
    assert isinstance(run.state, RunState)
    assert not any(isinstance(v, np.ndarray) for v in vars(run.state).values())
    assert len(pickle.dumps(run.state)) < 5_000  # a few iterates, not 2000 samples


def test_stop_keeps_what_was_done_and_says_stopped():
    problem = _paper_problem(5e-6, 1)
    run = GaussNewtonRun(problem, (0.1, 0.4, 0.0))
    next(run), next(run)
    run.stop()
    result = run.result()
    assert result.status == "stopped" and not result.success and result.n_iter == 1
    assert "stopped" in result.interval_note


def test_a_resumed_state_must_be_a_point_of_the_problem():
    problem = _paper_problem(5e-6, 1)
    bad = RunState(theta=(5.0, 5.0, 0.1), cost=1.0, history=(), nfev=0)
    with pytest.raises(HansenError, match="not a point of this problem's model set"):
        GaussNewtonRun(problem, state=bad)


# ---------------------------------------------------------------- the end point's checks

def _identify_cli_case(a, b, w, r_std, seed, theta0, controller=(1.0,), **kw):
    data = simulate(ExperimentSettings(plant=Plant.first_order(a, b, w), r_std=r_std, seed=seed,
                                       controller=TransferFunction(controller, (1.0,))))
    problem = make_problem(data, "hansen-exact", factors=coprime_factors(TransferFunction(controller, (1.0,))))
    return problem, gauss_newton(problem, theta0, iterations=100, **kw)


def test_a_backlash_that_never_moves_is_not_identifiable_not_a_success():
    # the first example: the plant's backlash never leaves its band, y = 0; the run used
    # to say converged/xtol with std.err ≈ 1e-18 at b̂ ≈ 1e-18
    problem, r = _identify_cli_case(-0.26336948290971807, 0.878789479333288, 0.2528784778822873, 0.03, 141,
                                    (0.41355977831099644, 0.8544543129606212, 0.1081564608850285),
                                    controller=(0.5,))
    assert not r.success and r.status == "not_identifiable"
    assert {"a", "w"} <= set(r.unidentifiable)
    assert "not identifiable" in r.std_error_notes.values()


def test_a_local_minimum_without_warning_is_now_said():
    # the second example: V_N = 1.7e-4 on noise-free data whose truth has V_N = 0
    problem, r = _identify_cli_case(0.23529371492039886, 0.5564175170099263, 0.0752272844480553, 0.05, 774,
                                    (-0.5587451908143649, -0.29641670368592754, 0.26085629302401303))
    assert not r.success or np.abs(r.theta - [0.23529371492039886, 0.5564175170099263,
                                              0.0752272844480553]).max() < 1e-6


def test_the_noise_stop_does_not_fire_on_noise_free_data_far_from_the_truth():
    # the third example: the 'noise' termination fired on noise-free data
    truth = np.array([-0.11201215914463725, 0.5790551876093238, 0.1363997317353786])
    problem, r = _identify_cli_case(*truth, 0.05, 238, (-0.8426627308718757, 0.40361909184470623,
                                                        0.02527183427401627), controller=(0.5,))
    assert r.termination != "noise" or np.abs(r.theta - truth).max() < 1e-6
    assert not r.success or np.abs(r.theta - truth).max() < 1e-6


@pytest.mark.parametrize("start, says", [(0.9, "the data do not bound {c} from above"),
                                         (1.05, "V_N does not depend on {c}")],
                         ids=["reaches-the-edge", "above-every-input"])
def test_a_saturation_never_reached_is_not_identifiable(start, says):
    # The plant never saturates (level 0.9, far above the input). From below the largest input the
    # run raises ĉ to it, an exact fit, where no larger level changes V_N (the issue's "0.137 ±
    # 6e-19 where any level ≥ 0.137 fits"); from above it the level does not enter V_N at all.
    data = simulate(ExperimentSettings(plant=Plant.first_order(0.2, 0.5, 0.9, "saturation")))
    problem = make_problem(data, "hansen-exact", factors=coprime_factors(),
                           structure=ModelStructure(1, 1, "saturation"))
    r = gauss_newton(problem, (0.2, 0.5, start * float(np.max(np.abs(data.u)))))
    assert not r.success and r.status == "not_identifiable" and "c" in r.unidentifiable, r.message
    assert says.format(c=hat("c")) in r.message


def test_a_fit_that_explains_nothing_is_not_adequate():
    # a model of b̂ = 0 explains none of β: whatever the correlations, not a success
    data = simulate(ExperimentSettings(sigma2=5e-6, seed=2))
    problem = make_problem(data, "hansen-exact", factors=coprime_factors())
    r = gauss_newton(problem, (0.2, 0.0, 0.1), fixed=("b",))
    assert not r.success and r.status in ("inadequate", "not_identifiable"), r.message


def test_no_exception_but_hansen_error_from_random_loops_and_starts():
    # A small seeded version of the honesty benchmark's scan (benchmarks/honesty.py): random
    # stabilised loops of every family, random starts; every run is a result or a HansenError,
    # and no success is farther than 1e-6 from the truth of these noise-free data.
    import importlib
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    honesty = importlib.import_module("honesty")
    rows = [row for f in range(len(honesty.FAMILIES)) for k in range(3)
            for row in honesty.scan_loop((f, k, 11, 4))]
    assert rows and not [r for r in rows if r["outcome"] == "exception"]
    assert not [r for r in rows if r["outcome"] == "false"], [r.get("example") for r in rows if r["outcome"] == "false"]


def test_intervals_respect_the_bound_of_w():
    # a linear plant fitted with a backlash model: ŵ ends on its bound 0, and the interval is cut there
    data = simulate(ExperimentSettings(plant=Plant.first_order(0.2, 0.5, 0.0, "none"), sigma2=5e-6, seed=3))
    problem = make_problem(data, "hansen-exact", factors=coprime_factors())
    r = gauss_newton(problem, (0.1, 0.4, 0.05))
    lo, hi = r.intervals(0.95)["w"]
    assert lo >= 0.0 and hi >= lo
    assert r.corrected()[2] >= 0.0


def test_a_converged_run_at_low_snr_says_its_interval_is_not_trusted_and_corrects_it():
    # The paper at σ² = 5e-5 (14 dB): the scheme's bias of b̂ and ŵ is about one standard error;
    # the interval is centred at θ̂ − bias, and the result says why it is not trusted as it stands.
    r = identify(simulate(ExperimentSettings(sigma2=5e-5, seed=1)))
    assert r.success and not r.intervals_trusted
    assert "biased" in r.interval_note or "SNR" in r.interval_note
    assert r.bias[2] < 0 and r.bias[1] < 0  # ŵ and b̂ come out too small
    lo, hi = r.intervals(0.95)["w"]
    assert math.isclose(0.5 * (lo + hi), r.theta[2] - r.bias[2], rel_tol=1e-9)


def test_at_the_papers_snr_the_interval_is_trusted():
    r = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=1)))
    assert r.success and r.intervals_trusted and r.interval_note == ""
    assert np.all(np.isfinite(r.bias)) and np.all(np.abs(r.bias) < 0.5 * r.std_errors)


def test_the_gradient_warning_does_not_fire_on_a_good_integrator_run_or_the_direct_method():
    data = simulate(ExperimentSettings(plant=Plant.first_order(-1.0, 0.5, 0.1), sigma2=5e-6, seed=1,
                                       controller=TransferFunction((0.8,), (1.0,))))
    factors = coprime_factors(TransferFunction((0.8,), (1.0,)), TransferFunction((0.4,), (1.0, -1.0)))
    r = identify(data, factors)
    assert r.success and not r.warnings, r.warnings
    direct = identify(simulate(ExperimentSettings(plant=Plant.first_order(-0.5, 1.0, 0.3), sigma2=5e-6)),
                      method="direct", theta0=(-0.5, 1.0, 0.3))
    assert not any("static gain" in w for w in direct.warnings)
    # … and still fires where the stuck loop gain is 2
    stuck = identify(simulate(ExperimentSettings(plant=Plant.first_order(-0.5, 1.0, 0.3))), theta0=(-0.5, 1.0, 0.3))
    assert any("static gain |C(1) b̂(1)/â(1)| = 2" in w for w in stuck.warnings)


def test_a_stall_message_prints_the_remaining_step_not_the_threshold():
    r = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=1)), gradient="paper", iterations=300)
    if r.status == "stalled" and "remaining" in r.message:
        assert "0.1 standard errors" not in r.message.split("remaining Gauss–Newton step is ")[1][:25]
    assert "or the exact gradient" in r.message or r.status != "stalled"
    exact = identify(simulate(ExperimentSettings(plant=Plant.first_order(-0.5, 1.0, 0.3))), theta0=(0.1, 0.4, 0.0),
                     iterations=100)
    assert "exact gradient" not in exact.message  # it is in use: not advised
