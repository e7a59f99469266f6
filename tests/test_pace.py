"""hansen_app.pace: a session's reruns beyond a burst wait for their turn (issue 24)."""

from __future__ import annotations

import pytest
import streamlit as st

from hansen_app import pace


@pytest.fixture
def served(monkeypatch):
    """A served session's clock and sleep, on a fresh session state."""
    clock = {"t": 100.0}
    slept = []
    monkeypatch.setattr(pace, "served", lambda: True)
    monkeypatch.setattr(pace, "_sleep", lambda s: (slept.append(s), clock.__setitem__("t", clock["t"] + s)))
    st.session_state.pop(pace._KEY, None)
    yield clock, slept
    st.session_state.pop(pace._KEY, None)


def test_a_burst_passes_and_a_flood_is_paced(served):
    clock, slept = served
    waits = []
    for _ in range(20):  # a client asking for a rerun every 0.1 s
        waits.append(pace.pace(now=lambda: clock["t"]))
        clock["t"] += 0.1
    assert waits[:pace.BURST] == [0.0] * pace.BURST
    assert all(w > 0 for w in waits[pace.BURST + 1:])
    # beyond the burst about one run per PACE_S
    took = clock["t"] - 100.0
    assert (20 - pace.BURST - 1) * pace.PACE_S <= took <= (20 - pace.BURST + 1) * pace.PACE_S


@pytest.mark.parametrize(("clicks", "every"), [(10, 1.0), (60, pace.PACE_S)])
def test_a_student_at_a_human_pace_never_waits(served, clicks, every):
    clock, slept = served
    for _ in range(clicks):
        assert pace.pace(now=lambda: clock["t"]) == 0.0
        clock["t"] += every
    assert slept == []


def test_a_test_harness_session_is_not_paced(monkeypatch):
    monkeypatch.setattr(pace, "_sleep", lambda s: pytest.fail("AppTest's runs must not sleep"))
    assert not pace.served()  # no runtime in this process
    for _ in range(20):
        assert pace.pace() == 0.0


