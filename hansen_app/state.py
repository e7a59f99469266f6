"""Session state of the dashboard: the settings (spec), widget binding, and the URL.

The spec lives in ``st.session_state`` under a non-widget key, so it survives page
changes (Streamlit drops a widget's state when its page is not shown). Each widget is
seeded from the spec and writes back to it; the URL's query parameters mirror the
spec, so a teacher can share a link that opens the same experiment.
"""

from __future__ import annotations

from typing import Any

import streamlit as st

from .spec import DEFAULTS, from_query, to_query

SPEC = "_spec"
URL_PROBLEMS = "_url_problems"


def init() -> dict[str, Any]:
    """Create the spec from the URL on a session's first run; return it."""
    if SPEC not in st.session_state:
        spec, problems = from_query(st.query_params.to_dict())
        st.session_state[SPEC] = spec
        st.session_state[URL_PROBLEMS] = problems
    return st.session_state[SPEC]


def spec() -> dict[str, Any]:
    return init()


def widget_key(key: str) -> str:
    return f"w_{key}"


def seed_widget(key: str, clamp=None) -> str:
    """Make sure the widget for ``key`` starts at the spec's value; return its key."""
    wk = widget_key(key)
    if wk not in st.session_state:
        value = spec()[key]
        st.session_state[wk] = clamp(value) if clamp else value
    return wk


def commit(key: str) -> Any:
    """Copy a widget's value into the spec."""
    value = st.session_state[widget_key(key)]
    spec()[key] = value
    return value


def number(container, label: str, key: str, *, min_value=None, max_value=None, **kwargs) -> Any:
    """``number_input`` bound to the spec, with bounds enforced in the widget itself."""
    def clamp(v):
        if min_value is not None and v < min_value:
            v = min_value
        if max_value is not None and v > max_value:
            v = max_value
        return type(DEFAULTS[key])(v)
    wk = seed_widget(key, clamp)
    container.number_input(label, key=wk, min_value=min_value, max_value=max_value, **kwargs)
    return commit(key)


def text(container, label: str, key: str, **kwargs) -> str:
    wk = seed_widget(key)
    container.text_input(label, key=wk, **kwargs)
    return commit(key)


def choice(container, label: str, key: str, options, **kwargs) -> Any:
    wk = seed_widget(key, lambda v: v if v in options else options[0])
    container.radio(label, options, key=wk, **kwargs)
    return commit(key)


def reset(keys) -> None:
    """Back to the paper's values for ``keys`` (used as an on_click callback)."""
    s = spec()
    for k in keys:
        s[k] = DEFAULTS[k]
        st.session_state.pop(widget_key(k), None)


def sync_url() -> None:
    """Write the spec's non-default values into the URL (only when they changed)."""
    wanted = to_query(spec())
    if st.query_params.to_dict() != wanted:
        st.query_params.from_dict(wanted)
