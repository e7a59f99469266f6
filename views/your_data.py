"""Your data: identify a plant from your own closed-loop measurements."""

import hashlib
import weakref

import numpy as np
import pandas as pd
import streamlit as st

from hansen_app import display, downloads, figures, live, pace, report_view, safe, state
from hansen_app.compute import LARGE_N
from hansen_app.settings import CONTROLLER_NONLINEARITY_CHOICES, NONLINEARITY_LABEL, spec_key
from hansen_app.uploads import UPLOAD_LIMIT_MB, size_problem
from hansen_app.widgets import explain
from hansen_core import HansenError, read_data_csv

STORE, DATA = "_upload_result", "_upload_data"
#: The report's "data" table: which file the run fitted.
DATA_FIELDS = ("data_file", "data_sha256", "columns", "samples")


def _recipe(ident, data_ref, factors):
    """``make_problem`` for the report: the run's problem on the uploaded data, built on click.
    The button holds the data weakly: a new upload frees the old file's arrays."""
    def make_problem():
        data = data_ref()
        if data is None:
            raise HansenError("the data of the run were replaced by another upload: run again")
        return ident.problem(data, factors)
    return make_problem


st.title("Your data")
st.caption("Upload closed-loop measurements, choose the controller, the nominal model and the "
           "model structure, and identify — with the live view, step mode, cost surface and report of the "
           "Identification page.")
explain("""
**The file.** A CSV with a header and one row per sample: columns `r1, r2, u, y` (any order;
a column `t` and other extra columns are ignored) — or `r, u, y` when both references were the
same signal split as r1 = r2 = r/2 (the paper's (6.4)). Cells must be plain numbers, UTF-8.

**What the scheme needs from you.** The controller C that ran the loop (C = V_l⁻¹ U_l, with its
nonlinearity φ_c on the control error if it clipped or ignored small errors) and a
nominal model P0 that C stabilizes; from them the coprime factors and the signals α (6.8) and
β (6.9) are computed. They are the settings of the **Experiment** page, shown here and shared
with it. The model P(θ) and θ[0] are those of the **Identification** page.
""")

c1, c2 = st.columns([0.55, 0.45], gap="large")
with c1:
    layout = state.choice(st, "columns of the file", "upload", "layout", ("r1r2", "r"), horizontal=True,
                          format_func={"r1r2": "r1, r2, u, y", "r": "r, u, y  (r1 = r2 = r/2)"}.get)
    upload = st.file_uploader("data CSV", type=["csv", "txt"], key="upload_file",
                              max_upload_size=UPLOAD_LIMIT_MB, help=f"at most {UPLOAD_LIMIT_MB} MB")
with c2:
    st.markdown("**Controller and nominal model** (shared with the Experiment page)")
    a1, a2 = st.columns(2)
    state.text(a1, "C numerator", "experiment", "c_num")
    state.text(a2, "C denominator", "experiment", "c_den")
    a1, a2 = st.columns([0.6, 0.4], vertical_alignment="bottom")
    c_kind = state.choice(a1, "φ_c on the control error", "experiment", "c_nl", CONTROLLER_NONLINEARITY_CHOICES,
                          format_func={"none": "none (linear C)", **NONLINEARITY_LABEL}.get, horizontal=True,
                          help="C = C_lin ∘ φ_c, as the controller ran: α is then computed from u and y "
                               "(section 4.2)")
    if c_kind != "none":
        state.number(a2, "φ_c level / width", "experiment", "c_nl_par", step=0.01, format="%.3f")
    a1, a2 = st.columns(2)
    state.text(a1, "P0 numerator", "factors", "p0_num")
    state.text(a2, "P0 denominator", "factors", "p0_den")
    if state.group("factors").mode == "explicit":
        st.caption("The Experiment page holds explicit factors N_l, D_l, U_l, V_l; they are used.")

rejected = False  # the uploader's file was not loaded: the page says which file it still uses
if upload is not None:
    raw = upload.getvalue()
    digest = hashlib.sha256(raw).hexdigest()
    too_large = size_problem(upload.name, len(raw))
    if too_large:
        st.error(too_large, icon=":material/error:")
        rejected = True
    elif st.session_state.get(DATA, {}).get("key") != (digest, layout):
        try:
            data = read_data_csv(raw, reference=layout)
            st.session_state[DATA] = {"key": (digest, layout), "name": upload.name, "data": data}
        except HansenError as exc:
            st.error(f"{safe.code_span(upload.name)}: {safe.message(str(exc).removeprefix('data: '))}",
                     icon=":material/error:")
            rejected = True

