"""Soak: does a server stay bounded under large experiments, and give the memory back?

The target of issue 15: "4 sessions × N = 10⁶ and 150 reruns keep the server under 1.5 GB
and return to within 200 MB of its start after the sessions close".

Starts ``streamlit run app.py`` on 127.0.0.1 (a free port, stopped by its PID) and samples
the resident memory of the server's process tree — the server and its children (the
study pool's workers, if any), through psutil when it is installed, else
``/proc/<pid>/status`` VmRSS — every ``--interval`` seconds for the whole run. Then:

1. **start**: one warm-up session at the paper's example (N = 2000) visits Overview,
   Identification (Run) and Experiment and closes, so that numba's kernel, plotly and the
   pages' modules are loaded; the RSS a few seconds later is the start (the RSS of the bare
   server just after its health check is printed too, as "cold");
2. **sessions**: ``--sessions`` browser contexts of one headless Chromium, each its own
   Streamlit session, opened at once on ``/experiment?n=N&seed=S&sigma2=5e-6`` (even ones)
   or ``/identification?…`` (odd ones; the pause of the live chart then set to 0 with its
   slider), every session with its own seed S = 1000·(i + 1), so that no two share a
   cached experiment;
3. **reruns**: ``--reruns`` user actions in all, round-robin over the sessions and in
   lockstep (every session starts its next action, then all are awaited), each one rerun of
   a page's script:

   * an Experiment session repeats [seed → a new value, seed → a new value, seed → a new
     value, reload the page]: three new N-sample experiments (simulation, α, β, the page's
     charts and downloads), then a reload, which is a new Streamlit session on the same
     settings (the old one is disconnected, as when a student reloads);
   * an Identification session repeats [Run (Gauss–Newton on the current experiment, pause
     0; the result opens on its first tab), sidebar → Experiment, seed → a new value,
     sidebar → Identification]: one new experiment and one identification per cycle, in one
     session.

4. **settle**: all contexts are closed (their websockets close) and the RSS is sampled for
   ``--settle`` seconds; the last sample is the end. With ``--probe``, two small sessions
   are then opened and closed and the RSS is sampled again 10 s later: Streamlit keeps a
   disconnected session for ``server.disconnectedSessionTTL`` (120 s) and drops expired ones
   only when another session disconnects, and deletes a download button's file only in the
   second orphan sweep after the session ends (sweeps run when a script run finishes), so a
   server that nobody uses any more gives nothing back by itself.

The RSS is summed over the processes, so pages a fork child shares with the server count
twice; MB here are 10⁶ bytes. Streamlit's own account of its caches
(``/_stcore/metrics``, family ``cache_memory_bytes``: ``st.cache_data`` entries, media
files such as download-button payloads, uploaded files) is printed after every round of
reruns, at their end, at the end of the settle and after the probe, to tell which cache
holds what. ``--session-stats`` adds the open sessions' ``st.session_state`` (pympler's
count, which counts an unpickled array's buffer twice: halve it for the arrays of a cached
experiment). The server inherits the environment, so an allocator's settings can be tried
without a change here, e.g. ``MALLOC_MMAP_THRESHOLD_=131072 python benchmarks/soak.py``.

    python benchmarks/soak.py                                  # the issue's soak, ~45 min here
    python benchmarks/soak.py --settle 150 --probe             # and what Streamlit gives back
    python benchmarks/soak.py --sessions 2 --reruns 8 --n 20000 --settle 10    # a smoke run
"""

from __future__ import annotations

import argparse
import re
import signal
import statistics
import sys
import tempfile
import threading
import time
import urllib.request
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tools.browser import (CHROMIUM, CHROMIUM_ARGS, SIDEBAR_LINK_SELECTOR, open_app,  # noqa: E402
                           start_streamlit, stop_streamlit)
from tools.processes import children  # noqa: E402

MB = 1e6
PEAK_TARGET = 1500 * MB  # issue 15: "under 1.5 GB"
RETURN_TARGET = 200 * MB  # "within 200 MB of its start"
SIGMA2 = 5e-6  # the paper's noisy case, so that every seed gives a different identification
VIEWPORT = {"width": 1440, "height": 1000}
PAUSE_SLIDER = "pause per iteration (s)"

