"""Experiment: the closed loop of Figure 1.1, its factors, and the signals α and β."""

import json

import numpy as np
import streamlit as st

from hansen_app import downloads, figures, safe, state
from hansen_app.checks import experiment_checks, loop_poles
from hansen_app.compute import weakly
from hansen_app.display import chart, inputs, loop_fails, reduced, run_estimate, show_checks
from hansen_app.settings import (CONTROLLER_NONLINEARITY_CHOICES, NOMINAL_NONLINEARITIES, NONLINEARITY_LABEL, ORDERS,
                                 ExperimentSpec)
from hansen_app.widgets import explain, prepared_or_last_good
from hansen_core import HansenError
from hansen_core.youla import alpha_linear
from hansen_core.io import safe_cells
from hansen_core.nonlinear import NONLINEARITY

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

**A nonlinear controller.** With a static nonlinearity φ_c on the control error — an error
limiter (saturation) or a controller that ignores small errors (dead-zone) — C = C_lin ∘ φ_c and
U_l = U_lin ∘ φ_c is nonlinear. Then α = V_l u − U_l(−y) (first line of section 4.2) must be
computed from the measured u and y, so it carries the noise: the noise enters in two places,
(4.3)–(4.4), and the scheme is biased at low SNR more than with a linear C.

**The backlash plot** shows p against u: moving up, p = u − w/2; moving down, p = u + w/2;
between the two lines the backlash is stuck and p stays constant — the hysteresis loop.
""")

#: The plant's linear part by order (na = nb), one label for each of ORDERS. (Bound methods
#: of dicts, not lambdas, as format functions: a lambda defined in a page holds the page's
#: globals, and with them its experiment, for as long as Streamlit keeps the widget.)
LINEAR_LABEL = {1: "b/(z+a)", 2: "(b1 z + b2)/(z² + a1 z + a2)",
                3: "(b1 z² + b2 z + b3)/(z³ + a1 z² + a2 z + a3)"}

# Three columns and the controller below: four side by side were too narrow at 1280 px (labels
# wrapped, radio options broke mid-word, the SNR and the reset button were cut).
with inputs("Experiment settings"):  # folded in projector mode
    left, mid, right = st.columns(3, gap="medium")
    with left:
        st.subheader("Plant P (6.1)")
        order = state.choice(st, "linear part", "experiment", "plant_order", ORDERS, horizontal=True,
                             format_func=LINEAR_LABEL.get)
        kind = state.choice(st, "nonlinearity", "experiment", "plant_nl", tuple(NONLINEARITY_LABEL),
                            format_func=NONLINEARITY_LABEL.get, horizontal=True,
                            help="backlash (6.2)–(6.3) as in the paper, or a static dead-zone or saturation")
        one = order == 1
        record = NONLINEARITY[kind]
        for name in state.group("experiment").structure().param_names:  # the plant's θ (6.1)
            key = ExperimentSpec.plant_field(name)
            if name in record.parameters:
                i = record.parameters.index(name)
                state.number(st, f"{name}  ({record.parameter_labels[i]})", "experiment", key, step=0.01,
                             format="%.4f", help=f"{record.parameter_labels[i]}, "
                             f"{'>' if record.lower_open[i] else '>='} {record.lower[i]:g}")
            elif name.startswith("a"):
                state.number(st, "a  (pole at z = −a)" if one else name, "experiment", key,
                             min_value=-5.0, max_value=5.0, step=0.05, format="%.4f",
                             help=("y_t = −a y_{t−1} + b p_{t−1}. |a| < 1: a stable plant; a = −1: an "
                                   "integrator; |a| > 1: unstable. The plant may be unstable when C "
                                   "stabilises the loop." if one else
                                   "the plant may be open-loop unstable when C stabilises the loop")
                             if name in ("a", "a1") else None)
            else:
                state.number(st, "b  (gain)" if one else name, "experiment", key, min_value=-10.0,
                             max_value=10.0, step=0.05, format="%.4f")
    with mid:
        st.subheader("Noise v = H e")
        state.number(st, "σ²  (variance of e)", "experiment", "sigma2", step=1e-6, format="%.2e",
                     help="paper: 0 and 5·10⁻⁶ (the paper says about 24 dB; the SNR "
                          "measured here is about 25 dB)")
        c1, c2 = st.columns(2, vertical_alignment="bottom")
        state.text(c1, "H num", "experiment", "h_num",
                   help="numerator of H, coefficients in descending powers of z")
        state.text(c2, "H den", "experiment", "h_den",
                   help="denominator of H in descending powers of z: num 1, 0 and den 1, -0.9 give "
                        "H = z/(z − 0.9), the coloured noise of Compare methods; num 1 gives 1/(z − 0.9)")
        snr_slot = st.empty()
    with right:
        st.subheader("Reference")
        state.number(st, "std of r", "experiment", "r_std", step=0.01, format="%.4f",
                     help="r white Gaussian, r1 = r2 = r/2 (6.4); 0.1 gives rms(y) ≈ 0.04 as in the paper")
        state.number(st, "low-pass pole of r (0 = white)", "experiment", "r_pole", step=0.05, format="%.2f",
                     help="r filtered by √(1−ρ²)·z/(z − ρ), variance kept")
        c1, c2 = st.columns(2, vertical_alignment="bottom")
        state.number(c1, "N (samples)", "experiment", "n", step=500)
        state.number(c2, "seed", "experiment", "seed", step=1)
        seconds = run_estimate(state.group("experiment").n)
        if seconds:
            st.warning(f"N = {state.group('experiment').n}: one identification takes about {seconds:.0f} s "
                       "here, a Monte Carlo study that many times its runs.", icon=":material/schedule:")
    st.subheader("Controller C and coprime factors")
    st.caption("Every transfer function is num/den with coefficients in descending powers of z: "
               "num 0.6, den 1, 0.1 is 0.6/(z + 0.1).")
    ctrl, nominal, more = st.columns(3, gap="medium")
    with ctrl:
        c1, c2 = st.columns(2, vertical_alignment="bottom")
        state.text(c1, "C numerator", "experiment", "c_num")
        state.text(c2, "C denominator", "experiment", "c_den")
        c_kind = state.choice(st, "φ_c on the control error", "experiment", "c_nl", CONTROLLER_NONLINEARITY_CHOICES,
                              format_func={"none": "none (linear C)", **NONLINEARITY_LABEL}.get, horizontal=True,
                              help="C = C_lin ∘ φ_c: an error limiter (saturation) or a controller that ignores "
                                   "small errors (dead-zone). U_l = U_lin ∘ φ_c is then nonlinear, α is computed "
                                   "from u and y (section 4.2) and the noise enters it too (4.3)")
        if c_kind != "none":
            state.number(st, "φ_c level / width", "experiment", "c_nl_par", step=0.01, format="%.3f",
                         help="saturation: |e| clipped at this level (> 0); dead-zone: errors within half "
                              "this width give no control (>= 0)")
        mode = state.choice(st, "Coprime factors", "factors", "mode", ("computed", "explicit"), horizontal=True,
                            format_func={"computed": "from C and P0", "explicit": "enter N_l, D_l, U_l, V_l"}.get)
    if mode == "computed":
        with nominal:
            c1, c2 = st.columns(2, vertical_alignment="bottom")
            state.text(c1, "P0 numerator", "factors", "p0_num")
            state.text(c2, "P0 denominator", "factors", "p0_den")
        with more:
            p0_kind = state.choice(st, "φ0 of P0", "factors", "p0_nl", NOMINAL_NONLINEARITIES,
                                   format_func={"none": "none", **NONLINEARITY_LABEL}.get,
                                   horizontal=True,
                                   help="a known static nonlinearity: P0 = (n/d) ∘ φ0 makes N_l nonlinear")
            if p0_kind != "none":
                state.number(st, "φ0 width / level", "factors", "p0_nl_par", step=0.01, format="%.3f")
    else:
        for col, pairs in ((nominal, (("nl", "N_l"), ("dl", "D_l"))), (more, (("ul", "U_l"), ("vl", "V_l")))):
            for pre, name in pairs:
                c1, c2 = col.columns(2, vertical_alignment="bottom")
                state.text(c1, f"{name} numerator", "factors", f"{pre}_num")
                state.text(c2, f"{name} denominator", "factors", f"{pre}_den")
    st.button("Reset to the paper's example", on_click=state.reset, args=(("experiment", "factors"),),
              key="reset_experiment", icon=":material/restart_alt:")

settings = state.settings()
try:  # the current settings' poles, also when C does not stabilise the plant
    poles = loop_poles(settings.experiment.plant(), settings.experiment.controller())
except HansenError:
    poles = None
prepared, error, stale = prepared_or_last_good(settings)

st.divider()
checks_slot = st.container()  # filled below, once the experiment is known
pole_col, text_col = st.columns([0.4, 0.6], gap="medium")
with pole_col:  # drawn also when the settings are invalid: an unstable loop shows why
    if poles is not None:
        st.markdown("**Poles: the plant on its own (×) and the loop with C (○)**")
        chart(figures.pole_map(poles.open_loop, poles.closed_loop), key="fig_poles")
        st.caption(poles.caption())
with text_col:
    st.markdown("""