loaded = st.session_state.get(DATA)
if loaded is None:
    st.info("Upload a CSV to start. To try the page, download a data CSV from the Experiment page "
            "and upload it here.")
    st.stop()

data = loaded["data"]
if data.n > LARGE_N:  # a long record's run gives way to the class, as a large experiment's (app.py)
    pace.lower_priority()
if rejected:
    st.warning(f"{safe.code_span(upload.name)} was not loaded. The page still uses "
               f"{safe.code_span(loaded['name'])} ({data.n} samples): Run fits that file, and the "
               "results below are its own.", icon=":material/warning:")
else:
    st.markdown(f"{safe.code_span(loaded['name'])}: {data.n} samples")
p1, p2 = st.columns([0.35, 0.65])
with p1:
    st.dataframe(pd.DataFrame({"r1": data.r1, "r2": data.r2, "u": data.u, "y": data.y}).head(200),
                 height=300, key="upload_preview")
with p2:
    st.caption(f"Time plots {figures.time_note(data.n)}.")
    display.chart(figures.signals(np.arange(data.n), data.r1 + data.r2, data.u, data.y),
                    key="fig_upload_signals")

try:
    factors = state.settings().coprime_factors()
except HansenError as exc:
    st.error(safe.message(exc), icon=":material/error:")
    st.stop()

pause, run = live.controls(data.n, step_store=STORE)
hint = st.empty()  # the "Press Run" hint's place, taken before a run draws (see views/identification.py)
live.recover(STORE)
settings = state.settings()
experiment = settings.experiment  # of the Experiment page, only the controller ran these data
controller = (experiment.c_num, experiment.c_den, experiment.c_nl, experiment.c_nl_par)
data_key = f"{loaded['key'][0]}{loaded['key'][1]}{controller}{spec_key(settings.factors)}"
current = {"data_key": data_key}
#: What the run was computed with, for its JSON export and its report: the file, not the
#: Experiment page's plant (which did not make these data).
computed_with = {"data_file": loaded["name"], "data_sha256": loaded["key"][0], "columns": loaded["key"][1],
                 "samples": data.n, "c_num": experiment.c_num, "c_den": experiment.c_den, "c_nl": experiment.c_nl,
                 "c_nl_par": experiment.c_nl_par, **settings.factors.to_dict()}
try:  # one problem for the run, the result plots and the export
    prob = settings.ident.problem(data, factors)
except HansenError as exc:
    prob = None
    st.error(safe.message(exc), icon=":material/error:")
if run and prob is not None:
    live.run(STORE, prob, settings.ident, {}, pause, data_key=data_key, computed_with=computed_with)
# step mode, as on the Identification page: the surface the steps move on beside their status
steps, surface = live.steps_with_surface(STORE, prob, settings, current, {}, data_key + spec_key(settings.ident),
                                         data_key=data_key)


def data_download(saved):
    if prob is None:
        return
    st.download_button("Data CSV (with α, β)", downloads.data_csv(data, prob.alpha, prob.beta),
                       file_name="hansen_your_data.csv", mime="text/csv", on_click="ignore",
                       key="dl_upload_data", icon=":material/download:")
    # the report refits nothing: it needs the problem of the run (this file, these factors)
    same = saved.matches(current, spec_key(settings.ident))
    report_view.report_button(_recipe(settings.ident, weakref.ref(data), factors) if same else None,
                              saved.result, {"data": {k: computed_with[k] for k in DATA_FIELDS},
                                             "controller and factors": {k: v for k, v in computed_with.items()
                                                                        if k not in DATA_FIELDS},
                                             "identification": settings.ident.to_dict()}, key="upload")


if live.show_result(STORE, settings, current=current, problem=prob, extra_downloads=data_download,
                    after_estimate=surface) is None and steps is None:
    hint.info("Press **Run** to fit θ from θ[0], or **Next iteration** to take one Gauss–Newton step at a time.")
