"""Shared fixtures of the unit tests (one test file per module of ``hansen_core``).

The project runs pytest with ``--import-mode=importlib``, where test modules cannot
import from this file; shared helpers are therefore handed out as fixtures.

* ``rng``: a seeded :func:`numpy.random.default_rng` (never global seeding).
* ``central_difference``: the central finite-difference Jacobian used to check
  analytic sensitivities.
* ``max_rel_diff``: ``max|a − b| / max|b|``, the "equal to rounding" measure.
* ``clear_streamlit_caches``: empty ``st.cache_data`` and the dashboard's experiment caches
  (``st.cache_resource``) before and after a test (the dashboard's AppTest modules use it
  through ``pytestmark``).
* ``plotly_array``: an array of a figure's JSON (a list, or plotly ≥ 6's base64 ``bdata``).
* ``paper_data`` / ``paper_factors``: the noise-free experiment of the paper's
  section 6 and its factors (6.7) (pure functions of fixed settings, computed once).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pytest

from hansen_core import ExperimentSettings, coprime_factors, simulate

#: Seed of the ``rng`` fixture; every random test signal derives from it.
SEED = 20240607


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded generator per test (tests do not share random state)."""
    return np.random.default_rng(SEED)


def _central_difference(fun: Callable[[np.ndarray], np.ndarray], x, rel_step: float = 1e-6,
                        ) -> np.ndarray:
    """Central differences ``(f(x + h e_j) − f(x − h e_j)) / 2h``, one column per ``x_j``.

    ``h = rel_step · max(1, |x_j|)``; the truncation error is O(h²) for a smooth
    ``f`` and the rounding error O(eps·|f|/h), both far below 1e-6 relative for the
    signals used here. Returns an array of shape ``f(x).shape + (x.size,)``.
    """
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.size):
        h = rel_step * max(1.0, abs(float(x[j])))
        e = np.zeros_like(x)
        e[j] = h
        cols.append((np.asarray(fun(x + e), float) - np.asarray(fun(x - e), float)) / (2.0 * h))
    return np.stack(cols, axis=-1)


@pytest.fixture(scope="session")
def central_difference():
    return _central_difference


def _max_rel_diff(actual, reference) -> float:
    actual, reference = np.asarray(actual, float), np.asarray(reference, float)
    return float(np.max(np.abs(actual - reference)) / np.max(np.abs(reference)))


@pytest.fixture(scope="session")
def max_rel_diff():
    return _max_rel_diff


def _plotly_array(value) -> np.ndarray:
    """A plotly array from the figure JSON: a list, or plotly ≥ 6's {"dtype", "bdata"}."""
    if isinstance(value, dict):
        import base64

        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"])
    return np.asarray(value, dtype=float)


@pytest.fixture(scope="session")
def plotly_array():
    return _plotly_array


@pytest.fixture(scope="session")
def paper_data():
    """Section 6: a = 0.2, b = 0.5, w = 0.1, C = 1, r1 = r2 = r/2, N = 2000, σ² = 0."""
    return simulate(ExperimentSettings())


@pytest.fixture(scope="session")
def paper_factors():
    """The factors (6.7) of C = 1 and P0 = 0.6/(z + 0.1)."""
    return coprime_factors()


@pytest.fixture
def clear_streamlit_caches():
    """Empty Streamlit's data caches and the dashboard's experiment caches around a test, so
    no AppTest sees another's results. The compiled-kernel and machine-speed resources stay."""
    import streamlit as st  # the library's tests do not need streamlit

    from hansen_app import compute

    def clear() -> None:
        st.cache_data.clear()
        compute._prepare_small.clear()
        compute._prepare_large.clear()
    clear()
    yield
    clear()


def _wait_until(predicate: Callable[[], bool], timeout: float = 5.0) -> float:
    """Seconds until ``predicate()`` held; fails the test after ``timeout``."""
    import time
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout:
            pytest.fail(f"not within {timeout} s")
        time.sleep(0.005)
    return time.monotonic() - start


@pytest.fixture
def wait_until():
    """:func:`_wait_until`: poll a condition that another thread or process makes true."""
    return _wait_until
