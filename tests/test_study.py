"""Tests of hansen_core.study: the Monte Carlo engine of issue 5 and the ``study`` CLI.

What issue 5 asks to be shown: at σ² = 0 every run converges to the truth; the accuracy
follows the noise level; under feedback with coloured noise the direct method is biased
and the Hansen scheme is not; serial, process-pool and Dask runs give identical rows.
Every study here runs through an explicit executor (never the default process pool) with
a fixed root seed. The accuracy tests are statistical tests whose limits come from the
sampling distributions of K independent realizations (Student t for a mean, F for a ratio
of variances) at a stated false-alarm probability, not from measured output.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from concurrent.futures import CancelledError, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hansen_core.errors import HansenError, StabilityError
from hansen_core.experiment import ExperimentSettings, simulate
from hansen_core.factors import coprime_factors
from hansen_core.estimators import make_problem
from hansen_core.identify import gauss_newton
from hansen_core.lti import TransferFunction as TF
from hansen_core.model import PAPER_THETA0, ModelStructure, Plant
from hansen_core.study import (METHODS, StudyResult, StudySettings, run_study, sigma2_for_snr,
                               summarize)

REPO_ROOT = Path(__file__).resolve().parent.parent

#: The true plant of section 6, (6.1): b/(z + a) ∘ backlash(w).
TRUTH = {"a": 0.2, "b": 0.5, "w": 0.1}
WHITE = TF((1.0,), (1.0,), "H")
#: Coloured noise v_t = 0.9 v_{t−1} + e_t, H = 1/(1 − 0.9 z⁻¹); Σ h_k² = 1/(1 − 0.81).
H_AR1 = TF((1.0, 0.0), (1.0, -0.9), "H")
#: Realizations per level in the statistical tests: their seeds are spawned from one
#: SeedSequence, so the K estimates of one level are independent and identically distributed.
K = 30
#: A small noise level (SNR ≈ 45 dB) and the paper's σ² = 5e-6, a factor 100 apart (σ: 10).
SMALL, PAPER = 5e-8, 5e-6
#: False-alarm probability of each family of statistical tests below, split over its
#: m tests by Bonferroni (each test at ALPHA/m), so a correct library fails a family with
#: probability below 1 %.
ALPHA = 0.01


#: The estimators the white-noise statistics below are about (the Hansen scheme's two gradients
#: and the direct method); the classical methods' statistics are in tests/test_methods.py.
STATISTICS = ("hansen-exact", "hansen-paper", "direct")
#: Every estimator but the two-stage ones, which are biased on the backlash plant even without
#: noise (their first stage is linear: tests/test_methods.py shows it).
EXACT_ON_BACKLASH = tuple(m for m in METHODS if m not in ("two-stage", "projection"))


def _serial(settings: StudySettings, **options) -> StudyResult:
    """``run_study`` in this process, one realization after another."""
    with ThreadPoolExecutor(1) as executor:
        return run_study(settings, executor, **options)


def _estimates(result, method: str, sigma2: float, param: str) -> np.ndarray:
    """The K estimates of ``param`` by ``method`` at ``sigma2``, from the per-run table."""
    runs = result.runs
    est = runs.loc[(runs["method"] == method) & (runs["sigma2"] == sigma2), param].to_numpy(float)
    assert est.size == result.settings.runs and np.all(np.isfinite(est))
    return est


def _t_statistic(result, method: str, sigma2: float, param: str) -> float:
    """(mean − θ) / (s/√K): the Monte Carlo bias in standard errors of the mean."""
    est = _estimates(result, method, sigma2, param)
    return float((est.mean() - TRUTH[param]) / (est.std(ddof=1) / np.sqrt(est.size)))


def _t_limit(m: int) -> float:
    """Two-sided Student-t limit for one of m tests of a family at level ALPHA, K − 1 dof."""
    return float(stats.t.ppf(1.0 - ALPHA / (2 * m), K - 1))


# --------------------------------------------------------------------------- accuracy


@pytest.mark.parametrize("method", EXACT_ON_BACKLASH, ids=EXACT_ON_BACKLASH)
def test_noise_free_runs_converge_to_the_truth(method):
    # Without noise β = β(θ0) exactly (Hansen) and y = P(θ0) u exactly (direct): every
    # realization's minimum is the true θ, whatever the reference.
    result = _serial(StudySettings(sigma2=(0.0,), runs=4, methods=(method,)))
    runs = result.runs
    assert len(runs) == 4 and runs["success"].all(), runs["status"].tolist()
    for name, true in TRUTH.items():
        np.testing.assert_allclose(runs[name], true, rtol=0, atol=1e-8)
    assert np.isinf(runs["snr_db"]).all()


@pytest.fixture(scope="module")
def white_study():
    # White noise (H = 1), K realizations at SMALL and PAPER; realization k reuses one
    # standard-normal noise sequence at both levels (common random numbers).
    return _serial(StudySettings(sigma2=(SMALL, PAPER), runs=K, methods=STATISTICS, seed=0))


@pytest.mark.parametrize("method", STATISTICS, ids=STATISTICS)
def test_small_noise_estimates_are_unbiased_within_their_standard_error(white_study, method):
    # With white noise all three estimators are consistent: the Hansen scheme fits β(θ) to
    # α = U_l r1 + V_l r2, which holds no noise, and output error (direct) sees a v that is
    # uncorrelated with the past of u that P(θ) u uses. Their bias is of second order,
    # O(σ²), against a standard error s/√K of order σ, so at σ² = 5e-8 it is far below one
    # standard error, and (mean − θ)/(s/√K) is Student t with K − 1 degrees of freedom
    # (the estimates are near normal at high SNR). Family: 3 methods × 3 parameters.
    # (At the paper's 5e-6 the O(σ²) bias of the Hansen scheme is about 0.1–0.2 s: not
    # a defect, but a test with many realizations would see it; hence the small level.)
    for param in TRUTH:
        t = _t_statistic(white_study, method, SMALL, param)
        assert abs(t) <= _t_limit(len(STATISTICS) * len(TRUTH)), (param, t)


@pytest.mark.parametrize("method", STATISTICS, ids=STATISTICS)
def test_standard_deviation_scales_with_the_noise_amplitude(white_study, method):
    # To first order in the noise the estimation error is linear in e = σ z, so the std of
    # an estimate is proportional to σ: 100 × σ² gives 10 × the std. Sampling spread: for
    # independent levels, (s1/s2)² / (σ1/σ2)² is F(K − 1, K − 1); the common random numbers
    # correlate the two levels positively, which only narrows the spread, so the F limit
    # is conservative. Family: 3 methods × 3 parameters.
    m = len(STATISTICS) * len(TRUTH)
    q = float(np.sqrt(stats.f.ppf(1.0 - ALPHA / (2 * m), K - 1, K - 1)))   # ≈ 1.88 for K = 30
    for param in TRUTH:
        ratio = (_estimates(white_study, method, PAPER, param).std(ddof=1)
                 / _estimates(white_study, method, SMALL, param).std(ddof=1))
        assert 10.0 / q <= ratio <= 10.0 * q, (param, ratio)


def test_summary_of_a_study_is_consistent(white_study):
    # rmse² = bias² + (n − 1)/n · std² (std with ddof = 1), since
    # mean((x − θ)²) = (mean(x) − θ)² + mean((x − mean(x))²); every run gave an estimate.
    s = white_study.summary
    assert len(s) == 2 * len(STATISTICS) * len(TRUTH)
    assert (s["n"] == K).all() and (s["n_failed"] == 0).all()
    np.testing.assert_allclose(s["rmse"] ** 2, s["bias"] ** 2 + (s["n"] - 1) / s["n"] * s["std"] ** 2,
                               rtol=1e-10)
    np.testing.assert_allclose(s["mean"] - s["true"], s["bias"], rtol=0, atol=1e-15)
    for (method, sigma2, param), row in s.set_index(["method", "sigma2", "param"]).iterrows():
        est = _estimates(white_study, method, sigma2, param)
        assert row["mean"] == pytest.approx(est.mean(), rel=1e-12)
        assert row["std"] == pytest.approx(est.std(ddof=1), rel=1e-12)


@pytest.fixture(scope="module")
def coloured_study():
    # The paper's σ² = 5e-6 with coloured noise v_t = 0.9 v_{t−1} + e_t, K realizations.
    return _serial(StudySettings(base=ExperimentSettings(noise=H_AR1), sigma2=(PAPER,), runs=K,
                                 methods=STATISTICS, seed=0))


@pytest.mark.parametrize("param", ["a", "b"], ids=["a", "b"])
def test_direct_method_is_biased_with_coloured_noise_under_feedback(coloured_study, param):
    # Under the default feedback C = 1, u = r2 + C(r1 − y) contains −v; with coloured v the
    # output error y − P(θ) u is correlated with the past u that P(θ) u uses, so the output
    # error fit of the linear part converges to a wrong θ: its Monte Carlo bias must be
    # significant, |t| beyond the limit at which an unbiased estimator would exceed it with
    # probability ALPHA/2 (family: a and b).
    t = _t_statistic(coloured_study, "direct", PAPER, param)
    assert abs(t) > _t_limit(2), t


@pytest.mark.parametrize("method", ["hansen-exact", "hansen-paper"], ids=["exact", "paper"])
def test_hansen_scheme_is_unbiased_with_coloured_noise_under_feedback(coloured_study, method):
    # The Hansen scheme fits β to α = U_l r1 + V_l r2, which is built from the references
    # only: the noise enters β alone, as in open loop, whatever its colour. What bias is
    # left is of second order, O(σ²) (about 0.2 s here, seen with 200 runs), an expected
    # |t| ≈ 0.2 √K ≈ 1.1, well within the Student-t limit that every parameter's mean must
    # meet (family: 2 variants × 3 parameters; the direct method's |t| is ≈ 7–12).
    for param in TRUTH:
        t = _t_statistic(coloured_study, method, PAPER, param)
        assert abs(t) <= _t_limit(2 * len(TRUTH)), (param, t)


# --------------------------------------------------------------------------- executors

#: 2 levels × 4 runs = 8 realizations, one per task (chunksize=1).
EXECUTOR_STUDY = StudySettings(sigma2=(5e-6, 5e-5), runs=4, methods=STATISTICS, seed=3)
N_TASKS = 8


class _ReverseCompletionExecutor(ThreadPoolExecutor):
    """Task i of n finishes only after task i + 1 has: completion in reverse submission order.

    Shows that the table does not depend on the order in which the executor finishes.
    """

    def __init__(self, n_tasks: int) -> None:
        super().__init__(max_workers=n_tasks)  # every task waits in its own thread
        self.n_tasks = n_tasks
        self.completed: list[int] = []
        self._done = [threading.Event() for _ in range(n_tasks)]
        self._submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        i = self._submitted
        self._submitted += 1

        def after_the_next():
            out = fn(*args, **kwargs)
            if i + 1 < self.n_tasks and not self._done[i + 1].wait(60):
                raise TimeoutError(f"task {i + 1} of {self.n_tasks} never finished")
            return out

        future = super().submit(after_the_next)

        def finished(_):
            self.completed.append(i)
            self._done[i].set()

        future.add_done_callback(finished)
        return future


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is a dev dependency")
    cluster = distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                       dashboard_address="127.0.0.1:0")  # not 8787 on every interface
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@pytest.fixture(scope="module")
def serial_reference():
    return _serial(EXECUTOR_STUDY, chunksize=1)


@pytest.fixture(params=["process-pool-2", "dask-local-cluster", "reverse-completion"])
def executor(request):
    if request.param == "dask-local-cluster":
        yield request.getfixturevalue("dask_client").get_executor()
        return
    if request.param == "process-pool-2":
        pool = ProcessPoolExecutor(2)
    else:
        pool = _ReverseCompletionExecutor(N_TASKS)
    with pool:
        yield pool


def test_parallel_study_equals_serial_study(serial_reference, executor):
    result = run_study(EXECUTOR_STUDY, executor, chunksize=1)
    pd.testing.assert_frame_equal(result.runs, serial_reference.runs, check_exact=True)
    pd.testing.assert_frame_equal(result.summary, serial_reference.summary, check_exact=True)
    if isinstance(executor, _ReverseCompletionExecutor):
        assert executor.completed == list(range(N_TASKS))[::-1]


@pytest.mark.parametrize("window", [1, 3])
def test_a_windowed_study_equals_the_serial_one_and_keeps_its_window(serial_reference, window):
    """``window``: at most that many tasks handed over and not finished, on a process pool."""
    outstanding, most = [], [0]

    class Counting(ProcessPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):
            future = super().submit(fn, *args, **kwargs)
            outstanding.append(future)
            most[0] = max(most[0], sum(not f.done() for f in outstanding))
            return future

    with Counting(2) as pool:
        result = run_study(EXECUTOR_STUDY, pool, chunksize=1, window=window)
    pd.testing.assert_frame_equal(result.runs, serial_reference.runs, check_exact=True)
    assert len(outstanding) == N_TASKS and most[0] == window


def test_studies_that_share_an_executor_take_turns_within_their_windows():
    """Two studies on one first-in-first-out worker: with a window the second one's first
    realization comes after a few of the first's; without one, after all of them."""
    settings = StudySettings(sigma2=(5e-6,), runs=6, methods=("direct",), base=ExperimentSettings(n=300))

    def order(window):
        finished: list[str] = []
        with ThreadPoolExecutor(1) as shared:
            shared.submit(time.sleep, 0.5)  # the worker is busy while both studies hand over
            threads = [threading.Thread(target=run_study, args=(settings, shared),
                                        kwargs={"chunksize": 1, "window": window,
                                                "progress": lambda d, t, tag=tag: finished.append(tag)})
                       for tag in "AB"]
            for t in threads:
                t.start()
                time.sleep(0.05)  # A hands its tasks over first
            for t in threads:
                t.join(120)
        return finished

    assert order(None).index("B") == 6  # B waited for every realization of A
    assert order(1)[:4] == ["A", "B", "A", "B"]  # one each, in turn


