"""The identification view shared by the Identification and Your-data pages.

Controls for θ[0] and Gauss–Newton, a live run (progress bar and convergence chart each
iteration, a Stop button), step mode (one Gauss–Newton step per click), recovery of
interrupted runs, and the result panel.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd
import streamlit as st

from hansen_core import (GaussNewtonRun, HansenError, IdentificationResult, bootstrap, fit, hat,
                         result_from_history, write_history_csv)
from hansen_core.multistart import stopped_starts
from hansen_core.summary import parameter_table, shows_bias

from . import compute, display, downloads, figures, kept, safe, state, validation_view
from .runs import StoredRun
from .settings import NONLINEARITY_LABEL, ORDER_LABEL, ORDERS, IdentSpec, Settings, spec_key
from .widgets import explain

TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-9, 1e-10, 1e-12)
FTOLS = (0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4)
#: How a status is shown: converged is the only success; a stop by the user is information.
STATUS_BOX = {"converged": st.success, "stopped": st.info}
#: Step mode: the suffix of its store and the keys of its buttons.
STEPS, STEP_NEXT, STEP_RESET = "_steps", "step_next", "step_reset"


def _bounds(name: str, structure) -> tuple[float, float]:
    """The θ[0] field's range: wide for the linear part (an open-loop unstable model is in
    the Hansen model set), from the nonlinearity's record for its parameters."""
    kind = structure.kind
    if name in kind.parameters:
        i = kind.parameters.index(name)
        lo = kind.lower[i]
        return (lo + 1e-3 if kind.lower_open[i] else lo, 10.0)
    return (-5.0, 5.0) if name.startswith("a") else (-10.0, 10.0)


#: Samples × starts × iterations from which a run without a pause is shown live. At about
#: 0.1 µs per sample and Gauss–Newton iteration (0.07 s for the paper's example at N = 10⁵,
#: 6 iterations), a smaller run ends before the live chart's first redraw (:data:`REDRAW_S`).
LIVE_WORK = 2_000_000
#: The iterations counted for a run. The paper's example converges in 6 or 7; with noise,
#: ten seeds at each of its σ² = 5·10⁻⁶, 5·10⁻⁵, 5·10⁻⁴ took 6–25 (medians 6, 8, 16).
#: "Most iterations" (default 50) would count every run of N ≥ 40 000 as live. A run that
#: takes longer than counted is drawn live all the same, below its unfolded options.
TYPICAL_ITERATIONS = 10


def running(samples: int) -> bool:
    """Whether this script run is a live run: started by the Run button, and slowed by a
    pause or long enough for the live chart to be drawn (``samples`` × starts × iterations
    ≥ :data:`LIVE_WORK`, the iterations at most :data:`TYPICAL_ITERATIONS`). A button's
    value is set before the script runs, so the page lays itself out for the live run
    (inputs folded, the chart right under the run's buttons) before the button is drawn;
    a shorter run ends before anything live is drawn, and its page is not folded."""
    if not st.session_state.get("run"):
        return False
    ident = state.group("ident")
    work = samples * ident.starts * min(ident.iterations, TYPICAL_ITERATIONS)
    return state.group("view").pause > 0 or work >= LIVE_WORK


def watching(store: str, settings: Settings, current: Mapping[str, Any]) -> bool:
    """Whether the page shows what a class watches: a run (Run pressed now: live, or its
    result at the end of this script run), step mode (its steps kept, or "Next iteration"
    pressed now), or the run of ``store`` made with these settings and data (``current`` as
    in :func:`show_result`). Such a page is laid out for a 1280×720 projector: the options
    folded (:func:`controls` with ``fold``), no title or prose above the run."""
    return (bool(st.session_state.get("run")) or stepping(store)
            or matching_result(store, settings, current) is not None)


