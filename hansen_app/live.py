"""The identification view shared by the Identification and Your-data pages.

Controls for θ[0] and Gauss–Newton, a live run (progress bar and convergence chart each
iteration, a Stop button), recovery of interrupted runs, and the result panel.
"""

from __future__ import annotations

import json
import time
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd
import streamlit as st

from hansen_core import (HansenError, IdentificationResult, gauss_newton, hat, result_from_history,
                         write_history_csv)

from . import compute, figures, state
from .settings import NONLINEARITY_LABEL, IdentSpec, Settings, spec_key

TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-9, 1e-10, 1e-12)


def _bounds(name: str, order: int) -> tuple[float, float]:
    if name.startswith("a"):
        return (-0.999, 0.999) if order == 1 else (-1.999, 1.999)
    if name.startswith("b"):
        return (-10.0, 10.0)
    return (0.0, 5.0) if name == "w" else (1e-3, 10.0)


def controls() -> tuple[float, bool]:
    """Model, θ[0] and Gauss–Newton options bound to the settings; returns (pause, run clicked)."""
    c0, c1, c2, c3, c4 = st.columns([1, 1, 1, 1.1, 1.1], gap="small")
    with c0:
        st.markdown("**Model P(θ)** (6.10)")
        state.choice(st, "linear part", "ident", "model_order", (1, 2), horizontal=True,
                     format_func={1: "1st order", 2: "2nd order"}.get,
                     help="1st order: b/(z+a) as in the paper; 2nd order: (b1 z + b2)/(z² + a1 z + a2)")
        state.choice(st, "nonlinearity", "ident", "model_nl", tuple(NONLINEARITY_LABEL),
                     format_func=NONLINEARITY_LABEL.get)
    ident: IdentSpec = state.group("ident")
    structure = ident.structure()
    names = structure.param_names
    with c1:
        st.markdown("**Initial θ[0]** (6.12)")
        for name in names:
            lo, hi = _bounds(name, structure.na)
            state.number(st, f"{hat(name)}[0]", "ident", IdentSpec.theta0_field(name), min_value=lo,
                         max_value=hi, step=0.01 if name in ("w", "c") else 0.05, format="%.4f")
    with c2:
        st.markdown("**Gauss–Newton** (5.9)")
        state.number(st, "step γ", "ident", "step", step=0.05, format="%.2f")
        state.number(st, "most iterations", "ident", "iterations", step=5)
        state.select_slider(st, "tolerance on the relative change of θ", "ident", "tol", TOLERANCES,
                            format_func=lambda t: f"{t:.0e}")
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
    with c4:
        st.markdown("**Run**")
        pause = state.slider(st, "pause per iteration (s)", "view", "pause", 0.0, 1.0, 0.05,
                             help="slows the live chart down so a class can follow the iterations")
        run = st.button("Run", type="primary", key="run", icon=":material/play_arrow:", width="stretch")
        st.button("Stop", key="stop", icon=":material/stop:", width="stretch")
        st.caption("Stop keeps the iterations done so far.")
    return pause, run


def recover(store: str) -> None:
    """A run interrupted by Stop or by leaving the page left its iterations: keep them."""
    live_key = store + "_live"
    if live_key in st.session_state:
        live = st.session_state.pop(live_key)
        if live["records"]:
            st.session_state[store] = {**live, "result": result_from_history(
                live["names"], live["records"], status="stopped", fixed=live["fixed"])}


def run(store: str, problem, ident: IdentSpec, truth: Mapping[str, float], pause: float,
        **meta: Any) -> None:
    """Gauss–Newton with the convergence chart redrawn after every iteration."""
    live_key = store + "_live"
    try:
        options = ident.options()
        names = problem.structure.param_names
        live = {"records": [], "names": names, "fixed": options["fixed"], "truth": dict(truth),
                "ident_key": spec_key(ident), **meta}
        st.session_state[live_key] = live
        progress = st.progress(0.0, text="starting …")
        chart = st.empty()
        run_id = time.time_ns()

        def show(record) -> bool:
            live["records"].append(record)
            frame = pd.DataFrame([{"iteration": r.iteration, **dict(zip(names, r.theta)), "cost": r.cost}
                                  for r in live["records"]])
            progress.progress(min(1.0, record.iteration / options["iterations"]),
                              text=f"iteration {record.iteration}: V_N = {record.cost:.3e}  "
                                   f"(stops on convergence, at most {options['iterations']})")
            chart.plotly_chart(figures.convergence(frame, names, truth,
                                                   iterations=max(10, record.iteration + 1)),
                               key=f"live_{run_id}_{record.iteration}")
            if pause:
                time.sleep(pause)
            return False

        compute.ensure_compiled(problem, ident.theta0())
        result = gauss_newton(problem, ident.theta0(), callback=show, **options)
        st.session_state.pop(live_key, None)
        st.session_state[store] = {**live, "result": result}
        progress.empty()
        chart.empty()
    except HansenError as exc:
        st.session_state.pop(live_key, None)
        st.error(f"{exc}", icon=":material/error:")


