"""Downloads built when they are clicked, not on every rerun.

``st.download_button(data=...)`` takes a callable with no arguments (in the Streamlit 1.68
this project runs; older versions take only str, bytes or a file): the button is drawn with no file, and the callable runs when the user clicks, in a thread
of its own. The full-precision data CSV of a large experiment takes seconds and hundreds
of MB to write (N = 10⁶: about 7 s and 135 MB), so building it on every rerun of a page,
for a button that is seldom pressed, made every rerun that slow. Pass
:func:`experiment_csv` (a simulated experiment) or :func:`data_csv` (data the session holds
anyway, an upload) instead of the text::

    st.download_button("Data CSV", downloads.experiment_csv(compute.weakly(prepared)), ...)

Streamlit keeps the callable as long as the session lives, a disconnected one too (for
``server.disconnectedSessionTTL``). A callable that held a simulated experiment kept it
alive after the experiment had left the cache: 81 MB per session at N = 10⁶, 60 arrays of
N samples in a soak of four sessions (benchmarks/soak.py). :func:`experiment_csv` takes a
getter instead, :func:`hansen_app.compute.weakly`, which prepares the experiment again if
it has gone by the click.
"""

from __future__ import annotations

import json
from functools import partial
from typing import TYPE_CHECKING, Callable

import numpy as np

from hansen_core import DataSet, write_data_csv
from hansen_core.io import safe_cells

if TYPE_CHECKING:
    from .compute import Prepared
    from .runs import StoredRun

__all__ = ["data_csv", "experiment_csv", "run_json"]


def run_json(saved: "StoredRun") -> str:
    """The "Settings and result JSON" of a finished run: the settings it was computed with
    (:attr:`~hansen_app.runs.StoredRun.settings`, not the page's of the moment) and its
    result; text cells that a spreadsheet would take for a formula are quoted."""
    return json.dumps(safe_cells({"settings": saved.settings, "result": saved.result.to_json_dict()}),
                      indent=2, allow_nan=False, default=float)


def data_csv(data: DataSet, alpha: np.ndarray | None = None,
             beta: np.ndarray | None = None) -> Callable[[], str]:
    """A callable that writes the data CSV ``t, r1, r2, u, y[, alpha, beta]`` of ``data``
    (:func:`hansen_core.write_data_csv`, full precision) when it is called."""
    return partial(write_data_csv, data, None, alpha, beta)


def experiment_csv(get: Callable[[], Prepared]) -> Callable[[], str]:
    """A callable that writes the data CSV, with α and β, of the experiment ``get()``
    returns when it is called. Pass :func:`hansen_app.compute.weakly` of the experiment, so
    that the button does not keep it alive."""
    def build() -> str:
        p = get()
        return data_csv(p.data, p.alpha, p.beta)()
    return build
