"""Model validation on the Identification and Your-data pages: the correlation plots of
:func:`hansen_core.validate` with their bands, and the re-simulated output against y."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import streamlit as st
from plotly.subplots import make_subplots

from hansen_core import IdentificationResult, Validation, validate

from . import display


SHOWN = 300  # samples of y drawn at first (the x axis can be zoomed out)


def figure(v: Validation, y: np.ndarray) -> go.Figure:
    """Three panels: autocorrelation of ε, cross-correlation of ε with the input (both with
    their 99 % bands), and y against the re-simulated output."""
    fig = make_subplots(rows=1, cols=3, horizontal_spacing=0.08, subplot_titles=(
        "autocorrelation of ε", f"cross-correlation ε, {v.input_name}", f"y, re-simulated: fit {v.fit_y:.0f} %"))
    fig.add_bar(x=v.lags, y=v.autocorr, row=1, col=1, name="r_ε(τ)", marker_color="#4c78a8",
                showlegend=False)
    fig.add_bar(x=v.cross_lags, y=v.crosscorr, row=1, col=2, name=f"r_ε{v.input_name}(τ)",
                marker_color=["#e45756" if (t >= 0 and abs(c) > v.joint_band) else "#4c78a8"
                              for t, c in zip(v.cross_lags, v.crosscorr)], showlegend=False)
    for col, band, lags, name in ((1, v.autocorr_band, v.lags, "99 % band"),
                                  (2, v.crosscorr_band, v.cross_lags, "99 % band per lag")):
        for sign in (1, -1):
            fig.add_scatter(x=[lags[0], lags[-1]], y=[sign * band] * 2, mode="lines", row=1, col=col,
                            line=dict(color="#888", dash="dash", width=1), name=name,
                            showlegend=False, hoverinfo="skip")
    for sign in (1, -1):
        fig.add_scatter(x=[v.cross_lags[0], v.cross_lags[-1]], y=[sign * v.joint_band] * 2,
                        mode="lines", row=1, col=2, line=dict(color="#e45756", dash="dot", width=1),
                        name="joint 99 % band (the verdict)", showlegend=sign == 1, hoverinfo="skip")
    t = np.arange(y.size)
    fig.add_scatter(x=t, y=y, row=1, col=3, name="y measured", line=dict(color="#9d9d9d", width=1))
    fig.add_scatter(x=t, y=v.y_sim, row=1, col=3, name="re-simulated", line=dict(color="#f58518", width=1.5))
    fig.update_xaxes(title_text="lag τ", row=1, col=1)
    fig.update_xaxes(title_text="lag τ", row=1, col=2)
    fig.update_xaxes(title_text="t", range=[0, min(SHOWN, y.size)], row=1, col=3)
    fig.update_layout(height=360, margin=dict(l=60, r=20, t=48, b=80), hovermode="closest",
                      legend=dict(orientation="h", y=-0.22, yanchor="top", x=0))
    return fig


def show(problem, result: IdentificationResult, key: str) -> None:
    """The validation panel of ``result`` on ``problem``'s data."""
    try:
        v = validate(problem, result)
    except ValueError as exc:
        st.warning(f"No validation: {exc}", icon=":material/warning:")
        return
    st.subheader("Validation")
    first, *rest = v.summary().splitlines()
    (st.success if v.independent else st.warning)(
        rest[0] + ".", icon=":material/check_circle:" if v.independent else ":material/warning:")
    st.caption(f"{first}. {rest[1]}. Bars: correlations; dashed: the 99 % band of each lag; dotted: "
               "the joint 99 % band over lags 0…M on which the verdict is taken (MATLAB's `resid`).")
    display.chart(figure(v, problem.data.y), key=f"fig_validation_{key}")
