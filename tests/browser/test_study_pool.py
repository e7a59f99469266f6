"""The study pool and the web server in a real browser (issue 15: "the first Monte Carlo study
breaks every page already open"; "a crashed server cannot be restarted").

Each test starts its own server (127.0.0.1, a free port, stopped by its own PID), so the
pool is started by the study of the test, while the other session is already connected:
the situation in which a pool forked inside the server left the other sessions waiting
for ever.
"""

from __future__ import annotations

import os
import signal
import time

import pytest

from helpers import (DATAFRAME_SELECTOR, PLOTLY_SELECTOR, PROGRESS_SELECTOR, assert_no_streamlit_exception,
                     fill_number, go_to_page, main_button, open_app, wait_for_app_idle)

from tools.browser import REPO_ROOT, start_streamlit, stop_streamlit
from tools.processes import LOKY_WORKER, alive, children

#: Realizations per level of the long study: 3 levels × 2 estimators × 300, long enough for the
#: other session to do its work meanwhile (600 until the sample loop carried a controller's
#: nonlinearity, issue 22, which made a residual with ψ about 1.4 times slower and the study
#: outlast the 180 s the test gives it to finish; 400 until the page refused studies longer
#: than hansen_app.studies.STUDY_LIMIT_S on the server's workers, issue 24: 300 is about 3 min).
LONG_K = 300
#: The long study must end within this (it took 180 s and more on a shared, loaded machine).
STUDY_END_MS = 600_000
#: The other session's work must be drawn within this while the study runs (the bug: never).
OTHER_SESSION_MS = 40_000


@pytest.fixture
def server(tmp_path):
    """A fresh server: ``(process, base_url, port)``; stopped (or found dead) at the end."""
    proc, url = start_streamlit(REPO_ROOT / "app.py", tmp_path / "server.log")
    try:
        yield proc, url, int(url.rsplit(":", 1)[1])
    finally:
        stop_streamlit(proc)


def _start_study(page, base_url: str, k: int) -> None:
    open_app(page, base_url)
    go_to_page(page, "Monte Carlo", expect_selector=".st-key-mc_run")
    fill_number(page, "realizations K per level", k, expect_query={"mc_runs": str(k)})
    main_button(page, "Run study").click()


def test_a_session_keeps_working_while_another_runs_a_study(server, other_session, tmp_path):
    _, url, _ = server
    student, runner = other_session(), other_session()
    open_app(student, url)  # connected before the pool exists

    _start_study(runner, url, LONG_K)
    runner.locator(PROGRESS_SELECTOR).wait_for(state="visible", timeout=60_000)
    runner.wait_for_function(  # the pool is up and realizations are coming back
        """() => Array.from(document.querySelectorAll('[data-testid="stProgress"]'))
                 .some(e => / [1-9]\\d* of \\d+ realizations/.test(e.innerText))""", timeout=60_000)

    # The student reproduces the paper's example and opens the Experiment page, with charts.
    main_button(student, "Reproduce the paper's example").click()
    wait_for_app_idle(student, OTHER_SESSION_MS, expect_selector=DATAFRAME_SELECTOR)
    student.locator(PLOTLY_SELECTOR).nth(1).wait_for(state="visible", timeout=OTHER_SESSION_MS)
    go_to_page(student, "Experiment", expect_selector=PLOTLY_SELECTOR, timeout_ms=OTHER_SESSION_MS)
    student.locator(f"{PLOTLY_SELECTOR} .js-plotly-plot .scatterlayer .trace").first.wait_for(
        state="attached", timeout=OTHER_SESSION_MS)
    assert runner.locator(PROGRESS_SELECTOR).is_visible(), "the study ended before the student's work"
    assert_no_streamlit_exception(student)

    # and the study finishes with its boxes and table (its length is the machine's: LONG_K must
    # outlast the student's work on a fast one, and a loaded one takes minutes more for it)
    wait_for_app_idle(runner, STUDY_END_MS, expect_selector=DATAFRAME_SELECTOR)
    assert runner.locator(PLOTLY_SELECTOR).count() == 1
    assert runner.locator(PROGRESS_SELECTOR).count() == 0
    runner.screenshot(path=str(tmp_path / "study.png"))
    student.screenshot(path=str(tmp_path / "student.png"))
    assert_no_streamlit_exception(runner)
    assert student.errors == [] and runner.errors == []