def _nice_in_a_thread(call) -> tuple[int, int]:
    """The nice value of a fresh thread after ``call()`` there, and of this thread then."""
    import os
    import threading
    out = {}

    def body():
        call()
        out["thread"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    t = threading.Thread(target=body)
    t.start()
    t.join()
    return out["thread"], os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


def test_a_large_experiments_run_gives_way_in_its_own_thread_only(monkeypatch):
    import os
    import threading
    mine = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    monkeypatch.setattr(pace, "served", lambda: True)
    thread, here = _nice_in_a_thread(pace.lower_priority)
    assert thread == max(mine, pace.LARGE_NICE)
    assert here == mine  # the rest of the server (here: the test's thread) keeps its priority
    # the wiring: the router lowers a large experiment's runs, Your data a long upload's
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    assert "pace.lower_priority()" in (root / "app.py").read_text()
    assert "pace.lower_priority()" in (root / "views" / "your_data.py").read_text()


def test_a_test_harness_run_keeps_its_priority():
    thread, here = _nice_in_a_thread(lambda: None)
    assert pace.lower_priority() is None
    assert _nice_in_a_thread(pace.lower_priority)[0] == thread


# ---- the class's queue for the interpreter (pace.Turns, pace.turn) ----

def _enter_in_thread(turns, use, order, name, release=None):
    """A run in a thread of its own: it takes a turn, notes it, and leaves (once ``release`` is set)."""
    import threading

    def body():
        ticket, _ = turns.enter(use)
        order.append(name)
        if release is not None:
            release.wait(5)
        turns.leave(ticket)
    t = threading.Thread(target=body, daemon=True)
    t.start()
    return t


def test_turns_hold_at_most_their_slots_and_the_least_used_waiter_goes_first(wait_until):
    import threading
    turns = pace.Turns(slots=2, hold=60.0, max_wait=60.0)
    a, _ = turns.enter(0.0)
    b, _ = turns.enter(0.0)
    order: list[str] = []
    reading = threading.Event()
    flood = _enter_in_thread(turns, 9.0, order, "flood")  # a client that ran all the time
    wait_until(lambda: turns.busy() == (2, 1))
    student = _enter_in_thread(turns, 1.0, order, "student", reading)  # came later, ran little
    wait_until(lambda: turns.busy() == (2, 2))
    assert order == []  # both slots held: nobody else runs
    turns.leave(a)
    wait_until(lambda: order == ["student"])  # not first come: least used
    assert turns.busy() == (2, 1)  # the student and b hold the turns; the flood waits
    turns.leave(b)
    wait_until(lambda: order == ["student", "flood"])
    reading.set()
    student.join(5)
    flood.join(5)
    assert order == ["student", "flood"] and turns.busy() == (0, 0)
    turns.leave(b)  # leaving twice: nothing


def test_equal_use_is_first_come_first_served(wait_until):
    turns = pace.Turns(slots=1, hold=60.0, max_wait=60.0)
    held, _ = turns.enter(0.0)
    order: list[str] = []
    threads = []
    for i in range(4):
        threads.append(_enter_in_thread(turns, 2.0, order, f"s{i}"))
        wait_until(lambda n=i + 1: turns.busy()[1] == n)
    turns.leave(held)
    for t in threads:
        t.join(5)
    assert order == ["s0", "s1", "s2", "s3"]


def test_a_turn_ends_after_hold_seconds_and_nobody_waits_past_max_wait():
    import time
    turns = pace.Turns(slots=1, hold=0.3, max_wait=60.0)
    turns.enter(0.0)  # a run of minutes that never leaves (a study, a large experiment)
    t0 = time.monotonic()
    _, waited = turns.enter(0.0)
    assert 0.25 <= time.monotonic() - t0 < 3.0 and waited >= 0.25
    stuck = pace.Turns(slots=1, hold=60.0, max_wait=0.3)
    stuck.enter(0.0)
    t0 = time.monotonic()
    stuck.enter(0.0)
    assert 0.25 <= time.monotonic() - t0 < 3.0


def test_a_sessions_use_counts_its_runs_and_fades(served, monkeypatch):
    clock, _ = served
    uses = []
    fresh = pace.Turns(slots=1)
    monkeypatch.setattr(pace, "_turns", fresh)
    real_enter = fresh.enter
    monkeypatch.setattr(fresh, "enter", lambda use, gone: (uses.append(use), real_enter(use, gone))[1])
    st.session_state.pop(pace._USE_KEY, None)
    for _ in range(3):
        t = pace.turn(now=lambda: clock["t"])
        t.leave()
        t.leave()  # twice: nothing
    clock["t"] += pace.USE_HALF_LIFE_S
    pace.turn(now=lambda: clock["t"]).leave()
    assert uses == [0.0, 1.0, 2.0, pytest.approx(1.5)]
    assert fresh.busy() == (0, 0)
    st.session_state.pop(pace._USE_KEY, None)


def test_a_test_harness_session_takes_no_turn(monkeypatch):
    monkeypatch.setattr(pace._turns, "enter", lambda use, gone: pytest.fail("AppTest's runs take no turn"))
    t = pace.turn()
    assert t.ticket is None
    t.leave()


def test_the_router_takes_a_turn_for_the_whole_run_and_gives_it_back():
    import ast
    from pathlib import Path
    tree = ast.parse((Path(__file__).resolve().parent.parent / "app.py").read_text())
    calls = [ast.unparse(n) for n in tree.body]
    taken = next(i for i, c in enumerate(calls) if c == "turn = pace.turn()")
    assert calls[taken - 1] == "pace.pace()"
    rest = tree.body[taken + 1:]
    assert len(rest) == 1 and isinstance(rest[0], ast.Try)  # everything after it, inside one try
    assert [ast.unparse(n) for n in rest[0].finalbody] == ["turn.leave()"]


# ---- a run Streamlit no longer wants (a flood's superseded reruns) waits for nothing ----

def test_superseded_reads_streamlits_own_stop_request(monkeypatch):
    """Against Streamlit's real request object: a run asked to stop (fastReruns: another run
    of the session started) is superseded; a run asked to rerun, or left alone, is not. If a
    Streamlit upgrade moves the state, this fails rather than the pace waiting for ghosts."""
    import types

    from streamlit.runtime import scriptrunner
    from streamlit.runtime.scriptrunner_utils.script_requests import RerunData, ScriptRequests
    requests = ScriptRequests()
    monkeypatch.setattr(scriptrunner, "get_script_run_ctx",
                        lambda suppress_warning=False: types.SimpleNamespace(script_requests=requests))
    assert not pace.superseded()
    requests.request_rerun(RerunData())
    assert not pace.superseded()
    requests.request_stop()
    assert pace.superseded()
    monkeypatch.setattr(scriptrunner, "get_script_run_ctx", lambda suppress_warning=False: None)
    assert not pace.superseded()  # no run context (a bare script): wanted


def test_a_superseded_run_stops_waiting_for_its_pace_and_takes_nothing(served):
    clock, slept = served
    for _ in range(pace.BURST):
        pace.pace(now=lambda: clock["t"])
    tokens = st.session_state[pace._KEY]
    calls = []

    def gone():
        calls.append(clock["t"])
        return len(calls) > 3  # asked to stop while it waited
    waited = pace.pace(now=lambda: clock["t"], gone=gone)
    assert waited == pytest.approx(3 * pace.LOOK_S) and len(slept) == 3
    assert st.session_state[pace._KEY] == tokens  # the session's next run does not pay for it


def test_a_superseded_run_leaves_the_queue_and_its_session_is_not_charged(served, monkeypatch, wait_until):
    import threading
    clock, _ = served
    fresh = pace.Turns(slots=1, hold=60.0, max_wait=60.0)
    monkeypatch.setattr(pace, "_turns", fresh)
    held, _ = fresh.enter(0.0)
    stop = threading.Event()
    out = {}
    st.session_state.pop(pace._USE_KEY, None)
    ctx = __import__("streamlit.runtime.scriptrunner", fromlist=["x"]).get_script_run_ctx(suppress_warning=True)

    def body():
        from streamlit.runtime.scriptrunner import add_script_run_ctx
        add_script_run_ctx(threading.current_thread(), ctx)
        out["turn"] = pace.turn(now=lambda: clock["t"], gone=stop.is_set)
    t = threading.Thread(target=body, daemon=True)
    t.start()
    wait_until(lambda: fresh.busy() == (1, 1))
    stop.set()  # the session asked for another run meanwhile
    t.join(5)
    assert out["turn"].ticket is None and fresh.busy() == (1, 0)
    assert pace._USE_KEY not in st.session_state
    fresh.leave(held)


def test_the_server_does_not_collect_all_garbage_after_every_run():
    """``runner.postScriptGC = false``: Streamlit's full collection after each run took 0.15 s
    of the interpreter, two thirds of a light Run's wait (0.35 → 0.12 s p50 without it,
    ``benchmarks/classroom.py``). The option is Streamlit's own: a renamed one fails here."""
    import tomllib
    from pathlib import Path

    from streamlit import config
    root = Path(__file__).resolve().parent.parent
    server = tomllib.loads((root / ".streamlit" / "config.toml").read_text())
    assert server["runner"]["postScriptGC"] is False
    assert "runner.postScriptGC" in config._config_options_template
    # large experiments still collect and trim after their runs
    assert "memory.release()" in (root / "app.py").read_text()