def controls(samples: int, step_store: str | None = None, blocked: str | None = None, *,
             fold: bool = False, about: tuple[str, str] | None = None) -> tuple[float, bool]:
    """Model, θ[0] and Gauss–Newton options bound to the settings, then the run's row of
    buttons; returns (pause, run clicked). ``samples``: the length of the data the run fits.
    ``blocked``: why there is nothing to fit (the experiment's settings are invalid); Run and
    Next iteration are then off, with that reason, so that a run never fits other data than
    the settings on screen.

    The options fold into an expander in projector mode, while a run is live
    (:func:`running`) and with ``fold`` (:func:`watching`), so that the live chart, or the
    result, is on the screen (at 1280×720 it would start below the fold); with ``fold``,
    ``about`` (the page's caption and its "What am I looking at?", which the page then
    leaves out) is drawn inside. With
    ``step_store`` (the store of :func:`steps`) the row also has the
    step-mode buttons "Next iteration" (key ``step_next``) and "Reset steps" (``step_reset``).
    """
    folded = running(samples) or fold
    title = "Model, θ[0] and Gauss–Newton settings" + (" — folded: open to change them" * folded)
    with display.inputs(title, fold=folded):
        if about is not None and fold:  # the page left them out: what it watches comes first
            st.caption(about[0])
            explain(about[1])
        _options()
    return _run_row(step_store, blocked)


def _options() -> None:
    c0, c1, c2, c3 = st.columns([1, 1, 1, 1.1], gap="small")
    with c0:
        st.markdown("**Model P(θ)** (6.10)")
        state.choice(st, "linear part", "ident", "model_order", ORDERS, horizontal=True,
                     format_func=ORDER_LABEL.get,
                     help="1st order: b/(z+a) as in the paper; 2nd order: (b1 z + b2)/(z² + a1 z + a2); "
                          "3rd order likewise")
        state.choice(st, "nonlinearity", "ident", "model_nl", tuple(NONLINEARITY_LABEL),
                     format_func=NONLINEARITY_LABEL.get)
    ident: IdentSpec = state.group("ident")
    structure = ident.structure()
    names = structure.param_names
    with c1:
        st.markdown("**Initial θ[0]** (6.12)")
        for name in names:
            lo, hi = _bounds(name, structure)
            state.number(st, f"{hat(name)}[0]", "ident", IdentSpec.theta0_field(name), min_value=lo,
                         max_value=hi, step=0.01 if name in structure.kind.parameters else 0.05,
                         format="%.4f")
    with c2:
        st.markdown("**Gauss–Newton** (5.9)")
        state.number(st, "step γ", "ident", "step", step=0.05, format="%.2f")
        state.number(st, "most iterations", "ident", "iterations", step=5)
        with st.expander("stopping tests and starts"):
            state.select_slider(st, "xtol: relative step", "ident", "tol", TOLERANCES,
                                format_func=lambda t: f"{t:.0e}",
                                help="converged when the Gauss–Newton step is below this relative to θ")
            state.select_slider(st, "ftol: relative decrease of V_N", "ident", "ftol", FTOLS,
                                format_func=lambda t: f"{t:.0e}" if t else "0 (off)",
                                help="converged when V_N fell by less than this fraction and the "
                                     "Gauss–Newton model predicts no more")
            state.select_slider(st, "gtol: first-order optimality", "ident", "gtol", FTOLS,
                                format_func=lambda t: f"{t:.0e}" if t else "0 (off)",
                                help="converged when ε is this close to orthogonal to every column of ψ")
            state.number(st, "starts", "ident", "starts", step=1,
                         help="1: from θ[0] only. K > 1: θ[0] and K − 1 space-filling starts around "
                              "it; the lowest V_N is kept and the distinct minima are listed — V_N of "
                              "a backlash model can have several local minima")
    with c3:
        st.markdown("**Gradient ψ** (5.5)–(5.6)")
        state.choice(st, "variant", "ident", "gradient", ("exact", "paper"),
                     format_func={"exact": "exact sensitivities", "paper": "paper's (6.11)"}.get,
                     help="the paper's variant sets the backlash derivative to 0 while it is stuck")
        state.multi(st, "hold fixed at θ[0]", "ident", "fix", names, format_func=hat)
        ident = state.group("ident")
        with st.expander("data filter L (5.7)", expanded=(ident.l_num, ident.l_den) != ("1", "1")):
            state.text(st, "L numerator", "ident", "l_num", help="ε = L[β − β(θ)] in (5.7); default 1")
            state.text(st, "L denominator", "ident", "l_den")


