"""Small page helpers shared by the dashboard's pages."""

from __future__ import annotations

from typing import Any

import streamlit as st

from hansen_core import HansenError

from . import safe
from .checks import refusals
from .compute import Prepared, prepare
from .settings import Settings


def explain(markdown: str) -> None:
    """The collapsed "What am I looking at?" box every page has."""
    with st.expander("What am I looking at?", expanded=False, icon=":material/help:"):
        st.markdown(markdown)


def keep_last_good(name: str, value: Any, error: Exception | None) -> tuple[Any, bool]:
    """Show ``error`` and fall back to the last good ``value`` stored under ``name``.

    Returns the value to show and whether it is stale (from earlier settings).
    """
    key = f"_last_good_{name}"
    if error is None:
        st.session_state[key] = value
        return value, False
    st.error(safe.message(error), icon=":material/error:")
    old = st.session_state.get(key)
    if old is not None:
        st.info("Showing the last valid settings' results until the input above is fixed.")
    return old, old is not None


def prepared_or_last_good(settings: Settings) -> tuple[Prepared | None, HansenError | None, bool]:
    """The current settings' experiment, or the last valid one's while they are invalid.

    Returns (experiment or None, the settings' error or None, stale). The session keeps the
    last valid *settings*, not their arrays (81 MB at N = 10⁶): the experiment is shared in
    the cache (:func:`~hansen_app.compute.prepare`) and prepared again from those settings
    when it has left it, so a session, also one that has disconnected and that Streamlit
    keeps for a while, holds no large arrays of its own.
    """
    try:
        prepared, error = prepare(settings.experiment, settings.factors), None
    except HansenError as exc:
        prepared, error = None, exc
    current = None if prepared is None else (settings.experiment, settings.factors)
    specs, stale = keep_last_good("experiment", current, error)
    if prepared is None and specs is not None:
        prepared = prepare(*specs)
    return prepared, error, stale


def refusals_of(settings: Settings, methods) -> dict[str, str]:
    """The estimators of ``methods`` that cannot identify the current experiment's plant,
    with why (:func:`hansen_app.checks.refusals`; none if the settings are invalid: the
    study itself then reports them)."""
    try:
        prepared = prepare(settings.experiment, settings.factors)
    except HansenError:
        return {}
    return refusals(prepared.data.settings.plant, methods)
