"""The dashboard's start-up machinery, in one place, with the reasons.

A class opens the dashboard at once on one small server, so what a first page waits for was
measured in the browser (benchmarks/README.md, "What a user waits for") and cut where the
cut was worth its code. Every such measure of the project is listed here; those of the
dashboard live in this module, those of the library in :mod:`hansen_core._jit` (the library
must not import the app):

* **numba on first use** (:mod:`hansen_core._jit`): importing numba takes 0.15–0.25 s, which
  every ``import hansen_core`` (a CSV read, a report, a first page) paid although it runs no
  sample loop; the compiled functions get their dispatchers on their first call.
* **imports on use** in the library: pandas (0.3 s), scipy's ``linalg``, ``signal``,
  ``stats`` and ``special`` (0.15–0.3 s each) and plotly (only :mod:`hansen_core.figures`
  imports it) are imported inside the functions that use them, each marked
  ``# imported on use``; :mod:`hansen_core._jit` says which and why.
* **the kernel's warm-up** (:func:`start_warm_up`, below): a background thread loads the
  compiled sample loop from numba's disk cache (or compiles it after an install) once per
  server, a second after the first page was drawn, since the load holds the GIL for 0.7 s.
* **the frontend's chunks** (:func:`preload_components`, below): Streamlit's frontend loads a
  component's JavaScript when a page first draws one (plotly's is 4.7 MB); the browser
  imports a result's components once the page is drawn and idle, so a first Run does not
  wait for them. It imports Streamlit's own files by their installed names, and leaves out
  any it cannot find (a Streamlit whose frontend is laid out otherwise).
* **plotly's ``_validate=False``** in the live convergence chart
  (:func:`hansen_core.figures.convergence`): its frame is built and validated once per set
  of parameters, and each redraw only puts numbers into it; validating the whole figure on
  every redraw cost more than the iteration it shows.
"""

from __future__ import annotations

import json
import threading
import time
from functools import lru_cache
from pathlib import Path

import streamlit as st

from hansen_core import warm_up as core_warm_up

__all__ = ["start_warm_up", "warming_up", "mark_loaded", "WARM_UP_DELAY_S", "preload_components", "PRELOADED_CHUNKS"]


#: The server's one warm-up thread (see :func:`start_warm_up`).
_warm: dict[str, threading.Thread] = {}
_warm_lock = threading.Lock()
_loaded = threading.Event()  # a run loaded the kernel itself (mark_loaded)
#: Seconds between the end of the first script run and the warm-up. The script's end is not
#: the page on the screen: the server still sends the page and the browser draws it, 0.3–0.9 s
#: on a cold server (measured), and the warm-up (numba's import and the kernel's load, 0.7 s
#: of mostly GIL-holding Python) made that 0.3 s slower when it started at once.
WARM_UP_DELAY_S = 1.0


_sleep = time.sleep  # the warm-up's wait (tests replace it, not the time module's own)


def _warm_up_after(delay: float) -> None:
    _sleep(delay)
    core_warm_up()


def start_warm_up(delay: float = WARM_UP_DELAY_S) -> None:
    """Compile the numba kernel, or load it from its on-disk cache, once per server process,
    in a background thread, so that no page waits for it before it is drawn.

    The first start after an install compiles for several seconds; pages that run the loop
    meanwhile wait inside numba's compiler lock, under their own spinner, and the sidebar
    says why (:func:`warming_up`). A daemon thread: it ends with the server. The app starts
    it at the end of a script run, and the thread waits ``delay`` seconds for the page to be
    drawn; a run started meanwhile loads the kernel itself.
    """
    with _warm_lock:
        if "thread" not in _warm:
            _warm["thread"] = threading.Thread(target=_warm_up_after, args=(delay,),
                                               name="hansen-warm-up", daemon=True)
            _warm["thread"].start()


