"""Compare methods: the Hansen scheme against the direct method, under white and coloured noise."""

import streamlit as st

from hansen_app import figures, safe, state
from hansen_app.checks import refusal_note, study_settings_note, without_refused
from hansen_app.studies import bias_table, largest_bias, level_labels, run_studies, stopped
from hansen_app.display import chart, inputs, run_estimate
from hansen_app.figures import shared_ranges
from hansen_app.settings import CompareSpec
from hansen_app.widgets import explain, refusals_of
from hansen_core import METHOD_LABELS, HansenError

RESULT = "_compare_result"
#: The two studies: key in the result, label of the progress bar.
NOISES = (("white", "white noise"), ("coloured", "coloured noise"))

st.title("Compare methods")
st.caption("Why closed-loop identification needs the Hansen scheme: the direct method against it, "
           "side by side, with white and with coloured noise.")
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
""")

with inputs("Comparison settings"):
    c1, c2, c3, c4 = st.columns(4, gap="medium")
    state.number(c1, "σ² (variance of e)", "compare", "sigma2", step=1e-6, format="%.1e")
    state.slider(c2, "pole ρ of H = z/(z − ρ)", "compare", "rho", 0.0, 0.98, 0.02)
    state.number(c3, "realizations K", "compare", "runs", step=10)
    with c4:
        st.markdown("&nbsp;")
        go = st.button("Compare", type="primary", key="cmp_run", icon=":material/play_arrow:")

settings = state.settings()
uses, ignored = study_settings_note(settings.ident)
st.caption(uses)
seconds = run_estimate(settings.experiment.n, 2 * len(CompareSpec.METHODS) * settings.compare.runs)
if seconds:
    st.warning(f"N = {settings.experiment.n}: the comparison identifies {4 * settings.compare.runs} data "
               f"sets, about {seconds:.0f} s on one core.", icon=":material/schedule:")
if ignored:
    st.warning(ignored, icon=":material/warning:")
refused = refusals_of(settings, CompareSpec.METHODS)
if refused:
    st.info(refusal_note(refused, CompareSpec.METHODS), icon=":material/info:")

ended = stopped("cmp_stop")  # this run is the one the Stop button asked for: keep what was finished
if ended is not None:
    st.session_state[RESULT] = {key: ended.results.get(label) for key, label in NOISES} | {
        "rho": settings.compare.rho, "notes": {key: ended.notes[label] for key, label in NOISES
                                               if label in ended.notes}}
if go:
    try:
        studies = settings.compare.study_settings(settings.experiment.settings(), settings.coprime_factors(),
                                                  settings.ident)
        results = run_studies([(label, without_refused(studies[key], refused)) for key, label in NOISES],
                              "cmp_stop")
        st.session_state[RESULT] = {key: results[label] for key, label in NOISES} | {
            "rho": settings.compare.rho, "notes": {}}
    except HansenError as exc:
        st.error(safe.message(exc), icon=":material/error:")

saved = st.session_state.get(RESULT)
if saved is not None:
    st.caption("The same σ² gives a lower SNR with the coloured noise: H amplifies e by "
               "Σh² = 1/(1 − ρ²).")
    for note in saved["notes"].values():
        st.warning(note, icon=":material/stop_circle:")
shown = [saved[key] for key, _ in NOISES if saved[key] is not None] if saved is not None else []
if not shown:
    st.info("Press **Compare**: K realizations with white noise and K with coloured noise, each "
            "identified by the Hansen scheme and by the direct method.")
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
