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


def bind(key: str, clamp=None) -> str:
    """Set the widget for ``key`` to the spec's value before it is drawn; return its key.

    The spec is the source of truth: widgets write into it from their ``on_change``
    callback (:func:`commit`), which runs before the script, and every run seeds the
    widget from it. Seeding on every run (not only when the key is missing) matters:
    Streamlit keeps a widget's state for one run after a page change, and a widget with
    the same key on the new page would otherwise start empty.
    """
    value = spec()[key]
    if clamp is not None:
        value = clamp(value)
        spec()[key] = value
    wk = widget_key(key)
    st.session_state[wk] = value
    return wk


def commit(key: str) -> Any:
    """Copy a widget's value into the spec (the widgets' ``on_change`` callback)."""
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
    container.number_input(label, key=bind(key, clamp), min_value=min_value, max_value=max_value,
                           on_change=commit, args=(key,), **kwargs)
    return spec()[key]


def text(container, label: str, key: str, **kwargs) -> str:
    container.text_input(label, key=bind(key, lambda v: str(v)), on_change=commit, args=(key,),
                         max_chars=200, **kwargs)
    return spec()[key]


def choice(container, label: str, key: str, options, **kwargs) -> Any:
    container.radio(label, options, key=bind(key, lambda v: v if v in options else options[0]),
                    on_change=commit, args=(key,), **kwargs)
    return spec()[key]


def select_slider(container, label: str, key: str, options, **kwargs) -> Any:
    def nearest(v):
        return v if v in options else min(options, key=lambda o: abs(o - v))
    container.select_slider(label, options, key=bind(key, nearest), on_change=commit, args=(key,),
                            **kwargs)
    return spec()[key]


def slider(container, label: str, key: str, lo: float, hi: float, step: float, **kwargs) -> float:
    container.slider(label, lo, hi, step=step, key=bind(key, lambda v: min(max(float(v), lo), hi)),
                     on_change=commit, args=(key,), **kwargs)
    return spec()[key]


def multi(container, label: str, key: str, options, **kwargs) -> list[str]:
    """A multi-select pills widget stored in the spec as a comma-separated string."""
    wk = widget_key(key)
    st.session_state[wk] = [n for n in str(spec()[key]).split(",") if n in options]

    def store() -> None:
        spec()[key] = ",".join(st.session_state[wk] or [])
    container.pills(label, list(options), selection_mode="multi", key=wk, on_change=store, **kwargs)
    return [n for n in str(spec()[key]).split(",") if n in options]


def reset(keys) -> None:
    """Back to the paper's values for ``keys`` (used as an on_click callback)."""
    s = spec()
    for k in keys:
        s[k] = DEFAULTS[k]


def sync_url() -> None:
    """Write the spec's non-default values into the URL (only when they changed)."""
    wanted = to_query(spec())
    if st.query_params.to_dict() != wanted:
        st.query_params.from_dict(wanted)
