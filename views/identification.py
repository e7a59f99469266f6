"""Identification: Gauss–Newton on the Hansen scheme's criterion, drawn live."""

import streamlit as st

from hansen_app import downloads, live, report_view, safe, state
from hansen_app.compute import experiment_key, weakly
from hansen_app.settings import spec_key
from hansen_app.widgets import explain, prepared_or_last_good
from hansen_core import HansenError

STORE = "_ident_result"
CAPTION = ("Fit θ of the model P(θ) — by default b̂/(z + â) ∘ backlash(ŵ) (6.10) — to the α, β of "
           "the current experiment by Gauss–Newton (5.7)–(5.10).")
EXPLAIN = """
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

**The cost surface** shows V_N (5.7) over two parameters, the others held at θ̂ or at the truth,
with the Gauss–Newton path projected on it. **Next iteration** takes one step at a time from
θ[0] and draws it there; **Reset steps** goes back to θ[0].
"""

settings = state.settings()
prepared, invalid, _ = prepared_or_last_good(settings)  # while invalid, the last valid one's
samples = prepared.data.n if prepared is not None else 0
live.recover(STORE)  # before the controls: a run stopped or cut short is a result to watch
live.restore(STORE)
current = {"exp_key": experiment_key(settings.experiment, settings.factors)}
# What the room watches (a run live, its result, step mode) is laid out for a 1280×720
# projector: no title or prose above it, the options folded (issue 23).
watching = live.watching(STORE, settings, current)
if not watching:
    st.title("Identification")
    st.caption(CAPTION)
    explain(EXPLAIN)
# The "Press Run" hint goes above the options: a live run folds the header away, and an
# element of the last script run stays on the page, faded, until this run draws something
# at its place. Here the run's first element (its progress) takes the hint's place at once;
# as the last element of the page it stayed under the live chart for the whole run (issue 23).
hint = st.empty()
if prepared is None:
    st.page_link("views/experiment.py", label="Fix the experiment", icon=":material/tune:")
    st.stop()

# a run fits the experiment on screen or none: not the last valid one behind an error
blocked = ("the experiment's settings are invalid (the error above); fix them on the Experiment page"
           if invalid is not None else None)
pause, run = live.controls(samples, step_store=STORE, blocked=blocked, fold=watching,
                           about=(CAPTION, EXPLAIN))
settings = state.settings()  # with the controls' changes

try:  # one problem for the run and the result plots; a bad data filter L is reported here
    prob = settings.ident.problem(prepared.data, prepared.factors)
except HansenError as exc:
    prob = None
    st.error(safe.message(exc), icon=":material/error:")
truth = prepared.data.settings.plant.true_theta(settings.ident.structure())
if run and prob is not None:
    experiment, factors = prepared.specs  # the settings on screen (Run is off while they are invalid)
    live.run(STORE, prob, settings.ident, truth, pause, keep=True, exp_key=prepared.key,
             computed_with={**experiment.to_dict(), **factors.to_dict()})
# step mode: the surface the steps move on beside their status, both under the buttons
steps, surface = live.steps_with_surface(STORE, prob, settings, current, truth,
                                         current["exp_key"] + spec_key(settings.ident), exp_key=prepared.key)


def data_download(saved):
    get = weakly(prepared)  # neither `prob` nor `prepared` is held by the buttons
    st.download_button("Data CSV (with α, β)", downloads.experiment_csv(get),
                       file_name="hansen_data.csv", mime="text/csv", on_click="ignore",
                       key="dl_data_ident", icon=":material/download:", disabled=invalid is not None,
                       help="off while the experiment's settings are invalid: it would export the "
                            "last valid one's data" if invalid is not None else None)
    # the report needs the problem the run was fitted on: the same data and identification settings
    same = saved.matches({"exp_key": prepared.key}, spec_key(settings.ident))
    recipe = report_view.problem_recipe(settings.ident, get)
    report_view.report_button(recipe if same and prob is not None else None, saved.result,
                              report_view.sections(settings), key="ident", truth=saved.truth)


if live.show_result(STORE, settings, current=current, problem=prob, extra_downloads=data_download,
                    after_estimate=surface) is None and steps is None:
    hint.info("Press **Run** to start from θ[0], or **Next iteration** to take one Gauss–Newton "
              "step at a time. The experiment is the one on the Experiment page (default: the "
              "paper's example).")