def _run_row(step_store: str | None, blocked: str | None = None) -> tuple[float, bool]:
    """Run, the step-mode buttons, Stop and the pause, in one row that wraps on a phone
    (a horizontal container, not columns, which would stack them one per line)."""
    off = f"off: {blocked}" if blocked else None
    with st.container(horizontal=True, vertical_alignment="bottom", gap="small", key="run_row"):
        run = st.button("Run", type="primary", key="run", icon=":material/play_arrow:",
                        disabled=blocked is not None, help=off)
        if step_store is not None:
            walked = st.session_state.get(step_store + STEPS)
            done = bool(walked and walked.result is not None
                        and walked.ident_key == spec_key(state.group("ident")))
            st.button("Next iteration", key=STEP_NEXT, icon=":material/skip_next:",
                      disabled=done or blocked is not None,
                      help=off if off else "one Gauss–Newton step (5.9) from the current point "
                                           "(θ[0] at first), drawn on the cost surface")
            st.button("Reset steps", key=STEP_RESET, icon=":material/restart_alt:",
                      disabled=not walked, help="back to θ[0]", on_click=st.session_state.pop,
                      args=(step_store + STEPS, None))
        st.button("Stop", key="stop", icon=":material/stop:",
                  help="stops the live run and keeps the iterations done so far")
        pause = state.slider(st, "pause per iteration (s)", "view", "pause", 0.0, 1.0, 0.05, width=240,
                             help="slows the live chart down so a class can follow the iterations")
    if blocked:
        st.caption(f"Run is off: {blocked}.")
    return pause, run and blocked is None


#: What an interrupted run says: stopped by the Stop button, or cut short otherwise.
INTERRUPTED = ("interrupted before it ended: the page was left, or a setting changed, while the "
               "run was live (Streamlit stops a page's script when it starts again); the "
               "iterations done are kept — press Run to run it to the end")


def recover(store: str) -> None:
    """A run interrupted by Stop, or by leaving the page or changing a setting mid-run,
    left its iterations: keep them, and say which of the two it was (only the Stop button
    is "stopped by the user")."""
    live_key = store + "_live"
    if live_key in st.session_state:
        live: StoredRun = st.session_state.pop(live_key)
        by_user = bool(st.session_state.get("stop"))
        if live.records:
            st.session_state[store] = live.ended(result_from_history(
                live.names, live.records, status="stopped", fixed=live.fixed,
                message=None if by_user else INTERRUPTED))
        elif live.finished:  # a multi-start: the starts that had finished
            result = stopped_starts(live.finished, live.starts,
                                    "stopped by the user" if by_user else "interrupted")
            if result is not None:
                st.session_state[store] = live.ended(result, result.history)
        elif live.starts > 1:
            st.info(f"The run was {'stopped' if by_user else 'interrupted'} before any of its "
                    f"{live.starts} starts had finished: there is nothing to keep.",
                    icon=":material/stop_circle:")


#: With no pause, the live chart is redrawn at most this often (seconds): a run of the
#: paper's example takes milliseconds, and a plotly figure per iteration would cost the
#: browser far more than the run.
REDRAW_S = 0.25


def restore(store: str) -> None:
    """A new session (a reload, or a shared link) whose URL names a kept run shows it
    (:mod:`hansen_app.kept`); a token the server no longer holds is said and dropped."""
    if store in st.session_state:
        return
    saved = state.restore(kept.URL_PARAM)
    if saved is not None:
        st.session_state[store] = saved


