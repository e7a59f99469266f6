"""A class with a few heavy students, measured at the server (issue 24): ratios, not seconds.

Starts ``streamlit run app.py`` on 127.0.0.1 (a free port, stopped by its PID) and drives it
with clients that speak Streamlit's protocol (:mod:`tools.protocol`, no browser: the two
cores are the server's). Light students each open the Identification page and then, again
and again, press Run on the paper's example (pause 0) and read the result for 5–15 s.
A light Run's wait is from the click to its ``script_finished``. The phases, one after the
other on one server:

1. **control**: the light students alone;
2. **mixed**: the light students, while ``--heavy`` students start the largest Monte Carlo
   study the page runs (300 realizations × 3 levels × 3 estimators = 2700 identifications,
   about 4.5 min of the server's workers; the fields allow 2000 realizations, which the page
   refuses and offers as a script: checked first) and ``--large`` students open
   Identification by a link with N = 10⁶ and press Run;
3. **flood**: the same, and ``--flood`` clients that each ask for a rerun twice a second,
   one of which also sends Streamlit's "clear cache" (any client may);
4. **stop**: each heavy student presses Stop; the wait from the click to the page with the
   realizations finished so far, and what that page says;
5. **idle**: every client leaves; the memory of the server and of its workers after
   ``--idle`` seconds (the workers exit after ``hansen_app.pool.IDLE_TIMEOUT_S``).

    python benchmarks/classroom.py                       # 20 light, 3 heavy, 2 large, 10 flood
    python benchmarks/classroom.py --light 10 --phase 30 # a shorter look

The table gives each phase's p50/p90/max and the p90's ratio to the control phase, against
the targets of issue 24: a light Run's p90 ≤ 2× its control and ≤ 1 s; Stop → partial
result ≤ 1 s; the memory 150 s after the class left within 200 MB of the server's start.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tools.browser import start_streamlit, stop_streamlit  # noqa: E402
from tools.processes import children  # noqa: E402
from tools.protocol import Session  # noqa: E402

#: The largest study the Monte Carlo page's fields allow (K = 2000, three levels, three estimators:
#: 18,000 identifications), which the page refuses to run on the server (about 30 min of its two
#: workers, hansen_app.studies.STUDY_LIMIT_S) and offers as a script.
LARGEST_STUDY = "mc_runs=2000&mc_sigma2=5e-6,5e-5,5e-4&mc_methods=hansen-exact,hansen-paper,direct"
#: The largest study the page runs: K = 300 of the same, about 4.5 min of the two workers.
HEAVY_STUDY = "mc_runs=300&mc_sigma2=5e-6,5e-5,5e-4&mc_methods=hansen-exact,hansen-paper,direct"
#: A link to the Identification page with the largest N a student may ask for by URL.
LARGE = "n=1000000&sigma2=5e-6"
#: Seconds a light student reads a result before the next Run (a class reads, changes a setting, runs).
THINK_S = (5.0, 15.0)
FLOOD_HZ = 2.0


def _tree(pid: int) -> list[int]:
    """``pid`` and all its descendants (the server and its study workers)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += list(children(p))
    return out


def rss_mb(pid: int) -> tuple[float, float]:
    """Resident memory (MB) of the process ``pid`` and of all its descendants together."""
    def one(p: int) -> float:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
        except OSError:
            pass
        return 0.0
    procs = _tree(pid)
    return one(pid), sum(one(p) for p in procs[1:])


class Light(threading.Thread):
    """A student who runs the paper's example, reads the result, and runs it again."""

    def __init__(self, base: str, seed: int) -> None:
        super().__init__(daemon=True)
        self.base, self.rng = base, random.Random(seed)
        self.phase = "control"
        self.waits: dict[str, list[float]] = {}
        self.errors: list[str] = []
        self.opened = threading.Event()
        self.stop = threading.Event()

    def run(self) -> None:
        s = Session(self.base)
        try:
            s.open("identification")
            self.opened.set()
            self.stop.wait(self.rng.uniform(0.0, THINK_S[1]))  # a class does not press Run in lockstep
            while not self.stop.is_set():
                phase, t0 = self.phase, time.perf_counter()
                s.send(trigger="Run", pause_zero=True)
                s.finish()
                wait = time.perf_counter() - t0
                if s.elements.get("dataframe", 0) < 1 or not any("converged" in a for a in s.alerts):
                    self.errors.append(f"{phase}: a Run without its result ({s.status}; {s.alerts[:2]})")
                elif phase == self.phase:  # a Run that straddles two phases counts in neither
                    self.waits.setdefault(phase, []).append(wait)
                self.stop.wait(self.rng.uniform(*THINK_S))
        except Exception as exc:  # a benchmark reports what failed
            self.errors.append(f"{self.phase}: {type(exc).__name__}: {exc}")
            self.opened.set()
        finally:
            s.close()


