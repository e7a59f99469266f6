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
    monkeypatch.setattr(pace, "_served", lambda: True)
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
    assert not pace._served()  # no runtime in this process
    for _ in range(20):
        assert pace.pace() == 0.0