def run(store: str, problem, ident: IdentSpec, truth: Mapping[str, float], pause: float,
        *, computed_with: Mapping[str, Any], keep: bool = False, **meta: Any) -> None:
    """Gauss–Newton with the convergence chart redrawn after every iteration (at most
    every :data:`REDRAW_S` seconds when there is no pause). With ``keep`` the finished run
    is also kept on the server and the URL points to it, so that a reload shows it again
    (:func:`restore`); only for data the settings determine, not for an upload.
    ``computed_with``: the settings of ``problem``'s data and of ``ident``, which the run's
    export states (:attr:`StoredRun.settings`)."""
    live_key = store + "_live"
    try:
        options = ident.options()
        names = problem.structure.param_names
        records: list = []
        finished: list = []
        live = StoredRun(names, options["fixed"], dict(truth), spec_key(ident), dict(meta), records,
                         starts=ident.starts, finished=finished,
                         settings={**computed_with, **ident.to_dict()})
        st.session_state[live_key] = live
        progress = st.progress(0.0, text="starting …")
        chart = st.empty()
        run_id = time.time_ns()
        drawn = [time.perf_counter()]

        def show(record) -> bool:
            records.append(record)
            progress.progress(min(1.0, record.iteration / options["iterations"]),
                              text=f"iteration {record.iteration}: V_N = {record.cost:.3e}  "
                                   f"(stops on convergence, at most {options['iterations']})")
            now = time.perf_counter()
            if pause or now - drawn[0] >= REDRAW_S:
                frame = _frame(records, names)
                display.chart(figures.convergence(frame, names, truth,
                                                  iterations=max(10, record.iteration + 1),
                                                  height=LIVE_HEIGHT[display.projector_on()]),
                              chart, key=f"live_{run_id}_{record.iteration}")
                drawn[0] = now
            if pause:
                time.sleep(pause)
            return False

        compute.ensure_compiled(problem, ident.theta0())

        def each(done: int, total: int) -> None:
            progress.progress(done / total, text=f"start {done} of {total} finished")

        result = fit(None, problem=problem, theta0=ident.theta0(), starts=ident.starts,
                     callback=show if ident.starts == 1 else None, progress=each, finished=finished,
                     **options).result
        st.session_state.pop(live_key, None)
        st.session_state[store] = live.ended(result, records if ident.starts == 1 else result.history)
        st.session_state[tab_key(store)] = SECTIONS[0]  # a new result opens on its estimate
        if keep:
            state.keep(kept.URL_PARAM, st.session_state[store])
        # after the result is kept (a click now cuts short only this): its tab then opens at once
        progress.progress(1.0, text="validating the estimate …")
        validation_view.prepare(problem, result, store)
        progress.empty()
        chart.empty()
    except HansenError as exc:
        st.session_state.pop(live_key, None)
        st.error(safe.message(exc), icon=":material/error:")


#: The live chart's height (px) in normal mode and in projector mode (before projector mode's
#: enlargement by a quarter): the whole of it on a 1280×720 screen under the run's buttons
#: and progress bar (tests/browser/test_live_view.py).
LIVE_HEIGHT = {False: 400, True: 310}


def _frame(records, names: tuple[str, ...]) -> pd.DataFrame:
    """Iteration records as the convergence chart takes them: iteration, θ, cost."""
    return pd.DataFrame([{"iteration": r.iteration, **dict(zip(names, r.theta)), "cost": r.cost}
                         for r in records])


def stepping(store: str) -> bool:
    """Whether the page is in step mode: steps kept, or "Next iteration" pressed now."""
    return bool(st.session_state.get(STEP_NEXT)) or st.session_state.get(store + STEPS) is not None


