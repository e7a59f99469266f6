"""Overview: what the Hansen scheme does, and the paper's example in one click."""

import streamlit as st

from hansen_app import diagrams, figures, state
from hansen_app.compute import identify_cached, prepare
from hansen_app.display import chart
from hansen_app.lessons import LESSONS
from hansen_app.settings import ExperimentSpec, FactorSpec, IdentSpec
from hansen_app.widgets import explain

st.title("Closed-loop identification with the Hansen scheme")
st.markdown("""
A nonlinear plant — a **backlash followed by first-order dynamics** — runs under feedback.
Identifying it from (u, y) directly is biased, because feedback makes u depend on the noise.
The **Hansen scheme** turns the closed-loop problem into an open-loop one: with coprime factors
of the controller and of a nominal model it computes two signals α and β from the data, which
are related by the **Youla–Kučera parameter** R, β = R α. R is parametrized through a model
P(θ) of the plant, and θ = [â, b̂, ŵ] is fitted by Gauss–Newton.
""")

explain("""
**Figure 1.1** is the experiment: the controller C acts on r1 − y, the second reference r2 is
added to its output, and the plant P — here a backlash followed by b/(z+a) — produces y, to
which the measurement noise v = H e is added.

**Figure 4.1** is the same plant written through coprime factors of a nominal model,
P0 = D_l⁻¹N_l, and the Youla–Kučera parameter R: every plant that C stabilizes has such an R,
and R maps α (computed from the references) to β (computed from u and y). Identifying R is an
open-loop problem, and R is parametrized by a model P(θ) so that θ can be read off directly.

**Figure 6.1** (below) shows the estimates against the iteration of Gauss–Newton (5.9):
ŵ solid, â dashed, b̂ dotted, the true values as thin dashed lines.
""")

# One above the other: side by side each would be half as wide, its text half as tall.
st.markdown("**The closed loop (Figure 1.1)**")
diagrams.show("closed_loop")
st.markdown("**Plant described through its Youla–Kučera parameter R (Figure 4.1)**")
diagrams.show("youla")

st.markdown("**The key equations**")
st.caption("Signals of R from the data (4.2), (6.8)")
st.latex(r"\alpha = U_l r_1 + V_l r_2,\qquad \beta = -N_l u + D_l y")
st.caption("The model-based predictor of the Youla–Kučera parameter (5.2)")
st.latex(r"\beta(\theta) = \bigl(D_l P(\theta) - N_l\bigr)\bigl(V_l + U_l P(\theta)\bigr)^{-1}\alpha")
st.caption("The Gauss–Newton step (5.9) with the Hessian estimate (5.10), ψ = ∂β(θ)/∂θ")
# Two lines, so a phone's width holds each (one line was cut at 390 px).
st.latex(r"\theta_{i+1} = \theta_i - \gamma\, H_i^{-1} V_N'(\theta_i),")
st.latex(r"H_i = \frac{1}{N}\sum_{t=1}^{N} \psi_t(\theta_i)\,\psi_t(\theta_i)^{\mathsf T}")

st.divider()
st.subheader("Lessons")
st.caption("Each lesson loads a prepared experiment into every page — the plant, the controller, the "
           "factors, the model and the studies — and says what to look at.")


def _load(key: str) -> None:
    state.load(LESSONS[key].apply(state.settings()))  # the lesson's key goes into the URL


loaded = state.group("view").lesson  # the lesson loaded here, or by the shared link that opened the page
if "lesson_pick" not in st.session_state and loaded in LESSONS:
    st.session_state["lesson_pick"] = loaded
pick = st.selectbox("lesson", list(LESSONS), format_func=lambda k: LESSONS[k].title, key="lesson_pick")
lesson = LESSONS[pick]
with st.container(border=True):
    st.markdown(f"**{lesson.title}**")  # whole: a phone's select box cuts the longer titles
    st.markdown(lesson.story)
    st.button("Load this lesson", type="primary", key="load_lesson", on_click=_load, args=(pick,),
              icon=":material/school:")
    if loaded == pick:
        if state.settings() == lesson.apply(state.settings()):
            st.success(f"Loaded: {lesson.title}. Every page now uses its settings.", icon=":material/check:")
            st.page_link(lesson.next_page, label=lesson.next_label, icon=":material/arrow_forward:")
        else:
            st.caption("The settings have changed since this lesson was loaded; load it again to start over.")

st.divider()
st.subheader("The paper's example (section 6, Figure 6.1)")
st.caption("a = 0.2, b = 0.5, w = 0.1, C = 1, P0 = 0.6/(z + 0.1), N = 2000, θ0 = [0.1, 0.4, 0]; "
           "σ² = 0 and σ² = 5·10⁻⁶.")

@st.fragment
def paper_example() -> None:
    """The button and Figure 6.1 for both noise levels. A fragment: the click reruns only
    this, not the diagrams and lessons above (what the class waits for is the figure)."""
    if st.button("Reproduce the paper's example", type="primary", key="reproduce",
                 icon=":material/play_arrow:"):
        st.session_state["_overview_example"] = True

    if st.session_state.get("_overview_example"):
        rows = []
        for sigma2 in (0.0, 5e-6):  # the paper's example, whatever the current settings are
            col = st.container()
            experiment, factors, ident = ExperimentSpec(sigma2=sigma2), FactorSpec(), IdentSpec()
            prep = prepare(experiment, factors)
            result = identify_cached(experiment, factors, ident)
            truth = prep.data.settings.plant.true_theta(ident.structure())
            title = f"σ² = {sigma2:g}" + (f"  (SNR {prep.snr_db:.0f} dB)" if sigma2 else "")
            chart(figures.convergence(result.to_frame(), result.param_names, truth, title=title),
                  col, key=f"fig_example_{sigma2}")
            for name, value in result.theta_dict().items():
                rows.append({"σ²": sigma2, "parameter": name, "true": truth[name], "estimate": value,
                             "error": value - truth[name]})
            col.caption(f"{result.message}; {result.n_iter} iterations.")
        st.dataframe(rows, hide_index=True, key="example_table",
                     column_config={"estimate": st.column_config.NumberColumn(format="%.6f"),
                                    "error": st.column_config.NumberColumn(format="%.2e")})
        st.markdown("Without noise the estimates converge to the true values; at σ² = 5·10⁻⁶ they are "
                    "close but not exact: *the accuracy of the final parameter estimates decreases with σ² "
                    "increasing*. Change the experiment on the **Experiment** page and run it on the "
                    "**Identification** page.")


paper_example()
