"""One session's reruns, paced, so that a client that floods reruns slows only itself (issue 24).

Every click, every changed widget and every reload asks the server for a rerun of the page's
script, and Streamlit runs them all: a page of the dashboard takes 0.1–0.2 s of the server's
one interpreter lock (the Overview 0.1 s, Identification 0.2 s, measured over the protocol),
so ten clients asking twice a second (20 reruns a second) wanted more than the server has, and
the whole class waited: light Runs took seconds and the websockets of other students were
closed for missed keep-alive pings (``benchmarks/classroom.py``).

:func:`pace` is called first in every script run of a served session: a token bucket per
session. A session holds up to :data:`BURST` runs that start at once and earns one more every
:data:`PACE_S` seconds; a run without one sleeps until it is earned (which costs the server
nothing). Streamlit coalesces the reruns a session asks for while one of its runs is under
way into its next one, so a flooding client gets the latest state of its page one run per
:data:`PACE_S`, and ten of them take half of the server's lock, not all of it. A student
clicking at a human pace does not wait: ten clicks a second apart, or a click every
:data:`PACE_S` seconds for ever.

Only served sessions are paced: a session of Streamlit's test harness (``AppTest``, which has
no runtime) is not, so the tests run at their own pace.
"""

from __future__ import annotations

import time

import streamlit as st

__all__ = ["pace", "BURST", "PACE_S"]

#: Runs a session may start at once (the bucket's size).
BURST = 8
#: Seconds in which a session earns one more run: its sustained pace.
PACE_S = 2.0
_KEY = "_run_starts"
_sleep = time.sleep  # tests replace it


def _served() -> bool:
    """Whether this script run belongs to a session of a running server (not AppTest's)."""
    try:
        from streamlit import runtime
        return runtime.exists()
    except Exception:  # no runtime module state at all
        return False


def pace(now=time.monotonic) -> float:
    """Take one run from this session's bucket, waiting until one is earned if it is empty
    (:data:`BURST`, :data:`PACE_S`); returns the wait (s)."""
    if not _served():
        return 0.0
    t = now()
    tokens, last = st.session_state.get(_KEY, (float(BURST), t))
    tokens = min(float(BURST), tokens + (t - last) / PACE_S)
    wait = (1.0 - tokens) * PACE_S if tokens < 1.0 else 0.0
    if wait:
        _sleep(wait)
        tokens = 1.0
    st.session_state[_KEY] = (tokens - 1.0, now())
    return wait
