"""The live run of the Identification page under AppTest: its layout while live, what an
interrupted run says, and a finished run that a reload (a new session on the same URL)
shows again."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import compute, kept, live
from hansen_app.runs import StoredRun
from hansen_core import IterationRecord

APP = str(Path(__file__).resolve().parent.parent / "app.py")
IDENT = "views/identification.py"
STORE = "_ident_result"

pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _ident(query: dict[str, str] | None = None) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=60)
    for k, v in (query or {}).items():
        at.query_params[k] = v
    at.run()
    at.switch_page(IDENT).run()
    assert not at.exception
    return at


def _labels(at: AppTest) -> list[str]:
    return [e.label for e in at.expander]


def test_a_run_and_its_result_fold_the_options_and_the_prose():
    """Issue 23: what the room watches, a run and its result, starts under the run's buttons
    (at 1280×720 the result's chart and table are then on the screen); the page's title and
    caption are not drawn above it, the caption is inside the folded options."""
    # the paper's example without a pause: 2000 samples, 7 iterations, a few ms
    at = _ident({})
    assert at.title and at.title[0].value == "Identification"
    at.slider(key="w_pause").set_value(0.0).run()  # a session's setting, not a link's
    at.button(key="run").click().run()
    assert not at.exception and at.session_state[STORE].result.success
    assert any("folded: open to change them" in label for label in _labels(at))
    assert not at.title
    assert at.caption and "Fit θ of the model" in at.caption[0].value  # inside the folded options


def test_a_long_run_without_a_pause_folds_the_options(monkeypatch):
    monkeypatch.setattr(live, "LIVE_WORK", 2000 * live.TYPICAL_ITERATIONS)  # the paper's example: long
    at = _ident({})
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception
    assert any("folded: open to change them" in label for label in _labels(at))


def test_the_options_fold_while_the_run_is_live_and_unfold_when_a_setting_changes():
    at = _ident({})  # the default pause, 0.15 s per iteration
    assert not any("folded" in label for label in _labels(at))
    at.button(key="run").click().run()
    assert not at.exception
    assert any("folded: open to change them" in label for label in _labels(at))
    # the options inside the folded expander still hold the session's values
    assert at.number_input(key="w_theta0_a").value == pytest.approx(0.1)  # the paper's θ[0] (6.12)
    assert at.session_state[STORE].result.success
    at.run()  # the next rerun (opening a result tab, say) keeps the layout
    assert any("folded: open to change them" in label for label in _labels(at))
    at.number_input(key="w_theta0_a").set_value(0.15).run()  # the result is no longer this page's
    assert not any("folded" in label for label in _labels(at))
    assert at.title and at.title[0].value == "Identification"


def _interrupted(at: AppTest, *, stop: bool) -> str:
    """Leave a half-done live run in the session, as an interrupted script does, and rerun."""
    rec = IterationRecord(iteration=0, theta=(-0.5, 1.0, 0.2), cost=0.1, step=0.0, halvings=0, nfev=1)
    at.session_state[STORE + "_live"] = StoredRun(("a", "b", "w"), (), {}, "{}", {"exp_key": "x"}, [rec])
    if stop:
        at.button(key="stop").click().run()
    else:
        at.run()
    assert not at.exception
    return at.session_state[STORE].result.message


def test_stop_says_stopped_by_the_user():
    assert _interrupted(_ident(), stop=True) == "stopped by the user"


def test_a_run_cut_short_otherwise_does_not_say_the_user_stopped_it():
    message = _interrupted(_ident(), stop=False)
    assert message == live.INTERRUPTED
    assert "user" not in message and "left" in message


def test_stop_during_a_multi_start_keeps_the_starts_that_finished():
    """Issue 27: Stop on a multi-start kept nothing, even after a minute of work."""
    from hansen_core import ExperimentSettings, gauss_newton, make_problem, simulate
    problem = make_problem(simulate(ExperimentSettings(n=300)), "hansen-exact")
    done = [((0.1, 0.4, 0.0), gauss_newton(problem, (0.1, 0.4, 0.0), check=False, confirm=False)),
            ((0.3, 0.9, 0.2), "the model loop diverges at sample 3")]
    at = _ident()
    at.session_state[STORE + "_live"] = StoredRun(("a", "b", "w"), (), {}, "{}", {"exp_key": "x"},
                                                  starts=16, finished=done)
    at.button(key="stop").click().run()
    assert not at.exception
    result = at.session_state[STORE].result
    assert result.status == "stopped" and not result.success
    assert result.message.startswith("stopped: stopped by the user after 2 of 16 starts had finished")
    assert "1 could not be run" in result.message and not result.intervals_trusted
    np.testing.assert_allclose(result.theta, done[0][1].theta)


def test_stop_before_any_start_finished_says_so():
    at = _ident()
    at.session_state[STORE + "_live"] = StoredRun(("a", "b", "w"), (), {}, "{}", {"exp_key": "x"}, starts=8)
    at.button(key="stop").click().run()
    assert not at.exception and STORE not in at.session_state
    assert any("before any of its 8 starts had finished" in i.value for i in at.info)


def test_a_reload_shows_the_finished_run_again():
    at = _ident({"pause": "0"})
    at.button(key="run").click().run()
    token = at.query_params[kept.URL_PARAM]
    theta = at.session_state[STORE].result.theta
    assert token and kept.get(token) is not None

    again = _ident(dict(at.query_params))  # a reload: a new session on the same URL
    assert not again.exception
    assert again.session_state[STORE].result.theta.tolist() == theta.tolist()
    assert any("converged" in s.value for s in again.success)
    assert not any("settings changed" in i.value for i in again.info)


def test_another_session_on_the_same_settings_does_not_see_the_run():
    at = _ident({"pause": "0"})
    at.button(key="run").click().run()
    other = _ident({"pause": "0"})  # same settings, no token: a classmate's page
    assert STORE not in other.session_state
    assert any("Press **Run**" in i.value for i in other.info)


def test_a_token_the_server_no_longer_holds_is_said_and_dropped():
    at = _ident({kept.URL_PARAM: "no-such-run"})
    assert any("no longer kept" in i.value for i in at.info)
    assert kept.URL_PARAM not in at.query_params


def _run(blob: bytes) -> StoredRun:
    """A stored run of about ``len(blob)`` pickled bytes."""
    return StoredRun(("a",), (), {}, "{}", {"blob": blob})


def test_the_store_is_bounded_in_bytes(monkeypatch):
    monkeypatch.setattr(kept, "MAX_BYTES", 10_000)
    kept.clear()
    tokens = [kept.put(_run(b"x" * 3000)) for _ in range(10)]
    assert kept.held_bytes() <= 10_000
    assert kept.get(tokens[0]) is None and kept.get(tokens[-1]) is not None
    assert kept.put(_run(b"x" * 20_000)) is None  # larger than the store: not kept


def test_the_first_page_does_not_wait_for_the_kernel_to_compile(monkeypatch):
    """A first start after an install compiles numba's loop for seconds: the page is drawn
    meanwhile and the sidebar says why a run may wait."""
    import threading

    from hansen_app import startup

    release = threading.Event()
    monkeypatch.setattr(startup, "core_warm_up", lambda: release.wait(30))
    monkeypatch.setattr(startup, "_warm", {})
    monkeypatch.setattr(startup, "_loaded", threading.Event())
    try:
        at = AppTest.from_file(APP, default_timeout=20).run()  # times out if the page waited
        assert not at.exception
        assert startup.warming_up()
        assert any("in the background" in c.value for c in at.sidebar.caption)
    finally:
        release.set()
    startup._warm["thread"].join(5)
    at.run()
    assert not startup.warming_up()
    assert not any("in the background" in c.value for c in at.sidebar.caption)


def test_the_warm_up_note_goes_with_the_run_that_loaded_the_kernel(monkeypatch):
    """Issue 23, item 6: a Run before the warm-up has loaded the kernel loads it itself; the
    sidebar's "loads in the background" note is gone from the page that shows its result."""
    import threading

    from hansen_app import startup

    release = threading.Event()
    monkeypatch.setattr(startup, "core_warm_up", lambda: release.wait(30))
    monkeypatch.setattr(startup, "_warm", {})
    monkeypatch.setattr(startup, "_loaded", threading.Event())
    compute._compiled.clear()  # a kernel compiled by an earlier test would not mark it loaded
    try:
        at = AppTest.from_file(APP, default_timeout=60).run()
        at.switch_page("views/identification.py").run()
        assert any("in the background" in c.value for c in at.sidebar.caption)
        at.slider(key="w_pause").set_value(0.0).run()
        at.button(key="run").click().run()
        assert not at.exception and at.session_state["_ident_result"].result.success
        assert startup._warm["thread"].is_alive()  # the warm-up has not finished: the run loaded it
        assert not any("in the background" in c.value for c in at.sidebar.caption)
    finally:
        release.set()
        startup._warm["thread"].join(5)


def test_the_warm_up_waits_for_the_first_page_to_be_sent_and_drawn(monkeypatch):
    """The app starts the warm-up at the end of its first script run, and the warm-up thread
    first waits WARM_UP_DELAY_S: the page is still being sent and drawn then, and the
    warm-up's GIL-holding import slowed that (benchmarks/README.md, cold start)."""
    from hansen_app import startup

    calls = []
    monkeypatch.setattr(startup, "core_warm_up", lambda: calls.append("warm"))
    monkeypatch.setattr(startup, "_sleep", lambda s: calls.append(("sleep", s)))
    monkeypatch.setattr(startup, "_warm", {})
    at = AppTest.from_file(APP, default_timeout=20).run()
    assert not at.exception
    startup._warm["thread"].join(5)
    assert calls == [("sleep", startup.WARM_UP_DELAY_S), "warm"]
    at.run()
    startup.start_warm_up(delay=0.0)  # once per server: later runs and calls start nothing
    assert calls == [("sleep", startup.WARM_UP_DELAY_S), "warm"] and not startup.warming_up()
