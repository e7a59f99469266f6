"""A class in lockstep, measured at the server: clients that speak Streamlit's protocol.

Starts ``streamlit run app.py`` on 127.0.0.1 (a free port, stopped by its PID) and opens
S sessions over Streamlit's websocket (``/_stcore/stream``, protobuf ``BackMsg`` /
``ForwardMsg``, as the browser does; :mod:`tools.protocol`), without a browser: on this 2-core machine twenty
Chromium pages would spend the CPU the server is measured on. Every session then does what
the issue's class does, all sessions at the same moment, step after step:

1. open the Overview (the server already warm: one session, the lecturer, has opened it
   3 s before, and the kernel has been loaded in the background meanwhile);
2. click "Reproduce the paper's example" (Figure 6.1; the first click of all computes it);
3. switch to Identification;
4. set the pause to 0 and click Run (the paper's example, seven Gauss–Newton iterations).

A step's wait for one session is from the moment the messages were sent to the session's
``script_finished``: its whole page has been computed and sent. What a browser adds, the
drawing of the charts, is in ``benchmarks/latency.py``.

    python benchmarks/lockstep.py --students 20
    python benchmarks/lockstep.py --students 20 --repeat 3   # three classes, one server each

The machine is shared: compare within one run, and against the target of issue 15
(20 students, p90 ≤ 5 s for each step).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tools.browser import start_streamlit, stop_streamlit  # noqa: E402
from tools.protocol import STEPS, Session, lockstep  # noqa: E402


#: Seconds between the lecturer's first look at the Overview and the class opening it: the
#: kernel is loaded in the background once that first page is drawn (about a second).
LECTURER_S = 3.0


def _quantile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def one_class(students: int) -> dict[str, list[float]]:
    log = Path(tempfile.mkdtemp()) / "server.log"
    proc, base = start_streamlit(REPO / "app.py", log)
    try:
        warm = Session(base)  # the server warm (kernel loaded, page modules read): a lecturer's own look
        lockstep([warm], STEPS[0])
        warm.close()
        time.sleep(LECTURER_S)
        sessions = [Session(base) for _ in range(students)]
        out = {step: lockstep(sessions, step) for step in STEPS}
        for s in sessions:
            s.close()
        return out
    finally:
        stop_streamlit(proc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--students", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=1, help="classes, each on a fresh server")
    args = ap.parse_args()
    runs = [one_class(args.students) for _ in range(args.repeat)]
    print(f"{args.students} protocol sessions in lockstep, {args.repeat} class(es); seconds from the "
          f"click to the session's script_finished (median over classes)")
    print(f"{'step':<26} {'p50':>7} {'p90':>7} {'max':>7} {'target p90':>11}  met")
    for step in STEPS:
        p50 = statistics.median(_quantile(r[step], 0.5) for r in runs)
        p90 = statistics.median(_quantile(r[step], 0.9) for r in runs)
        top = statistics.median(r[step][-1] for r in runs)
        target = 5.0 if step != "open Overview" else None
        met = "" if target is None else ("yes" if p90 <= target else "no")
        print(f"{step:<26} {p50:>7.2f} {p90:>7.2f} {top:>7.2f} {'' if target is None else target:>11}  {met}")


if __name__ == "__main__":
    main()
