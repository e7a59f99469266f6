"""Running Monte Carlo studies from the dashboard: a shared process pool, live progress and a
Stop button.

A page runs its studies with :func:`run_studies`, which shows a progress bar and a Stop
button while they run, and calls :func:`stopped` once per run, before that. Pressing Stop
makes the browser ask for a rerun. With Streamlit's fast reruns (the default) the server
then asks the running script to stop, which it does at its next Streamlit call, and at
once starts a new run in another thread, whose first act is the button's callback. So
the callback does the stopping (:class:`_Studies`): it cancels the chunks still queued,
waits for the stopped run to leave :func:`run_studies` (at its next progress report: a
chunk finished, or :data:`POLL_S` later; :data:`STOP_WAIT_S` at the most), and
keeps what was finished: the studies done, whole, and the realizations of the one under
way. The new run's :func:`stopped` hands them to the page with a note that counts them
("stopped after k of K realizations"). A rerun for any other reason (another widget,
leaving the page) drops the studies as before, and the pool stays usable throughout.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import weakref
from concurrent.futures import CancelledError, Executor, Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pandas as pd
import streamlit as st

from hansen_core import ESTIMATORS, METHOD_LABELS, HansenError, StudyResult, StudySettings, run_study
from hansen_core.study import realization_seconds, study_result, study_script

from .pool import default_workers, start_pool

__all__ = ["StudyInterrupted", "StoppedStudies", "CHUNK_REALIZATIONS", "STOP_WAIT_S", "POLL_S", "pool",
           "retire_pool",
           "run_studies",
           "stopped", "partial_result", "stop_note", "level_labels", "summary_table", "SUMMARY_FORMAT",
           "bias_table", "largest_bias"]

#: Pools in which a worker died: never handed out again (see :func:`pool`).
_broken: weakref.WeakSet = weakref.WeakSet()

#: Realizations (one seed at one noise level) per task sent to the pool. Small, so that the
#: progress bar moves often, a Stop is honoured within a few realizations, and the tasks a
#: Stop cannot cancel (running, or already queued by loky) keep the pool busy only briefly.
CHUNK_REALIZATIONS = 4
#: Seconds the Stop button's callback waits for the stopped run to let go of its studies
#: (the chunks under way finish in that time at the paper's N); then it takes what was
#: finished by then, so that the wait does not grow with N (issue 24). A chunk still running
#: when it gives up ends in its worker and is not shown. The whole Stop, click to partial
#: result in Chromium, measured 2.1 s (Monte Carlo) and 4.3 s (Compare); beyond this wait it
#: is the page's rerun and the drawing of what was kept.
STOP_WAIT_S = 0.1
#: Seconds between a running study's progress reports while none of its chunks finishes
#: (``run_study``'s ``poll``): its script notices a user who left, or a rerun, only at such a
#: call. Waiting for a chunk instead, on a pool shared with two other studies under load, a
#: stopped run held its thread for minutes (``benchmarks/classroom.py``).
POLL_S = 0.25


class StudyInterrupted(HansenError):
    """A study lost a worker process; the pages show it like any other error (one line)."""


def _usable(executor: Executor) -> bool:
    """Not retired, and (where loky says so) not broken by a worker that died while idle."""
    flags = getattr(executor, "_flags", None)
    return executor not in _broken and getattr(flags, "broken", None) is None


def _shut_down(executor: Executor) -> None:
    executor.shutdown(wait=False, kill_workers=True)


_pool_lock = threading.Lock()
_pool: list[Executor] = []  # the server's pool, once started


def pool() -> Executor:
    """One process pool per server, shared by all sessions (:func:`hansen_app.pool.start_pool`:
    its workers hold none of the server's sockets and die with it).

    It is held by this module, not by ``st.cache_resource``: any browser can ask the server
    to clear Streamlit's caches (the "Clear cache" menu item), and a cached pool was then
    shut down with ``kill_workers=True`` under the other sessions' running studies, which
    showed loky's ShutdownExecutorError. Nothing a client sends reaches this pool.

    A pool that lost a worker is retired by :func:`run_studies`; the next call starts a
    new one. Only that pool is retired, so a session whose study ran on an older broken
    pool never retires the new pool of another session.
    """
    with _pool_lock:
        if not _pool or not _usable(_pool[0]):
            if _pool:
                _shut_down(_pool.pop())
            with st.spinner("Starting worker processes …"):
                _pool.append(start_pool())
        return _pool[0]


def retire_pool() -> None:
    """Shut the server's pool down (tests; a server's pool otherwise lives as long as it)."""
    with _pool_lock:
        while _pool:
            _shut_down(_pool.pop())


class _Recording(Executor):
    """An executor that hands every task to ``inner`` and keeps the futures in submission
    order, so the chunks finished when a study is stopped can still be read."""

    def __init__(self, inner: Executor) -> None:
        self.inner = inner
        self.futures: list[Future] = []

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future = self.inner.submit(fn, *args, **kwargs)
        self.futures.append(future)
        return future

    def cancel_pending(self) -> None:
        for future in list(self.futures):
            future.cancel()  # False, and no effect, for a chunk that is running or done

    def finished_rows(self) -> list[dict[str, Any]]:
        """The rows of every chunk that has finished without an error, in submission order."""
        return [row for f in list(self.futures)
                if f.done() and not f.cancelled() and f.exception() is None for row in f.result()]


def _chunksize(settings: StudySettings) -> int:
    """:data:`CHUNK_REALIZATIONS`, or fewer so that each core gets about four tasks (the
    library's rule for its default)."""
    total = settings.runs * len(settings.sigma2)
    return max(1, min(CHUNK_REALIZATIONS, total // (4 * _workers())))


def partial_result(settings: StudySettings, rows: Sequence[dict[str, Any]]) -> StudyResult | None:
    """The study of ``settings`` restricted to the finished realizations ``rows`` (rows of
    :attr:`StudyResult.runs`, in any order), ordered and summarized as a whole study is
    (:func:`hansen_core.study.study_result`); None without rows.

    Its ``settings`` are the planned ones: ``settings.runs`` is the K that was asked for.
    """
    return study_result(settings, rows) if rows else None


def _realizations(result: StudyResult | None, settings: StudySettings) -> list[int]:
    """Finished realizations per noise level of ``settings`` (one realization: one seed at
    one level, identified by every estimator)."""
    if result is None:
        return [0] * len(settings.sigma2)
    per = result.runs.groupby("sigma2")["run"].nunique()
    return [int(per.get(s, 0)) for s in settings.sigma2]


def stop_note(label: str, settings: StudySettings, result: StudyResult | None) -> str:
    """What a stopped study shows: "<label>: stopped after k of K realizations", k counted
    from ``result`` (the finished realizations), K = realizations per level × levels, and
    per level when there are several."""
    done = _realizations(result, settings)
    total = settings.runs * len(settings.sigma2)
    if not sum(done):
        return f"**{label}: stopped before any of its {total} realizations had finished**; nothing to show."
    text = f"**{label}: stopped after {sum(done)} of {total} realizations**"
    if len(done) > 1:
        text += " (" + ", ".join(f"σ² = {s:.1e}: {k} of {settings.runs}"
                                 for s, k in zip(settings.sigma2, done)) + ")"
    return text + ". The figures, tables and CSV files below hold only these."


@dataclass(frozen=True)
class StoppedStudies:
    """Studies ended by their Stop button.

    ``results`` holds, by label, the studies that had finished, whole, and the one under way
    with the realizations it had finished (:func:`partial_result`; left out when none had).
    ``notes`` says, by label, for every study that did not finish, what is shown of it.
    """

    results: dict[str, StudyResult] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)


class _Studies:
    """The studies of one :func:`run_studies` call as far as they got, shared by the script
    run that runs them and the run the Stop button starts (in another thread)."""

    def __init__(self, studies: Sequence[tuple[str, StudySettings]]) -> None:
        self.studies = tuple(studies)
        self.done: dict[str, StudyResult] = {}
        self.current: _Recording | None = None  # the chunks of the study under way
        self.stop = threading.Event()  # set by the Stop button
        self.left = threading.Event()  # the running script has left run_studies

    def stop_and_keep(self, wait: float) -> StoppedStudies:
        """Stop: cancel the queued chunks, wait up to ``wait`` s for the running script to
        let go, and return what was finished."""
        self.stop.set()
        current = self.current
        if current is not None:
            current.cancel_pending()
        self.left.wait(wait)
        results, notes = dict(self.done), {}
        current = self.current
        under_way = True  # the first study not done is the one under way
        for label, settings in self.studies:
            if label in results:
                continue
            if under_way:
                partial = partial_result(settings, current.finished_rows() if current else [])
                if partial is not None:
                    results[label] = partial
                notes[label] = stop_note(label, settings, partial)
                under_way = False
            else:
                notes[label] = f"**{label}: not run**; the studies were stopped before it started."
        return StoppedStudies(results, notes)


def _running_key(stop_key: str) -> str:
    return f"_studies_running_{stop_key}"


def _stopped_key(stop_key: str) -> str:
    return f"_studies_stopped_{stop_key}"


def _press(stop_key: str) -> None:
    """The Stop button's callback, at the start of the run it asked for."""
    studies = st.session_state.pop(_running_key(stop_key), None)
    if studies is not None:
        st.session_state[_stopped_key(stop_key)] = studies.stop_and_keep(STOP_WAIT_S)


def stopped(stop_key: str) -> StoppedStudies | None:
    """What the studies run under ``stop_key`` had finished, when this script run is the one
    their Stop button asked for; None otherwise. Call it once per run, before running
    studies: it also forgets studies that a rerun for another reason interrupted."""
    st.session_state.pop(_running_key(stop_key), None)
    return st.session_state.pop(_stopped_key(stop_key), None)


class _Abandoned(Exception):
    """The browser that started the study has gone: nobody will see the study."""


def _session_left() -> bool:
    """Whether this script run's browser has gone (its websocket closed). Streamlit keeps a
    disconnected session for ``server.disconnectedSessionTTL`` (120 s) in case it comes back,
    and its script runs on meanwhile: a study left behind kept the shared workers busy."""
    try:
        from streamlit import runtime
        from streamlit.runtime.scriptrunner import get_script_run_ctx
        ctx = get_script_run_ctx()
        return bool(runtime.exists() and ctx is not None
                    and not runtime.get_instance().is_active_session(ctx.session_id))
    except Exception:  # no runtime (a bare script): nobody can leave
        return False


#: Studies running now, server-wide (:func:`_run_one`): each one's progress says how many share
#: the workers.
_running = [0]
_running_lock = threading.Lock()


def _workers() -> int:
    """The shared pool's workers (:func:`hansen_app.pool.start_pool`'s default)."""
    return default_workers()


def _window() -> int:
    """Chunks one study keeps handed to the shared pool (``run_study``'s ``window``): one per
    worker and one more, so that a study alone keeps every worker busy, and studies together
    take turns in the pool's first-in-first-out queue. Without a window the first of three
    students' studies queued all of its 1500 chunks and the other two showed no realization for
    minutes (``benchmarks/classroom.py``)."""
    return _workers() + 1


def _pace_text(done: int, total: int, started: float, now: float) -> str:
    """"about 3 min left at this pace": from the study's own realizations per second so far
    (what the workers give it under today's load, shared with the studies running beside it);
    empty before it has a pace (its first finished chunk, or in its first 5 s)."""
    seconds = now - started
    if done <= 0 or done >= total or seconds < 5.0:
        return ""
    left = (total - done) * seconds / done
    return f" · about {left / 60:.0f} min left at this pace" if left >= 90 else f" · about {left:.0f} s left"


def _run_one(settings: StudySettings, label: str, bar, state: _Studies) -> StudyResult:
    """One study on the shared pool, its chunks recorded in ``state.current``."""
    started = time.monotonic()

    def report(done: int, total: int) -> None:
        if _session_left():
            raise _Abandoned(label)
        with _running_lock:
            others = _running[0] - 1
        shared = f" · {others + 1} studies share the {_workers()} workers" if others > 0 else ""
        bar.progress(done / total, text=f"{label}: {done} of {total} realizations"
                     + _pace_text(done, total, started, time.monotonic()) + shared)

    state.current = None  # until this study's chunks are submitted
    bar.progress(0.0, text=f"{label}: starting …")
    executor = None
    with _running_lock:
        _running[0] += 1
    try:
        executor = pool()
        state.current = _Recording(executor)
        return run_study(settings, state.current, progress=report, chunksize=_chunksize(settings),
                         window=_window(), poll=POLL_S)
    except BrokenProcessPool:
        if executor is not None:
            _broken.add(executor)
            _shut_down(executor)
        raise StudyInterrupted(
            f"{label}: the study was interrupted because a worker process died (killed, or out of "
            "memory). Press the button again: re-running starts a new pool of workers.") from None
    finally:
        with _running_lock:
            _running[0] -= 1


def run_studies(studies: Sequence[tuple[str, StudySettings]], stop_key: str) -> dict[str, StudyResult]:
    """Run ``studies`` (label, settings) one after the other on the shared pool, with a progress
    bar and a Stop button (widget key ``stop_key``) while they run.

    Returns
    -------
    dict
        The results by label, when every study ran to its end. After a press of Stop this
        script run ends instead (``st.stop``), and the page's next run gets what was finished
        from :func:`stopped` with the same ``stop_key``.

    Raises
    ------
    StudyInterrupted
        If a worker process died during a study (killed, or out of memory). The broken
        pool is shut down and replaced on the next study.
    """
    state = st.session_state[_running_key(stop_key)] = _Studies(studies)
    slot = st.empty()
    with slot.container():
        bar = st.progress(0.0, text="starting …")
        st.button("Stop", key=stop_key, on_click=_press, args=(stop_key,), icon=":material/stop:",
                  help="Stop the study: the realizations already finished are kept and shown.")
    try:
        for label, settings in state.studies:
            state.done[label] = _run_one(settings, label, bar, state)
            if state.stop.is_set():
                break
        if not state.stop.is_set():
            return dict(state.done)
    except CancelledError:  # a chunk the Stop button cancelled
        if not state.stop.is_set():
            raise
    except _Abandoned:  # its browser left: the queued chunks go (below), and nothing is drawn
        pass
    finally:
        # Whatever ended this run before its studies did (Stop, another rerun, the student
        # leaving: Streamlit stops the script at its next call, the progress bar's), the
        # chunks still queued are dropped: they went on in the shared workers for hours
        # (18,000 identifications of a study nobody would see; benchmarks/classroom.py).
        if state.current is not None and len(state.done) < len(state.studies):
            state.current.cancel_pending()
        state.left.set()
        slot.empty()
    st.stop()  # the run the Stop button started shows what was finished


#: Seconds a study may take on the server's workers (its measured work shared by them); a longer
#: one is not run here, and the page offers it as a script for the command line or a Dask cluster
#: (issue 24: the largest study the page allowed, 18,000 identifications, kept two cores busy
#: for 20 minutes and a class waited).
STUDY_LIMIT_S = 300.0
#: Samples × identifications below which a study is "a few seconds" without measuring it.
MEASURED_FROM = 500_000


@st.cache_data(max_entries=64, show_spinner="Timing one realization of this study on this server …")
def _realization_seconds(key: str, _settings: StudySettings) -> float:
    return realization_seconds(_settings)


@dataclass(frozen=True)
class Plan:
    """What a page's studies will cost, measured before they run (:func:`plan`)."""

    studies: tuple[tuple[str, StudySettings], ...]
    #: Identifications of N samples, all studies together.
    identifications: int
    #: Seconds of one core's work (one realization of each study timed, in CPU time), or None
    #: for a small plan, which is not timed (below :data:`MEASURED_FROM`).
    cpu_seconds: float | None
    workers: int

    @property
    def seconds(self) -> float | None:
        """Seconds on the server's workers, if no other study shares them."""
        return None if self.cpu_seconds is None else self.cpu_seconds / self.workers

    @property
    def too_long(self) -> bool:
        return self.seconds is not None and self.seconds > STUDY_LIMIT_S

    def duration(self) -> str:
        """": about 12 min on this server's 2 workers (measured: 0.8 s of one core per realization)"."""
        if self.seconds is None:
            return ": a few seconds."
        per = self.cpu_seconds / max(1, sum(s.runs * len(s.sigma2) for _, s in self.studies))
        return (f": about {_minutes(self.seconds)} on this server's {self.workers} worker processes, if no "
                f"other study shares them (measured here: {per:.2g} s of one core per realization).")

    def refusal(self) -> str:
        """Why the page does not run it, and where to run it."""
        return (f"**Too long for this server:** about {_minutes(self.seconds)} of its {self.workers} worker "
                f"processes, which the class shares; the dashboard runs studies of up to "
                f"{_minutes(STUDY_LIMIT_S)}. Lower K or the number of levels or estimators, or run this very study "
                "(the same seeds, the same table) on your own machine or a cluster: download **study.py** and "
                "run `python study.py` (every core), or `python study.py --scheduler tcp://HOST:8786` (a Dask "
                "cluster). It prints the summary table; `--out runs.csv` writes one row per run.")

    def script(self) -> str:
        """The script that runs these studies (:func:`hansen_core.study.study_script`)."""
        return study_script(self.studies)


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def plan(studies: Sequence[tuple[str, StudySettings]]) -> Plan:
    """The cost of ``studies`` (label, settings): a large plan (:data:`MEASURED_FROM` samples ×
    identifications or more) is timed by running one realization of each study, cached by
    everything but K (:func:`hansen_core.study.realization_seconds`)."""
    studies = tuple(studies)
    count = sum(s.runs * len(s.sigma2) * len(s.methods) for _, s in studies)
    samples = sum(s.runs * len(s.sigma2) * len(s.methods) * s.base.n for _, s in studies)
    cpu = None
    if samples >= MEASURED_FROM:
        cpu = sum(_realization_seconds(repr(dataclasses.replace(s, runs=1)), s) * s.runs * len(s.sigma2)
                  for _, s in studies)
    return Plan(studies, count, cpu, _workers())


def level_labels(runs: pd.DataFrame) -> list[str]:
    """``5e-06, 25 dB`` per row: the x labels of the box plots, on one line, so that plotly
    turns them when they would run into each other (on a phone: three panels of three)."""
    snr = runs.groupby("sigma2")["snr_db"].transform("mean")
    return [f"{s:.0e}, {d:.0f} dB" if s > 0 else "0, ∞ dB" for s, d in zip(runs["sigma2"], snr)]


def summary_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The study summary with readable names, in the order a reader scans it."""
    out = summary.assign(method=summary["method"].map(METHOD_LABELS))
    out = out.rename(columns={"sigma2": "σ²", "snr_db": "SNR (dB)", "param": "parameter",
                              "n_converged": "converged", "n_failed": "no estimate"})
    return out[["method", "σ²", "SNR (dB)", "parameter", "true", "mean", "bias", "std", "rmse", "n",
                "converged", "no estimate"]]


SUMMARY_FORMAT = {"σ²": "%.1e", "SNR (dB)": "%.1f", "true": "%.4f", "mean": "%.4f",
                  "bias": "%.2e", "std": "%.2e", "rmse": "%.2e"}


def bias_table(result: StudyResult, methods: Sequence[str]) -> pd.DataFrame:
    """The bias (mean estimate − truth) per parameter (rows) and estimator (columns, by label)."""
    table = result.summary.pivot(index="param", columns="method", values="bias")[list(methods)]
    return table.rename(columns=METHOD_LABELS).rename_axis("parameter")


def largest_bias(result: StudyResult) -> dict[str, float]:
    """The largest |bias| over the parameters, per estimator."""
    return result.summary.assign(abs_bias=result.summary["bias"].abs()).groupby(
        "method", sort=False)["abs_bias"].max().to_dict()


def controller_comparison(nonlinear: StudyResult, linear: StudyResult) -> pd.DataFrame:
    """Bias and spread per estimator, SNR and parameter under the nonlinear controller and
    under its linear part alone (the studies of the Monte Carlo page's two controllers), with
    the ratio of the two |bias|: the part the noise entering α (4.3) adds."""
    keys = ["method", "level", "param"]

    def part(result: StudyResult, tag: str) -> pd.DataFrame:
        s = result.summary.copy()
        s["level"] = s["sigma2"].map({v: i for i, v in enumerate(result.settings.sigma2)})
        return s[keys + ["snr_db", "bias", "std"]].rename(
            columns={"snr_db": f"SNR {tag} (dB)", "bias": f"bias {tag}", "std": f"std {tag}"})

    both = part(nonlinear, "φ_c").merge(part(linear, "linear C"), on=keys)
    both["|bias| ratio"] = both["bias φ_c"].abs() / both["bias linear C"].abs().where(
        both["bias linear C"] != 0)
    both["method"] = both["method"].map(METHOD_LABELS)
    return both.drop(columns=["level"]).rename(columns={"param": "parameter"})


def noise_twice_note(table: pd.DataFrame, controller: str) -> str:
    """What to notice in :func:`controller_comparison`'s table, computed from it: at the
    lowest SNR, the parameter whose bias the nonlinear controller raises most."""
    if table.empty:
        return ""
    lowest = table[table["SNR φ_c (dB)"] == table["SNR φ_c (dB)"].min()]
    row = lowest.loc[lowest["bias φ_c"].abs().idxmax()]
    ratio = row["|bias| ratio"]
    times = f"{ratio:.1f} times as much" if ratio == ratio else "where the linear controller gives none"
    return (f"At {row['SNR φ_c (dB)']:.0f} dB the {row['method']} estimate of {row['parameter']} is biased by "
            f"{row['bias φ_c']:.2e} under C = {controller}, and by {row['bias linear C']:.2e} under its linear "
            f"part alone at {row['SNR linear C (dB)']:.0f} dB: {times}. With a linear C, α = U_l r1 + V_l r2 "
            "is free of noise; with φ_c on the error, α = V_l u − U_l(−y) carries it — the noise enters twice, "
            "(4.3)–(4.4), and the errors in α bias the fit.")


#: |bias| within this many standard errors of the mean (std/√K) reads as unbiased; beyond
#: :data:`BIASED_SE` as biased; between, undecided at this K.
UNBIASED_SE, BIASED_SE = 3.0, 5.0


def _verdict(z: float) -> str:
    if not np.isfinite(z):
        return "no converged run"
    if z <= UNBIASED_SE:
        return "unbiased"
    return "biased" if z > BIASED_SE else "undecided"


def method_table(results: dict[str, StudyResult], labels: dict[str, str]) -> pd.DataFrame:
    """Per estimator, noise model and parameter: bias, std, RMSE, the bias in standard errors
    of the mean (std/√K over the converged runs) and the converged count."""
    rows = []
    for key, result in results.items():
        if result is None:
            continue
        for _, r in result.summary.iterrows():
            k = max(int(r["n"]), 1)  # bias and std count every finite estimate: so does the s.e.
            se = float(r["std"]) / math.sqrt(k) if r["std"] > 0 else math.nan
            rows.append({"method": METHOD_LABELS[r["method"]], "noise": labels[key], "SNR (dB)": r["snr_db"],
                         "parameter": r["param"], "true": r["true"], "bias": r["bias"], "std": r["std"],
                         "rmse": r["rmse"], "bias / s.e.": abs(float(r["bias"])) / se if se == se and se > 0 else math.nan,
                         "converged": f"{int(r['n_converged'])}/{int(r['n'])}", "_method": r["method"],
                         "_noise": key})
    return pd.DataFrame(rows)


def consistency_table(table: pd.DataFrame, labels: dict[str, str]) -> pd.DataFrame:
    """Per estimator: the textbook's condition, and under each noise model what the numbers
    show (the largest |bias| over the parameters in standard errors of the mean)."""
    out = []
    for method in dict.fromkeys(table["_method"]):
        row = {"method": METHOD_LABELS[method], "consistent when (the textbook)": ESTIMATORS[method].condition}
        for key, label in labels.items():
            mine = table[(table["_method"] == method) & (table["_noise"] == key)]
            if mine.empty:
                row[f"{label}: the numbers"] = "not run"
                continue
            worst = mine.loc[mine["bias / s.e."].fillna(np.inf).idxmax()]
            z = float(worst["bias / s.e."])
            row[f"{label}: the numbers"] = (f"{_verdict(z)} (largest: {worst['parameter']} by {z:.1f} s.e.)"
                                             if np.isfinite(z) else _verdict(z))
        out.append(row)
    return pd.DataFrame(out)


def compare_notes(table: pd.DataFrame, labels: dict[str, str], nonlinear_plant: bool) -> list[str]:
    """What to notice, computed from :func:`method_table`: which estimators are biased under
    each noise model, and what that says."""
    notes = []
    verdicts: dict[str, dict[str, str]] = {}
    for (method, key), mine in table.groupby(["_method", "_noise"], sort=False):
        verdicts.setdefault(key, {})[method] = _verdict(float(mine["bias / s.e."].fillna(np.inf).max()))
    names = lambda ms: ", ".join(METHOD_LABELS[m] for m in ms)  # noqa: E731
    for key, label in labels.items():
        got = verdicts.get(key, {})
        biased = [m for m, v in got.items() if v == "biased"]
        clean = [m for m, v in got.items() if v == "unbiased"]
        if not got:
            continue
        text = f"With {label}: " + (f"biased — {names(biased)}" if biased else "no estimator is clearly biased")
        text += f"; unbiased within {UNBIASED_SE:g} s.e. — {names(clean)}." if clean else "."
        notes.append(text)
    white, coloured = verdicts.get("white", {}), verdicts.get("coloured", {})
    flips = [m for m in coloured if white.get(m) == "unbiased" and coloured[m] == "biased"]
    if flips:
        notes.append(f"Only the colour of the noise changed for {names(flips)}: "
                     + ("its noise model (output error, H = 1) is right for white noise and wrong for coloured — "
                        "under feedback u is correlated with the past noise, which the wrong noise model leaves "
                        "in ε." if flips == ["direct"] else "their noise model cannot describe the coloured noise."))
    both = [m for m in white if white[m] == "biased" and coloured.get(m) == "biased"]
    if both and nonlinear_plant:
        notes.append(f"Biased with white noise too: {names(both)} — the plant is nonlinear: a linear first stage (or "
                     "a linear noise description) cannot separate the noise-free input, so the textbook's "
                     "consistency for linear loops does not carry over.")
    return notes