class Heavy(threading.Thread):
    """A student who starts the largest study the Monte Carlo page runs, and later Stops it."""

    def __init__(self, base: str) -> None:
        super().__init__(daemon=True)
        self.base = base
        self.session = Session(base)
        self.started = threading.Event()
        self.stopped = threading.Event()
        self.done = threading.Event()
        self.errors: list[str] = []
        self.alerts: list[str] = []

    def run(self) -> None:
        s = self.session
        try:
            s.open("monte_carlo", HEAVY_STUDY)
            s.send(trigger="Run study")
            self.started.set()
            s.finish()  # the study's run, then (after Stop) the run that shows what was kept
            self.alerts = list(s.alerts)
            if not self.stopped.is_set():
                self.errors.append(f"the study's run ended before Stop ({s.status}; {s.alerts[:2]})")
        except Exception as exc:
            self.errors.append(f"{type(exc).__name__}: {exc}")
        finally:
            self.started.set()
            self.done.set()

    def press_stop(self) -> float:
        """Press Stop; seconds until the page with the finished realizations is drawn."""
        t0 = time.perf_counter()
        self.stopped.set()
        try:
            self.session.send(trigger="Stop")
        except Exception as exc:  # the connection is gone
            self.errors.append(f"Stop: {type(exc).__name__}: {exc}")
            return float("nan")
        if not self.done.wait(120):
            self.errors.append("no page 120 s after Stop")
        return time.perf_counter() - t0


class Large(threading.Thread):
    """A student who opens Identification with N = 10⁶ by a link and presses Run."""

    def __init__(self, base: str) -> None:
        super().__init__(daemon=True)
        self.base = base
        self.open_s = self.run_s = float("nan")
        self.errors: list[str] = []

    def run(self) -> None:
        s = Session(self.base)
        try:
            t0 = time.perf_counter()
            s.open("identification", LARGE)
            self.open_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            s.send(trigger="Run", pause_zero=True)
            s.finish()
            self.run_s = time.perf_counter() - t0
        except Exception as exc:
            self.errors.append(f"{type(exc).__name__}: {exc}")
        finally:
            s.close()


class Flood(threading.Thread):
    """A client that asks for a rerun of the Overview twice a second and reads what comes."""

    def __init__(self, base: str, clear_cache: bool = False) -> None:
        super().__init__(daemon=True)
        self.base, self.clear = base, clear_cache
        self.stop = threading.Event()
        self.sent = 0
        self.errors: list[str] = []

    def run(self) -> None:
        s = Session(self.base)
        try:
            s.open("")
            reader = threading.Thread(target=self._drain, args=(s,), daemon=True)
            reader.start()
            while not self.stop.wait(1.0 / FLOOD_HZ):
                s.send()
                self.sent += 1
                if self.clear and self.sent == 10:
                    s.clear_cache()
        except Exception as exc:
            self.errors.append(f"{type(exc).__name__}: {exc}")
        finally:
            s.close()

    def _drain(self, s: Session) -> None:
        try:
            while True:
                s.ws.recv()
        except Exception:  # closed at the end
            pass


