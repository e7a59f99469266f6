"""Running Monte Carlo studies from the dashboard: a shared process pool and live progress."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Sequence

import pandas as pd
import streamlit as st

from hansen_core import METHOD_LABELS, StudyResult, StudySettings, run_study, warm_up


@st.cache_resource(show_spinner="Starting worker processes …")
def pool() -> Executor:
    """One process pool per server, shared by all sessions, its workers started at once.

    ``fork`` is used because ``spawn`` and ``forkserver`` re-import the ``__main__``
    module in each worker, which under Streamlit is the app script itself. The kernel is
    compiled before the fork (so no compiler lock can be held) and the pool forks all its
    workers on the first task, here, not later from a busy server.
    """
    warm_up()
    ex = ProcessPoolExecutor(max_workers=os.cpu_count() or 1,
                             mp_context=multiprocessing.get_context("fork"))
    ex.submit(int).result()
    return ex


def run_with_progress(settings: StudySettings, label: str) -> StudyResult:
    """Run a study on the shared pool with a progress bar; a broken pool is replaced once."""
    bar = st.progress(0.0, text=f"{label}: starting …")

    def report(done: int, total: int) -> None:
        bar.progress(done / total, text=f"{label}: {done} of {total} realizations")
    try:
        result = run_study(settings, pool(), progress=report)
    except BrokenProcessPool:
        pool.clear()
        result = run_study(settings, pool(), progress=report)
    bar.empty()
    return result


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
