"""Drive the dashboard in a real browser: a local Streamlit server and headless chromium.

One implementation for the README screenshot script (``tools/screenshot.py``) and the
browser tests (``tests/browser/``, which import it from here; ``tools/`` imports nothing
from ``tests/``):

* :func:`start_streamlit` / :func:`stop_streamlit`: ``streamlit run`` on 127.0.0.1 at a
  free port, in its own process group, stopped through that group (``os.killpg`` on its
  own PID), never by name;
* :data:`CHROMIUM` and :data:`CHROMIUM_ARGS`: Debian's chromium, quiet on a closed network;
* the waits (:func:`wait_for_app_idle`), the exception check, and small drivers of the
  dashboard (:func:`open_app`, :func:`go_to_page`, :func:`run_identification`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Sequence

__all__ = ["REPO_ROOT", "HOST", "free_port", "streamlit_command", "start_streamlit", "stop_streamlit",
           "CHROMIUM", "CHROMIUM_ARGS", "APP_IDLE_SELECTOR", "EXCEPTION_SELECTOR", "SIDEBAR_LINK_SELECTOR",
           "PLOTLY_SELECTOR", "DATAFRAME_SELECTOR", "ALERT_SELECTOR", "ALERT_CONTENT", "wait_for_app_idle",
           "assert_no_streamlit_exception", "open_app", "go_to_page", "run_identification"]

REPO_ROOT = Path(__file__).resolve().parent.parent  # tools/ -> repo root
HOST = "127.0.0.1"
START_TIMEOUT_S = 60.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def streamlit_command(app_path: Path, port: int, extra_args: Sequence[str] = ()) -> list[str]:
    """``streamlit run`` headless on 127.0.0.1:``port``, no telemetry, no file watcher.

    ``extra_args`` are further ``--section.option value`` pairs for streamlit.
    """
    return [
        sys.executable, "-m", "streamlit", "run", str(app_path),
        "--server.headless", "true",
        "--server.address", HOST,
        "--server.port", str(port),
        "--browser.gatherUsageStats", "false",
        "--server.fileWatcherType", "none",
        *extra_args,
    ]


def _read_log(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError as exc:
        return f"<could not read {path}: {exc}>"


def _healthy(health_url: str) -> bool:
    try:
        with urllib.request.urlopen(health_url, timeout=2) as resp:
            return resp.status == 200 and resp.read().decode().strip() == "ok"
    except (urllib.error.URLError, ConnectionError, OSError):
        return False


def start_streamlit(app_path: str | os.PathLike, log_path: str | os.PathLike, port: int | None = None,
                    timeout: float = START_TIMEOUT_S,
                    extra_args: Sequence[str] = ()) -> tuple[subprocess.Popen, str]:
    """Start ``streamlit run app_path`` and wait until ``/_stcore/health`` answers ``ok``.

    Parameters
    ----------
    app_path : path of the Streamlit entry script; the server's working directory is
        the repository root.
    log_path : file that receives the server's stdout and stderr.
    port : TCP port on 127.0.0.1; a free one when None.
    timeout : seconds to wait for the health check.
    extra_args : further streamlit options, e.g. ``("--client.toolbarMode", "minimal")``.

    Returns
    -------
    (proc, base_url) : the server process (leader of its own process group) and
        ``http://127.0.0.1:PORT``.

    Raises
    ------
    FileNotFoundError
        If ``app_path`` is not a file.
    RuntimeError
        If the server exits before it is healthy or is not healthy within ``timeout``;
        the message holds the command and the server log. The process is stopped first.
    """
    app_path, log_path = Path(app_path).resolve(), Path(log_path)
    if not app_path.is_file():
        raise FileNotFoundError(f"Streamlit app not found: {app_path}")
    port = free_port() if port is None else int(port)
    cmd = streamlit_command(app_path, port, extra_args)
    base_url = f"http://{HOST}:{port}"
    health_url = base_url + "/_stcore/health"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, cwd=str(REPO_ROOT), stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + timeout
    while True:
        rc = proc.poll()
        if rc is not None:
            problem = f"streamlit exited early with code {rc}"
            break
        if _healthy(health_url):
            return proc, base_url
        if time.monotonic() > deadline:
            problem = f"streamlit did not answer {health_url} within {timeout:.0f} s"
            break
        time.sleep(0.05)  # fine-grained: the latency benchmark times a cold start from here
    stop_streamlit(proc)
    raise RuntimeError(f"{problem}\ncommand: {' '.join(cmd)}\n"
                       f"--- server log ({log_path}) ---\n{_read_log(log_path)}")


@contextlib.contextmanager
def serving(app_path: str | os.PathLike, log_path: str | os.PathLike, **options):
    """``with serving(app, log) as base_url:`` — :func:`start_streamlit`, then
    :func:`stop_streamlit` on leaving, whatever happens inside."""
    proc, base_url = start_streamlit(app_path, log_path, **options)
    try:
        yield base_url
    finally:
        stop_streamlit(proc)


def stop_streamlit(proc: subprocess.Popen, timeout: float = 15.0) -> None:
    """Stop the server's process group (SIGTERM, then SIGKILL after ``timeout`` s) and reap it."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