def steps(store: str, problem, ident: IdentSpec, truth: Mapping[str, float], *, where=None,
          **meta: Any) -> dict[str, Any] | None:
    """Step mode: one Gauss–Newton step (5.9) per click of "Next iteration", shown with its
    status (:func:`steps_chart` draws the steps so far); "Reset steps" goes back to θ[0].

    Each click takes the next iterate of a :class:`hansen_core.GaussNewtonRun`, resumed
    from its kept state: the same iterates as a whole Run. When the run ends (converged,
    stalled, diverged, not identifiable, the iteration limit) step mode ends with its result. Steps of other settings (``ident`` or ``meta``,
    e.g. the experiment key) are dropped. The status is drawn in ``where`` (a container;
    default: here). Returns the steps (``records``, ``note``, ``result`` once ended) or None.
    """
    key = store + STEPS
    walked = st.session_state.get(key)
    if walked is not None and not walked.matches(meta, spec_key(ident)):
        st.info("The settings changed: step mode starts again from θ[0].", icon=":material/history:")
        st.session_state.pop(key)
        walked = None
    if st.session_state.get(STEP_NEXT) and problem is not None:
        try:
            walked = _step(walked, problem, ident, truth, meta)
        except HansenError as exc:
            st.error(safe.message(exc), icon=":material/error:")
        else:
            st.session_state[key] = walked
            if walked.result is not None:
                st.rerun()  # this step ended step mode: redraw the controls with Next disabled
    if walked is not None:
        with where if where is not None else st.container():
            _step_status(walked, ident.iterations)
    return walked


def steps_with_surface(store: str, problem, settings: Settings, current: Mapping[str, Any],
                       truth: Mapping[str, float], problem_key: str, **meta: Any):
    """Step mode (:func:`steps`) with the cost surface the steps move on beside their status,
    both under the buttons, then the chart of the steps, as every page with a run draws them.

    Returns ``(steps, surface)``: the steps (None outside step mode) and, when there is a
    run of these settings to draw it for, the "Cost surface" tab's function for
    :func:`show_result` (``after_estimate``), else None.
    """
    from . import surface_view  # the surface's section: imported where it is drawn

    surface_at, beside = st.columns([0.62, 0.38], gap="small") if stepping(store) else (None, None)
    walked = steps(store, problem, settings.ident, truth, where=beside, **meta)
    fitting = matching_result(store, settings, current)

    def cost_surface(beside=None):
        surface_view.section(problem, problem_key, result=fitting, steps=walked.records if walked else (),
                             truth=truth, fixed=settings.ident.fixed(), beside=beside)

    if walked is not None:
        if problem is not None:
            with surface_at:
                cost_surface(beside)
        steps_chart(walked)
    return walked, cost_surface if walked is None and fitting is not None and problem is not None else None


def _step_note(record, before: float) -> str:
    """What one step did, in words: γ, halvings, V_N before and after."""
    change = f"V_N {before:.4g} → {record.cost:.4g}"
    if record.step == 0.0:  # the optimizer's probe: see gauss_newton
        return (f"Step {record.iteration}: no Gauss–Newton step lowered V_N, a probe next to θ did "
                f"({change}): a kink of V_N where backlash modes switch, which ψ does not see.")
    halved = (f"γ = {record.step:g} after {record.halvings} halving{'s' if record.halvings != 1 else ''}"
              if record.halvings else f"the full step γ = {record.step:g}")
    singular = "; H was singular: the minimum-norm step" if record.singular else ""
    return f"Step {record.iteration}: {halved}, {change}{singular}."


def _step(walked: StoredRun | None, problem, ident: IdentSpec, truth: Mapping[str, float],
          meta: Mapping[str, Any]) -> StoredRun:
    """One click of "Next iteration": the next iterate of the very run a whole Run takes.

    The run's whole state (:class:`hansen_core.RunState`: θ, V_N, the iterates and the
    counters — nothing of the data's size) is kept between clicks and resumed, so step mode
    takes the same iterates as an unbroken run, to the last bit."""
    options = ident.options()
    if walked is None:
        compute.ensure_compiled(problem, ident.theta0())
        run = GaussNewtonRun(problem, ident.theta0(), **options)
        walked = StoredRun(problem.structure.param_names, options["fixed"], dict(truth),
                           spec_key(ident), dict(meta))
    elif walked.result is not None:
        return walked
    else:
        run = GaussNewtonRun(problem, state=walked.state, **options)
    records = list(walked.records)
    notes = []
    for record in run:
        before = records[-1].cost if records else None
        records.append(record)
        if before is not None:
            notes.append(_step_note(record, before))
            break
    run.settle()  # a step that ends the run says so at once
    final = run.result() if run.done else None
    if not notes:
        notes.append("No step: the point already meets a stopping test.")
    nfev = final.nfev if final is not None else run.state.nfev
    return walked.with_records(records, nfev=nfev, note=" ".join(notes), result=final, state=run.state)


