"""Compare methods: the closed-loop lecture in one page — every method beside the Hansen scheme,
under white and coloured noise, on a linear or a nonlinear plant."""

import streamlit as st

from hansen_app import figures, safe, state
from hansen_app.checks import refusal_note, study_settings_note, without_refused
from hansen_app.studies import (BIASED_SE, UNBIASED_SE, bias_table, compare_notes, consistency_table, largest_bias,
                                level_labels, method_table, plan, run_studies, stopped)
from hansen_app.display import ROW_PX, chart, inputs
from hansen_app.figures import shared_ranges
from hansen_app.settings import COMPARE_PLANT_LABEL, COMPARE_PLANTS
from hansen_app.checks import refusals
from hansen_app.widgets import explain, refusals_of
from hansen_core import METHOD_LABELS, METHODS, HansenError

RESULT = "_compare_result"
#: The two studies: key in the result, label of the progress bar.
NOISES = (("white", "white noise"), ("coloured", "coloured noise"))

st.title("Compare methods")
st.caption("The closed-loop lecture in one page: the classical methods beside the Hansen scheme, side by "
           "side, with white and with coloured noise, on a linear or a nonlinear plant.")
explain("""
Under feedback the plant input u depends on past noise through the controller. The **direct
method** fits P(θ) to (u, y) as if the loop were open. With **white** measurement noise the
model's output error is still uncorrelated with u's past, and the direct estimate is fine. With
**coloured** noise v = H e, H = z/(z − ρ) (v_t = ρ v_{t−1} + e_t), the noise at time t is
correlated with its own past, which fed back into u: the direct estimate is **biased**, however
many data you take. (Transfer functions are written in powers of z, as the coefficient fields
take them: this H is `H num` = 1, 0 and `H den` = 1, −ρ on the Experiment page.)

The **Hansen scheme** uses α = U_l r1 + V_l r2, which depends on the references only (6.8), as
the input of its open-loop problem β = R α: the noise does not enter the regressor, and the
estimate stays (nearly) unbiased at high SNR.

The classical methods (Forssell & Ljung, *Closed-loop identification revisited*, 1999; Van den
Hof & Schrama, 1993):

* **direct PEM** — the direct method with a noise model H = C/D fitted with the plant: consistent
  when H can describe the true noise, because its prediction error is then white;
* **indirect** — the closed loop [P(θ), C] simulated from the references and fitted to y: the
  references are independent of the noise, so it is consistent for any noise colour (and it
  handles an unstable plant, since the loop is stable);
* **two-stage** — a causal FIR of u on the references gives û, the input the references explain,
  then P(θ) is fitted from û to y; **projection** — the same with a non-causal FIR (also for a
  nonlinear controller).

These are the textbook's statements for **linear** loops. With a backlash in the plant the
noise-free u is a nonlinear function of r: a linear first stage cannot reproduce it, so the
two-stage and projection methods are biased even without noise — what the comparison shows.
""")

with inputs("Comparison settings"):
    c1, c2 = st.columns([0.45, 0.55], gap="medium")
    state.choice(c1, "plant", "compare", "plant", COMPARE_PLANTS, format_func=COMPARE_PLANT_LABEL.get,
                 help="a prepared loop is identified with a model of its own family from its default θ[0]; "
                      "the Experiment page's loop with the Identification page's model")
    state.multi(c2, "methods", "compare", "methods", METHODS, widget="multiselect", format_func=METHOD_LABELS.get)
    c1, c2, c3, c4 = st.columns(4, gap="medium")
    with c1:
        kind = state.choice(st, "noise level given as", "compare", "kind", ("sigma2", "snr"), horizontal=True,
                            format_func={"sigma2": "σ²", "snr": "SNR (dB)"}.get)
        if kind == "sigma2":
            state.number(st, "σ² (variance of e)", "compare", "sigma2", step=1e-6, format="%.1e")
        else:
            state.number(st, "SNR (dB), both noise models", "compare", "snr", step=5.0, format="%.1f")
    state.slider(c2, "pole ρ of H = z/(z − ρ)", "compare", "rho", 0.0, 0.98, 0.02)
    state.number(c3, "realizations K", "compare", "runs", step=10)
    with c4:
        st.markdown("&nbsp;")
        go = st.button("Compare", type="primary", key="cmp_run", icon=":material/play_arrow:")

settings = state.settings()
methods = settings.compare.methods
uses, ignored = study_settings_note(settings.ident)
if settings.compare.plant == "experiment":
    st.caption(uses)
else:
    st.caption(f"The loop: {COMPARE_PLANT_LABEL[settings.compare.plant]}, identified with a model of its own family "
               "from its default θ[0]; N, the seed and the reference are the Experiment page's.")
    ignored = None
if ignored:
    st.warning(ignored, icon=":material/warning:")
if not methods:
    st.info("Choose at least one method.", icon=":material/info:")
    st.stop()
if settings.compare.plant == "experiment":
    refused = refusals_of(settings, methods)
else:
    try:
        refused = refusals(settings.compare.loop(settings.experiment.settings(), settings.coprime_factors())[0].plant,
                           methods)
    except HansenError:
        refused = {}
if refused:
    st.info(refusal_note(refused, methods), icon=":material/info:")


def _studies() -> list:
    """The comparison's two studies (label, settings), without the estimators refused."""
    studies = settings.compare.study_settings(settings.experiment.settings(), settings.coprime_factors(),
                                              settings.ident)
    runnable = [(label, without_refused(studies[key], refused)) for key, label in NOISES]
    return [(label, study) for label, study in runnable if study is not None]