def show_result(store: str, settings: Settings, *, current: Mapping[str, Any], problem,
                extra_downloads: Callable[[Any], None] | None = None) -> IdentificationResult | None:
    """Termination message, convergence chart, estimate table, β against β(θ̂), downloads.

    ``current`` holds the keys that must match the stored run for its β plot to be drawn
    (e.g. the experiment key); ``problem`` gives β(θ̂) and ε for the current data (None
    when the current settings do not make one).
    """
    saved = st.session_state.get(store)
    if saved is None:
        return None
    result: IdentificationResult = saved["result"]
    same_data = all(saved.get(k) == v for k, v in current.items())
    if not same_data or saved["ident_key"] != spec_key(settings.ident):
        st.info("The settings changed since this run; the results below are from the earlier "
                "settings. Press **Run** to update them.", icon=":material/history:")
    (st.success if result.success else st.warning)(
        f"{result.message} — after {result.n_iter} iteration(s) and {result.nfev} predictor runs; "
        f"V_N = {result.cost:.3e}.")
    truth = saved["truth"]
    names = result.param_names
    st.plotly_chart(figures.convergence(result.to_frame(), names, truth), key=f"fig_convergence_{store}")
    true = np.array([truth.get(n, np.nan) for n in names])
    table = pd.DataFrame({"parameter": [hat(n) for n in names], "estimate": result.theta})
    if np.isfinite(result.std_errors).any():
        table["std. error"] = result.std_errors
    if result.fixed:
        table["fixed"] = [n in result.fixed for n in names]
    if truth:
        table.insert(1, "true", true)
        table.insert(3, "error", result.theta - true)
    left, right = st.columns([0.5, 0.5])
    with left:
        st.markdown("**Estimate**")
        st.dataframe(table, hide_index=True, key=f"result_table_{store}",
                     column_config={"estimate": st.column_config.NumberColumn(format="%.8f"),
                                    "true": st.column_config.NumberColumn(format="%.4f"),
                                    "error": st.column_config.NumberColumn(format="%.2e"),
                                    "std. error": st.column_config.NumberColumn(
                                        format="%.1e", help="approximate; assumes white ε")})
        st.caption("Standard errors from λ̂ (Σψψᵀ)⁻¹ with λ̂ the residual variance: an order of "
                   "magnitude, since the noise in β is filtered, not white.")
    with right:
        if same_data and problem is not None and problem.structure.param_names == names:
            beta_hat, eps = problem.prediction(result.theta)
            st.plotly_chart(figures.prediction(np.arange(beta_hat.size), problem.beta, beta_hat, eps),
                            key=f"fig_prediction_{store}")
        else:
            st.caption("β(θ̂) is drawn for the data the run used; run again to see it for these.")
    st.subheader("Export")
    d1, d2, d3 = st.columns(3)
    d1.download_button("Iteration history CSV", write_history_csv(result), file_name="hansen_history.csv",
                       mime="text/csv", on_click="ignore", key=f"dl_history_{store}",
                       icon=":material/download:")
    d3.download_button("Settings and result JSON", json.dumps(
        {"settings": {**settings.experiment.to_dict(), **settings.factors.to_dict(),
                      **settings.ident.to_dict(), "pause": settings.view.pause},
         "result": result.to_json_dict()}, indent=2, allow_nan=False, default=float),
        file_name="hansen_run.json", mime="application/json", on_click="ignore", key=f"dl_run_{store}",
        icon=":material/download:")
    if extra_downloads is not None:
        with d2:
            extra_downloads(saved)
    return result
