"""Start and stop a local ``streamlit run`` server: one implementation for the browser
tests (``conftest.py``) and the README screenshot script (``tools/screenshot.py``).

The server binds 127.0.0.1 on a free port, runs in its own process group and is
stopped through that group (``os.killpg`` on its own PID), never by name.
"""

from __future__ import annotations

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

__all__ = ["REPO_ROOT", "free_port", "streamlit_command", "start_streamlit", "stop_streamlit"]

REPO_ROOT = Path(__file__).resolve().parent.parent.parent  # tests/browser/ -> tests/ -> repo root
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
        time.sleep(0.25)
    stop_streamlit(proc)
    raise RuntimeError(f"{problem}\ncommand: {' '.join(cmd)}\n"
                       f"--- server log ({log_path}) ---\n{_read_log(log_path)}")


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
