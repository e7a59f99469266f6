"""Session state of the dashboard: the settings, widget binding, and the URL.

The settings (:class:`~hansen_app.settings.Settings`, one frozen dataclass per group) live
in ``st.session_state`` under a non-widget key, so they survive page changes (Streamlit
drops a widget's state when its page is not shown). Each widget is bound to one field of
one group (or to one element of a parameter vector, e.g. θ[0]'s ``theta0_a2``): it is seeded
from the field on every run and its ``on_change`` callback commits the new value with the
group's ``with_value``. The URL's query parameters
mirror the settings, so a teacher can share a link that opens the same experiment.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Sequence

import streamlit as st

from . import kept
from .settings import MAX_TEXT, Settings, spec_key

SETTINGS = "_settings"
URL_PROBLEMS = "_url_problems"


def init() -> Settings:
    """Create the settings (and the result token) from the URL on a session's first run;
    return them."""
    if SETTINGS not in st.session_state:
        problems: list[str] = []
        params = st.query_params.to_dict()
        st.session_state[SETTINGS] = Settings.from_query(params, problems)
        st.session_state[URL_PROBLEMS] = problems
        st.session_state[KEPT_TOKENS] = {  # param: [token, key of the settings, restored yet]
            param: [token, _kept_key(st.session_state[SETTINGS], param), False]
            for param in KEPT if isinstance(token := params.get(param), str) and 0 < len(token) <= 64}
    return st.session_state[SETTINGS]


#: What the pages keep on the server for a reload or a link (:mod:`hansen_app.kept`), by URL
#: parameter: the settings groups the result depends on. The Identification page's run
#: (``result=…``), the Monte Carlo page's study and the Compare page's comparison.
KEPT = {kept.URL_PARAM: ("experiment", "factors", "ident"),
        "mc_result": ("experiment", "factors", "ident", "study"),
        "cmp_result": ("experiment", "factors", "ident", "compare")}
#: What a page says when the result its link names is no longer kept.
_GONE = {kept.URL_PARAM: "The run this link pointed to is no longer kept on this server (it keeps the "
                         "latest runs, and a restart forgets them): press **Run** to compute it again."}
_GONE_STUDY = ("The study this link pointed to is no longer kept on this server (it keeps the latest "
               "results, and a restart forgets them): run it again.")
#: The session's tokens: param → [token, :func:`_kept_key` of the settings it was computed
#: with, whether it was restored yet].
KEPT_TOKENS = "_kept_tokens"


def _kept_key(s: Settings, param: str) -> str:
    return spec_key(*(getattr(s, name) for name in KEPT[param]))


def keep(param: str, value: Any) -> None:
    """Keep a page's finished (or stopped) run or study ``value`` on the server
    (:mod:`hansen_app.kept`) and point the URL parameter ``param`` (of :data:`KEPT`) at it
    while the settings it was computed with — the current ones — stay (:func:`sync_url`)."""
    token = kept.put(value)
    tokens = st.session_state.setdefault(KEPT_TOKENS, {})
    if token is None:
        tokens.pop(param, None)
    else:
        tokens[param] = [token, _kept_key(settings(), param), True]


def restore(param: str) -> Any:
    """The result the URL's ``param`` points to, once per session (a reload, a shared link);
    None when there is none, when it was restored already, or when the server no longer
    keeps it (then the page says so, and the URL drops it)."""
    init()
    entry = st.session_state.get(KEPT_TOKENS, {}).get(param)
    if entry is None or entry[2]:
        return None
    entry[2] = True
    value = kept.get(entry[0])
    if value is None:
        st.info(_GONE.get(param, _GONE_STUDY), icon=":material/history:")
        st.session_state[KEPT_TOKENS].pop(param, None)
        sync_url()  # the URL no longer names it
    return value


def settings() -> Settings:
    return init()


def group(name: str) -> Any:
    """The settings group ``name`` ("experiment", "factors", "ident", …)."""
    return getattr(settings(), name)


def _put(name: str, spec: Any) -> None:
    st.session_state[SETTINGS] = replace(settings(), **{name: spec})


def widget_key(group_name: str, name: str) -> str:
    """``w_`` + the field's URL parameter name, e.g. ``w_a``, ``w_mc_runs``."""
    return "w_" + type(group(group_name)).url_name(name)


def _coerce(group_name: str, name: str, value: Any) -> Any:
    kind = type(group(group_name)).meta(name)["kind"]
    if kind is tuple:
        return tuple(value or ())
    return kind(value)


def bind(group_name: str, name: str, clamp: Callable[[Any], Any] | None = None) -> str:
    """Set the widget of a field to its value before it is drawn; return the widget key.

    The settings are the source of truth: widgets write into them from their
    ``on_change`` callback (:func:`commit`), which runs before the script, and every run
    seeds the widget from them. Seeding on every run (not only when the key is missing)
    matters: Streamlit keeps a widget's state for one run after a page change, and a
    widget with the same key on the new page would otherwise start empty. A value the
    widget cannot show (out of its bounds, not among its options) is clamped, and the
    clamped value is committed.
    """
    spec = group(group_name)
    shown = spec.value(name)
    if clamp is not None:
        value = _coerce(group_name, name, clamp(shown))
        if value != shown:
            _put(group_name, spec.with_value(name, value))
            shown = value
    wk = widget_key(group_name, name)
    st.session_state[wk] = list(shown) if isinstance(shown, tuple) else shown
    return wk


def commit(group_name: str, name: str) -> Any:
    """Copy a widget's value into its field (the widgets' ``on_change`` callback)."""
    value = _coerce(group_name, name, st.session_state[widget_key(group_name, name)])
    _put(group_name, group(group_name).with_value(name, value))
    return value


