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

:func:`turn` is the class's queue for the interpreter. A bucket keeps one client's runs to
one per :data:`PACE_S`, but ten such clients together still asked for more than the server's
one interpreter lock gives: every run started at once and shared the lock, so a light
student's Run took as long as ten flood runs beside it (its p90 3× the control in
``benchmarks/classroom.py``). At most :data:`SLOTS` served runs hold a turn at a time; the
others wait (asleep), and the next turn goes to the waiting session that has used the server
least lately (its runs' count, halved every :data:`USE_HALF_LIFE_S` seconds), first come
first served among equals: a student who runs now and then goes before a client that runs
without end, which gets what is left. More runs at once would not finish sooner: they would
share the same lock. A turn ends with its run, or after :data:`HOLD_S` seconds whatever the
run does (a study that waits for the workers, a large experiment, live iterations with a
pause), and nobody waits more than :data:`MAX_WAIT_S`: the queue can slow a run, never stop it.
"""

from __future__ import annotations

import os
import threading
import time

import streamlit as st

__all__ = ["pace", "turn", "lower_priority", "served", "Turns", "BURST", "PACE_S", "LARGE_NICE",
           "SLOTS", "HOLD_S", "USE_HALF_LIFE_S", "MAX_WAIT_S", "LOOK_S", "superseded"]

#: Runs a session may start at once (the bucket's size).
BURST = 8
#: Seconds in which a session earns one more run: its sustained pace.
PACE_S = 2.0
#: The nice value of a large experiment's script thread (:func:`lower_priority`): that of the
#: study workers (``hansen_app.pool.WORKER_NICE``).
LARGE_NICE = 10
#: Served runs that hold a turn at once (:func:`turn`).
SLOTS = 2
#: Seconds a run holds its turn at most: then the next one starts beside it.
HOLD_S = 1.0
#: Seconds in which a session's recent use (its count of runs) halves: how long a flood of
#: runs puts its client behind the others.
USE_HALF_LIFE_S = 20.0
#: Seconds a run waits for its turn at most.
MAX_WAIT_S = 15.0
_KEY = "_run_starts"
_USE_KEY = "_run_use"
_sleep = time.sleep  # tests replace it


def served() -> bool:
    """Whether this script run belongs to a session of a running server (not AppTest's)."""
    try:
        from streamlit import runtime
        return runtime.exists()
    except Exception:  # no runtime module state at all
        return False


#: Seconds between two looks, while a run waits, at whether it is still wanted.
LOOK_S = 0.1


def superseded() -> bool:
    """Whether Streamlit has asked this script run to stop: the session asked for another
    run meanwhile (with ``runner.fastReruns``, the default, that one starts at once in a
    thread of its own), or it ended. A run waiting here would otherwise wait on, take its
    session's turn and run up to its next Streamlit call: a client that floods reruns left
    hundreds of such runs waiting (``benchmarks/classroom.py``). Streamlit has no public
    call for this; its request state is read where it keeps it, and a run whose state cannot
    be read counts as wanted."""
    try:
        from streamlit.runtime.scriptrunner import get_script_run_ctx
        from streamlit.runtime.scriptrunner_utils.script_requests import ScriptRequestType
        ctx = get_script_run_ctx(suppress_warning=True)
        requests = getattr(ctx, "script_requests", None)
        return getattr(requests, "_state", None) == ScriptRequestType.STOP
    except Exception:  # another Streamlit: no way to tell, so it is wanted
        return False


def pace(now=time.monotonic, gone=superseded) -> float:
    """Take one run from this session's bucket, waiting until one is earned if it is empty
    (:data:`BURST`, :data:`PACE_S`); returns the wait (s). A run that ``gone()`` says is no
    longer wanted stops waiting, takes nothing and returns (its next Streamlit call ends it)."""
    if not served():
        return 0.0
    t = now()
    tokens, last = st.session_state.get(_KEY, (float(BURST), t))
    tokens = min(float(BURST), tokens + (t - last) / PACE_S)
    wait = (1.0 - tokens) * PACE_S if tokens < 1.0 else 0.0
    end = t + wait
    while now() < end:
        if gone():
            return now() - t
        _sleep(min(LOOK_S, end - now()))
    if wait:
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


class Turns:
    """Turns at a shared resource: at most ``slots`` held at once, the next to the waiter with
    the least ``use`` (then the first come); a turn ends at :meth:`leave`, or ``hold`` seconds
    after it began; a waiter goes in after ``max_wait`` seconds whatever the queue."""

    def __init__(self, slots: int = SLOTS, hold: float = HOLD_S, max_wait: float = MAX_WAIT_S,
                 clock=time.monotonic) -> None:
        self.slots, self.hold, self.max_wait, self._clock = slots, hold, max_wait, clock
        self._cond = threading.Condition()
        self._held: dict[int, float] = {}  # ticket → when its turn began
        self._waiting: dict[int, tuple[float, int]] = {}  # ticket → (use, ticket): the queue's order
        self._next = 0

    def _live(self, now: float) -> int:
        for ticket in [k for k, began in self._held.items() if now - began >= self.hold]:
            del self._held[ticket]  # a turn held longer than ``hold``: over
        return len(self._held)

    def enter(self, use: float = 0.0, gone=lambda: False) -> tuple[int | None, float]:
        """Wait for a turn; returns its ticket (for :meth:`leave`) and the seconds waited, or
        no ticket if ``gone()`` (asked every :data:`LOOK_S` seconds) says the run is no longer
        wanted."""
        with self._cond:
            ticket, self._next = self._next, self._next + 1
            start = self._clock()
            self._waiting[ticket] = (use, ticket)
            try:
                while True:
                    now = self._clock()
                    free = self.slots - self._live(now)
                    ahead = sorted(self._waiting.values())[:max(free, 0)]
                    if (use, ticket) in ahead or now - start >= self.max_wait:
                        self._held[ticket] = now
                        return ticket, now - start
                    if gone():
                        return None, now - start
                    ends = [began + self.hold for began in self._held.values()]
                    until = min([*ends, start + self.max_wait, now + LOOK_S])
                    self._cond.wait(max(0.0, until - now) + 1e-3)
            finally:
                del self._waiting[ticket]
                self._cond.notify_all()  # the queue changed: the next may be the first now

    def leave(self, ticket: int | None) -> None:
        """End the turn ``ticket`` (again, after it ran out, or None: nothing)."""
        with self._cond:
            self._held.pop(ticket, None)
            self._cond.notify_all()

    def busy(self) -> tuple[int, int]:
        """(turns held, runs waiting) now."""
        with self._cond:
            return self._live(self._clock()), len(self._waiting)


#: The server's turns: one queue for every served session's script runs.
_turns = Turns()


class _Turn:
    def __init__(self, ticket: int | None) -> None:
        self.ticket = ticket

    def leave(self) -> None:
        if self.ticket is not None:
            _turns.leave(self.ticket)
            self.ticket = None


def turn(now=time.monotonic, gone=superseded) -> _Turn:
    """Wait for this script run's turn at the server (:class:`Turns`: :data:`SLOTS`, by the
    session's recent use); call ``.leave()`` on the result when the run ends. A session of the
    test harness takes no turn, nor does a run that ``gone()`` says is no longer wanted (its
    next Streamlit call ends it); neither counts as use."""
    if not served():
        return _Turn(None)
    t = now()
    use, last = st.session_state.get(_USE_KEY, (0.0, t))
    use *= 0.5 ** ((t - last) / USE_HALF_LIFE_S)
    ticket, _ = _turns.enter(use, gone)
    if ticket is not None:
        st.session_state[_USE_KEY] = (use + 1.0, t)
    return _Turn(ticket)
