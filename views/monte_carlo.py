"""Monte Carlo: how accuracy depends on the noise level, per estimator."""

import streamlit as st

from hansen_app import figures, safe, state
from hansen_app.checks import refusal_note, study_settings_note, without_refused
from hansen_app.studies import (SUMMARY_FORMAT, controller_comparison, level_labels, noise_twice_note, plan,
                                run_studies, stopped, summary_table)
from hansen_app.display import ROW_PX, chart, inputs, study_size
from hansen_app.widgets import explain, refusals_of
from hansen_core import METHOD_LABELS, METHODS, HansenError
from hansen_core.io import safe_cells

RESULT = "_mc_result"
#: The same study with the controller's linear part alone (φ_c removed), when asked for.
RESULT_LINEAR = "_mc_result_linear"
#: Why the result shown is a part of the study asked for (set by a press of Stop).
STOPPED_NOTE = "_mc_stopped_note"
LABEL = "Monte Carlo"
LABEL_LINEAR = "Monte Carlo, linear C"

st.title("Monte Carlo")
st.caption("Repeat the experiment K times per noise level with independent noise and see the spread "
           "of the estimates: bias, standard deviation and RMSE per parameter.")
explain("""
The paper only says that *the accuracy of the final parameter estimates decreases with σ²
increasing*. Here that is measured: for each noise level, K realizations of the experiment of
the **Experiment** page (same settings, new seeds from one `SeedSequence`) are identified from
θ[0]. Each box shows the K estimates of one parameter; the dashed green line is the truth.

* **bias** = mean(θ̂) − θ, **std** = spread of θ̂, **RMSE** = √(bias² + std²).
* The Hansen scheme relies on a small-noise linearization of R (section 4.2 b): at low SNR its
  estimates become biased, too.
* With a **nonlinear controller** (φ_c on the control error, Experiment page) α is computed
  from the measured u and y and carries the noise (4.3): switch on *also with the linear
  controller* to see, at the same SNRs, what that adds to the bias.
* The **direct method** fits P(θ) to (u, y) and ignores the feedback. With white noise it is
  fine; with coloured noise under feedback it is biased — see **Compare methods**.
""")
DIRECT_WINS = (
    "**Why the direct method can win here.** With white noise (H = 1, the default) the direct "
    "method's noise model — white output error — is the true one, so it is consistent: unbiased "
    "for large N, and with a smaller spread than the Hansen scheme, which fits R from α and β and "
    "pays for the detour. The direct method is biased when its noise model is wrong, e.g. coloured "
    "noise under feedback: see **Compare methods**, or set H on the Experiment page.")

with inputs("Study settings"):
    c1, c2, c3 = st.columns([0.35, 0.4, 0.25], gap="medium")
    with c1:
        state.choice(st, "noise levels given as", "study", "kind", ("sigma2", "snr"), horizontal=True,
                     format_func={"sigma2": "σ²", "snr": "SNR (dB)"}.get)
        state.text(st, "levels (comma separated)", "study", state.group("study").levels_field)
    with c2:
        state.number(st, "realizations K per level", "study", "runs", step=10)
    # the page's width: in a column its chips were cut ("direct meth…")
    state.multi(st, "estimators", "study", "methods", METHODS, widget="multiselect",
                format_func=METHOD_LABELS.get)
    if state.group("experiment").c_nl != "none":
        state.toggle(st, "also with the linear controller C_lin (φ_c removed), at the same levels", "study",
                     "linear_too", help="runs the study twice: with C = C_lin ∘ φ_c as set on the Experiment "
                     "page, and with C_lin alone — the bias the noise adds by entering α (4.3)")
settings = state.settings()
uses, ignored = study_settings_note(settings.ident)
refused = refusals_of(settings, settings.study.methods)


def _studies() -> list:
    """The page's studies (label, settings): the study, and its twin with the linear C when asked for."""
    base, factors = settings.experiment.settings(), settings.coprime_factors()
    study = without_refused(settings.study.study_settings(base, factors, settings.ident), refused)
    twin = settings.study.linear_twin(base, factors, settings.ident)
    twin = without_refused(twin, refused) if twin is not None else None
    return [] if study is None else [(LABEL, study)] + ([(LABEL_LINEAR, twin)] if twin is not None else [])


try:
    planned = plan(_studies())  # timed before it runs: too long for the class server, it is not run
except HansenError:
    planned = None  # invalid settings: said when Run is pressed
with c3:
    st.markdown("&nbsp;")
    go = st.button("Run study", type="primary", key="mc_run", icon=":material/play_arrow:",
                   disabled=planned is not None and planned.too_long)
st.caption(uses)
if ignored:
    st.warning(ignored, icon=":material/warning:")
