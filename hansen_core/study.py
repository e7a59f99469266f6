"""Monte Carlo studies: accuracy against noise level, gradient variants, and the direct method.

A study runs K realizations (independent seeds spawned from one
:class:`numpy.random.SeedSequence`) for each noise level σ² and identifies every
data set with each estimator:

``hansen-exact``   the Hansen scheme with exact sensitivities (5.5)-(5.6);
``hansen-paper``   the Hansen scheme with the paper's memoryless gradient (6.11);
``direct``         the direct method: P(θ) fitted to (u, y) by output error, ignoring
                   the feedback (biased when the noise is coloured under feedback).

Realization k uses the same reference and the same standard-normal noise sequence at
every σ² (common random numbers), so differences between levels and methods are not
blurred by different draws. Work is spread over any :class:`concurrent.futures.Executor`
(default: a process pool on the local cores); a Dask cluster's
``Client(...).get_executor()`` works the same way.
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from . import _validate
from .errors import HansenError
from .experiment import ExperimentSettings, simulate
from .factors import PAPER_NOMINAL, CoprimeFactors, coprime_factors
from .lti import TransferFunction, as_tf
from .model import ModelStructure, Plant
from .estimators import ESTIMATORS, METHODS
from .identify import fit

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

__all__ = ["METHODS", "StudySettings", "StudyResult", "run_study", "study_result", "sigma2_for_snr",
           "summarize", "direct_refusal"]


@dataclass(frozen=True)
class StudySettings:
    """What a Monte Carlo study runs.

    Parameters
    ----------
    base : ExperimentSettings
        The experiment; its ``sigma2`` and ``seed`` are replaced per run.
    sigma2 : sequence of float
        Noise variances σ² to sweep (use :func:`sigma2_for_snr` for SNR levels in dB).
    runs : int
        Realizations K per level.
    methods : sequence of str
        Any of :data:`METHODS`.
    nominal : TransferFunction
        P0 for the coprime factors (with the experiment's controller).
    structure : ModelStructure
        The model P(θ); default the paper's (6.10).
    theta0 : sequence of float, optional
        Initial θ of every run; None (the default): ``structure.default_theta0()``, the
        paper's (6.12) for its model. Stored resolved, as a tuple.
    seed : int
        Entropy of the root SeedSequence.
    iterations, step, tol, ftol, gtol, fixed : Gauss–Newton options
        (:func:`~hansen_core.optimizer.gauss_newton`).
    data_filter : TransferFunction, optional
        The data filter L of (5.7) for every run.
    factors : CoprimeFactors, optional
        Explicit factors for every run (their controller must be the experiment's);
        default: computed from the experiment's controller and ``nominal``.
    """

    base: ExperimentSettings = field(default_factory=ExperimentSettings)
    sigma2: tuple[float, ...] = (5e-6,)
    runs: int = 20
    methods: tuple[str, ...] = ("hansen-exact",)
    nominal: TransferFunction = PAPER_NOMINAL
    structure: ModelStructure = field(default_factory=ModelStructure)
    theta0: tuple[float, ...] | None = None
    seed: int = 0
    iterations: int = 50
    tol: float = 1e-9
    factors: CoprimeFactors | None = None
    step: float = 1.0
    ftol: float = 1e-8
    gtol: float = 1e-8
    fixed: tuple[str, ...] = ()
    data_filter: TransferFunction | None = None

    def __post_init__(self) -> None:
        levels = tuple(dict.fromkeys(_validate.real("sigma2", s, lo=0.0)
                                     for s in np.atleast_1d(self.sigma2)))
        if not levels:
            raise HansenError("`sigma2` needs at least one noise level")
        object.__setattr__(self, "sigma2", levels)
        object.__setattr__(self, "runs", _validate.integer("runs", self.runs, lo=1, hi=1_000_000))
        methods = tuple(self.methods) if not isinstance(self.methods, str) else (self.methods,)
        if not methods:
            raise HansenError("`methods` needs at least one of " + ", ".join(ESTIMATORS))
        for m in methods:
            _validate.choice("methods", m, tuple(ESTIMATORS))
        object.__setattr__(self, "methods", tuple(dict.fromkeys(methods)))
        object.__setattr__(self, "nominal", as_tf(self.nominal, "P0").renamed("P0"))
        theta0 = self.structure.default_theta0() if self.theta0 is None else self.theta0
        object.__setattr__(self, "theta0", tuple(self.structure.theta(theta0, "theta0")))
        object.__setattr__(self, "seed", _validate.integer("seed", self.seed, lo=0))
        object.__setattr__(self, "step", _validate.real("step", self.step, lo=0.0, hi=1.0, lo_open=True))
        object.__setattr__(self, "ftol", _validate.real("ftol", self.ftol, lo=0.0))
        object.__setattr__(self, "gtol", _validate.real("gtol", self.gtol, lo=0.0))
        fixed = (self.fixed,) if isinstance(self.fixed, str) else tuple(self.fixed)
        unknown = [n for n in fixed if n not in self.structure.param_names]
        if unknown:
            raise HansenError(f"`fixed` names unknown parameter(s) {', '.join(unknown)}; the parameters "
                              f"are {', '.join(self.structure.param_names)}")
        object.__setattr__(self, "fixed", fixed)
        if self.factors is None:
            coprime_factors(self.base.controller, self.nominal)  # refuse an unstabilizing pair now
        else:
            if not self.factors.controller.same_response(self.base.controller):
                raise HansenError(
                    f"`factors` belong to C = {self.factors.controller}, but the experiment's controller "
                    f"is C = {self.base.controller}; the scheme needs the factors of the controller "
                    "that ran the loop")
            if self.factors.controller_nonlinearity != self.base.controller_nonlinearity:
                raise HansenError(
                    f"`factors` belong to C = {self.factors.control_law}, but the experiment's "
                    f"controller is C = {self.base.control_law}; the scheme needs the factors of the "
                    "controller that ran the loop, its nonlinearity included")


@dataclass(frozen=True)
class StudyResult:
    """One row per run (``runs``) and bias/std/RMSE per method, level and parameter (``summary``).

    ``truth`` holds the true values of the model parameters the plant shares with the model.
    """

    settings: StudySettings
    runs: pd.DataFrame
    summary: pd.DataFrame
    truth: dict[str, float] = field(default_factory=dict)


def sigma2_for_snr(base: ExperimentSettings, snr_db: Sequence[float] | float) -> tuple[float, ...]:
    """Noise variances that give the requested SNRs (dB) for the experiment ``base``.

    The signal power is that of the noise-free output and ``var v = σ² Σ h_k²``.
    :attr:`ExperimentData.snr_db` measures ``y − v`` of the noisy loop instead, in which
    C feeds the noise back into u; the two agree within 0.3 dB from 10 dB up and drift
    apart below (about 1 dB at 0 dB).
    """
    clean = simulate(replace(base, sigma2=0.0))
    power = float(np.mean(clean.y ** 2))
    gain = float(np.sum(base.noise.impulse(4096) ** 2))
    return tuple(power / (gain * 10 ** (_validate.real("snr_db", s) / 10))
                 for s in np.atleast_1d(snr_db))


def _run_seeds(settings: StudySettings) -> list[int]:
    children = np.random.SeedSequence(settings.seed).spawn(settings.runs)
    return [int(c.generate_state(1, np.uint32)[0]) for c in children]


def _one(settings: StudySettings, level: int, run: int, seed: int) -> list[dict[str, Any]]:
    """Simulate one realization at one noise level and identify it with every method."""
    sigma2 = settings.sigma2[level]
    exp = replace(settings.base, sigma2=sigma2, seed=seed)
    data = simulate(exp)
    factors = settings.factors or _factors(exp, settings.nominal)
    rows = []
    for method in settings.methods:
        refusal = ESTIMATORS[method].refusal(settings.base.plant)
        try:
            if refusal:
                raise HansenError(refusal)
            res = fit(data, method, factors=factors, structure=settings.structure,
                      theta0=settings.theta0, data_filter=settings.data_filter,
                      iterations=settings.iterations, step=settings.step, tol=settings.tol,
                      ftol=settings.ftol, gtol=settings.gtol, fixed=settings.fixed, check=False).result
            est, cost, n_iter, status, ok = res.theta, res.cost, res.n_iter, res.status, res.success
        except HansenError as exc:  # e.g. θ0 gives an unstable model loop for this method
            est = np.full(settings.structure.n_params, np.nan)
            cost, n_iter, status, ok = np.nan, 0, f"{'refused' if refusal else 'error'}: {exc}", False
        row = {"method": method, "sigma2": sigma2, "snr_db": data.snr_db, "run": run, "seed": seed,
               "controller": f"C = {exp.control_law}"}
        row.update(zip(settings.structure.param_names, map(float, est)))
        row.update(cost=cost, n_iter=n_iter, status=status, success=ok)
        rows.append(row)
    return rows


def _factors(exp: ExperimentSettings, nominal) -> CoprimeFactors:
    """The factors of the experiment's controller (its nonlinearity φ_c on U_l) and P0."""
    factors = coprime_factors(exp.controller, nominal)
    if exp.controller_nonlinearity is not None:
        factors = factors.with_controller_nonlinearity(*exp.controller_nonlinearity)
    return factors


def direct_refusal(plant: Plant) -> str | None:
    """Why the direct method cannot identify ``plant``, or None (its record's
    :meth:`~hansen_core.estimators.Estimator.refusal`; kept for earlier callers)."""
    return ESTIMATORS["direct"].refusal(plant)


def _chunk(settings: StudySettings, tasks: list[tuple[int, int, int]]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for level, run, seed in tasks:
        out.extend(_one(settings, level, run, seed))
    return out


def summarize(runs: pd.DataFrame, truth: dict[str, float]) -> pd.DataFrame:
    """Bias, standard deviation and RMSE of each parameter per method and noise level.

    Runs that ended in an error (no estimate) are left out and counted in ``n_failed``.
    """
    import pandas as pd  # imported on use (hansen_core._jit)
    rows = []
    for (method, sigma2), g in runs.groupby(["method", "sigma2"], sort=False):
        for param, true in truth.items():
            est = g[param].to_numpy(dtype=float)
            est = est[np.isfinite(est)]
            err = est - true
            rows.append({
                "method": method, "sigma2": sigma2, "snr_db": float(g["snr_db"].mean()),
                "param": param, "true": true,
                "mean": float(np.mean(est)) if est.size else np.nan,
                "std": float(np.std(est, ddof=1)) if est.size > 1 else np.nan,
                "bias": float(np.mean(err)) if est.size else np.nan,
                "rmse": float(np.sqrt(np.mean(err ** 2))) if est.size else np.nan,
                "n": int(est.size), "n_converged": int(g["success"].sum()),
                "n_failed": int(len(g) - est.size),
            })
    return pd.DataFrame(rows)


def run_study(settings: StudySettings, executor: Executor | None = None, *,
              progress: Callable[[int, int], Any] | None = None, chunksize: int | None = None,
              window: int | None = None, poll: float | None = None) -> StudyResult:
    """Run a Monte Carlo study (see the module docstring).

    Parameters
    ----------
    settings : StudySettings
    executor : concurrent.futures.Executor, optional
        Where the runs go. ``None``: a process pool on the local cores, created and shut
        down here. Pass e.g. ``ThreadPoolExecutor(1)`` for serial runs in-process, or a
        Dask ``Client(...).get_executor()`` for a cluster.
    progress : callable(done, total), optional
        Called after each finished chunk of realizations (and every ``poll`` seconds).
    chunksize : int, optional
        Realizations per task (default: about 4 tasks per worker).
    window : int, optional
        At most this many tasks handed to ``executor`` and not finished at a time; the next
        is handed over as one finishes. ``None`` (the default): all at once. On an executor
        that several studies share (the dashboard's pool, first in, first out) a window lets
        the studies take turns: with all of one study's tasks queued first, a second study
        waited for the whole of the first before its first realization.
    poll : float, optional
        Also call ``progress`` (with the same count) every ``poll`` seconds while no chunk
        finishes. ``None`` (the default): only after a chunk. A Streamlit script notices a
        Stop, or a user who left, only when it next calls Streamlit: without a poll it waited
        for one of its chunks, which on a shared pool took up to minutes
        (``benchmarks/classroom.py``).

    Returns
    -------
    StudyResult
        Rows are ordered by noise level, run and method whatever order the executor
        finishes in, so serial and parallel studies give identical tables.
    """
    if chunksize is not None:
        chunksize = _validate.integer("chunksize", chunksize, lo=1)
    if window is not None:
        window = _validate.integer("window", window, lo=1)
    if poll is not None:
        poll = _validate.real("poll", poll, lo=0.0, lo_open=True)
    seeds = _run_seeds(settings)
    # Realization by realization across the levels (run k at every level, then run k + 1),
    # so that a study cut short (a Stop in the dashboard) holds about as many runs of each
    # level, not all of the first levels and none of the last.
    tasks = [(lv, k, seeds[k]) for k in range(settings.runs) for lv in range(len(settings.sigma2))]
    own = executor is None
    workers = os.cpu_count() or 1
    if own:
        executor = ProcessPoolExecutor(max_workers=workers)
    size = chunksize or max(1, min(64, len(tasks) // (4 * workers) or 1))
    chunks = [tasks[i:i + size] for i in range(0, len(tasks), size)]
    results: list[list[dict[str, Any]] | None] = [None] * len(chunks)
    futures: dict[Any, int] = {}
    todo = iter(range(len(chunks)))

    def hand_over(count: int) -> set:
        """Submit the next ``count`` chunks; their futures."""
        submitted = {executor.submit(_chunk, settings, chunks[i]): i
                     for i in itertools.islice(todo, max(count, 0))}
        futures.update(submitted)
        return set(submitted)

    try:
        done, running = 0, hand_over(window or len(chunks))
        while running:
            finished, running = wait(running, timeout=poll, return_when=FIRST_COMPLETED)
            if not finished and progress is not None:
                progress(done, len(tasks))  # a poll: nothing finished for ``poll`` seconds
            for fut in sorted(finished, key=futures.__getitem__):
                results[futures[fut]] = fut.result()
                done += len(chunks[futures[fut]])
                if progress is not None:
                    progress(done, len(tasks))
            running |= hand_over((window or 0) - len(running))
    except BaseException:
        # Interrupted (e.g. a dashboard user left the page) or failed: do not leave the
        # remaining chunks queued on a shared executor.
        for fut in futures:
            fut.cancel()
        raise
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
    return study_result(settings, [row for chunk in results for row in chunk])  # type: ignore[union-attr]


def study_result(settings: StudySettings, rows: Sequence[dict[str, Any]]) -> StudyResult:
    """The study of ``settings`` from its rows, ordered and summarized.

    Parameters
    ----------
    settings : StudySettings
        The study the rows are from. A part of it (a study stopped early) keeps the planned
        settings: ``settings.runs`` is the K that was asked for.
    rows : sequence of dict
        One row per realization and estimator, as :func:`run_study`'s tasks return them, in
        any order: all of them or a part.

    Returns
    -------
    StudyResult
        Rows ordered by noise level, run and method (as :func:`run_study` returns them),
        summarized per level and method (:func:`summarize`).
    """
    import pandas as pd  # imported on use (hansen_core._jit)
    if not rows:
        raise HansenError("rows must hold at least one realization's rows, got none")
    runs = pd.DataFrame(list(rows))
    # the sort keys; a row of another study has none (NaN)
    runs["_level"] = runs["sigma2"].map({s: i for i, s in enumerate(settings.sigma2)})
    runs["_m"] = runs["method"].map({m: i for i, m in enumerate(settings.methods)})
    foreign = np.flatnonzero((runs["_level"].isna() | runs["_m"].isna()).to_numpy())
    if foreign.size:
        row = runs.iloc[foreign[0]]
        raise HansenError(f"rows must be from this study (σ² in {settings.sigma2}, method in "
                          f"{settings.methods}), got sigma2 = {row['sigma2']}, method = {row['method']!r}")
    runs = runs.sort_values(["_level", "run", "_m"], kind="stable").drop(columns=["_level", "_m"])
    runs = runs.reset_index(drop=True)
    truth = settings.base.true_theta(settings.structure)
    return StudyResult(settings, runs, summarize(runs, truth), truth)


# --------------------------------------------------------------------------- cost and scripts

#: Samples of the realization :func:`realization_seconds` times (its cost is scaled to N from it).
MEASURE_N = 5000


def realization_seconds(settings: StudySettings, n_max: int = MEASURE_N) -> float:
    """Seconds of one core's work for one realization of ``settings`` (simulation and every
    estimator), measured by running one.

    It is run at the largest noise level (where the estimators iterate most) with
    N = min(N, ``n_max``) samples and scaled to N in proportion (the sample loops are linear in
    N), after an untimed realization of 100 samples that loads the compiled sample loops. The
    clock is this thread's CPU time (:func:`time.thread_time`): what the work costs,
    whatever else the machine runs meanwhile. A wall-clock measurement on a loaded server gave
    two estimates of the same study three times apart (895 s and 2670 s, issue 24).
    """
    import time  # imported on use (hansen_core._jit)
    n = min(settings.base.n, n_max)
    one = replace(settings, base=replace(settings.base, n=n), sigma2=(max(settings.sigma2),), runs=1)
    seed = _run_seeds(one)[0]
    # untimed, a few samples: the sample loops this study needs are compiled (or loaded from
    # numba's cache) by this first call, which took ten times the realization itself
    _one(replace(one, base=replace(one.base, n=min(n, 100))), 0, 0, seed)
    start = time.thread_time()
    _one(one, 0, 0, seed)
    return (time.thread_time() - start) * settings.base.n / n


def study_seconds(settings: StudySettings) -> float:
    """Seconds of one core's work for the whole study: :func:`realization_seconds` times K times
    the levels."""
    return realization_seconds(settings) * settings.runs * len(settings.sigma2)


#: What a study script needs to rebuild its settings from their ``repr``.
_SCRIPT_IMPORTS = ("import numpy as np\n"
                   "from hansen_core import (CoprimeFactors, ExperimentSettings, ModelStructure, Plant, "
                   "StudySettings,\n                         TransferFunction)\n")


def _rebuilt(text: str) -> Any:
    names: dict[str, Any] = {}
    exec(_SCRIPT_IMPORTS, names)  # noqa: S102 - our own fixed imports
    return eval(text, names)  # noqa: S307 - the repr this module just wrote


def study_script(studies: Sequence[tuple[str, StudySettings]]) -> str:
    """A Python script that runs ``studies`` (label, settings) exactly as given, on the local
    cores or a Dask cluster (``--scheduler``), with the command line's output
    (:func:`hansen_core.cli.run_studies_main`).

    The settings are written as their ``repr`` and checked here to read back equal, so the
    script runs the very study (the same seeds: the same table).

    Raises
    ------
    HansenError
        If a setting has no ``repr`` that reads back equal (none of the dashboard's does).
    """
    lines = []
    for label, settings in studies:
        text = repr(settings)
        if _rebuilt(text) != settings:
            raise HansenError(f"the study {label!r} cannot be written as a script: its settings do not "
                              "read back from their repr")
        lines.append(f"    {label!r}: {text},\n")
    labels = ", ".join(label for label, _ in studies)
    return (f'"""Monte Carlo studies of the Hansen scheme dashboard: {labels}.\n\n'
            "Run them on every core of this machine:  python study.py\n"
            "on a Dask cluster:                      python study.py --scheduler tcp://HOST:8786\n"
            "one row per run to CSV files:           python study.py --out runs.csv\n"
            "(python study.py --help lists the options.) Needs hansen_core importable.\n"
            '"""\n\n' + _SCRIPT_IMPORTS + "\nfrom hansen_core.cli import run_studies_main\n\n"
            "STUDIES = {\n" + "".join(lines) + "}\n\n"
            'if __name__ == "__main__":\n    raise SystemExit(run_studies_main(STUDIES))\n')
