"""Core calls of the dashboard, cached where they are pure.

The cached functions take the settings groups themselves (frozen dataclasses, hashed
by value), so the same settings are served from the cache on every page.

Experiments are cached with ``st.cache_resource``, not ``st.cache_data``: ``cache_data``
hands every call its own unpickled copy, so four sessions on one N = 10⁶ experiment held
four copies of 81 MB beside the cache's own, and every rerun paid the unpickling. A
:class:`Prepared` is immutable instead (a frozen dataclass whose arrays are read-only,
:func:`_frozen`) and shared by every session that uses the same settings.
"""

from __future__ import annotations

import dataclasses
import weakref
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import streamlit as st

from hansen_core import (CoprimeFactors, Coprimeness, ExperimentData, IdentificationResult, alpha_beta,
                         differential_coprimeness, fit, simulate)

from . import startup
from .settings import ExperimentSpec, FactorSpec, IdentSpec, checked, spec_key


@dataclass(frozen=True)
class Prepared:
    """An experiment ready for identification: data, factors, α, β and the SNR."""

    data: ExperimentData
    factors: CoprimeFactors
    alpha: np.ndarray
    beta: np.ndarray
    snr_db: float
    #: The settings it was prepared from (:func:`weakly` prepares it again from them).
    specs: tuple[ExperimentSpec, FactorSpec]
    #: The factor check of a nonlinear controller along these data (section 2); None for a
    #: linear controller, whose check is the Bezout identity.
    coprimeness: Coprimeness | None = None

    @property
    def key(self) -> str:
        """:func:`experiment_key` of its settings."""
        return experiment_key(*self.specs)


def experiment_key(experiment: ExperimentSpec, factors: FactorSpec) -> str:
    """What the simulated data and the factors depend on, as one comparable text."""
    return spec_key(experiment, factors)


#: Experiments of more samples than this go to the cache of large experiments.
LARGE_N = 20_000
#: Bytes a cached :class:`Prepared` holds per sample: the experiment's r1, r2, u, y, r, e, v, p
#: (float64) and the backlash mode (int8), 65 B, and α, β, 16 B.
BYTES_PER_SAMPLE = 81
#: Entries of each cache. The caches are bounded in bytes, not only in entries: at most
#: 32 × LARGE_N × 81 B ≈ 52 MB of small experiments (the paper's N = 2000 takes 0.16 MB),
#: and 2 × MAX_SAMPLES × 81 B ≈ 162 MB of large ones, which also leave after LARGE_TTL_S, so
#: a server returns close to its start once the students who ran them have gone.
SMALL_ENTRIES, LARGE_ENTRIES, LARGE_TTL_S = 32, 2, 600


def _frozen(*objects: Any) -> None:
    """Make every array field of these dataclasses read-only: a cached :class:`Prepared` is
    shared by every session (``tests/test_compute.py`` checks all of them)."""
    for obj in objects:
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)


def _prepared(experiment: ExperimentSpec, factors: FactorSpec) -> Prepared:
    settings, f = checked(experiment, factors)
    data = simulate(settings)
    alpha, beta = alpha_beta(data, f)
    coprime = differential_coprimeness(f, data) if f.controller_nonlinearity is not None else None
    prepared = Prepared(data, f, alpha, beta, data.snr_db, (experiment, factors), coprime)
    _frozen(data, prepared)
    return prepared


def weakly(prepared: Prepared) -> Callable[[], Prepared]:
    """A callable that returns ``prepared`` while it is alive (in the cache, or used by a
    page), and the same experiment prepared anew from its settings once it has gone.

    For what a session keeps beyond its script run, e.g. a download built on click:
    Streamlit keeps such a callable as long as the session lives, a disconnected one too
    (``server.disconnectedSessionTTL``), and a callable that held the experiment itself kept
    81 MB per session alive at N = 10⁶ after it had left the cache; a soak of four sessions
    (benchmarks/soak.py) found 60 arrays of N samples held that way.

    An experiment that has gone is prepared again outside the cache, on every call: at
    N = 10⁶ a click then simulates for a few seconds and holds 81 MB while its file is built.
    """
    ref, specs = weakref.ref(prepared), prepared.specs

    def get() -> Prepared:
        return ref() or _prepared(*specs)  # the same settings and seed: the same numbers
    return get


@st.cache_resource(max_entries=SMALL_ENTRIES, show_spinner="Simulating the closed loop …")
def _prepare_small(experiment: ExperimentSpec, factors: FactorSpec) -> Prepared:
    return _prepared(experiment, factors)


@st.cache_resource(max_entries=LARGE_ENTRIES, ttl=LARGE_TTL_S,
                   show_spinner="Simulating the closed loop (a large N: a few seconds) …")
def _prepare_large(experiment: ExperimentSpec, factors: FactorSpec) -> Prepared:
    return _prepared(experiment, factors)


def prepare(experiment: ExperimentSpec, factors: FactorSpec) -> Prepared:
    """Validate the experiment and the factors, simulate, factor and compute α, β (cached:
    up to :data:`LARGE_N` samples in a cache of :data:`SMALL_ENTRIES`, larger experiments in
    one of :data:`LARGE_ENTRIES` that expire after :data:`LARGE_TTL_S` seconds)."""
    if experiment.n <= LARGE_N:
        return _prepare_small(experiment, factors)
    return _prepare_large(experiment, factors)


@st.cache_data(max_entries=16, show_spinner=False)
def identify_cached(experiment: ExperimentSpec, factors: FactorSpec,
                    ident: IdentSpec) -> IdentificationResult:
    """A whole identification without live display (the overview's one-click example)."""
    prep = prepare(experiment, factors)
    return fit(None, problem=ident.problem(prep.data, prep.factors), theta0=ident.theta0(),
               **ident.options()).result


def ensure_compiled(problem, theta0) -> None:
    """Compile the sample loop for this problem's orders before a live run starts, under a
    spinner: the kernel is specialised per model and factor order (hansen_core.kernels),
    and a new combination takes one to two seconds on first use (then it is cached on disk)."""
    _compiled((problem.scheme,) + problem.kernel_orders(), problem, tuple(theta0))


@st.cache_resource(show_spinner="Compiling the sample loop for this model structure (once, a second "
                                "or two) …", max_entries=64)
def _compiled(orders: tuple, _problem, _theta0: tuple[float, ...]) -> bool:
    _problem.residual(np.asarray(_theta0, dtype=float))  # without ψ: the same signature
    startup.mark_loaded()
    return True
