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


def _band(fig: go.Figure, lags, band, row: int, col: int, *, name: str, color: str, dash: str,
          legend: bool = False) -> None:
    """± a band: one level (a number) or one per lag (an array, drawn as steps)."""
    lags = np.asarray(lags)
    flat = np.ndim(band) == 0
    x = [lags[0], lags[-1]] if flat else lags
    y = np.array([band, band]) if flat else np.asarray(band)
    for sign in (1, -1):
        fig.add_scatter(x=x, y=sign * y, mode="lines", row=row, col=col, name=name,
                        line=dict(color=color, dash=dash, width=1, shape="linear" if flat else "hvh"),
                        showlegend=legend and sign == 1, hoverinfo="skip")


def figure(v: Validation, y: np.ndarray) -> go.Figure:
    """Four panels: the autocorrelation of ε, its cross-correlation with the input's past
    (both with their 99 % bands), every test of the verdict as a z-value against the joint band,
    and y against the re-simulated output."""
    x = v.input_name
    fig = make_subplots(rows=2, cols=2, horizontal_spacing=0.08, vertical_spacing=0.2, subplot_titles=(
        "autocorrelation of ε", f"cross-correlation of ε with the past of {x}",
        f"ε against {x}, {x}², {x}³: |z| (the verdict)", f"y, re-simulated: fit {v.fit_y:.0f} %"))
    fig.add_bar(x=v.lags, y=v.autocorr, row=1, col=1, name="r_ε(τ)", marker_color="#4c78a8",
                showlegend=False)
    bad = set(v.outside())
    fig.add_bar(x=v.cross_lags, y=v.crosscorr, row=1, col=2, name=f"r_ε{x}(τ)",
                marker_color=["#e45756" if int(t) in bad else "#4c78a8" for t in v.cross_lags],
                showlegend=False)
    _band(fig, v.lags, v.autocorr_band, 1, 1, name="99 % band", color="#888", dash="dash")
    _band(fig, v.cross_lags, v.crosscorr_band, 1, 2, name="99 % band per lag", color="#888", dash="dash")
    _band(fig, v.cross_lags, v.joint_band, 1, 2, name="joint 99 % band", color="#e45756", dash="dot")
    dep = v.dependence
    colors = {"linear": "#4c78a8", "quadratic": "#f58518", "cubic": "#54a24b"}
    for i, test in enumerate(dep.tests):
        fig.add_scatter(x=dep.lags, y=np.abs(dep.correlation[i]) / dep.sigma[i], row=2, col=1,
                        mode="lines+markers", name=f"{test} test", marker=dict(size=4),
                        line=dict(color=colors.get(test, "#888"), width=1.2))
    _band(fig, dep.lags, dep.joint_z(), 2, 1, name="joint 99 % band (the verdict)", color="#e45756",
          dash="dot", legend=True)
    t = np.arange(y.size)
    fig.add_scatter(x=t, y=y, row=2, col=2, name="y measured", line=dict(color="#9d9d9d", width=1))
    fig.add_scatter(x=t, y=v.y_sim, row=2, col=2, name="re-simulated", line=dict(color="#f58518", width=1.5))
    fig.update_xaxes(title_text="lag τ", row=1, col=1)
    fig.update_xaxes(title_text="lag τ", row=1, col=2)
    fig.update_xaxes(title_text="lag τ", row=2, col=1)
    fig.update_yaxes(title_text="|z|", rangemode="tozero", row=2, col=1)
    fig.update_xaxes(title_text="t", range=[0, min(SHOWN, y.size)], row=2, col=2)
    fig.update_layout(height=620, margin=dict(l=60, r=20, t=48, b=80), hovermode="closest",
                      legend=dict(orientation="h", y=-0.12, yanchor="top", x=0))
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
    (st.success if v.adequate else st.warning)(
        rest[0] + ".", icon=":material/check_circle:" if v.adequate else ":material/warning:")
    st.caption(f"{first}. {rest[1]}. Top right: the correlation of ε with the input's past, dashed "
               "the 99 % band of each lag (it accounts for the fit), dotted the joint band over lags "
               "0…M. Bottom left: every test of the verdict — the linear one of MATLAB's `resid`, and "
               "the quadratic and cubic ones of Billings & Voon that see a wrong nonlinearity — as "
               "|correlation| over its standard deviation, against the joint 99 % band of all of them.")
    display.chart(figure(v, problem.data.y), key=f"fig_validation_{key}")
