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

:func:`lower_priority` is the other half of a fair share: a script run of a large experiment
(N > ``hansen_app.compute.LARGE_N``, up to 10⁶ samples: a Run of minutes) gives way to the
class. Its thread runs at :data:`LARGE_NICE`, as the study workers do (``hansen_app.pool``):
under Linux a thread's nice value is its own (``setpriority(2)``: "the nice value is a
per-thread attribute"), so the other sessions' script threads and the server's event loop keep
nice 0. Two N = 10⁶ Runs in the server process made a light student's Run p90 2× its control
(``benchmarks/classroom.py``); the numba kernels release the interpreter lock, so what they took
was the CPU, which the scheduler now gives to the class first. Streamlit runs a session's
reruns in a thread of its own that ends when it has no rerun left (``ScriptRunner``), so the
lower priority stays with that student's runs of the moment; an unprivileged process cannot
raise it back, and does not need to.
"""

from __future__ import annotations

import os
import threading
import time

import streamlit as st

__all__ = ["pace", "lower_priority", "served", "BURST", "PACE_S", "LARGE_NICE"]

#: Runs a session may start at once (the bucket's size).
BURST = 8
#: Seconds in which a session earns one more run: its sustained pace.
PACE_S = 2.0
#: The nice value of a large experiment's script thread (:func:`lower_priority`): that of the
#: study workers (``hansen_app.pool.WORKER_NICE``).
LARGE_NICE = 10
_KEY = "_run_starts"
_sleep = time.sleep  # tests replace it


def served() -> bool:
    """Whether this script run belongs to a session of a running server (not AppTest's)."""
    try:
        from streamlit import runtime
        return runtime.exists()
    except Exception:  # no runtime module state at all
        return False


def pace(now=time.monotonic) -> float:
    """Take one run from this session's bucket, waiting until one is earned if it is empty
    (:data:`BURST`, :data:`PACE_S`); returns the wait (s)."""
    if not served():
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


def lower_priority(nice: int = LARGE_NICE) -> int | None:
    """Run the rest of this thread (a served session's script run) at nice value ``nice``, or
    leave it where it is if it is already that nice; returns the thread's nice value then, None
    where it cannot be set (not Linux, or not a served session: the test harness runs the page
    in the test's own thread)."""
    if not served() or not hasattr(os, "setpriority"):
        return None
    tid = threading.get_native_id()  # Linux: PRIO_PROCESS with a thread id sets that thread alone
    try:
        if os.getpriority(os.PRIO_PROCESS, tid) < nice:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        return os.getpriority(os.PRIO_PROCESS, tid)
    except OSError:
        return None