#: Counts the app's script runs that ended (running → notRunning), installed in every page
#: load of a context; a wait for a long rerun needs its end, not only the idle state.
TRACKER_JS = """(() => {
  window.__soakEnded = 0;
  let last = null;
  const check = () => {
    const app = document.querySelector('[data-testid="stApp"]');
    const now = app ? app.getAttribute('data-test-script-state') : null;
    if (now === last) return;
    if (last === 'running' && now !== 'running') window.__soakEnded += 1;
    last = now;
  };
  new MutationObserver(check).observe(document, {subtree: true, childList: true, attributes: true,
                                                  attributeFilter: ['data-test-script-state']});
})();"""

#: (condition, app state, exceptions shown) of a page; the condition is ``(arg) => bool``.
STATUS_JS = """([cond, arg]) => {
  const app = document.querySelector('[data-testid="stApp"]');
  const ok = !!(new Function('return ' + cond)())(arg);
  return [ok, app ? app.getAttribute('data-test-script-state') : null,
          document.querySelectorAll('[data-testid="stException"]').length];
}"""

COND = {
    "seed": "v => new URLSearchParams(location.search).get('seed') === v",
    "run": """before => (window.__soakEnded || 0) > before &&
              Array.from(document.querySelectorAll('[data-testid="stAlert"]'))
                   .some(e => e.innerText.includes('predictor runs'))""",
    "page": """t => { const h = document.querySelector('h1');
                      return !!h && h.innerText.trim().startsWith(t) &&
                             (t !== 'Experiment' ||
                              document.querySelectorAll('[data-testid="stPlotlyChart"]').length >= 2); }""",
    "ended": "before => (window.__soakEnded || 0) > before",
}


# ---------------------------------------------------------------- memory of the server

def _tree_rss_psutil(pid: int) -> tuple[int, int]:
    import psutil
    try:
        root = psutil.Process(pid)
        procs = [root] + root.children(recursive=True)
    except psutil.Error:
        return 0, 0
    total = 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total, len(procs)


def _vm_rss(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _tree_rss_proc(pid: int) -> tuple[int, int]:
    pids, todo = [], [pid]
    while todo:
        p = todo.pop()
        pids.append(p)
        todo.extend(children(p))
    return sum(_vm_rss(p) for p in pids), len(pids)


try:
    import psutil  # noqa: F401
    tree_rss, RSS_SOURCE = _tree_rss_psutil, "psutil"
except ImportError:
    tree_rss, RSS_SOURCE = _tree_rss_proc, "/proc VmRSS"


class Sampler(threading.Thread):
    """Samples the RSS of the server's process tree until stopped; keeps the peak and a
    timeline of (seconds since start, bytes, processes)."""

    def __init__(self, pid: int, interval: float):
        super().__init__(daemon=True)
        self.pid, self.interval = pid, interval
        self.t0 = time.monotonic()
        self.timeline: list[tuple[float, int, int]] = []
        self.peak, self.peak_at, self.peak_phase = 0, 0.0, ""
        self.phase = "start"
        self._halt = threading.Event()
        self._lock = threading.Lock()

    def sample(self) -> int:
        rss, nproc = tree_rss(self.pid)
        with self._lock:
            t = time.monotonic() - self.t0
            self.timeline.append((t, rss, nproc))
            if rss > self.peak:
                self.peak, self.peak_at, self.peak_phase = rss, t, self.phase
        return rss

    def run(self) -> None:
        while not self._halt.wait(self.interval):
            self.sample()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=5)


def cache_bytes(base: str) -> dict[str, int]:
    """Streamlit's ``cache_memory_bytes`` family from ``/_stcore/metrics``, summed per
    (cache type, cache name); empty if the endpoint does not answer."""
    try:
        with urllib.request.urlopen(f"{base}/_stcore/metrics?families=cache_memory_bytes",
                                    timeout=30) as resp:
            text = resp.read().decode()
    except OSError:
        return {}
    out: dict[str, int] = defaultdict(int)
    for line in text.splitlines():
        m = re.match(r'cache_memory_bytes\{(.*)\}\s+([0-9.eE+]+)', line)
        if m:
            labels = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
            name = labels.get("cache_type", "?") + (f" {labels['cache']}" if labels.get("cache") else "")
            out[name] += int(float(m.group(2)))
    return dict(out)


# ---------------------------------------------------------------- the sessions

#: The actions each kind of session repeats (one rerun each; see the module's docstring).
CYCLES = {"experiment": ("seed", "seed", "seed", "reload"),
          "identification": ("run", "page:Experiment", "seed", "page:Identification")}


@dataclass
class Pending:
    """An action under way: what it waits for, since when, and until when."""

    what: str
    cond: str
    arg: Any
    started: float
    timeout_s: float
    soft: bool = False
    seen: bool = False  # condition and idle state held at the previous poll
    last_error: str = ""