def test_after_kill_9_of_the_server_its_workers_exit_and_a_server_restarts_on_the_port(
        server, other_session, tmp_path):
    proc, url, port = server
    page = other_session()
    _start_study(page, url, 2)
    wait_for_app_idle(page, 120_000, expect_selector=DATAFRAME_SELECTOR)
    family = children(proc.pid)
    workers = [pid for pid, cmd in family.items() if LOKY_WORKER in cmd]
    assert len(workers) == (os.cpu_count() or 1), family
    page.context.close()

    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    start = time.monotonic()
    while any(alive(pid) for pid in family) and time.monotonic() - start < 5:
        time.sleep(0.05)
    left = [pid for pid in family if alive(pid)]
    for pid in left:  # only if the test fails: do not leave them behind
        os.kill(pid, signal.SIGKILL)
    assert not left, f"still running 5 s after kill -9 of the server: {[family[p] for p in left]}"

    again, again_url = start_streamlit(REPO_ROOT / "app.py", tmp_path / "restart.log", port=port, timeout=30)
    try:
        assert again_url == url
        fresh = other_session()
        open_app(fresh, again_url)
        assert_no_streamlit_exception(fresh)
    finally:
        stop_streamlit(again)


def test_a_cache_clear_and_a_rerun_flood_leave_another_sessions_study_and_run_working(server, other_session,
                                                                                     tmp_path):
    """Issue 24, item 4: while a student's study runs in Chromium, one protocol client floods
    reruns (5 a second) and sends Streamlit's "clear cache", which any client may; a third
    student presses Run meanwhile. The study goes on to its table, the Run converges, and no
    page shows a traceback (a cleared cache shut the shared pool down under the study, with
    loky's ShutdownExecutorError on the runner's page)."""
    import threading

    from tools.protocol import Session

    _, url, _ = server
    runner = other_session()
    _start_study(runner, url, 100)
    runner.wait_for_function(
        """() => Array.from(document.querySelectorAll('[data-testid="stProgress"]'))
                 .some(e => / [1-9]\\d* of \\d+ realizations/.test(e.innerText))""", timeout=60_000)

    flood, stop, sent, cleared = Session(url), threading.Event(), [0], threading.Event()
    flood.open("")

    def drain():
        try:
            while True:
                flood.ws.recv()
        except Exception:  # closed at the end
            pass

    def send():
        while not stop.wait(0.2):
            flood.send()
            sent[0] += 1
            if sent[0] == 5:
                flood.clear_cache()
                cleared.set()
    threads = [threading.Thread(target=drain, daemon=True), threading.Thread(target=send, daemon=True)]
    for t in threads:
        t.start()
    light = Session(url)
    try:
        light.open("identification")
        for i in range(2):  # during the flood, and after the cache was cleared
            if i == 1:
                assert cleared.wait(30), "the flood did not get to its cache clear"
            light.send(trigger="Run", pause_zero=True)
            light.finish()
            assert light.status == "FINISHED_SUCCESSFULLY", light.status
            assert "exception" not in light.elements, light.alerts
            assert any("converged" in a for a in light.alerts), light.alerts
    finally:
        stop.set()
        threads[1].join(10)
        flood.close()
        light.close()
    assert sent[0] >= 5  # the cache was cleared while the study ran
    assert runner.locator(PROGRESS_SELECTOR).count() == 1, "the study ended before the flood did"

    wait_for_app_idle(runner, STUDY_END_MS, expect_selector=DATAFRAME_SELECTOR)
    runner.screenshot(path=str(tmp_path / "study_after_flood.png"))
    assert runner.locator(PLOTLY_SELECTOR).count() == 1
    assert_no_streamlit_exception(runner)
    assert runner.errors == []
