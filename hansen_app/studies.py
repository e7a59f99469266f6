"""Running Monte Carlo studies from the dashboard: a shared process pool and live progress."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import pandas as pd
import streamlit as st

from hansen_core.study import StudyResult, StudySettings, run_study


@st.cache_resource(show_spinner="Starting worker processes …")
def pool() -> Executor:
    """One process pool per server, shared by all sessions, its workers started at once.

    ``fork`` is used because ``spawn`` and ``forkserver`` re-import the ``__main__``
    module in each worker, which under Streamlit is the app script itself. The kernel is
    compiled before the fork (so no compiler lock can be held) and the pool forks all its
    workers on the first task, here, not later from a busy server.
    """
    from hansen_core.kernels import warm_up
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


def run_with_progress(settings: StudySettings, label: str) -> StudyResult:
    bar = st.progress(0.0, text=f"{label}: starting …")

    def report(done: int, total: int) -> None:
        bar.progress(done / total, text=f"{label}: {done} of {total} realizations")
    result = run_study(settings, pool(), progress=report)
    bar.empty()
    return result


def level_labels(runs: pd.DataFrame) -> pd.Series:
    """``σ² = 5e-06 (25 dB)`` per row, for the x axis of the box plots."""
    snr = runs.groupby("sigma2")["snr_db"].transform("mean")
    return [f"σ²={s:.1e} ({d:.0f} dB)" if s > 0 else "σ²=0" for s, d in zip(runs["sigma2"], snr)]
