"""The sidebar's summary of the current settings."""

import streamlit as st

from hansen_core import HansenError

from . import safe
from .state import settings


def summary() -> None:
    s = settings()
    try:
        experiment, _ = s.checked()  # the pages' check: the same message for the same mistake
        plant = experiment.plant.structure.describe(experiment.plant.theta)
        theta0 = ", ".join(f"{v:g}" for v in s.ident.theta0())
        lines = [f"**Plant** P = {plant}", f"**Controller** C = {experiment.control_law}",
                 f"**Nominal** P0 = {s.factors.nominal()}" if s.factors.mode == "computed"
                 else "**Factors** given explicitly",
                 f"**Noise** σ² = {experiment.sigma2:g}, H = {experiment.noise}",
                 f"**N** = {experiment.n}, seed {experiment.seed}",
                 f"**θ0** = [{theta0}], {s.ident.gradient} gradient"]
    except HansenError as exc:
        lines = [f"⚠️ current settings are invalid: {safe.message(exc)}"]
    st.caption("  \n".join(lines))
    st.caption("The page's URL holds these settings: copy it to share this experiment.")