# ---------------------------------------------------------------- chromium and waits

#: Debian's chromium (apt-get install chromium), never a `playwright install` download.
CHROMIUM = "/usr/bin/chromium"
#: Quiet on a closed network: no QUIC, no component updates, no sync, no first-run UI.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

APP_IDLE_SELECTOR = '[data-testid="stApp"][data-test-script-state="notRunning"]'
EXCEPTION_SELECTOR = '[data-testid="stException"]'


#: How long a test waits for a page to be drawn or idle. Generous: on a clean checkout of a
#: shared 2-core machine (CI) a cold server's first pages took 25-40 s while another test
#: process ran (measured); a page that hangs still fails, only later.
WAIT_MS = 90_000


def wait_for_app_idle(page, timeout_ms: int = WAIT_MS, expect_selector: str | None = None) -> None:
    """Wait until the Streamlit script run has finished.

    Right after a click the app may still read ``notRunning`` before the
    rerun starts, so for a rerun pass ``expect_selector`` (something that
    only appears once the result is there); it is awaited first, then the
    idle state.
    """
    if expect_selector is not None:
        page.wait_for_selector(expect_selector, state="visible", timeout=timeout_ms)
    page.wait_for_selector(APP_IDLE_SELECTOR, state="attached", timeout=timeout_ms)


def assert_no_streamlit_exception(page) -> None:
    """Fail if the app shows a Streamlit exception box (st.exception / uncaught error)."""
    boxes = page.locator(EXCEPTION_SELECTOR)
    n = boxes.count()
    if n:
        texts = []
        for i in range(n):
            try:
                texts.append(boxes.nth(i).inner_text(timeout=2_000))
            except Exception as exc:  # pragma: no cover - best effort for the message
                texts.append(f"<could not read text: {exc}>")
        raise AssertionError(
            f"{n} Streamlit exception element(s) on the page:\n" + "\n---\n".join(texts)
        )


# ---------------------------------------------------------------- driving the dashboard

SIDEBAR_LINK_SELECTOR = '[data-testid="stSidebarNavLink"]'
PLOTLY_SELECTOR = '[data-testid="stPlotlyChart"]'
DATAFRAME_SELECTOR = '[data-testid="stDataFrame"]'
ALERT_SELECTOR = '[data-testid="stAlert"]'
#: st.success / st.info / st.warning / st.error put their text in one of these.
ALERT_CONTENT = {kind: f'[data-testid="stAlertContent{kind.capitalize()}"]'
                 for kind in ("success", "info", "warning", "error")}


def open_app(page, base_url: str, timeout_ms: int = 60_000) -> None:
    """Load the app (a new session) and wait until its first run is done.

    The first run of a fresh server compiles or loads the numba kernel, hence the
    longer default timeout.
    """
    page.goto(base_url)
    wait_for_app_idle(page, timeout_ms, expect_selector=SIDEBAR_LINK_SELECTOR)


def go_to_page(page, title: str, expect_selector: str, timeout_ms: int = WAIT_MS) -> None:
    """Switch page with the sidebar link named ``title`` (keeps the session, unlike goto).

    ``expect_selector`` is something only the target page shows; it is awaited
    before the idle state (see :func:`wait_for_app_idle`).
    """
    label = page.get_by_text(title, exact=True)
    page.locator(SIDEBAR_LINK_SELECTOR).filter(has=label).click()
    wait_for_app_idle(page, timeout_ms, expect_selector=expect_selector)


def run_identification(page, timeout_ms: int = 120_000):
    """Press "Run" on the Identification page and wait for the result.

    Returns the locator of the termination alert (success or warning), awaited
    together with the end of the script run.
    """
    page.get_by_role("button", name="Run", exact=True).click()
    # The alert with "predictor runs" is the termination message; it appears only
    # once the run has finished (the live view shows a progress bar instead).
    message = page.locator(ALERT_SELECTOR, has_text="predictor runs")
    message.wait_for(state="visible", timeout=timeout_ms)
    wait_for_app_idle(page, timeout_ms)
    return message