def test_an_invalid_window_is_refused():
    with pytest.raises(HansenError, match="`window`"):
        _serial(StudySettings(runs=2), window=0)


def test_a_poll_reports_while_the_shared_pool_is_busy_and_a_stop_then_leaves_at_once():
    """``poll``: progress comes every ``poll`` seconds while another study holds the worker (a
    dashboard's script notices a Stop only at its next progress report), and an exception
    raised from it (Streamlit's rerun for the Stop) leaves the study's tasks cancelled."""
    settings = StudySettings(sigma2=(5e-6,), runs=4, methods=("direct",), base=ExperimentSettings(n=300))

    class Stop(Exception):
        pass

    reports: list[int] = []

    def progress(done, total):
        reports.append(done)
        if len(reports) == 3:
            raise Stop

    with ThreadPoolExecutor(1) as shared:
        busy = shared.submit(time.sleep, 3.0)  # another student's chunk holds the one worker
        t0 = time.monotonic()
        with pytest.raises(Stop):
            run_study(settings, shared, progress=progress, chunksize=1, window=2, poll=0.05)
        left = time.monotonic() - t0
        assert not busy.done()  # it left while the worker was still busy
    assert reports == [0, 0, 0] and left < 2.0
    # without a poll the first report waits for the worker
    reports.clear()
    with ThreadPoolExecutor(1) as shared:
        shared.submit(time.sleep, 0.5)
        t0 = time.monotonic()
        run_study(settings, shared, progress=lambda d, t: reports.append(round(time.monotonic() - t0, 1)),
                  chunksize=1)
    assert len(reports) == 4 and reports[0] >= 0.5