def _step_status(walked: StoredRun, limit: int) -> None:
    st.markdown("**Step mode**")
    records, result = walked.records, walked.result
    if result is None:
        st.info(f"{walked.note} Press **Next iteration** for step {len(records)} "
                f"(at most {limit}).", icon=":material/skip_next:")
    else:
        STATUS_BOX.get(result.status, st.warning)(
            f"Step mode ended: {result.message} — after {result.n_iter} step(s) and {result.nfev} "
            f"predictor runs; V_N = {result.cost:.3e}.",
            icon=":material/check_circle:" if result.success else ":material/warning:")
        st.caption(walked.note)


def steps_chart(walked: StoredRun) -> None:
    """The convergence chart (Figure 6.1) of the steps so far."""
    names = walked.names
    display.chart(figures.convergence(_frame(walked.records, names), names, walked.truth,
                                        iterations=max(10, len(walked.records))), key="fig_steps")


def matching_result(store: str, settings: Settings, current: Mapping[str, Any]) -> IdentificationResult | None:
    """The stored run if it was made with these settings and data (``current`` as in
    :func:`show_result`), else None."""
    saved: StoredRun | None = st.session_state.get(store)
    if saved is None or not saved.matches(current, spec_key(settings.ident)):
        return None
    return saved.result


#: The sections of a result, one tab each. Only the open tab is drawn: the others cost
#: neither the server nor the browser anything until a reader opens them, so a run's
#: result appears at once and fits a projector's screen.
SECTIONS = ("Convergence and estimate", "β and ε", "Validation", "Cost surface")


def tab_key(store: str) -> str:
    """The session key of the result's tabs (its value: the open tab's label)."""
    return f"result_tab_{store}"


def show_result(store: str, settings: Settings, *, current: Mapping[str, Any], problem,
                extra_downloads: Callable[[Any], None] | None = None,
                after_estimate: Callable[[], None] | None = None) -> IdentificationResult | None:
    """Termination message, then the result's sections in tabs (:data:`SECTIONS`: the
    convergence chart and estimate table, β against β(θ̂) and ε, the validation, and the
    cost surface), then the downloads.

    ``current`` holds the keys that must match the stored run for its β plot and the
    validation to be drawn (e.g. the experiment key); ``problem`` gives β(θ̂) and ε for the
    current data (None when the current settings do not make one). ``after_estimate``
    draws the "Cost surface" tab (no such tab without it).
    """
    saved = st.session_state.get(store)
    if saved is None:
        return None
    result: IdentificationResult = saved.result
    same_data = saved.matches(current)
    if not saved.matches(current, spec_key(settings.ident)):
        st.info("The settings changed since this run: the results below, and the settings their "
                "JSON export states, are the earlier ones. Run again to update them.",
                icon=":material/history:")

    def status(warnings: bool = True) -> None:  # in every tab, where it is read with what the tab shows
        STATUS_BOX.get(result.status, st.warning)(
            f"{result.message} — after {result.n_iter} iteration(s) and {result.nfev} predictor runs; "
            f"V_N = {result.cost:.3e}.",
            icon=":material/check_circle:" if result.success else ":material/warning:")
        if warnings:
            _warnings(result)

    fits = same_data and problem is not None and problem.structure.param_names == result.param_names
    labels = [s for s in SECTIONS if s != "Cost surface" or after_estimate is not None]
    if st.session_state.get(tab_key(store)) not in labels:
        st.session_state[tab_key(store)] = labels[0]
    for label, tab in zip(labels, st.tabs(labels, key=tab_key(store), on_change="rerun")):
        if not tab.open:
            continue
        with tab:
            if label == "Convergence and estimate":
                _estimate_section(store, result, saved.truth, problem if fits else None, status)
                continue
            status()
            if label == "Cost surface":
                after_estimate()
            elif not fits:
                st.info("β(θ̂) and the validation are drawn for the data the run used; run again "
                        "to see them for these.", icon=":material/history:")
            elif label == "β and ε":
                beta_hat, eps = problem.prediction(result.theta)
                st.caption(f"The plots {figures.time_note(beta_hat.size)}.")
                display.chart(figures.prediction(np.arange(beta_hat.size), problem.beta, beta_hat, eps),
                              key=f"fig_prediction_{store}")
            else:
                validation_view.show(problem, result, store)
    st.subheader("Export")
    d1, d2, d3 = st.columns(3)
    d1.download_button("Iteration history CSV", lambda: write_history_csv(result), file_name="hansen_history.csv",
                       mime="text/csv", on_click="ignore", key=f"dl_history_{store}",
                       icon=":material/download:")
    # the settings the run was computed with, not the page's of the moment
    d3.download_button("Settings and result JSON", lambda: downloads.run_json(saved),
                       file_name="hansen_run.json", mime="application/json", on_click="ignore",
                       key=f"dl_run_{store}", icon=":material/download:")
    if extra_downloads is not None:
        with d2:
            extra_downloads(saved)
    return result


