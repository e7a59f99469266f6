"""Identification: Gauss–Newton on the Hansen scheme's criterion, drawn live."""

import json
import time

import numpy as np
import pandas as pd
import streamlit as st

from hansen_app import figures, state
from hansen_app import spec as S
from hansen_app.compute import experiment_key, final_prediction, prepare, problem
from hansen_app.widgets import explain, keep_last_good
from hansen_core.errors import HansenError
from hansen_core.identify import gauss_newton, result_from_history
from hansen_core.io import write_data_csv, write_history_csv

LIVE, RESULT = "_ident_live", "_ident_result"
TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-9, 1e-10, 1e-12)

st.title("Identification")
st.caption("Fit θ = [â, b̂, ŵ] of P(θ) = b̂/(z + â) ∘ backlash(ŵ) (6.10) to the α, β of the "
           "current experiment by Gauss–Newton (5.7)–(5.10).")
explain("""
**The predictor.** For a candidate θ the model loop z = V_l⁻¹(α − U_l P(θ) z) (5.4) is run
sample by sample and gives β(θ) = D_l P(θ) z − N_l z (5.3). At the true θ and without noise,
β(θ) = β exactly.

**The criterion and the step.** V_N(θ) = (1/2N) Σ ε², ε = β − β(θ) (5.7). Each iteration
takes θ ← θ − γ H⁻¹ V_N′ (5.9) with H = (1/N) Σ ψ ψᵀ (5.10), where ψ = ∂β(θ)/∂θ comes from
the sensitivity equations (5.5)–(5.6). A step that raises V_N or leaves the model set
(ŵ < 0, |â| ≥ 1) is halved.

**Exact or paper gradient.** The paper's (6.11) sets the backlash derivative to zero while
the backlash is stuck. The *exact* variant carries the derivative of the backlash edge through
stuck samples — the true derivative, which matches finite differences. Both converge without
noise; with noise the paper's gradient can stop short of the minimum.

**The chart** is Figure 6.1: ŵ solid, â dashed, b̂ dotted; true values as thin dashed lines.
""")

spec = state.spec()
try:
    prepared, error = prepare(spec), None
except HansenError as exc:
    prepared, error = None, exc
prepared, stale = keep_last_good("experiment", prepared, error)
if prepared is None:
    st.page_link("pages/experiment.py", label="Fix the experiment", icon=":material/tune:")
    st.stop()

c1, c2, c3, c4 = st.columns(4, gap="medium")
with c1:
    st.markdown("**Initial θ[0]** (6.12)")
    state.number(st, "â[0]", "theta0_a", min_value=-0.999, max_value=0.999, step=0.05, format="%.4f")
    state.number(st, "b̂[0]", "theta0_b", min_value=-10.0, max_value=10.0, step=0.05, format="%.4f")
    state.number(st, "ŵ[0]", "theta0_w", min_value=0.0, max_value=5.0, step=0.01, format="%.4f")
with c2:
    st.markdown("**Gauss–Newton** (5.9)")
    state.number(st, "step γ", "step", min_value=0.01, max_value=1.0, step=0.05, format="%.2f")
    state.number(st, "most iterations", "iterations", min_value=1, max_value=1000, step=5)
    wk = state.seed_widget("tol", lambda v: min(TOLERANCES, key=lambda t: abs(np.log10(t) - np.log10(max(v, 1e-300)))))
    st.select_slider("tolerance on the relative change of θ", TOLERANCES, key=wk,
                     format_func=lambda t: f"{t:.0e}")
    state.commit("tol")
with c3:
    st.markdown("**Gradient ψ** (5.5)–(5.6)")
    state.choice(st, "variant", "gradient", ("exact", "paper"),
                 format_func={"exact": "exact sensitivities", "paper": "paper's (6.11)"}.get)
    fixed_default = [n for n in str(spec["fix"]).split(",") if n in ("a", "b", "w")]
    fixed = st.pills("hold fixed at θ[0]", ["a", "b", "w"], selection_mode="multi",
                     default=fixed_default, key="w_fix_pills")
    spec["fix"] = ",".join(fixed or [])
with c4:
    st.markdown("**Display**")
    pause = st.slider("pause per iteration (s)", 0.0, 1.0, 0.15, 0.05, key="pause",
                      help="slows the live chart down so a class can follow the iterations")
    run = st.button("Run identification", type="primary", key="run", icon=":material/play_arrow:")
    st.button("Stop", key="stop", icon=":material/stop:",
              help="stops a running identification and keeps the iterations done so far")

exp_key = experiment_key(spec)
ident_key = S.spec_json(spec, S.IDENT_KEYS)
names = ("a", "b", "w")

