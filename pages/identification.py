"""Identification: Gauss–Newton on the Hansen scheme's criterion, drawn live."""

import streamlit as st

from hansen_app import live, state
from hansen_app.compute import experiment_key, prepare
from hansen_app.widgets import explain, keep_last_good
from hansen_core import HansenError, write_data_csv

STORE = "_ident_result"

st.title("Identification")
st.caption("Fit θ of the model P(θ) — by default b̂/(z + â) ∘ backlash(ŵ) (6.10) — to the α, β of "
           "the current experiment by Gauss–Newton (5.7)–(5.10).")
explain("""
**The predictor.** For a candidate θ the model loop z = V_l⁻¹(α − U_l P(θ) z) (5.4) is run
sample by sample and gives β(θ) = D_l P(θ) z − N_l z (5.3). At the true θ and without noise,
β(θ) = β exactly.

**The criterion and the step.** V_N(θ) = (1/2N) Σ ε², ε = L[β − β(θ)] (5.7). Each iteration
takes θ ← θ − γ H⁻¹ V_N′ (5.9) with H = (1/N) Σ ψ ψᵀ (5.10), where ψ = ∂β(θ)/∂θ comes from
the sensitivity equations (5.5)–(5.6). A step that raises V_N or leaves the model set
(ŵ < 0, an unstable model) is halved.

**Exact or paper gradient.** The paper's (6.11) sets the backlash derivative to zero while
the backlash is stuck. The *exact* variant carries the derivative of the backlash edge through
stuck samples — the true derivative, which matches finite differences. Both converge without
noise; with noise the paper's gradient can stop short of the minimum.

**A wrong model.** Choose a linear model (nonlinearity *none*) for the backlash plant and see
the estimate settle with a residual ε that the model cannot explain.

**The chart** is Figure 6.1: ŵ solid, â dashed, b̂ dotted; true values as thin dashed lines.
""")

settings = state.settings()
try:
    prepared, error = prepare(settings.experiment, settings.factors), None
except HansenError as exc:
    prepared, error = None, exc
prepared, _ = keep_last_good("experiment", prepared, error)
if prepared is None:
    st.page_link("pages/experiment.py", label="Fix the experiment", icon=":material/tune:")
    st.stop()

pause, run = live.controls()
live.recover(STORE)
settings = state.settings()  # with the controls' changes

try:  # one problem for the run and the result plots; a bad data filter L is reported here
    prob = settings.ident.problem(prepared.data, prepared.factors)
except HansenError as exc:
    prob = None
    st.error(f"{exc}", icon=":material/error:")
if run and prob is not None:
    live.run(STORE, prob, settings.ident, prepared.data.settings.plant.true_theta(settings.ident.structure()),
             pause, exp_key=prepared.key)


def data_download(saved):
    st.download_button("Data CSV (with α, β)",
                       write_data_csv(prepared.data, alpha=prepared.alpha, beta=prepared.beta),
                       file_name="hansen_data.csv", mime="text/csv", on_click="ignore",
                       key="dl_data_ident", icon=":material/download:")


if live.show_result(STORE, settings,
                    current={"exp_key": experiment_key(settings.experiment, settings.factors)},
                    problem=prob, extra_downloads=data_download) is None:
    st.info("Press **Run** to start from θ[0]. The experiment is the one on the "
            "Experiment page (default: the paper's example).")
