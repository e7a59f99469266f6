"""Tests of hansen_app.pool and the study runner of hansen_app.studies (issue 15: "a study
pool that cannot touch the server").

The pool's workers must hold none of the parent's sockets, must die with the parent even
on ``kill -9``, and a worker that dies mid-study must end the study at once with a clear
error, never a hang. Workers are found as the children of a process in ``/proc``; every
process a test starts is stopped by its own PID.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest
import streamlit as st
from streamlit.testing.v1 import AppTest

from hansen_app import studies
from hansen_app.pool import WATCHDOG_PERIOD_S, WORKER_NICE, start_pool
from hansen_core import StudySettings, run_study
from tools.processes import LOKY_WORKER, alive, children

REPO_ROOT = Path(__file__).resolve().parent.parent
APP = str(REPO_ROOT / "app.py")
#: How long a dead worker or server may take to be noticed (the watchdog looks every
#: WATCHDOG_PERIOD_S; a kernel call holding the interpreter can delay it a little).
PROMPT_S = 5.0


def _workers(pid: int) -> list[int]:
    return sorted(p for p, cmd in children(pid).items() if LOKY_WORKER in cmd)


def _sockets(pid: int) -> set[str]:
    """The ``socket:[inode]`` entries among the open file descriptors of ``pid``."""
    links = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            links.add(os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:
            pass
    return {link for link in links if link.startswith("socket:")}


#: Evaluated in a worker (``eval`` travels by name, so no module of the tests is imported
#: there): whether the worker has imported streamlit.
HAS_STREAMLIT = "'streamlit' in __import__('sys').modules"


def _start_pool(wait_until) -> tuple[object, list[int]]:
    """A started two-worker pool and the PIDs of its workers (this process may have other
    pools, e.g. the dashboard's shared one from another test)."""
    before = set(_workers(os.getpid()))
    ex = start_pool(2)
    wait_until(lambda: len(set(_workers(os.getpid())) - before) == 2, 30)
    return ex, sorted(set(_workers(os.getpid())) - before)


@pytest.fixture
def pool(wait_until):
    ex, pids = _start_pool(wait_until)
    try:
        yield ex, pids
    finally:
        ex.shutdown(wait=True, kill_workers=True)


def test_a_worker_holds_no_socket_of_the_parent_and_imports_no_streamlit(wait_until):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        listening = os.readlink(f"/proc/self/fd/{server.fileno()}")
        assert listening.startswith("socket:") and listening in _sockets(os.getpid())
        # a pool started while the parent listens, as the server does
        fresh, workers = _start_pool(wait_until)
        try:
            held = {pid: _sockets(pid) for pid in workers}
            imported = [fresh.submit(eval, HAS_STREAMLIT).result(timeout=60) for _ in range(4)]
        finally:
            fresh.shutdown(wait=True, kill_workers=True)
    assert len(workers) == 2
    assert held == {pid: set() for pid in workers}, f"the parent listens on {listening}"
    assert not any(imported)


def _long_study() -> StudySettings:
    """About ten seconds of work on two workers, in chunks of 64 realizations."""
    return StudySettings(sigma2=(5e-6,), runs=5000, methods=("hansen-exact",))


def test_a_worker_killed_mid_study_ends_the_study_promptly(pool):
    executor, workers = pool
    started = threading.Event()
    outcome: dict[str, object] = {}

    def study():
        try:
            run_study(_long_study(), executor, progress=lambda done, total: started.set())
            outcome["error"] = None
        except BaseException as exc:  # noqa: BLE001 - the test inspects it
            outcome["error"] = exc
        outcome["at"] = time.monotonic()

    runner = threading.Thread(target=study, daemon=True)
    runner.start()
    assert started.wait(60), "the study did not start"
    victim = workers[0]
    os.kill(victim, signal.SIGKILL)
    killed = time.monotonic()
    runner.join(PROMPT_S)
    assert not runner.is_alive(), f"the study still ran {PROMPT_S} s after worker {victim} was killed"
    assert isinstance(outcome["error"], BrokenProcessPool), outcome
    assert outcome["at"] - killed < PROMPT_S


def test_workers_exit_on_sigterm(pool, wait_until):
    _, workers = pool
    for pid in workers:
        os.kill(pid, signal.SIGTERM)
    wait_until(lambda: not any(alive(pid) for pid in workers), PROMPT_S)


PARENT = textwrap.dedent("""
    import os, sys, time
    sys.path.insert(0, {root!r})
    from hansen_app.pool import start_pool
    ex = start_pool(2)
    print("ready", flush=True)
    time.sleep(600)
""")


def test_workers_die_within_seconds_when_their_parent_is_killed_with_sigkill(wait_until):
    parent = subprocess.Popen([sys.executable, "-c", PARENT.format(root=str(REPO_ROOT))],
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert parent.stdout.readline().strip() == "ready"
        wait_until(lambda: len(_workers(parent.pid)) == 2, 30)
        family = children(parent.pid)  # the workers and the resource trackers
        parent.kill()
        parent.wait(10)
        took = wait_until(lambda: not any(alive(p) for p in family), PROMPT_S)
        assert took < 2 + 4 * WATCHDOG_PERIOD_S, took
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(10)
        for pid in children(parent.pid):  # none, unless the test failed
            os.kill(pid, signal.SIGKILL)


# ---------------------------------------------------------------- the pages' study runner


@pytest.fixture
def app_with_pools(monkeypatch, wait_until):
    """The app under AppTest, its shared pool a fresh one whose first instance has lost a
    worker (killed right after its start); later instances are healthy."""
    st.cache_data.clear()
    studies.retire_pool()
    started = []

    def start(max_workers=None):
        ex = start_pool(2)
        if not started:
            victim = ex.submit(os.getpid).result()
            os.kill(victim, signal.SIGKILL)
            wait_until(lambda: not alive(victim), PROMPT_S)
        started.append(ex)
        return ex

    monkeypatch.setattr(studies, "start_pool", start)
    at = AppTest.from_file(APP, default_timeout=60).run()
    try:
        yield at, started
    finally:
        studies.retire_pool()
        for ex in started:
            ex.shutdown(wait=True, kill_workers=True)
        st.cache_data.clear()


def test_a_dead_worker_is_reported_on_the_page_and_the_next_run_gets_a_new_pool(app_with_pools):
    at, started = app_with_pools
    at.switch_page("views/monte_carlo.py").run()
    at.number_input(key="w_mc_runs").set_value(4).run()
    at.button(key="mc_run").click().run()
    assert not at.exception
    errors = [e.value for e in at.error]
    assert len(errors) == 1 and "interrupted because a worker process died" in errors[0], errors
    assert "re-running starts a new pool" in errors[0]
    assert "_mc_result" not in at.session_state

    at.button(key="mc_run").click().run()
    assert not at.exception and not at.error
    assert len(started) == 2
    assert len(at.session_state["_mc_result"].runs) == 4 * 3 * 2


# ---------------------------------------------------------------- a class on one server (issue 24)


def test_workers_run_at_a_lower_priority_than_the_server(pool):
    executor, _ = pool
    mine = os.nice(0)
    assert {executor.submit(os.nice, 0).result(timeout=60) for _ in range(4)} == {mine + WORKER_NICE}


def test_idle_workers_exit_and_the_next_task_starts_them_again(wait_until):
    before = set(_workers(os.getpid()))
    ex = start_pool(2, idle_timeout=1.0)
    try:
        wait_until(lambda: len(set(_workers(os.getpid())) - before) == 2, 30)
        wait_until(lambda: not set(_workers(os.getpid())) - before, 30)  # idle: gone
        assert ex.submit(int, "7").result(timeout=60) == 7
    finally:
        ex.shutdown(wait=True, kill_workers=True)


def test_a_cache_clear_by_any_client_leaves_the_pool_and_a_running_study_alone():
    """Streamlit's "Clear cache" (any browser can send it) clears st.cache_resource: the pool
    must not live there, or the other sessions' studies die with loky's ShutdownExecutorError."""
    studies.retire_pool()
    shared = studies.pool()
    outcome: dict[str, object] = {}
    started = threading.Event()

    def study():
        try:
            outcome["result"] = run_study(StudySettings(sigma2=(5e-6,), runs=24, methods=("hansen-exact",)),
                                          shared, progress=lambda done, total: started.set(), chunksize=1)
        except BaseException as exc:  # noqa: BLE001 - the test inspects it
            outcome["error"] = exc

    runner = threading.Thread(target=study, daemon=True)
    try:
        runner.start()
        assert started.wait(60), "the study did not start"
        st.cache_resource.clear()
        st.cache_data.clear()
        runner.join(120)
        assert "error" not in outcome, outcome
        assert len(outcome["result"].runs) == 24  # one row per realization
        assert studies.pool() is shared
    finally:
        studies.retire_pool()


def test_a_study_its_page_abandons_leaves_no_queued_chunk_in_the_shared_workers(monkeypatch):
    """Issue 24: a student who leaves (or reruns) mid-study ends the script at its next
    Streamlit call; the chunks it had queued went on in the shared workers for hours
    (benchmarks/classroom.py). run_studies drops them as it is left."""
    from concurrent.futures import ThreadPoolExecutor

    from streamlit.testing.v1 import AppTest

    gate = threading.Event()
    inner = ThreadPoolExecutor(max_workers=1)
    made = {}

    def fake_run_study(settings, executor, progress=None, chunksize=None, window=None, poll=None):
        made["futures"] = [executor.submit(gate.wait, 30) for _ in range(8)]
        raise RuntimeError("the page's script was stopped")  # as StopException at the progress bar

    monkeypatch.setattr(studies, "pool", lambda: inner)
    monkeypatch.setattr(studies, "run_study", fake_run_study)

    def script():
        from hansen_app import studies as s
        from hansen_core import StudySettings
        try:
            s.run_studies([("study", StudySettings(sigma2=(5e-6,), runs=8, methods=("hansen-exact",)))], "stop")
        except RuntimeError:
            pass

    try:
        at = AppTest.from_function(script, default_timeout=30).run()
        assert not at.exception
        futures = made["futures"]
        assert sum(f.cancelled() for f in futures) == 7  # all but the one already running
    finally:
        gate.set()
        inner.shutdown(wait=True)
