"""Sessions in lockstep over Streamlit's own protocol (tools.protocol), without a browser:
what benchmarks/lockstep.py measures, checked for what each session is sent."""

from __future__ import annotations

import math

import pytest

from tools.protocol import STEPS, Session, lockstep


@pytest.fixture
def sessions(streamlit_server):
    made = [Session(streamlit_server) for _ in range(3)]
    yield made
    for s in made:
        s.close()


def test_three_sessions_in_lockstep_each_get_figure_6_1_and_a_converged_run(sessions):
    waits = {step: lockstep(sessions, step) for step in STEPS}  # raises on what a session missed
    assert all(len(w) == 3 and all(math.isfinite(x) and x > 0 for x in w) for w in waits.values()), waits
    for s in sessions:
        assert s.status == "FINISHED_SUCCESSFULLY", s.status
        assert s.elements.get("dataframe", 0) >= 1 and s.elements.get("plotly_chart", 0) >= 1, s.elements
        done = [a for a in s.alerts if "converged" in a]
        assert len(done) == 1 and "after 6 iteration(s)" in done[0], s.alerts  # the paper's example


def test_a_button_that_was_never_drawn_is_an_error_not_a_hang(streamlit_server):
    s = Session(streamlit_server)
    try:
        lockstep([s], "open Overview")
        with pytest.raises(RuntimeError, match=r"Run \(pause 0\), session 0: no widget 'pause per iteration"):
            lockstep([s], "Run (pause 0)")  # not on the Overview
    finally:
        s.close()