def _bounds(group_name: str, name: str, min_value, max_value) -> tuple[Any, Any]:
    meta = type(group(group_name)).meta(name)
    return (meta["lo"] if min_value is None else min_value,
            meta["hi"] if max_value is None else max_value)


#: Session key of the out-of-range entries refused by :func:`number`'s callback, by widget key.
REFUSED = "_refused_entries"


def _commit_number(group_name: str, name: str, label: str, lo, hi) -> None:
    """``on_change`` of a bound number field: commit a value within [lo, hi]; refuse one
    outside, keeping the field's last value and a message for :func:`number` to show."""
    wk = widget_key(group_name, name)
    value = st.session_state[wk]
    low = lo is not None and value is not None and value < lo
    high = hi is not None and value is not None and value > hi
    if value is None or low or high:
        what = ("a number" if value is None else f"{'>=' if low else '<='} {lo if low else hi:g}")
        kept = group(group_name).value(name)
        st.session_state.setdefault(REFUSED, {})[wk] = (
            f"{label} must be {what} (got {'nothing' if value is None else f'{value:g}'}); kept {kept:g}")
        return
    commit(group_name, name)


def number(container, label: str, group_name: str, name: str, *, min_value=None, max_value=None,
           **kwargs) -> Any:
    """``number_input`` bound to a field; its bounds (default: the field's) are checked here.

    The bounds are not given to the widget: Streamlit's own field refuses a value outside
    them silently, still saying "Press Enter to apply" after Enter. Here such a value is
    not applied, the field shows the last value again, and an error under it names the
    field and its bounds.
    """
    lo, hi = _bounds(group_name, name, min_value, max_value)

    def clamp(v):
        if lo is not None and v < lo:
            v = lo
        if hi is not None and v > hi:
            v = hi
        return v
    wk = bind(group_name, name, clamp)
    container.number_input(label, key=wk, on_change=_commit_number,
                           args=(group_name, name, label, lo, hi), **kwargs)
    refused = st.session_state.get(REFUSED, {}).pop(wk, None)
    if refused:
        container.error(refused, icon=":material/error:")
    return group(group_name).value(name)


def text(container, label: str, group_name: str, name: str, **kwargs) -> str:
    container.text_input(label, key=bind(group_name, name, str), on_change=commit,
                         args=(group_name, name), max_chars=MAX_TEXT, **kwargs)
    return getattr(group(group_name), name)


def choice(container, label: str, group_name: str, name: str, options: Sequence[Any], **kwargs) -> Any:
    """A radio bound to a field."""
    container.radio(label, options, key=bind(group_name, name, lambda v: v if v in options else options[0]),
                    on_change=commit, args=(group_name, name), **kwargs)
    return getattr(group(group_name), name)


def toggle(container, label: str, group_name: str, name: str, **kwargs) -> bool:
    """A toggle bound to a bool field."""
    container.toggle(label, key=bind(group_name, name, bool), on_change=commit, args=(group_name, name),
                     **kwargs)
    return bool(getattr(group(group_name), name))


def select_slider(container, label: str, group_name: str, name: str, options: Sequence[Any],
                  **kwargs) -> Any:
    def nearest(v):
        return v if v in options else min(options, key=lambda o: abs(o - v))
    container.select_slider(label, options, key=bind(group_name, name, nearest), on_change=commit,
                            args=(group_name, name), **kwargs)
    return getattr(group(group_name), name)


def slider(container, label: str, group_name: str, name: str, lo: float, hi: float, step: float,
           **kwargs) -> float:
    container.slider(label, lo, hi, step=step,
                     key=bind(group_name, name, lambda v: min(max(float(v), lo), hi)),
                     on_change=commit, args=(group_name, name), **kwargs)
    return getattr(group(group_name), name)


def multi(container, label: str, group_name: str, name: str, options: Sequence[str], *,
          widget: str = "pills", **kwargs) -> tuple[str, ...]:
    """A multi-select (``widget`` "pills" or "multiselect") bound to a tuple field; items
    not among ``options`` are dropped from the widget (the field keeps them)."""
    wk = widget_key(group_name, name)
    st.session_state[wk] = [n for n in getattr(group(group_name), name) if n in options]
    if widget == "pills":
        container.pills(label, list(options), selection_mode="multi", key=wk, on_change=commit,
                        args=(group_name, name), **kwargs)
    else:
        container.multiselect(label, list(options), key=wk, on_change=commit, args=(group_name, name),
                              **kwargs)
    return tuple(n for n in getattr(group(group_name), name) if n in options)


def load(new: Settings) -> None:
    """Replace all settings at once (a lesson loaded in one click); widgets reseed from them."""
    st.session_state[SETTINGS] = new


def reset(names: Sequence[str]) -> None:
    """Back to the paper's values for the groups ``names`` (an on_click callback)."""
    for name in names:
        _put(name, type(group(name))())


def sync_url() -> None:
    """Write the settings' non-default values, and the token of the last finished run,
    into the URL (only when they changed). The token goes with the settings the run was
    computed with only: a link never pairs a result with settings it was not computed with
    (after a change the page still shows the run, as from earlier settings; changed back,
    the link has it again)."""
    wanted = settings().to_query()
    for param, (token, key, _) in st.session_state.get(KEPT_TOKENS, {}).items():
        if key == _kept_key(settings(), param):
            wanted[param] = token
    if st.query_params.to_dict() != wanted:
        st.query_params.from_dict(wanted)