# A run that was interrupted (Stop, or leaving the page) left its iterations behind: keep them.
if LIVE in st.session_state:
    live = st.session_state.pop(LIVE)
    if live["records"]:
        st.session_state[RESULT] = {**live, "result": result_from_history(
            names, live["records"], status="stopped", fixed=live["fixed"])}

if run:
    try:
        prob = problem(prepared, spec["gradient"])
        options = S.ident_options(spec)
        live = {"records": [], "exp_key": prepared.key, "ident_key": ident_key,
                "gradient": spec["gradient"], "fixed": options["fixed"], "truth": prepared.truth}
        st.session_state[LIVE] = live
        progress = st.progress(0.0, text="starting …")
        chart = st.empty()
        run_id = time.time_ns()

        def show(record) -> bool:
            live["records"].append(record)
            frame = pd.DataFrame([{"iteration": r.iteration, **dict(zip(names, r.theta)), "cost": r.cost}
                                  for r in live["records"]])
            progress.progress(min(1.0, record.iteration / options["iterations"]),
                              text=f"iteration {record.iteration}: V_N = {record.cost:.3e}")
            chart.plotly_chart(figures.convergence(frame, names, prepared.truth),
                               key=f"live_{run_id}_{record.iteration}")
            if pause:
                time.sleep(pause)
            return False

        result = gauss_newton(prob, S.theta0(spec), callback=show, **options)
        st.session_state.pop(LIVE, None)
        st.session_state[RESULT] = {**live, "result": result}
        progress.empty()
        chart.empty()
    except HansenError as exc:
        st.session_state.pop(LIVE, None)
        st.error(f"{exc}", icon=":material/error:")

saved = st.session_state.get(RESULT)
if saved is None:
    st.info("Press **Run identification** to start from θ[0]. The experiment is the one on the "
            "Experiment page (default: the paper's example).")
    st.stop()

result = saved["result"]
if saved["exp_key"] != exp_key or saved["ident_key"] != ident_key:
    st.info("The settings changed since this run; the results below are from the earlier settings. "
            "Press **Run identification** to update them.", icon=":material/history:")
(st.success if result.success else st.warning)(
    f"{result.message}. {result.n_iter} iteration(s), {result.nfev} predictor runs, "
    f"V_N = {result.cost:.3e}.")

truth = saved["truth"]
st.plotly_chart(figures.convergence(result.to_frame(), result.param_names, truth), key="fig_convergence")

table = pd.DataFrame({
    "parameter": ["â", "b̂", "ŵ"],
    "true": [truth[n] for n in names],
    "estimate": result.theta,
    "error": result.theta - np.array([truth[n] for n in names]),
    "std. error": result.std_errors,
    "held fixed": [n in result.fixed for n in names],
})
left, right = st.columns([0.45, 0.55])
with left:
    st.markdown("**Estimate**")
    st.dataframe(table, hide_index=True, key="result_table",
                 column_config={"estimate": st.column_config.NumberColumn(format="%.8f"),
                                "true": st.column_config.NumberColumn(format="%.4f"),
                                "error": st.column_config.NumberColumn(format="%.2e"),
                                "std. error": st.column_config.NumberColumn(
                                    format="%.1e", help="approximate; assumes white ε")})
    st.caption("Standard errors from (λ̂ Σψψᵀ)⁻¹ with λ̂ the residual variance: an order of "
               "magnitude, since the noise in β is filtered, not white.")
with right:
    if saved["exp_key"] == prepared.key:
        beta_hat, eps = final_prediction(prepared, result, saved["gradient"])
        st.plotly_chart(figures.prediction(np.arange(prepared.data.n), prepared.beta, beta_hat, eps),
                        key="fig_prediction")
    else:
        st.caption("β(θ̂) is drawn for the experiment the run used; run again to see it for this one.")

st.subheader("Export")
d1, d2, d3 = st.columns(3)
d1.download_button("Iteration history CSV", write_history_csv(result), file_name="hansen_history.csv",
                   mime="text/csv", on_click="ignore", key="dl_history", icon=":material/download:")
d2.download_button("Data CSV (with α, β)",
                   write_data_csv(prepared.data, alpha=prepared.alpha, beta=prepared.beta),
                   file_name="hansen_data.csv", mime="text/csv", on_click="ignore", key="dl_data_ident",
                   icon=":material/download:")
d3.download_button("Settings and result JSON", json.dumps(
    {"settings": {k: spec[k] for k in S.DEFAULTS}, "result": result.to_json_dict()}, indent=2,
    allow_nan=False, default=float), file_name="hansen_run.json", mime="application/json",
    on_click="ignore", key="dl_run", icon=":material/download:")