class Session:
    """One browser context: one Streamlit session (a new one after each reload)."""

    def __init__(self, browser, base: str, index: int, n: int, timeout_s: float):
        self.index, self.base, self.n, self.timeout_s = index, base, n, timeout_s
        self.kind = "experiment" if index % 2 == 0 else "identification"
        self.seed = 1000 * (index + 1)
        self.context = browser.new_context(viewport=VIEWPORT)
        self.context.add_init_script(TRACKER_JS)
        self.page = self.context.new_page()
        self.page.set_default_timeout(timeout_s * 1000)
        self.done = 0  # actions of the rerun phase done
        self.pending: Pending | None = None
        self.times: dict[str, list[float]] = defaultdict(list)
        self.errors: list[str] = []

    def label(self) -> str:
        return f"session {self.index} ({self.kind})"

    # -- starting an action; :meth:`poll` says when it is over
    def _expect(self, what: str, cond: str, arg, timeout_s: float | None = None,
                soft: bool = False) -> None:
        """Await ``COND[cond](arg)`` and the idle app; ``soft``: a timeout is no error."""
        self.pending = Pending(what, COND[cond], arg, time.monotonic(),
                               self.timeout_s if timeout_s is None else timeout_s, soft)

    def open(self) -> None:
        self.page.goto(f"{self.base}/{self.kind}?n={self.n}&seed={self.seed}&sigma2={SIGMA2}",
                       wait_until="domcontentloaded")
        self._expect("open", "page", self.kind.capitalize())

    def set_pause_zero(self) -> None:
        """The live chart's pause to 0 (a per-session setting, not taken from the URL)."""
        thumb = self.page.get_by_role("slider", name=PAUSE_SLIDER)
        before = self.page.evaluate("() => window.__soakEnded || 0")
        thumb.focus()
        thumb.press("Home")
        lowest = thumb.get_attribute("min")  # as tests/browser/helpers.py moves a slider
        self.page.wait_for_function("([el, v]) => el.value === v", arg=[thumb.element_handle(), lowest],
                                    timeout=30_000)
        # the rerun it starts may be too short to be seen as running: wait for it a while
        self._expect("pause 0", "ended", before, timeout_s=15, soft=True)

    def start_next(self) -> None:
        action = CYCLES[self.kind][self.done % len(CYCLES[self.kind])]
        page = self.page
        if action == "seed":
            self.seed += 1
            field = page.get_by_role("spinbutton", name="seed", exact=True)
            field.fill(str(self.seed))
            field.press("Enter")
            self._expect("seed", "seed", str(self.seed))
        elif action == "run":
            before = page.evaluate("() => window.__soakEnded || 0")
            page.locator(".st-key-run button").click()
            self._expect("run", "run", before)
        elif action == "reload":
            page.reload(wait_until="domcontentloaded")
            self._expect("reload", "page", "Experiment")
        else:
            title = action.split(":", 1)[1]
            page.locator(SIDEBAR_LINK_SELECTOR).filter(has=page.get_by_text(title, exact=True)).click()
            self._expect(f"to {title}", "page", title)

    def poll(self) -> bool:
        """Whether the pending action is over: its condition holds and the app is idle, in
        two polls in a row. A timeout or a page error is recorded and ends the action."""
        pend = self.pending
        if pend is None:
            return True
        elapsed = time.monotonic() - pend.started
        try:
            ok, state, exceptions = self.page.evaluate(STATUS_JS, [pend.cond, pend.arg])
        except Exception as exc:  # e.g. a navigation in progress destroyed the context
            ok, state, exceptions = False, None, 0
            pend.last_error = str(exc).splitlines()[0]
        if ok and state == "notRunning":
            if pend.seen:
                self.pending = None
                self.times[pend.what].append(elapsed)
                if exceptions:
                    self.errors.append(f"{pend.what}: {exceptions} exception box(es) on the page")
                return True
            pend.seen = True
        else:
            pend.seen = False
        if elapsed > pend.timeout_s:
            if not pend.soft:
                self.errors.append(f"{pend.what} (action {self.done}): not over after "
                                   f"{pend.timeout_s:.0f} s (app state {state}; {pend.last_error})")
            self.pending = None
            return True
        return False

    def close(self) -> None:
        try:
            self.context.close()
        except Exception as exc:  # pragma: no cover - best effort
            self.errors.append(f"close: {exc}")


