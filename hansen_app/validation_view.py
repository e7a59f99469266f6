"""Model validation on the Identification and Your-data pages: the verdict of
:func:`hansen_core.validate` and its figure (:func:`hansen_core.figures.validation_figure`,
the report's validation figure too): the correlation plots with their bands, and the
re-simulated output against y."""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Callable

import plotly.graph_objects as go
import streamlit as st

from hansen_core import IdentificationResult, validate
from hansen_core.figures import validation_caption, validation_figure

from . import display, safe


@dataclass(frozen=True)
class _Drawn:
    """What the panel draws of one validation: its verdict, texts and figure (at most
    :data:`hansen_core.figures.MAX_POINTS` samples), not the validation's N-sample arrays."""

    result: IdentificationResult
    data: Callable[[], object]  # a weak reference to the data's y: a session holds no experiment
    adequate: bool
    verdict: str
    caption: str
    figure: go.Figure


def _drawn(problem, result: IdentificationResult) -> _Drawn:
    v = validate(problem, result)
    first, *rest = v.summary().splitlines()
    return _Drawn(result, weakref.ref(problem.data.y), v.adequate, rest[0] + ".",
                  f"{first}. {rest[1]}. {validation_caption(v)}", validation_figure(v, problem.data.y))


def _store(key: str) -> str:
    return f"_validation_{key}"


def prepare(problem, result: IdentificationResult, key: str) -> None:
    """Validate a run as it ends, so that its Validation tab opens without the wait (a
    second at N = 10⁶); a run that cannot be validated is said when the tab is opened."""
    try:
        st.session_state[_store(key)] = _drawn(problem, result)
    except ValueError:
        st.session_state.pop(_store(key), None)


def show(problem, result: IdentificationResult, key: str) -> None:
    """The validation panel of ``result`` on ``problem``'s data.

    The validation is computed once per run and data (:func:`prepare`, as the run ends) and
    kept, as drawn, for the session: at N = 10⁶ :func:`hansen_core.validate` takes about a
    second, and a class switches between the result's tabs.
    """
    store = _store(key)
    drawn: _Drawn | None = st.session_state.get(store)
    if drawn is None or drawn.result is not result or drawn.data() is not problem.data.y:
        try:
            drawn = st.session_state[store] = _drawn(problem, result)
        except ValueError as exc:
            st.session_state.pop(store, None)
            st.warning(f"No validation: {safe.message(exc)}", icon=":material/warning:")
            return
    st.subheader("Validation")
    (st.success if drawn.adequate else st.warning)(
        drawn.verdict, icon=":material/check_circle:" if drawn.adequate else ":material/warning:")
    st.caption(drawn.caption)
    display.chart(drawn.figure, key=f"fig_validation_{key}")
