"""Running Monte Carlo studies from the dashboard: a shared process pool and live progress."""

from __future__ import annotations

import weakref
from concurrent.futures import Executor
from concurrent.futures.process import BrokenProcessPool
from typing import Sequence

import pandas as pd
import streamlit as st

from hansen_core import METHOD_LABELS, HansenError, StudyResult, StudySettings, run_study

from .pool import start_pool

#: Pools in which a worker died: never handed out again (see :func:`pool`).
_broken: weakref.WeakSet = weakref.WeakSet()


class StudyInterrupted(HansenError):
    """A study lost a worker process; the pages show it like any other error (one line)."""


def _usable(executor: Executor) -> bool:
    """Not retired, and (where loky says so) not broken by a worker that died while idle."""
    flags = getattr(executor, "_flags", None)
    return executor not in _broken and getattr(flags, "broken", None) is None


def _shut_down(executor: Executor) -> None:
    executor.shutdown(wait=False, kill_workers=True)


@st.cache_resource(show_spinner="Starting worker processes …", validate=_usable, on_release=_shut_down)
def pool() -> Executor:
    """One process pool per server, shared by all sessions (:func:`hansen_app.pool.start_pool`:
    its workers hold none of the server's sockets and die with it).

    A pool that lost a worker is retired by :func:`run_with_progress`; the next call
    starts a new one. Only that pool is retired, so a session whose study ran on an
    older broken pool never retires the new pool of another session.
    """
    return start_pool()


def run_with_progress(settings: StudySettings, label: str) -> StudyResult:
    """Run a study on the shared pool with a progress bar.

    Raises
    ------
    StudyInterrupted
        If a worker process died during the study (killed, or out of memory). The broken
        pool is shut down and replaced on the next study.
    """
    bar = st.progress(0.0, text=f"{label}: starting …")

    def report(done: int, total: int) -> None:
        bar.progress(done / total, text=f"{label}: {done} of {total} realizations")
    executor = None
    try:
        executor = pool()
        return run_study(settings, executor, progress=report)
    except BrokenProcessPool:
        if executor is not None:
            _broken.add(executor)
            _shut_down(executor)
        raise StudyInterrupted(
            f"{label}: the study was interrupted because a worker process died (killed, or out of "
            "memory). Press the button again: re-running starts a new pool of workers.") from None
    finally:
        bar.empty()


def level_labels(runs: pd.DataFrame) -> list[str]:
    """``5e-06<br>25 dB`` per row: short two-line labels for the x axis of the box plots."""
    snr = runs.groupby("sigma2")["snr_db"].transform("mean")
    return [f"{s:.0e}<br>{d:.0f} dB" if s > 0 else "0<br>∞ dB" for s, d in zip(runs["sigma2"], snr)]


def summary_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The study summary with readable names, in the order a reader scans it."""
    out = summary.assign(method=summary["method"].map(METHOD_LABELS))
    out = out.rename(columns={"sigma2": "σ²", "snr_db": "SNR (dB)", "param": "parameter",
                              "n_converged": "converged", "n_failed": "failed"})
    return out[["method", "σ²", "SNR (dB)", "parameter", "true", "mean", "bias", "std", "rmse", "n",
                "converged", "failed"]]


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