def wait_all(sessions: list[Session], poll_s: float = 0.25) -> None:
    waiting = [s for s in sessions if s.pending is not None]
    while waiting:
        time.sleep(poll_s)
        waiting = [s for s in waiting if not s.poll()]


def warm_up(browser, base: str, timeout_s: float) -> None:
    """One session at the paper's example: Overview, Identification (Run), Experiment."""
    s = Session(browser, base, 1, 2000, timeout_s)
    try:
        open_app(s.page, base, timeout_ms=int(timeout_s * 1000))
        for action in ("page:Identification", "run", "page:Experiment"):
            if action == "run":
                before = s.page.evaluate("() => window.__soakEnded || 0")
                s.page.locator(".st-key-run button").click()
                s._expect("run", "run", before)
            else:
                title = action.split(":", 1)[1]
                s.page.locator(SIDEBAR_LINK_SELECTOR).filter(
                    has=s.page.get_by_text(title, exact=True)).click()
                s._expect(title, "page", title)
            wait_all([s])
    finally:
        s.close()
    if s.errors:
        raise RuntimeError("warm-up session failed: " + "; ".join(s.errors))


# ---------------------------------------------------------------- the run

def _fmt(b: float) -> str:
    return f"{b / MB:,.0f} MB"


def _terminate(signum, frame):  # SIGTERM: leave through the finally blocks
    raise SystemExit(128 + signum)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--reruns", type=int, default=150, help="user actions in all, over the sessions")
    ap.add_argument("--n", type=int, default=1_000_000, help="samples N of every experiment")
    ap.add_argument("--settle", type=float, default=60.0,
                    help="seconds to sample after the sessions close; the last sample is the end")
    ap.add_argument("--interval", type=float, default=0.2, help="seconds between RSS samples")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds one action may take")
    ap.add_argument("--probe", action="store_true",
                    help="after the settle, open and close two small sessions (paper's example) "
                         "and sample again 10 s later: a disconnect and a script run are what make "
                         "Streamlit drop expired sessions and orphaned download files")
    ap.add_argument("--session-stats", action="store_true",
                    help="serve with server.enableExpensiveMemoryStats, so /_stcore/metrics "
                         "reports the bytes of the open sessions' st.session_state")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, _terminate)
    from playwright.sync_api import sync_playwright

    log = Path(tempfile.mkdtemp(prefix="soak-")) / "server.log"
    t_start = time.monotonic()
    extra = ("--client.toolbarMode", "minimal")
    if args.session_stats:
        extra += ("--server.enableExpensiveMemoryStats", "true")
    proc, base = start_streamlit(REPO / "app.py", log, extra_args=extra)
    sampler = Sampler(proc.pid, args.interval)
    marks: dict[str, int] = {"cold": sampler.sample()}
    sampler.start()
    sessions: list[Session] = []
    checkpoints: list[tuple[float, int]] = []
    caches: dict[str, dict[str, int]] = {}
    errors: list[str] = []
    phase_times: dict[str, float] = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                sampler.phase = "warm-up"
                warm_up(browser, base, args.timeout)
                time.sleep(5)
                marks["start"] = sampler.sample()
                sampler.peak = 0  # the peak of the soak, from its start
                t_sessions = time.monotonic()
                sampler.phase = "open sessions"
                sessions = [Session(browser, base, i, args.n, args.timeout) for i in range(args.sessions)]
                for s in sessions:
                    s.open()
                wait_all(sessions)
                for s in sessions:
                    if s.kind == "identification":
                        s.set_pause_zero()
                wait_all(sessions)
                marks["sessions open"] = sampler.sample()
                phase_times["open"] = time.monotonic() - t_sessions
                sampler.phase = "reruns"
                t_reruns = time.monotonic()
                left = args.reruns
                while left > 0:
                    active = sessions[:left]
                    for s in active:
                        try:
                            s.start_next()
                        except Exception as exc:
                            s.errors.append(f"start of action {s.done}: {exc}")
                            s.pending = None
                    wait_all(active)
                    for s in active:
                        s.done += 1
                    left -= len(active)
                    done = args.reruns - left
                    held = cache_bytes(base)
                    media = sum(v for k, v in held.items() if "media" in k)
                    data = sum(v for k, v in held.items() if k.startswith("st_cache_data"))
                    print(f"  {done:>4} reruns, {time.monotonic() - t_reruns:6.0f} s, "
                          f"RSS {_fmt(sampler.timeline[-1][1])}, peak {_fmt(sampler.peak)}; "
                          f"st.cache_data {_fmt(data)}, media files {_fmt(media)}", flush=True)
                phase_times["reruns"] = time.monotonic() - t_reruns
                marks["reruns done"] = sampler.sample()
                caches["at the end of the reruns"] = cache_bytes(base)
                sampler.phase = "settle"
                for s in sessions:
                    s.close()
                t_closed = time.monotonic()
                marks["sessions closed"] = sampler.sample()
                next_mark = [5, 15, 30, 60, 90, 120, 180, 240, 300, 450, 600, 900]
                while (elapsed := time.monotonic() - t_closed) < args.settle:
                    if next_mark and elapsed >= next_mark[0]:
                        checkpoints.append((next_mark.pop(0), sampler.timeline[-1][1]))
                    time.sleep(0.5)
                marks["end"] = sampler.sample()
                checkpoints.append((args.settle, marks["end"]))
                caches["at the end of the settle"] = cache_bytes(base)
                if args.probe:
                    sampler.phase = "probe"
                    for _ in range(2):
                        probe = browser.new_context()
                        open_app(probe.new_page(), base, timeout_ms=int(args.timeout * 1000))
                        probe.close()
                    time.sleep(10)
                    marks["after the probe"] = sampler.sample()
                    caches["after the probe"] = cache_bytes(base)
            finally:
                for s in sessions:
                    errors.extend(f"{s.label()}: {e}" for e in s.errors)
                browser.close()
    finally:
        try:
            sampler.stop()
        finally:
            stop_streamlit(proc)  # whatever failed before: the server goes, by its PID
    elapsed = time.monotonic() - t_start

    start, peak, end = marks["start"], sampler.peak, marks["end"]
    print(f"\nsoak: {args.sessions} sessions × N = {args.n:,}, {args.reruns} reruns, "
          f"settle {args.settle:g} s (RSS of the server and its children, {RSS_SOURCE}; MB = 10⁶ B)")
    rows = [
        ("server just started (cold, no session yet)", _fmt(marks["cold"]), "", ""),
        ("start: after one warm-up session (N = 2000)", _fmt(start), "", ""),
        (f"all {args.sessions} sessions open", _fmt(marks["sessions open"]), "", ""),
        (f"peak from the sessions' start on (reached during: {sampler.peak_phase})", _fmt(peak),
         f"< {_fmt(PEAK_TARGET)}", "pass" if peak < PEAK_TARGET else "FAIL"),
        ("after the reruns, sessions still open", _fmt(marks["reruns done"]), "", ""),
        (f"end: {args.settle:g} s after the sessions closed", _fmt(end), "", ""),
        ("end − start", f"{(end - start) / MB:+,.0f} MB", f"≤ {_fmt(RETURN_TARGET)}",
         "pass" if end - start <= RETURN_TARGET else "FAIL"),
        *([("after the probe (two small sessions opened and closed)", _fmt(marks["after the probe"]),
            "", "")] if "after the probe" in marks else []),
        ("elapsed (whole run)", f"{elapsed:.0f} s", "", ""),
        ("  of it: opening the sessions / the reruns",
         f"{phase_times.get('open', 0):.0f} s / {phase_times.get('reruns', 0):.0f} s", "", ""),
    ]
    w = max(len(r[0]) for r in rows)
    print(f"{'':<{w}}  {'measured':>14}  {'target':>10}  ")
    for name, value, target, verdict in rows:
        print(f"{name:<{w}}  {value:>14}  {target:>10}  {verdict}")
    print("\nRSS after the sessions closed: " + ", ".join(f"{t:g} s {_fmt(b)}" for t, b in checkpoints))
    times = defaultdict(list)
    for s in sessions:
        for what, values in s.times.items():
            times[what].extend(values)
    print("action times (median / max, s, in lockstep): " + "; ".join(
        f"{what} ×{len(v)} {statistics.median(v):.1f} / {max(v):.1f}" for what, v in sorted(times.items())))
    for when, found in caches.items():
        listed = ", ".join(f"{k} {_fmt(v)}" for k, v in sorted(found.items(), key=lambda kv: -kv[1]))
        print(f"Streamlit's caches {when}: {listed or 'none reported'}")
    if errors:
        print(f"\n{len(errors)} problem(s):")
        for e in errors:
            print("  " + e)
    print(f"server log: {log}")
    return 0 if (peak < PEAK_TARGET and end - start <= RETURN_TARGET and not errors) else 1


if __name__ == "__main__":
    sys.exit(main())