try:
    planned = plan(_studies())  # timed before it runs: too long for the class server, it is not run
except HansenError:
    planned = None  # invalid settings: said when Compare is pressed
if planned is not None and planned.too_long:
    st.warning(planned.refusal(), icon=":material/schedule:")
    st.download_button("study.py (this comparison as a script)", planned.script(), file_name="study.py",
                       mime="text/x-python", key="cmp_script", icon=":material/terminal:")
    go = False
elif planned is not None and planned.seconds is not None:
    st.caption(f"{planned.identifications} identifications of N = {settings.experiment.n} samples"
               + planned.duration())

restored = state.restore("cmp_result")  # a reload or a shared link of a comparison
if restored is not None and RESULT not in st.session_state:
    st.session_state[RESULT] = restored

ended = stopped("cmp_stop")  # this run is the one the Stop button asked for: keep what was finished
if ended is not None:
    st.session_state[RESULT] = {key: ended.results.get(label) for key, label in NOISES} | {
        "rho": settings.compare.rho, "plant": settings.compare.plant,
        "notes": {key: ended.notes[label] for key, label in NOISES if label in ended.notes}}
    state.keep("cmp_result", st.session_state[RESULT])  # for a reload or the page's link
if go:
    try:
        runnable = _studies()
        if not runnable:
            raise HansenError("none of the chosen methods can identify this plant")
        results = run_studies(runnable, "cmp_stop")
        st.session_state[RESULT] = {key: results.get(label) for key, label in NOISES} | {
            "rho": settings.compare.rho, "plant": settings.compare.plant, "notes": {}}
        state.keep("cmp_result", st.session_state[RESULT])
    except HansenError as exc:
        st.error(safe.message(exc), icon=":material/error:")

saved = st.session_state.get(RESULT)
if saved is not None:
    snrs = [float(saved[key].runs["snr_db"].mean()) for key, _ in NOISES if saved[key] is not None]
    if len(snrs) == 2 and abs(snrs[0] - snrs[1]) < 1.0:
        st.caption(f"Both noise models at the same SNR, about {snrs[0]:.0f} dB: σ² of the coloured noise is "
                   "scaled down by Σh² = 1/(1 − ρ²).")
    else:
        st.caption("The same σ² gives a lower SNR with the coloured noise: H amplifies e by "
                   "Σh² = 1/(1 − ρ²).")
    for note in saved["notes"].values():
        st.warning(note, icon=":material/stop_circle:")
shown = [saved[key] for key, _ in NOISES if saved[key] is not None] if saved is not None else []
if not shown:
    st.info("Press **Compare**: K realizations with white noise and K with coloured noise, each "
            "identified by every chosen method.")
    st.stop()

ranges = shared_ranges([res.runs for res in shown], shown[0].truth, shown[0].settings.structure.param_names)
st.caption("Both panels share their y axes, so the spread with white noise and the bias with coloured "
           "noise are read at one scale.")
cols = st.columns(2, gap="large")
for col, key, title in ((cols[0], "white", "white noise, H = 1"),
                        (cols[1], "coloured", f"coloured noise, H = z/(z − {saved['rho']:g})")):
    res = saved[key]
    with col:
        st.subheader(title)
        if res is None:
            st.caption("Not run: the comparison was stopped before this study had a finished realization.")
            continue
        names = res.settings.structure.param_names
        truth = res.truth
        runs_df = res.runs.assign(level=level_labels(res.runs))
        chart(figures.study_boxes(runs_df, truth, names, y_ranges=ranges), key=f"fig_cmp_{key}")
        table = bias_table(res, res.settings.methods)
        st.markdown("**bias** (mean estimate − truth)")
        st.dataframe(table, key=f"cmp_table_{key}",
                     column_config={c: st.column_config.NumberColumn(format="%.2e") for c in table.columns})
        st.caption("largest |bias|: " + ", ".join(f"{METHOD_LABELS[m]} {v:.1e}"
                                                  for m, v in largest_bias(res).items()))

labels = {"white": "white noise", "coloured": f"coloured noise (ρ = {saved['rho']:g})"}
table = method_table({key: saved[key] for key, _ in NOISES}, labels)
st.subheader("Every method, side by side")
st.markdown("**Bias, spread and RMSE** per method, noise and parameter; *bias / s.e.* is |bias| in standard errors "
            "of the mean (std/√K): within "
            f"{UNBIASED_SE:g} reads as unbiased, beyond {BIASED_SE:g} as biased.")
shown_table = table.drop(columns=["_method", "_noise"])
st.dataframe(shown_table, hide_index=True, key="cmp_methods_table", row_height=ROW_PX,
             height=min(ROW_PX * (len(shown_table) + 1) + 3, 600),
             column_config={"SNR (dB)": st.column_config.NumberColumn(format="%.1f"),
                            "true": st.column_config.NumberColumn(format="%.4g"),
                            **{c: st.column_config.NumberColumn(format="%.2e") for c in ("bias", "std", "rmse")},
                            "bias / s.e.": st.column_config.NumberColumn(format="%.1f")})
st.markdown("**Consistency**: what the textbook says, and what these numbers show")
st.table(consistency_table(table, labels).set_index("method"))  # a static table: its sentences wrap
nonlinear = shown[0].settings.base.plant.structure.nonlinearity != "none"
for note in compare_notes(table, labels, nonlinear):
    st.info(safe.message(note), icon=":material/lightbulb:")
