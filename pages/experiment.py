"""Experiment: the closed loop of Figure 1.1, its factors, and the signals α and β."""

import json

import numpy as np
import streamlit as st

from hansen_app import figures, state
from hansen_app.checks import experiment_checks
from hansen_app.compute import prepare
from hansen_app.settings import NONLINEARITY_LABEL
from hansen_app.widgets import explain, keep_last_good
from hansen_core import HansenError, write_data_csv

st.title("Experiment")
st.caption("Set up the closed loop u = r2 + C(r1 − y), y = P u + v (Figure 1.1) and look at "
           "what it produces. Every value starts at the paper's example (section 6).")

explain("""
**The loop (Figure 1.1).** The plant is P = b/(z+a) ∘ backlash(w) (6.1)–(6.3): the input u
first passes a backlash of width w — a gear with play: the output p only moves once u has
pushed through the dead band — and then first-order dynamics. A controller C (here C = 1,
(6.4)) closes the loop; the measurement noise v = H e is white Gaussian of variance σ².

**Why α and β.** Under feedback u is correlated with the noise, so fitting P to (u, y)
directly is biased. With left coprime factors C = V_l⁻¹U_l and P0 = D_l⁻¹N_l that satisfy
the Bezout identity N_l U_l + D_l V_l = 1, the signals α = U_l r1 + V_l r2 (6.8) and
β = −N_l u + D_l y (6.9) are related by β = R α (4.2) — an *open-loop* problem for the
Youla–Kučera parameter R, whose input α depends on the references only.

**The backlash plot** shows p against u: moving up, p = u − w/2; moving down, p = u + w/2;
between the two lines the backlash is stuck and p stays constant — the hysteresis loop.
""")

left, mid, right, far = st.columns(4, gap="medium")
with left:
    st.subheader("Plant P (6.1)")
    order = state.choice(st, "linear part", "experiment", "plant_order", (1, 2), horizontal=True,
                         format_func={1: "b/(z+a)", 2: "(b1 z + b2)/(z² + a1 z + a2)"}.get)
    kind = state.choice(st, "nonlinearity", "experiment", "plant_nl", tuple(NONLINEARITY_LABEL),
                        format_func=NONLINEARITY_LABEL.get, horizontal=True,
                        help="backlash (6.2)–(6.3) as in the paper, or a static dead-zone or saturation")
    one = order == 1
    state.number(st, "a  (pole at z = −a)" if one else "a1", "experiment", "a",
                 min_value=-0.999 if one else -1.999, max_value=0.999 if one else 1.999, step=0.05,
                 format="%.4f",
                 help="y_t = −a y_{t−1} + b p_{t−1}; |a| < 1 for a stable plant" if one else None)
    if not one:
        state.number(st, "a2", "experiment", "a2", min_value=-0.999, max_value=0.999, step=0.05,
                     format="%.4f")
    state.number(st, "b  (gain)" if one else "b1", "experiment", "b", min_value=-10.0, max_value=10.0,
                 step=0.05, format="%.4f")
    if not one:
        state.number(st, "b2", "experiment", "b2", min_value=-10.0, max_value=10.0, step=0.05, format="%.4f")
    if kind != "none":
        state.number(st, {"backlash": "w  (backlash width)", "deadzone": "w  (dead-zone width)",
                          "saturation": "c  (saturation level)"}[kind], "experiment", "w",
                     step=0.01, format="%.4f",
                     help="width of the dead band (6.2)–(6.3); 0 = linear" if kind != "saturation"
                     else "output limited to [−c, c]; must be > 0")
with mid:
    st.subheader("Noise v = H e")
    state.number(st, "σ²  (variance of e)", "experiment", "sigma2", step=1e-6, format="%.2e",
                 help="paper: 0 and 5·10⁻⁶ (the paper says about 24 dB; the SNR "
                      "measured here is about 25 dB)")
    c1, c2 = st.columns(2)
    state.text(c1, "H num", "experiment", "h_num",
               help="numerator of H, coefficients in descending powers of z")
    state.text(c2, "H den", "experiment", "h_den",
               help="denominator of H, e.g. 1, -0.9 for H = z/(z − 0.9)")
    snr_slot = st.empty()
with right:
    st.subheader("Reference")
    state.number(st, "std of r", "experiment", "r_std", step=0.01, format="%.4f",
                 help="r white Gaussian, r1 = r2 = r/2 (6.4); 0.1 gives rms(y) ≈ 0.04 as in the paper")
    state.number(st, "low-pass pole of r (0 = white)", "experiment", "r_pole", step=0.05, format="%.2f",
                 help="r filtered by √(1−ρ²)/(1 − ρ z⁻¹), variance kept")
    c1, c2 = st.columns(2)
    state.number(c1, "N (samples)", "experiment", "n", step=500)
    state.number(c2, "seed", "experiment", "seed", step=1)
