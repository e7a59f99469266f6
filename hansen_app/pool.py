"""The dashboard's worker processes for Monte Carlo studies, apart from the web server.

The pool is a :class:`loky.ProcessPoolExecutor` with loky's own start method: each
worker is a fresh interpreter started by fork + exec with every file descriptor closed
except the pipes of the pool itself. So a worker holds none of the server's sockets
(neither its listening socket nor the browsers' connections) and does not run the
server's ``__main__``: under ``streamlit run``, ``sys.modules["__main__"]`` is the app
script while a page runs, and a ``spawn`` or ``forkserver`` worker of the standard
library executes it again as ``__mp_main__`` (checked with a two-line app); loky workers leave ``__main__`` alone (its
``init_main_module=False``). A worker imports only :mod:`hansen_core` (through
:func:`init_worker`, in this module, which imports no streamlit) and the functions it
is sent.

A worker dies with the server:

* on SIGTERM (a fresh interpreter keeps the default action; a ``fork`` child would
  inherit the server's handler, print "Stopping..." and go on);
* on ``kill -9`` of the server: a daemon thread of :func:`init_worker` sees the parent
  change (the orphan is re-parented) and ends the worker within
  :data:`WATCHDOG_PERIOD_S` seconds, or as soon as a running kernel call gives the
  interpreter back. ``prctl(PR_SET_PDEATHSIG)`` is not used: it fires when the *thread*
  that started the worker ends, and Streamlit starts the pool from a script-run thread
  that ends after every run.

When a worker dies mid-study, loky marks the pool broken and every pending future
raises :class:`~concurrent.futures.process.BrokenProcessPool` (loky's
``TerminatedWorkerError`` names the exit code) at once; the caller replaces the pool.

A class shares one server (issue 24): the workers run at a lower scheduling priority
(:data:`WORKER_NICE`), so a student's identification in the server process goes first
whenever studies keep every core busy; and a worker with no work for
:data:`IDLE_TIMEOUT_S` seconds exits (loky's ``timeout``), so that an idle server holds no
workers' memory — the next study starts them again.
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import Executor

from loky import ProcessPoolExecutor
from loky.backend import get_context

from hansen_core import warm_up

__all__ = ["start_pool", "default_workers", "init_worker", "WATCHDOG_PERIOD_S", "WORKER_NICE", "IDLE_TIMEOUT_S"]

#: Seconds between two checks of a worker that its parent (the server) is still alive.
WATCHDOG_PERIOD_S = 0.25
#: How much nicer than the server a worker is (``os.nice``): under Linux's scheduler a
#: process at nice 10 gets about 1/10 of the CPU time of one at nice 0 when both want it.
WORKER_NICE = 10
#: Seconds a worker waits for work before it exits: an idle server gives the workers' memory
#: back soon after a class leaves (issue 24: within 150 s); a next study starts them again
#: (1–2 s, the kernel from numba's disk cache).
IDLE_TIMEOUT_S = 30


def _exit_when_orphaned(parent: int, period: float) -> None:
    while os.getppid() == parent:
        time.sleep(period)
    os._exit(1)  # the server is gone: nobody will read a result


def init_worker(parent: int, period: float = WATCHDOG_PERIOD_S, nice: int = WORKER_NICE) -> None:
    """Initializer of every worker: lower its priority, start the parent watchdog, then
    load the kernel.

    Parameters
    ----------
    parent : int
        PID of the process that created the pool (the server).
    period : float
        Seconds between two looks at ``os.getppid()``.
    nice : int
        Added to the worker's niceness (:data:`WORKER_NICE`).
    """
    if os.getppid() != parent:  # the server died while this worker started
        os._exit(1)
    if nice:
        os.nice(nice)
    threading.Thread(target=_exit_when_orphaned, args=(parent, period), daemon=True,
                     name="hansen-parent-watchdog").start()
    warm_up()  # numba's compiled kernel, from its on-disk cache


def default_workers() -> int:
    """Workers of a pool started without ``max_workers``: one per core."""
    return os.cpu_count() or 1


def start_pool(max_workers: int | None = None, idle_timeout: float = IDLE_TIMEOUT_S) -> Executor:
    """A started pool of ``max_workers`` workers (default: one per core), each of which
    exits after ``idle_timeout`` seconds without work (loky starts it again for the next).

    Its workers are launched here and the first one has run :func:`init_worker` when
    this returns, so a first study does not wait for the interpreter start-up.
    """
    ex = ProcessPoolExecutor(max_workers=max_workers or default_workers(), context=get_context("loky"),
                             initializer=init_worker, initargs=(os.getpid(),), timeout=idle_timeout)
    ex.submit(int).result()
    return ex