@pytest.mark.parametrize("poll", [0, -1.0, float("nan"), "soon"])
def test_an_invalid_poll_is_refused(poll):
    with pytest.raises(HansenError, match="`poll`"):
        _serial(StudySettings(runs=2), poll=poll)


# --------------------------------------------------------------------------- seeds and rows


def test_same_settings_give_the_same_table():
    settings = StudySettings(sigma2=(5e-6, 5e-5), runs=3, methods=("hansen-exact", "direct"), seed=11)
    first, again = _serial(settings), _serial(replace(settings))
    pd.testing.assert_frame_equal(first.runs, again.runs, check_exact=True)


def test_each_realization_has_its_own_seed():
    settings = StudySettings(sigma2=(0.0, 5e-6, 5e-5), runs=6, methods=("hansen-exact", "direct"), seed=5)
    runs = _serial(settings).runs
    per_run = runs.groupby("run")["seed"]
    # one seed per realization, shared by all levels and methods (common random numbers)
    assert (per_run.nunique() == 1).all()
    assert per_run.first().nunique() == settings.runs
    other = _serial(replace(settings, seed=6)).runs
    assert set(runs["seed"]).isdisjoint(other["seed"])


@pytest.mark.parametrize("method", METHODS, ids=METHODS)
def test_a_row_is_reproduced_from_its_seed_alone(method):
    # A row's (σ², seed) rebuild its data set, and identifying it again gives its estimate.
    settings = StudySettings(sigma2=(5e-6, 5e-5), runs=3, methods=(method,), seed=7)
    runs = _serial(settings).runs
    row = runs[(runs["method"] == method) & (runs["sigma2"] == 5e-5) & (runs["run"] == 2)].iloc[0]
    data = simulate(replace(settings.base, sigma2=5e-5, seed=int(row["seed"])))
    problem = make_problem(data, method, factors=coprime_factors(), structure=settings.structure)
    res = gauss_newton(problem, settings.theta0, iterations=settings.iterations, tol=settings.tol)
    np.testing.assert_array_equal(row[list(TRUTH)].to_numpy(float), res.theta)
    assert (row["cost"], row["n_iter"], row["status"]) == (res.cost, res.n_iter, res.status)
    assert row["snr_db"] == data.snr_db


