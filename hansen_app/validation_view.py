"""Model validation on the Identification and Your-data pages: the verdict of
:func:`hansen_core.validate` and its figure (:func:`hansen_core.figures.validation_figure`,
the report's validation figure too): the correlation plots with their bands, and the
re-simulated output against y."""

from __future__ import annotations

import streamlit as st

from hansen_core import IdentificationResult, validate
from hansen_core.figures import validation_caption, validation_figure

from . import display, safe


def show(problem, result: IdentificationResult, key: str) -> None:
    """The validation panel of ``result`` on ``problem``'s data."""
    try:
        v = validate(problem, result)
    except ValueError as exc:
        st.warning(f"No validation: {safe.message(exc)}", icon=":material/warning:")
        return
    st.subheader("Validation")
    first, *rest = v.summary().splitlines()
    (st.success if v.adequate else st.warning)(
        rest[0] + ".", icon=":material/check_circle:" if v.adequate else ":material/warning:")
    st.caption(f"{first}. {rest[1]}. {validation_caption(v)}")
    display.chart(validation_figure(v, problem.data.y), key=f"fig_validation_{key}")
