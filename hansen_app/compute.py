"""Core calls of the dashboard, cached with ``st.cache_data`` where they are pure."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import streamlit as st

from hansen_core import CoprimeFactors, ExperimentData, alpha_beta, simulate
from hansen_core.identify import HansenProblem, IdentificationResult, gauss_newton

from . import spec as S


@dataclass(frozen=True)
class Prepared:
    """An experiment ready for identification: data, factors, α, β and the SNR."""

    data: ExperimentData
    factors: CoprimeFactors
    alpha: np.ndarray
    beta: np.ndarray
    snr_db: float
    key: str


def experiment_key(spec: Mapping[str, Any]) -> str:
    return S.spec_json(spec, S.EXPERIMENT_KEYS)


def prepare(spec: Mapping[str, Any]) -> Prepared:
    """Validate the experiment part of a spec, simulate, factor and compute α, β (cached)."""
    return _prepare(experiment_key(spec))


@st.cache_data(max_entries=32, show_spinner="Simulating the closed loop …")
def _prepare(key: str) -> Prepared:
    spec = {**S.DEFAULTS, **json.loads(key)}
    settings = S.experiment_settings(spec)
    factors = S.factors(spec)
    data = simulate(settings)
    alpha, beta = alpha_beta(data, factors)
    return Prepared(data, factors, alpha, beta, data.snr_db, key)


def problem_for(data, factors: CoprimeFactors, spec: Mapping[str, Any]) -> HansenProblem:
    """The Hansen problem of the spec's model, gradient and data filter for these data."""
    return HansenProblem(data, factors, S.structure(spec), spec["gradient"], S.data_filter(spec))


@st.cache_data(max_entries=16, show_spinner=False)
def identify_cached(exp_key: str, ident_key: str) -> IdentificationResult:
    """A whole identification without live display (the overview's one-click example)."""
    spec = {**S.DEFAULTS, **json.loads(exp_key), **json.loads(ident_key)}
    prep = _prepare(exp_key)
    return gauss_newton(problem_for(prep.data, prep.factors, spec), S.theta0(spec),
                        **S.ident_options(spec))


def ensure_compiled(problem: HansenProblem, theta0: Any) -> None:
    """Compile the sample loop for this problem's orders before a live run starts, under a
    spinner: the kernel is specialised per model and factor order (hansen_core.kernels),
    and a new combination takes one to two seconds on first use (then it is cached on disk)."""
    f = problem.factors
    orders = (problem.structure.na, problem.structure.nb, f.loop_polynomials()[1].size,
              f.beta_polynomials()[2].size)
    _compiled(orders, problem, tuple(theta0))


@st.cache_resource(show_spinner="Compiling the sample loop for this model structure (once, a second "
                                "or two) …", max_entries=64)
def _compiled(orders: tuple[int, ...], _problem: HansenProblem, _theta0: tuple[float, ...]) -> bool:
    _problem.residual(np.asarray(_theta0, dtype=float))  # without ψ: the same signature
    return True


@st.cache_resource(show_spinner="Compiling the sample loop (first start only, a few seconds) …")
def warm_up() -> bool:
    """Compile the numba kernel, or load it from the on-disk cache, once per process."""
    from hansen_core.kernels import warm_up as _warm
    _warm()
    return True