**Stable loop, maybe unstable plant.** A pole outside the unit circle (or on it, as an
integrator's at z = 1) makes the plant unstable on its own: left alone its output drifts
away. What the Hansen scheme needs is that C stabilises the loop — the closed-loop poles, the
roots of χ = n·nc + d·dc, inside the circle. Its model loop (5.4) runs P(θ) in closed loop
with C, so it stays stable too. The direct method runs the model open loop and cannot.
""")
if prepared is None:
    st.stop()

data, f = prepared.data, prepared.factors
noise_free = not np.isfinite(prepared.snr_db)
snr_slot.metric("SNR (noise free, σ² = 0)" if noise_free else "SNR", "∞" if noise_free else f"{prepared.snr_db:.1f} dB",
                help="10 log10(mean(y − v)² / var v)")
with checks_slot:
    show_checks(experiment_checks(f, data, error, prepared.coprimeness), error, loop_fails(settings, poles, error))
with text_col.expander("The factors (6.5)–(6.7)", expanded=False):
    # P0 = D_l⁻¹N_l and C = V_l⁻¹U_l as products carry the factors' common pole: shown cancelled
    st.code(f.describe() + f"\n\nC  = V_l⁻¹ U_l = {reduced(f.controller)}\nP0 = D_l⁻¹ N_l = {reduced(f.nominal)}",
            language=None)

t = np.arange(data.n)
st.caption(f"Time plots {figures.time_note(data.n)}; drag to zoom in.")
tabs = st.tabs(["Signals r, u, y, v", "α and β", "Nonlinearity: p against u"])
with tabs[0]:
    chart(figures.signals(t, data.r, data.u, data.y, data.v if data.settings.sigma2 else None),
          key="fig_signals")
with tabs[1]:
    nonlinear_c = f.controller_nonlinearity is not None
    if nonlinear_c:
        st.caption(f"C = {safe.escape(f.control_law)} is nonlinear: α = V_l u − U_l(−y) (section 4.2) is computed from "
                   "the measured u and y, so it carries the noise — the noise enters twice, (4.3)–(4.4). "
                   "Dashed: the α a linear controller's factors would give, U_lin r1 + V_l r2.")
    chart(figures.alpha_beta(t, prepared.alpha, prepared.beta,
                             alpha_linear=alpha_linear(data, f) if nonlinear_c else None), key="fig_alpha_beta")
with tabs[2]:
    plant = data.settings.plant
    if plant.structure.nonlinearity == "none":
        st.caption("The plant is linear: p = u.")
    width = plant.theta[-1] if plant.structure.nonlinearity == "backlash" else None
    chart(figures.nonlinearity_plot(data.u, data.p, width), key="fig_backlash")

st.subheader("Export")
if stale:
    st.caption("Export is off while the settings above are invalid: the plots show the last valid "
               "settings' data, which is not what the settings say.")
d1, d2 = st.columns(2)
d1.download_button("Data CSV (t, r1, r2, u, y, alpha, beta)",
                   downloads.experiment_csv(weakly(prepared)),  # built on click, not per rerun
                   file_name="hansen_data.csv", mime="text/csv", on_click="ignore",
                   key="dl_data", icon=":material/download:", disabled=stale)
d2.download_button("Settings JSON", json.dumps(safe_cells(  # no text cell starts a formula (issue 26)
    {"experiment": {**settings.experiment.to_dict(), **settings.factors.to_dict()},
     "core": data.settings.to_dict(), "factors": f.to_dict()}), indent=2),
    file_name="hansen_experiment.json", mime="application/json", on_click="ignore",
    key="dl_settings", icon=":material/download:", disabled=stale)