def warming_up() -> bool:
    """Whether the kernel is not loaded yet: the warm-up thread has not been started (the
    server's first page is drawn before it starts) or is still compiling or loading it, and
    no run has loaded it itself (:func:`mark_loaded`)."""
    if _loaded.is_set():
        return False
    thread = _warm.get("thread")
    return thread is None or thread.is_alive()


def mark_loaded() -> None:
    """Say that the paper example's kernel is loaded: a run loaded it before the warm-up did
    (:func:`hansen_app.compute.ensure_compiled`), so the sidebar's note is no longer true."""
    _loaded.set()


#: Where Streamlit's frontend keeps its lazily loaded chunks, in the installed package.
_STATIC_JS = Path(st.__file__).parent / "static" / "static" / "js"

#: Streamlit's lazily loaded frontend chunks that the dashboard's results need: the charts
#: (4.7 MB of JavaScript, plotly.js), the tables (glide-data-grid), and the download buttons
#: and progress bar of a run (a first Run loaded them: 0.67 s to its table, 0.45 s after).
PRELOADED_CHUNKS = ("PlotlyChart", "DataFrame", "DownloadButton", "Progress")

#: Waits until the page's script runs are over (Streamlit marks the app ``notRunning``) and
#: have stayed over for a second (a first load pauses briefly between runs), or 8 s at
#: most; then until the browser is idle; then imports the chunks at URLS, one by one.
_PRELOAD_JS = """<script>(() => {
  const start = Date.now();
  let quiet = 0;
  const load = () => URLS.reduce(
    (done, url) => done.then(() => import(url)).catch(() => {}), Promise.resolve());
  const wait = () => {
    const app = document.querySelector('[data-testid="stApp"]');
    quiet = app && app.getAttribute("data-test-script-state") === "notRunning" ? quiet + 1 : 0;
    if (quiet >= 4 || Date.now() - start > 8000) {
      (window.requestIdleCallback || (f => setTimeout(f, 0)))(load, {timeout: 3000});
    } else {
      setTimeout(wait, 250);
    }
  };
  setTimeout(wait, 250);
})();</script>"""


@lru_cache(maxsize=None)
def _chunk(name: str) -> str | None:
    """The URL path of the installed Streamlit's frontend chunk ``static/js/{name}.*.js``, or
    None when this Streamlit has no such single file (its frontend is laid out otherwise)."""
    found = sorted(_STATIC_JS.glob(f"{name}.*.js"))
    if len(found) != 1:
        return None
    base = str(st.get_option("server.baseUrlPath") or "").strip("/")
    return "/" + "/".join(part for part in (base, "static/js", found[0].name) if part)


def preload_components() -> None:
    """Have the browser load the components of a result (charts, tables, download buttons,
    the progress bar: :data:`PRELOADED_CHUNKS`) once the page is drawn, before a result
    asks for them.

    Streamlit's frontend loads a component's JavaScript when a page first draws one: plotly's
    is 4.7 MB. On the Overview the first chart is Figure 6.1, so a class's first click in a
    new browser waited for the library as well as for the figure: 1.8–2.1 s, where a browser
    that had it took 0.6–0.8 s; the first Run on the Identification page waited likewise for
    the table's. This imports the same modules, by the URLs the frontend uses, once the
    page's script run is over and the browser is idle (:data:`_PRELOAD_JS`), so the page
    itself is not drawn later: an invisible chart that loaded plotly at once delayed the
    Overview's first drawing by 0.5–0.7 s. The script is a constant but for the chunks' URL
    paths, built from the installed files' names and the server's ``baseUrlPath`` and
    written as an escaped JSON list; a chunk that is not found is left out, and an import
    that fails does nothing.
    In the sidebar, where its empty element takes no room that matters.
    """
    urls = [url for url in map(_chunk, PRELOADED_CHUNKS) if url is not None]
    if urls:
        listed = json.dumps(urls).replace("</", "<\\/")  # never a closing tag inside the script
        st.html(_PRELOAD_JS.replace("URLS", listed), unsafe_allow_javascript=True)
