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
