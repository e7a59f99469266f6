"""Compare methods: the Hansen scheme against the direct method, under white and coloured noise."""

import streamlit as st

from hansen_app import figures, state
from hansen_app.settings import CompareSpec
from hansen_app.studies import bias_table, largest_bias, level_labels, run_with_progress
from hansen_app.widgets import explain
from hansen_core import HansenError

RESULT = "_compare_result"

st.title("Compare methods")
st.caption("Why closed-loop identification needs the Hansen scheme: the direct method against it, "
           "side by side, with white and with coloured noise.")
explain("""
Under feedback the plant input u depends on past noise through the controller. The **direct
method** fits P(θ) to (u, y) as if the loop were open. With **white** measurement noise the
model's output error is still uncorrelated with u's past, and the direct estimate is fine. With
**coloured** noise v = H e, H = 1/(1 − ρ z⁻¹), the noise at time t is correlated with its own
past, which fed back into u: the direct estimate is **biased**, however many data you take.

The **Hansen scheme** uses α = U_l r1 + V_l r2, which depends on the references only (6.8), as
the input of its open-loop problem β = R α: the noise does not enter the regressor, and the
estimate stays (nearly) unbiased at high SNR.
""")

c1, c2, c3, c4 = st.columns(4, gap="medium")
state.number(c1, "σ² (variance of e)", "compare", "sigma2", step=1e-6, format="%.1e")
state.slider(c2, "pole ρ of the coloured noise H = 1/(1 − ρ z⁻¹)", "compare", "rho", 0.0, 0.98, 0.02)
state.number(c3, "realizations K", "compare", "runs", step=10)
with c4:
    st.markdown("&nbsp;")
    go = st.button("Compare", type="primary", key="cmp_run", icon=":material/play_arrow:")

if go:
    settings = state.settings()
    try:
        studies = settings.compare.study_settings(settings.experiment.settings(), settings.coprime_factors(),
                                                  settings.ident)
        st.session_state[RESULT] = {"white": run_with_progress(studies["white"], "white noise"),
                                    "coloured": run_with_progress(studies["coloured"], "coloured noise"),
                                    "rho": settings.compare.rho}
    except HansenError as exc:
        st.error(str(exc), icon=":material/error:")

saved = st.session_state.get(RESULT)
if saved is not None:
    st.caption("The same σ² gives a lower SNR with the coloured noise: H amplifies e by "
               "Σh² = 1/(1 − ρ²).")
if saved is None:
    st.info("Press **Compare**: K realizations with white noise and K with coloured noise, each "
            "identified by the Hansen scheme and by the direct method.")
    st.stop()

cols = st.columns(2, gap="large")
for col, key, title in ((cols[0], "white", "white noise, H = 1"),
                        (cols[1], "coloured", f"coloured noise, H = 1/(1 − {saved['rho']:g} z⁻¹)")):
    res = saved[key]
    names = res.settings.structure.param_names
    truth = res.truth
    with col:
        st.subheader(title)
        runs_df = res.runs.assign(level=level_labels(res.runs))
        st.plotly_chart(figures.study_boxes(runs_df, truth, names), key=f"fig_cmp_{key}")
        table = bias_table(res, CompareSpec.METHODS)
        st.markdown("**bias** (mean estimate − truth)")
        st.dataframe(table, key=f"cmp_table_{key}",
                     column_config={c: st.column_config.NumberColumn(format="%.2e") for c in table.columns})
        worst = largest_bias(res)
        st.caption(f"largest |bias|: Hansen {worst['hansen-exact']:.1e}, direct {worst['direct']:.1e}")