#: The largest record the bootstrap button offers to resample (B refits of N samples each).
BOOTSTRAP_MAX_N = 20_000
BOOTSTRAP_RESAMPLES = 200


def _warnings(result: IdentificationResult) -> None:
    for warning in result.warnings:
        st.warning(warning, icon=":material/warning:")


def _estimate_section(store: str, result: IdentificationResult, truth: Mapping[str, float],
                      problem=None, status: Callable[..., None] = lambda warnings=True: None) -> None:
    """The convergence chart (Figure 6.1) beside the run's ``status`` and the estimate table
    with what its intervals are worth, then the result's warnings (under the table: a trap's
    two long warnings above it pushed the table off a projector's screen), the bootstrap on
    demand and the starts' end points."""
    # Side by side (stacked on a phone): at 1280×720 the chart and the table are both on the
    # screen after a run, where one under the other the table started below it (issue 23).
    chart, table = st.columns([0.4, 0.6], gap="small")
    with chart:
        display.chart(figures.convergence(result.to_frame(), result.param_names, truth, stacked=True),
                      key=f"fig_convergence_{store}")
    with table:
        status(warnings=False)  # then the table: its own columns say what it is (no heading: room)
        st.dataframe(estimate_table(result, truth), hide_index=True, key=f"result_table_{store}",
                     column_config={"estimate": st.column_config.NumberColumn(format="%.8f"),
                                    "true": st.column_config.NumberColumn(format="%.4f"),
                                    "error": st.column_config.NumberColumn(format="%.2e")})
        _warnings(result)  # what the estimate is worth, right under it
        if result.interval_note:
            st.warning(f"Intervals: {result.interval_note}.", icon=":material/info:")
        biased = np.isfinite(np.asarray(result.bias, dtype=float)).any() if np.size(result.bias) else False
        st.caption("± std. error from the sandwich covariance (a Newey–West middle, for the coloured ε of "
                   "the scheme; the bread is V_N's curvature over ± one std. error) pooled with the spread "
                   "of the identified loop re-simulated"
                   + (", and the scheme's bias at this noise level (section 4.2 b) estimated the same way; "
                      "the 95 % interval is θ̂ − bias ± 1.96 σ̂, cut at ŵ ≥ 0" if biased else
                      "; the 95 % interval is θ̂ ± 1.96 σ̂, cut at ŵ ≥ 0")
                   + ". Calibrated on eight loops at 16–34 dB (benchmarks/honesty.py).")
    if problem is not None and result.success:
        _bootstrap(store, result, problem)
    if result.minima:
        st.markdown("**End points of the starts** (lowest V_N first)")
        st.dataframe(minima_table(result), hide_index=True, key=f"minima_table_{store}")