def test_rows_are_ordered_by_level_run_and_method():
    # the settings' order of levels and methods, not a sorted one; duplicates of a method dropped
    settings = StudySettings(sigma2=(5e-5, 0.0), runs=3, methods=("direct", "hansen-paper", "direct"))
    assert settings.methods == ("direct", "hansen-paper")
    runs = _serial(settings, chunksize=2).runs
    expected = [(s, k, m) for s in (5e-5, 0.0) for k in range(3) for m in ("direct", "hansen-paper")]
    assert list(zip(runs["sigma2"], runs["run"], runs["method"])) == expected
    assert list(runs.index) == list(range(len(expected)))
    assert list(runs.columns) == ["method", "sigma2", "snr_db", "run", "seed", "controller", "a", "b", "w",
                                  "cost", "n_iter", "status", "success"]
    assert set(runs["controller"]) == {"C = 1"}  # as it ran the loop (a nonlinear one: "C = 1 ∘ saturation(c = 0.05)")


# --------------------------------------------------------------------------- summarize


def test_summarize_formulas_on_a_hand_made_table():
    # Per (method, σ²) and parameter, over the finite estimates x_i (n of them):
    # bias = mean(x) − θ, std = sample std (ddof 1), rmse = sqrt(mean((x − θ)²));
    # rows without an estimate count in n_failed; groups keep their first-seen order.
    nan = np.nan
    runs = pd.DataFrame({
        "method": ["x", "x", "x", "x", "y", "z"],
        "sigma2": [0.1, 0.1, 0.1, 0.1, 0.1, 0.1],
        "snr_db": [10.0, 12.0, 14.0, 11.0, 10.0, 9.0],
        "a": [1.1, 0.9, 1.3, nan, 1.5, nan],
        "b": [2.0, 2.4, 1.6, nan, 2.5, nan],
        "success": [True, True, False, False, True, False],
    })
    got = summarize(runs, {"a": 1.0, "b": 2.0})
    expected = pd.DataFrame({
        "method": ["x", "x", "y", "y", "z", "z"],
        "sigma2": [0.1] * 6,
        "snr_db": [11.75, 11.75, 10.0, 10.0, 9.0, 9.0],
        "param": ["a", "b"] * 3,
        "true": [1.0, 2.0] * 3,
        # x, a: errors 0.1, −0.1, 0.3; x, b: errors 0, 0.4, −0.4; y: one run; z: none
        "mean": [1.1, 2.0, 1.5, 2.5, nan, nan],
        "std": [0.2, 0.4, nan, nan, nan, nan],
        "bias": [0.1, 0.0, 0.5, 0.5, nan, nan],
        "rmse": [np.sqrt(0.11 / 3), np.sqrt(0.32 / 3), 0.5, 0.5, nan, nan],
        "n": [3, 3, 1, 1, 0, 0],
        "n_converged": [2, 2, 1, 1, 0, 0],
        "n_failed": [1, 1, 0, 0, 1, 1],
    })
    pd.testing.assert_frame_equal(got, expected, check_exact=False, rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------- SNR


SNR_CASES = [(noise, snr) for noise in ("white", "ar1") for snr in (10.0, 20.0, 30.0, 40.0)]
#: The paper's linear part b/(z + a), a = 0.2, b = 0.5, without the backlash: in a linear loop
#: the noise's effect on the signal power has a closed form (:func:`_snr_drift_limits`).
LINEAR_PLANT = Plant.first_order(0.2, 0.5, 0.0, "none")
#: The noise filters as (numerator, denominator) in powers of z⁻¹, for scipy.signal.
NOISE_FILTERS = {"white": ([1.0], [1.0]), "ar1": ([1.0], [1.0, -0.9])}


def _snr_drift_limits(noise: str, snr: float, n: int, m: int) -> tuple[float, float]:
    """Limits (dB) of ``snr_db − snr`` for LINEAR_PLANT under C = 1 and N = ``n`` samples,
    each passed by a correct library with probability at least 1 − ALPHA/m.

    Derivation. In the linear loop y = P u + v, u = r2 + C(r1 − y), superposition gives
    y − v = s − ν with s the noise-free output (the reference stream does not depend on σ²)
    and ν = T v, T = PC/(1 + PC) = 0.5 z⁻¹/(1 + 0.7 z⁻¹). sigma2_for_snr sets
    σ² Σh_k² = ρ P_s, ρ = 10^(−snr/10), P_s = mean(s²), and snr_db divides mean((y − v)²) by
    σ² Σh_k², so the drift is exactly 10 log10(1 − c + q) with c = 2 mean(s ν)/P_s and
    q = mean(ν²)/P_s. ν = σ A e, e standard normal and A the N × N lower-triangular Toeplitz
    matrix of the impulse response g_k of TH, whose spectral norm² is at most
    M = max_ω |TH(e^{iω})|²; G = Σ g_k².
    * Given s, mean(s ν) is normal, mean 0, variance σ²|Aᵀs|²/N² ≤ σ² M P_s/N: |c| ≤ c_hi =
      2 z sqrt(σ² M/(N P_s)), z the normal quantile 1 − ALPHA/(4m).
    * N mean(ν²)/σ² = eᵀAᵀA e = Σ λ_i Z_i² (λ the eigenvalues of AᵀA): tr = Σ_t Σ_{k≤t} g_k²
      lies in [N G − Σ k g_k², N G], Σ λ² ≤ M tr and max λ ≤ M, so Laurent & Massart (2000,
      Lemma 1) bound it by tr ± 2 sqrt(M tr x) (+ 2 M x above) except with probability e^{−x}
      per side, x = ln(4m/ALPHA).
    So 10 log10(1 − c_hi + q_lo) ≤ drift ≤ 10 log10(1 + c_hi + q_hi). The four one-sided
    bounds fail with total probability ≤ ALPHA/m.
    """
    from scipy import signal
    num, den = NOISE_FILTERS[noise]
    th_num, th_den = np.convolve([0.0, 0.5], num), np.convolve([1.0, 0.7], den)
    impulse = np.zeros(8192)
    impulse[0] = 1.0
    g = signal.lfilter(th_num, th_den, impulse)           # TH decays like 0.9^k: 8192 is ∞
    h = signal.lfilter(num, den, impulse)
    big_g, k_g = float(np.sum(g ** 2)), float(np.sum(np.arange(g.size) * g ** 2))
    # |TH|² = 0.25 / (|1 + 0.7e^{-iω}|² |den(e^{-iω})|²): a product of factors affine in cos ω
    # (concave in cos ω for ar1, monotone for white), so its maximum is at ω = 0 or π.
    _, resp = signal.freqz(th_num, th_den, worN=np.array([0.0, np.pi]))
    big_m = float(np.max(np.abs(resp) ** 2))
    var_ratio = 10 ** (-snr / 10) / float(np.sum(h ** 2))  # σ² / P_s
    z = float(stats.norm.ppf(1 - ALPHA / (4 * m)))
    x = float(np.log(4 * m / ALPHA))
    c_hi = 2 * z * np.sqrt(var_ratio * big_m / n)
    tr_hi, tr_lo = n * big_g, n * big_g - k_g
    q_hi = var_ratio / n * (tr_hi + 2 * np.sqrt(big_m * tr_hi * x) + 2 * big_m * x)
    q_lo = var_ratio / n * max(tr_lo - 2 * np.sqrt(big_m * tr_hi * x), 0.0)
    return 10 * np.log10(max(1 - c_hi + q_lo, 1e-300)), 10 * np.log10(1 + c_hi + q_hi)


@pytest.mark.parametrize("noise, snr", SNR_CASES, ids=[f"{n}-{s:g}dB" for n, s in SNR_CASES])
def test_sigma2_for_snr_gives_the_requested_snr(noise, snr):
    # The requested SNR up to the drift that the noise fed back through C adds to the
    # signal power, within the limits derived for a linear loop (_snr_drift_limits):
    # at 10 dB with white noise about −0.2 to +0.6 dB, at 40 dB about ±0.01 dB.
    base = ExperimentSettings(plant=LINEAR_PLANT, noise={"white": WHITE, "ar1": H_AR1}[noise])
    (sigma2,) = sigma2_for_snr(base, snr)
    lo, hi = _snr_drift_limits(noise, snr, base.n, len(SNR_CASES))
    assert lo <= simulate(replace(base, sigma2=sigma2)).snr_db - snr <= hi


def test_sigma2_for_snr_scales_in_closed_form():
    # 10 dB less SNR is 10 × σ²; the noise-free output does not depend on H, so the
    # coloured σ² is the white one divided by Σ h_k² = 1/(1 − 0.9²).
    white = np.array(sigma2_for_snr(ExperimentSettings(), [10.0, 20.0, 30.0]))
    coloured = np.array(sigma2_for_snr(ExperimentSettings(noise=H_AR1), [10.0, 20.0, 30.0]))
    np.testing.assert_allclose(white[:-1] / white[1:], 10.0, rtol=1e-12)
    np.testing.assert_allclose(white / coloured, 1.0 / (1.0 - 0.81), rtol=1e-12)


def test_sigma2_for_snr_at_low_snr_drifts_as_documented():
    """Below 10 dB the feedback of the noise into u changes the signal power (docstring).

    At 0 dB with white noise the limits of _snr_drift_limits exclude no drift: the signal
    power grows by 0.6 dB at least and 2.7 dB at most (the expected drift is
    10 log10(1 + Σg²) ≈ 1.7 dB, Σg² = 0.25/(1 − 0.49) for T = 0.5 z⁻¹/(1 + 0.7 z⁻¹)).
    """
    base = ExperimentSettings(plant=LINEAR_PLANT, noise=WHITE)
    (sigma2,) = sigma2_for_snr(base, 0.0)
    lo, hi = _snr_drift_limits("white", 0.0, base.n, 1)
    assert 0.0 < lo <= simulate(replace(base, sigma2=sigma2)).snr_db <= hi


# --------------------------------------------------------------------------- validation


BAD_SETTINGS = [
    ({"sigma2": (5e-6, -1.0)}, HansenError, r"`sigma2` must be >= 0, got -1"),
    ({"sigma2": ()}, HansenError, r"`sigma2` needs at least one noise level"),
    ({"runs": 0}, HansenError, r"`runs` must be >= 1, got 0"),
    ({"runs": True}, HansenError, r"`runs` must be an integer, got True"),
    ({"methods": ("hansen-exact", "foo")}, HansenError,
     r"`methods` must be one of hansen-exact, hansen-paper, direct, direct-pem, direct-pem2, indirect, "
     r"two-stage, projection; got 'foo'"),
    ({"methods": ()}, HansenError, r"`methods` needs at least one of hansen-exact"),
    ({"nominal": TF((2.0,), (1.0, 0.1))}, StabilityError,
     r"C = 1 does not stabilize P0 = 2 / \(z \+ 0\.1\)"),
    ({"seed": -1}, HansenError, r"`seed` must be >= 0, got -1"),
    ({"theta0": (0.1, 0.4)}, HansenError, r"`theta0` must have 3 values"),
]


@pytest.mark.parametrize("kwargs, error, match", BAD_SETTINGS,
                         ids=["negative-sigma2", "no-sigma2", "zero-runs", "bool-runs", "unknown-method",
                              "no-methods", "unstabilizing-nominal", "negative-seed", "short-theta0"])
def test_invalid_settings_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        StudySettings(**kwargs)


STRUCTURES = [ModelStructure(), ModelStructure(2, 1, "saturation"), ModelStructure(1, 1, "none"),
              ModelStructure(2, 2, "deadzone")]


@pytest.mark.parametrize("structure", STRUCTURES, ids=[str(s.to_dict()) for s in STRUCTURES])
def test_theta0_defaults_to_the_structures_own(structure):
    # One rule for the default θ0 (ModelStructure.default_theta0): a structure other than
    # the paper's gets its own, never the paper's three values (which a 4-parameter model
    # refused). The hand-written values are default_theta0's documented rule: 0.1 per a,
    # 0.4 per b, then 0 (a width) or 1 (a saturation level); the paper's (6.12) for its model.
    expected = {"backlash": (0.1, 0.4, 0.0), "saturation": (0.1, 0.1, 0.4, 1.0),
                "none": (0.1, 0.4), "deadzone": (0.1, 0.1, 0.4, 0.4, 0.0)}[structure.nonlinearity]
    settings = StudySettings(structure=structure)
    assert settings.theta0 == expected == structure.default_theta0()
    assert StudySettings(structure=structure, theta0=expected).theta0 == expected


def test_an_explicit_theta0_is_kept():
    assert StudySettings(theta0=(0.15, 0.45, 0.05)).theta0 == (0.15, 0.45, 0.05)
    assert StudySettings().theta0 == PAPER_THETA0


def test_cli_study_passes_theta0_and_defaults_to_the_models(tmp_path):
    # --theta0 reaches every run, and without it the CLI's study equals the library's
    # StudySettings default (no second copy of the default in the CLI).
    from hansen_core.cli import main
    for theta0 in ((0.15, 0.45, 0.05), None):
        out = tmp_path / f"runs-{theta0 is None}.csv"
        extra = [] if theta0 is None else ["--theta0", *map(str, theta0)]
        assert main(["study", "--sigma2", "5e-5", "--runs", "2", "--jobs", "1", "--iterations", "1",
                     "--out", str(out), *extra]) == 0
        library = _serial(StudySettings(sigma2=(5e-5,), runs=2, iterations=1, theta0=theta0)).runs
        pd.testing.assert_frame_equal(pd.read_csv(out), library, check_exact=True)
    # one Gauss–Newton step from different starts ends at different points
    first, default = (pd.read_csv(tmp_path / f"runs-{k}.csv") for k in (False, True))
    assert not np.array_equal(first[list(TRUTH)].to_numpy(), default[list(TRUTH)].to_numpy())


def test_factors_of_another_controller_are_refused():
    base = ExperimentSettings(controller=TF((0.5,), (1.0,), "C"))
    with pytest.raises(HansenError, match="controller"):
        _serial(StudySettings(base=base, factors=coprime_factors(), sigma2=(0.0,), runs=2))


@pytest.mark.parametrize("chunksize", [-1, 2.5], ids=["negative", "fractional"])
def test_invalid_chunksize_is_refused(chunksize):
    with pytest.raises(HansenError, match="`chunksize`"):
        _serial(StudySettings(runs=2), chunksize=chunksize)


def test_repeated_noise_levels_do_not_pool_realizations():
    result = _serial(StudySettings(sigma2=(5e-6, 5e-6), runs=2))
    assert (result.summary["n"] == 2).all(), result.summary["n"].tolist()


# --------------------------------------------------------------------------- progress


def test_progress_is_reported_up_to_the_total():
    calls: list[tuple[int, int]] = []
    settings = StudySettings(sigma2=(0.0, 5e-6), runs=4, methods=("direct",))
    _serial(settings, progress=lambda done, total: calls.append((done, total)), chunksize=3)
    done = [d for d, _ in calls]
    assert {t for _, t in calls} == {8}          # 2 levels × 4 runs
    assert len(calls) == 3                       # chunks of 3, 3 and 2 realizations
    assert done == sorted(done) and len(set(done)) == 3 and done[-1] == 8


# --------------------------------------------------------------------------- command line


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hansen_core", "study", *args], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)


CLI_STUDY = ("--sigma2", "5e-6", "5e-5", "--runs", "3", "--jobs", "1")


def test_cli_json_prints_the_summary():
    proc = _cli(*CLI_STUDY, "--json")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1
    records = json.loads(proc.stdout)["summary"]
    assert len(records) == 2 * 3                 # levels × parameters, one method
    for rec in records:
        assert {"method", "sigma2", "param", "mean", "std", "bias", "rmse"} <= rec.keys()
    assert {(r["method"], r["sigma2"], r["param"]) for r in records} == {
        ("hansen-exact", s, p) for s in (5e-6, 5e-5) for p in TRUTH}
    # the same numbers as the library's study with the CLI's defaults
    library = _serial(StudySettings(sigma2=(5e-6, 5e-5), runs=3)).summary
    for rec, (_, row) in zip(records, library.iterrows()):
        assert [rec[k] for k in ("mean", "std", "bias", "rmse")] == \
               [row[k] for k in ("mean", "std", "bias", "rmse")]


def test_cli_out_writes_one_row_per_run(tmp_path):
    out = tmp_path / "runs.csv"
    proc = _cli(*CLI_STUDY, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    table = pd.read_csv(out)
    library = _serial(StudySettings(sigma2=(5e-6, 5e-5), runs=3)).runs
    assert len(table) == 2 * 3                   # levels × runs, one method
    pd.testing.assert_frame_equal(table, library, check_exact=True)


@pytest.mark.parametrize("args, message", [
    (("--methods", "foo"), "argument --methods: invalid choice: 'foo'"),
    (("--sigma2", "-1"), "`sigma2` must be >= 0, got -1"),
], ids=["unknown-method", "negative-sigma2"])
def test_cli_bad_input_exits_2_with_one_error_line(args, message):
    proc = _cli("--runs", "3", "--jobs", "1", "--json", *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
    assert message in lines[0]
    assert proc.stdout == ""


def test_the_direct_method_is_refused_on_an_open_loop_unstable_plant_with_its_reason():
    # The integrating plant 0.5/(z − 1) ∘ backlash(0.1) under C = 0.8, K realizations at
    # SMALL and PAPER. The direct method is refused with its reason; the Hansen scheme
    # identifies the plant with the statistics the white-noise tests above derive: its
    # estimates are unbiased at SMALL within the Student-t limit (bias O(σ²) against a
    # standard error s/√K of order σ; family: 3 parameters), and their std scales with σ,
    # 10 × from SMALL to PAPER, within the F limit (family: 3 parameters).
    truth = {"a": -1.0, "b": 0.5, "w": 0.1}
    base = ExperimentSettings(plant=Plant.first_order(*truth.values()),
                              controller=TF((0.8,), (1.0,), "C"))
    settings = StudySettings(base=base, sigma2=(SMALL, PAPER), runs=K, methods=("hansen-exact", "direct"),
                             nominal=TF((0.4,), (1.0, -1.0), "P0"))
    result = run_study(settings, ThreadPoolExecutor(1))
    direct = result.runs[result.runs["method"] == "direct"]
    assert direct["status"].str.startswith("refused: the plant is open-loop unstable").all()
    assert "needs a stable model; the Hansen scheme does not" in direct["status"].iloc[0]
    assert not direct["success"].any() and direct["a"].isna().all()
    hansen = result.runs[result.runs["method"] == "hansen-exact"]
    assert hansen["success"].all()
    q = float(np.sqrt(stats.f.ppf(1.0 - ALPHA / (2 * len(truth)), K - 1, K - 1)))
    for param, true in truth.items():
        small, paper = (hansen.loc[hansen["sigma2"] == s2, param].to_numpy(float) for s2 in (SMALL, PAPER))
        t = (small.mean() - true) / (small.std(ddof=1) / np.sqrt(K))
        assert abs(t) <= _t_limit(len(truth)), (param, t)
        assert 10.0 / q <= paper.std(ddof=1) / small.std(ddof=1) <= 10.0 * q, param


def test_a_study_uses_the_identification_options():
    settings = StudySettings(sigma2=(5e-6,), runs=2, fixed=("w",), theta0=(0.1, 0.4, 0.1), step=0.5,
                             data_filter=TF((1.0,), (1.0, -0.5), "L"))
    result = run_study(settings, ThreadPoolExecutor(1))
    assert (result.runs["w"] == 0.1).all()  # held at θ0
    with pytest.raises(ValueError, match="fixed"):
        StudySettings(fixed=("x",))


class _FirstChunks(ThreadPoolExecutor):
    """A serial executor that runs only the first ``keep`` chunks submitted to it and cancels
    the rest, as a Stop does: what a study cut short holds."""

    def __init__(self, keep: int) -> None:
        super().__init__(1)
        self.keep, self.tasks = keep, []

    def submit(self, fn, /, *args, **kwargs):
        self.tasks.append(args[1])
        future = super().submit(fn, *args, **kwargs)
        if len(self.tasks) > self.keep:
            future.cancel()
        return future


def test_a_study_cut_short_holds_runs_of_every_level_and_orders_them_as_a_whole_one():
    settings = StudySettings(sigma2=(5e-6, 5e-5, 5e-4), runs=6, methods=("hansen-exact",),
                             base=ExperimentSettings(n=300))
    pool = _FirstChunks(keep=2)
    with pytest.raises(CancelledError):  # the cancelled chunks: run_study cannot finish
        run_study(settings, pool, chunksize=3)
    pool.shutdown()
    # realization by realization across the levels: run k at every level before run k + 1
    assert pool.tasks[0] == [(0, 0, pool.tasks[0][0][2]), (1, 0, pool.tasks[0][0][2]),
                             (2, 0, pool.tasks[0][0][2])]
    kept = [task for chunk in pool.tasks[:2] for task in chunk]
    assert sorted({lv for lv, _, _ in kept}) == [0, 1, 2] and sorted({k for _, k, _ in kept}) == [0, 1]

    from hansen_core.study import _chunk, study_result
    rows = [row for chunk in reversed(pool.tasks[:2]) for row in _chunk(settings, chunk)]
    part = study_result(settings, rows)  # rows in any order
    assert list(part.runs["sigma2"]) == [5e-6, 5e-6, 5e-5, 5e-5, 5e-4, 5e-4]
    assert list(part.runs["run"]) == [0, 1] * 3
    assert len(part.summary) == 3 * 3 and set(part.summary["n"]) == {2} and part.settings.runs == 6
    with ThreadPoolExecutor(1) as serial:
        whole = run_study(settings, serial)
    pd.testing.assert_frame_equal(part.runs, whole.runs[whole.runs["run"] < 2].reset_index(drop=True))
    with pytest.raises(HansenError, match="rows must hold at least one realization"):
        study_result(settings, [])
    with pytest.raises(HansenError, match="rows must be from this study.*sigma2 = 0.1"):
        study_result(settings, [{**rows[0], "sigma2": 0.1}])


# --------------------------------------------------------------------------- cost and scripts


def test_a_realizations_cost_is_this_threads_cpu_time_scaled_to_n(monkeypatch):
    """realization_seconds runs one realization at N = min(N, MEASURE_N) and scales by N; its
    clock is time.thread_time (a sleep, which costs no CPU, adds nothing)."""
    import hansen_core.study as study
    seen = {}

    def one(settings, level, run, seed):
        seen.setdefault("first n", settings.base.n)  # the untimed call that loads the sample loops
        seen["n"], seen["sigma2"], seen["runs"] = settings.base.n, settings.sigma2, settings.runs
        time.sleep(0.2)  # wall time, no CPU

    monkeypatch.setattr(study, "_one", one)
    big = StudySettings(base=ExperimentSettings(n=40_000), sigma2=(5e-6, 5e-4), runs=7)
    cost = study.realization_seconds(big)
    assert seen == {"first n": 100, "n": study.MEASURE_N, "sigma2": (5e-4,), "runs": 1}
    assert cost < 0.2 * 40_000 / study.MEASURE_N / 4  # the sleep is not counted
    seen.clear()
    real = study.realization_seconds(StudySettings(base=ExperimentSettings(n=60), runs=3))
    assert seen["first n"] == seen["n"] == 60 and real >= 0.0


def test_study_seconds_scale_with_k_and_the_levels(monkeypatch):
    import hansen_core.study as study
    monkeypatch.setattr(study, "realization_seconds", lambda settings: 0.5)
    assert study.study_seconds(StudySettings(sigma2=(5e-6, 5e-5, 5e-4), runs=10)) == 15.0


SCRIPT_STUDIES = {
    "Monte Carlo": StudySettings(base=ExperimentSettings(n=300, controller_nonlinearity=("saturation", 0.05),
                                                         noise=TF((1.0, 0.0), (1.0, -0.5))),
                                 sigma2=(5e-6, 5e-5), runs=2, methods=("hansen-exact", "direct"), seed=3,
                                 factors=None),
    "linear C": StudySettings(base=ExperimentSettings(n=300), sigma2=(5e-6,), runs=2, methods=("hansen-paper",),
                              theta0=(0.15, 0.45, 0.05), iterations=20, fixed=("w",)),
}


def test_a_study_script_runs_the_very_studies_and_writes_their_rows(tmp_path):
    """The script the dashboard offers for a study too long for its server: run as a program,
    it writes the same rows as run_study on the same settings, one file per study."""
    from hansen_core.study import study_script
    script = tmp_path / "study.py"
    script.write_text(study_script(list(SCRIPT_STUDIES.items())))
    proc = subprocess.run([sys.executable, str(script), "--jobs", "1", "--out", str(tmp_path / "runs.csv")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**__import__("os").environ, "PYTHONPATH": str(REPO_ROOT)})
    assert proc.returncode == 0, proc.stderr
    for label, settings in SCRIPT_STUDIES.items():
        slug = "-".join(label.lower().split())
        got = pd.read_csv(tmp_path / f"runs_{slug}.csv")
        want = run_study(settings, ThreadPoolExecutor(1)).runs
        assert len(got) == len(want)
        for name in settings.structure.param_names:
            np.testing.assert_allclose(got[name].to_numpy(), want[name].to_numpy(), rtol=1e-12)
    bad = subprocess.run([sys.executable, str(script), "--jobs", "-3"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60, env={**__import__("os").environ, "PYTHONPATH": str(REPO_ROOT)})
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--jobs" in bad.stderr


def test_a_setting_that_does_not_read_back_is_refused_not_scripted():
    from hansen_core.study import study_script

    class Odd(TF):
        def __repr__(self):
            return "TransferFunction(num=(2.0,), den=(1.0,), name='L')"  # not what it is

    settings = StudySettings(runs=2, data_filter=Odd((1.0,), (1.0,), "L"))
    with pytest.raises(HansenError, match="cannot be written as a script"):
        study_script([("odd", settings)])
