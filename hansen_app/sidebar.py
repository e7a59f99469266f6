"""The sidebar's summary of the current settings."""

import streamlit as st

from hansen_core.errors import HansenError

from . import spec as S
from .state import spec


def summary() -> None:
    s = spec()
    try:
        settings = S.experiment_settings(s)
        plant = settings.plant.structure.describe(settings.plant.theta)
        lines = [f"**Plant** P = {plant}", f"**Controller** C = {settings.controller}",
                 f"**Nominal** P0 = {S.tf(s, 'p0', 'P0')}" if s["factors"] == "computed"
                 else "**Factors** given explicitly",
                 f"**Noise** σ² = {settings.sigma2:g}, H = {settings.noise}",
                 f"**N** = {settings.n}, seed {settings.seed}",
                 f"**θ0** = [{s['theta0_a']:g}, {s['theta0_b']:g}, {s['theta0_w']:g}], "
                 f"{s['gradient']} gradient"]
    except HansenError as exc:
        lines = [f"⚠️ current settings are invalid: {exc}"]
    st.caption("  \n".join(lines))
    st.caption("The page's URL holds these settings: copy it to share this experiment.")