if refused:
    st.info(refusal_note(refused, settings.study.methods), icon=":material/info:")
if planned is not None and planned.too_long:
    st.warning(planned.refusal(), icon=":material/schedule:")
    st.download_button("study.py (this study as a script)", planned.script(), file_name="study.py",
                       mime="text/x-python", key="mc_script", icon=":material/terminal:")

def _keep() -> None:
    """Keep the study shown for a reload or the page's link (:func:`hansen_app.state.keep`)."""
    state.keep("mc_result", {k: st.session_state.get(k) for k in (RESULT, RESULT_LINEAR, STOPPED_NOTE)})


restored = state.restore("mc_result")  # a reload or a shared link of a study
if restored is not None and RESULT not in st.session_state:
    st.session_state.update(restored)

ended = stopped("mc_stop")  # this run is the one the Stop button asked for: keep what was finished
if ended is not None:
    st.session_state[RESULT] = ended.results.get(LABEL)
    st.session_state[RESULT_LINEAR] = ended.results.get(LABEL_LINEAR)
    st.session_state[STOPPED_NOTE] = " ".join(n for n in (ended.notes.get(LABEL), ended.notes.get(LABEL_LINEAR))
                                              if n) or None  # none if it had just finished
    _keep()
if go:
    try:
        studies = _studies()
        if studies:
            done = run_studies(studies, "mc_stop")
            st.session_state[RESULT] = done[LABEL]
            st.session_state[RESULT_LINEAR] = done.get(LABEL_LINEAR)
            st.session_state.pop(STOPPED_NOTE, None)
            _keep()
    except HansenError as exc:
        st.error(safe.message(exc), icon=":material/error:")

result = st.session_state.get(RESULT)
note = st.session_state.get(STOPPED_NOTE)
if note:
    st.warning(note, icon=":material/stop_circle:")
if result is None:
    st.info(f"Choose the levels and press **Run study**. {study_size(settings, refused, planned)}",
            icon=":material/info:")
    st.stop()

runs_df = result.runs.assign(level=level_labels(result.runs))
chart(figures.study_boxes(runs_df, result.truth, result.settings.structure.param_names), key="fig_mc_boxes")
if "direct" in result.settings.methods and result.settings.base.noise.order == 0:  # white noise
    st.info(DIRECT_WINS, icon=":material/lightbulb:")
summary = result.summary
st.markdown("**Bias, standard deviation and RMSE** per estimator, noise level and parameter")
table = summary_table(summary)
st.dataframe(table, hide_index=True, key="mc_summary", row_height=ROW_PX,  # every row, no blank ones
             height=ROW_PX * (len(table) + 1) + 3,
             column_config={c: st.column_config.NumberColumn(format=f) for c, f in SUMMARY_FORMAT.items()})
failed = int((~result.runs["success"]).sum())
if failed:
    st.caption(f"{failed} of {len(result.runs)} runs (every level and estimator together) did not converge: "
               "the column *converged* counts those that did, per row; the others' last estimate is "
               "still in the bias and spread (the status column of the runs CSV says why each stopped), "
               "and *no estimate* counts the runs that ended without one.")
linear = st.session_state.get(RESULT_LINEAR)
if linear is not None:
    law = result.settings.base.control_law
    st.subheader("The same study with the linear controller C_lin alone")
    chart(figures.study_boxes(linear.runs.assign(level=level_labels(linear.runs)), linear.truth,
                              linear.settings.structure.param_names), key="fig_mc_boxes_linear")
    comparison = controller_comparison(result, linear)
    st.markdown(f"**Bias under C = {safe.escape(law)} and under C_lin = {safe.escape(law.linear)}**, "
                "per estimator, level and parameter")
    st.dataframe(comparison, hide_index=True, key="mc_controllers", row_height=ROW_PX,
                 height=ROW_PX * (len(comparison) + 1) + 3,
                 column_config={c: st.column_config.NumberColumn(format="%.2e" if "bias" in c or "std" in c
                                                                 else "%.1f")
                                for c in comparison.columns if c not in ("method", "parameter")})
    st.info(safe.message(noise_twice_note(comparison, str(law))), icon=":material/lightbulb:")
d1, d2 = st.columns(2)
d1.download_button("Runs CSV (one row per run)", safe_cells(result.runs).to_csv(index=False),
                   file_name="hansen_mc_runs.csv", mime="text/csv", on_click="ignore",
                   key="dl_mc_runs", icon=":material/download:")
d2.download_button("Summary CSV", safe_cells(summary).to_csv(index=False), file_name="hansen_mc_summary.csv",
                   mime="text/csv", on_click="ignore", key="dl_mc_summary", icon=":material/download:")