def _q(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))] if v else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--light", type=int, default=20)
    ap.add_argument("--heavy", type=int, default=3)
    ap.add_argument("--large", type=int, default=2)
    ap.add_argument("--flood", type=int, default=10)
    ap.add_argument("--phase", type=float, default=60.0, help="seconds of each of the three load phases")
    ap.add_argument("--idle", type=float, default=150.0, help="seconds after the class left")
    args = ap.parse_args()

    log = Path(tempfile.mkdtemp()) / "server.log"
    proc, base = start_streamlit(REPO / "app.py", log)
    errors: list[str] = []
    rows, notes = [], []
    try:
        warm = Session(base)
        warm.open("")
        warm.close()
        probe = Session(base)
        probe.open("monte_carlo", LARGEST_STUDY)
        refusal = next((a for a in probe.alerts if "Too long for this server" in a), None)
        probe.close()
        notes.append("the largest study the fields allow (18,000 identifications): "
                     + (f"refused — {refusal[:150]} …" if refusal else "NOT refused"))
        time.sleep(3.0)  # the kernel's warm-up
        start_rss = rss_mb(proc.pid)
        lights = [Light(base, seed) for seed in range(args.light)]
        for s in lights:
            s.start()
        for s in lights:
            s.opened.wait(300)
        peak = [sum(start_rss)]

        def watch(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                peak[0] = max(peak[0], sum(rss_mb(proc.pid)))
                time.sleep(1.0)

        watch(args.phase)
        for s in lights:
            s.phase = "mixed"
        heavy = [Heavy(base) for _ in range(args.heavy)]
        large = [Large(base) for _ in range(args.large)]
        for t in heavy + large:
            t.start()
        watch(args.phase)
        for s in lights:
            s.phase = "flood"
        floods = [Flood(base, clear_cache=i == 0) for i in range(args.flood)]
        for f in floods:
            f.start()
        watch(args.phase)
        for s in lights:
            s.phase = "stop"
        for f in floods:
            f.stop.set()
        stops = [h.press_stop() if h.started.is_set() and not h.done.is_set() else float("nan") for h in heavy]
        for s in lights:
            s.stop.set()
        for t in lights + large + floods:
            t.join(600)
        for h in heavy:
            h.join(120)
            h.session.close()
        left = time.monotonic()
        at_leave = rss_mb(proc.pid)
        time.sleep(max(0.0, args.idle - (time.monotonic() - left)))
        idle = rss_mb(proc.pid)

        for t in lights + heavy + large + floods:
            errors += t.errors
        control = [w for s in lights for w in s.waits.get("control", [])]
        c90 = _q(control, 0.9)
        for phase in ("control", "mixed", "flood"):
            w = [x for s in lights for x in s.waits.get(phase, [])]
            rows.append((f"light Run, {phase}", _q(w, 0.5), _q(w, 0.9), max(w, default=float("nan")), len(w),
                         _q(w, 0.9) / c90))
        for i, h in enumerate(heavy):
            kept = next((a for a in h.alerts if "stopped" in a.lower()), "no note of what was kept")
            notes.append(f"heavy {i + 1}: Stop → page {stops[i]:.2f} s: {kept[:160]}")
        for i, g in enumerate(large):
            notes.append(f"large {i + 1}: Identification with N = 10⁶ opened in {g.open_s:.1f} s, Run {g.run_s:.1f} s")
        notes.append(f"flood: {sum(f.sent for f in floods)} reruns asked in {args.phase:g} s by {len(floods)} clients "
                     "(one also cleared the cache)")
        mem = (f"memory (MB, server + workers): start {start_rss[0]:.0f} + {start_rss[1]:.0f}; peak {peak[0]:.0f}; "
               f"as the class left {at_leave[0]:.0f} + {at_leave[1]:.0f}; {args.idle:g} s later {idle[0]:.0f} + "
               f"{idle[1]:.0f} ({sum(idle) - sum(start_rss):+.0f} against the start; target ≤ +200)")
    finally:
        stop_streamlit(proc)

    print(f"{args.light} light students, {args.heavy} heavy (the largest study the page runs), "
          f"{args.large} with N = 10⁶, "
          f"{args.flood} flooding; {args.phase:g} s per phase. Seconds from the click to script_finished.")
    print(f"{'step':<24} {'p50':>6} {'p90':>6} {'max':>6} {'runs':>5} {'p90/control':>12}  target met")
    for name, p50, p90, top, n, ratio in rows:
        met = "" if name.endswith("control") else ("yes" if ratio <= 2.0 and p90 <= 1.0 else "no")
        print(f"{name:<24} {p50:>6.2f} {p90:>6.2f} {top:>6.2f} {n:>5} {ratio:>12.2f}  {met}")
    stop_times = [x for x in stops if x == x]
    print(f"{'Stop → partial result':<24} {'':>6} {'':>6} {max(stop_times, default=float('nan')):>6.2f} "
          f"{len(stop_times):>5} {'':>12}  {'yes' if stop_times and max(stop_times) <= 1.0 else 'no'}")
    for line in notes + [mem]:
        print(line)
    if errors:
        print(f"{len(errors)} error(s), the first: " + " | ".join(errors[:3]))


if __name__ == "__main__":
    main()