with far:
    st.subheader("Controller")
    c1, c2 = st.columns(2)
    state.text(c1, "C numerator", "experiment", "c_num")
    state.text(c2, "C denominator", "experiment", "c_den")
    mode = state.choice(st, "Coprime factors", "factors", "mode", ("computed", "explicit"), horizontal=True,
                        format_func={"computed": "from C and P0", "explicit": "enter N_l, D_l, U_l, V_l"}.get)
    if mode == "computed":
        c1, c2 = st.columns(2)
        state.text(c1, "P0 numerator", "factors", "p0_num")
        state.text(c2, "P0 denominator", "factors", "p0_den")
        c1, c2 = st.columns(2)
        p0_kind = state.choice(c1, "φ0 of P0", "factors", "p0_nl", ("none", "deadzone", "saturation"),
                               format_func={"none": "none", "deadzone": "dead-zone",
                                            "saturation": "saturation"}.get,
                               help="a known static nonlinearity: P0 = (n/d) ∘ φ0 makes N_l nonlinear")
        if p0_kind != "none":
            state.number(c2, "φ0 width / level", "factors", "p0_nl_par", step=0.01, format="%.3f")
    else:
        for pre, name in (("nl", "N_l"), ("dl", "D_l"), ("ul", "U_l"), ("vl", "V_l")):
            c1, c2 = st.columns(2)
            state.text(c1, f"{name} numerator", "factors", f"{pre}_num")
            state.text(c2, f"{name} denominator", "factors", f"{pre}_den")
    st.button("Reset to the paper's example", on_click=state.reset, args=(("experiment", "factors"),),
              key="reset_experiment")

settings = state.settings()
try:
    prepared = prepare(settings.experiment, settings.factors)
    error = None
except HansenError as exc:
    prepared, error = None, exc
prepared, _ = keep_last_good("experiment", prepared, error)
if prepared is None:
    st.stop()

data, f = prepared.data, prepared.factors
snr_slot.metric("SNR", "∞ (noise free)" if not np.isfinite(prepared.snr_db) else f"{prepared.snr_db:.1f} dB",
                help="10 log10(mean(y − v)² / var v)")

st.divider()
for col, check in zip(st.columns(3), experiment_checks(f, data, error)):
    if check.passed is None:
        col.metric(check.label, check.value, help=check.reason)
    else:
        col.metric(check.label, check.value, delta="pass" if check.passed else "fail",
                   delta_color="normal" if check.passed else "inverse", delta_arrow="off",
                   help=check.reason)
with st.expander("The factors (6.5)–(6.7)", expanded=False):
    st.code(f.describe() + f"\n\nC  = V_l⁻¹ U_l = {f.controller}\nP0 = D_l⁻¹ N_l = {f.nominal}",
            language=None)

t = np.arange(data.n)
st.caption("Time plots open on the first 300 samples; drag to pan, double-click to see all N.")
tabs = st.tabs(["Signals r, u, y, v", "α and β", "Nonlinearity: p against u"])
with tabs[0]:
    st.plotly_chart(figures.signals(t, data.r, data.u, data.y, data.v if data.settings.sigma2 else None),
                    key="fig_signals")
with tabs[1]:
    st.plotly_chart(figures.alpha_beta(t, prepared.alpha, prepared.beta), key="fig_alpha_beta")
with tabs[2]:
    plant = data.settings.plant
    if plant.structure.nonlinearity == "none":
        st.caption("The plant is linear: p = u.")
    width = plant.theta[-1] if plant.structure.nonlinearity == "backlash" else None
    st.plotly_chart(figures.nonlinearity_plot(data.u, data.p, width), key="fig_backlash")

st.subheader("Export")
d1, d2 = st.columns(2)
d1.download_button("Data CSV (t, r1, r2, u, y, alpha, beta)",
                   write_data_csv(data, alpha=prepared.alpha, beta=prepared.beta),
                   file_name="hansen_data.csv", mime="text/csv", on_click="ignore",
                   key="dl_data", icon=":material/download:")
d2.download_button("Settings JSON", json.dumps(
    {"experiment": {**settings.experiment.to_dict(), **settings.factors.to_dict()},
     "core": data.settings.to_dict(), "factors": f.to_dict()}, indent=2),
    file_name="hansen_experiment.json", mime="application/json", on_click="ignore",
    key="dl_settings", icon=":material/download:")