def _bootstrap(store: str, result: IdentificationResult, problem) -> None:
    """A button that runs the parametric bootstrap of :func:`hansen_core.bootstrap` for this
    result, and its table once it has run (kept with the run)."""
    key = f"{store}_bootstrap"
    saved = st.session_state.get(key)
    if saved is not None and saved[0] is not result:
        st.session_state.pop(key, None)
        saved = None
    n = problem.data.n
    if saved is None:
        if n > BOOTSTRAP_MAX_N:
            st.caption(f"The bootstrap refits {BOOTSTRAP_RESAMPLES} re-simulated records: offered up to "
                       f"N = {BOOTSTRAP_MAX_N:,} samples (this record has {n:,}); `python -m hansen_core "
                       "identify --bootstrap B` runs it for any N.")
            return
        if st.button(f"Bootstrap the intervals ({BOOTSTRAP_RESAMPLES} resamples)", key=f"boot_{store}",
                     icon=":material/replay:",
                     help="Re-simulates the identified loop with the estimated noise and identifies each "
                          "record again: intervals that also hold where the small-noise theory does not"):
            with st.spinner(f"Refitting {BOOTSTRAP_RESAMPLES} re-simulated records …"):
                try:
                    boot = bootstrap(problem, result, BOOTSTRAP_RESAMPLES, jobs=2)
                except HansenError as exc:
                    st.error(f"No bootstrap: {safe.message(exc)}", icon=":material/error:")
                    return
            st.session_state[key] = (result, boot)
            saved = st.session_state[key]
        else:
            return
    boot = saved[1]
    st.markdown(f"**Parametric bootstrap**: {boot.converged} of {boot.resamples} refits converged; "
                f"noise {boot.noise.describe()}")
    st.dataframe(bootstrap_table(boot), hide_index=True, key=f"boot_table_{store}")
    if boot.note:
        st.warning(f"Bootstrap: {boot.note}.", icon=":material/warning:")


def bootstrap_table(boot) -> pd.DataFrame:
    """The bootstrap's standard error, bias and basic 95 % interval per parameter."""
    intervals = boot.intervals(0.95)
    return pd.DataFrame({
        "parameter": [hat(n) for n in boot.param_names],
        "± std. error": [f"{s:.2e}" if n in intervals else "— (held fixed)"
                         for n, s in zip(boot.param_names, boot.std_errors)],
        "bias": [f"{b:.2e}" if n in intervals else "—" for n, b in zip(boot.param_names, boot.bias)],
        "95 % interval": [f"[{intervals[n][0]:.5g}, {intervals[n][1]:.5g}]" if n in intervals else "—"
                          for n in boot.param_names]})


def estimate_table(result: IdentificationResult, truth: Mapping[str, float]) -> pd.DataFrame:
    """θ̂ with its std. error, the estimated bias (where it was estimated) and the 95 % interval
    as text (:func:`hansen_core.summary.parameter_table`), "—" and the reason where there is none."""
    rows = parameter_table(result, truth)
    table = pd.DataFrame({
        "parameter": [r.label for r in rows], "estimate": [r.estimate for r in rows],
        "± std. error": [f"{r.std_error:.2e}" if r.interval is not None else f"— ({r.note})" for r in rows],
        "95 % interval": [f"[{r.interval[0]:.5g}, {r.interval[1]:.5g}]" if r.interval is not None else "—"
                          for r in rows]})
    if shows_bias(rows):
        table.insert(3, "bias", [f"{r.bias:.2e}" if r.bias is not None else "—" for r in rows])
    if all(r.true is not None for r in rows):
        table.insert(1, "true", [r.true for r in rows])
        table.insert(3, "error", [r.error for r in rows])
    return table


def minima_table(result: IdentificationResult) -> pd.DataFrame:
    """The distinct end points of a multi-start run."""
    rows = [{"V_N": f"{m.cost:.6g}", **{hat(n): f"{x:.6g}" for n, x in zip(result.param_names, m.theta)},
             "status": m.status.replace("_", " "), "starts": m.count} for m in result.minima]
    return pd.DataFrame(rows)
