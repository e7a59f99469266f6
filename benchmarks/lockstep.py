"""A class in lockstep, measured at the server: clients that speak Streamlit's protocol.

Starts ``streamlit run app.py`` on 127.0.0.1 (a free port, stopped by its PID) and opens
S sessions over Streamlit's websocket (``/_stcore/stream``, protobuf ``BackMsg`` /
``ForwardMsg``, as the browser does), without a browser: on this 2-core machine twenty
Chromium pages would spend the CPU the server is measured on. Every session then does what
the issue's class does, all sessions at the same moment, step after step:

1. open the Overview (the server already warm: one session has opened it before);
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
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from streamlit.proto.BackMsg_pb2 import BackMsg  # noqa: E402
from streamlit.proto.ForwardMsg_pb2 import ForwardMsg  # noqa: E402
from websockets.sync.client import connect  # noqa: E402  (a dependency of streamlit)

from tools.browser import start_streamlit, stop_streamlit  # noqa: E402

STEPS = ("open Overview", "Reproduce (Figure 6.1)", "to Identification", "Run (pause 0)")
TIMEOUT_S = 300.0


@dataclass
class Session:
    """One protocol client: what the server last drew, and the widgets found in it."""

    base: str
    ws: object = None
    pages: dict[str, str] = field(default_factory=dict)  # url path → page script hash
    page_hash: str = ""
    widgets: dict[str, tuple[str, str]] = field(default_factory=dict)  # label → (id, fragment id)
    elements: dict[str, int] = field(default_factory=dict)  # element type → count, last run
    status: str = ""
    alerts: list[str] = field(default_factory=list)  # the alerts' texts, last run

    def connect(self) -> None:
        host = urlsplit(self.base).netloc
        self.ws = connect(f"ws://{host}/_stcore/stream", subprotocols=["streamlit"], max_size=None,
                          open_timeout=60, legacy=True)

    def send(self, *, trigger: str | None = None, pause_zero: bool = False, page: str | None = None) -> None:
        """A rerun as the browser asks for it: the current page (or ``page``), the button
        ``trigger`` pressed (its fragment only, if it is in one), the pause slider at 0."""
        msg = BackMsg()
        cs = msg.rerun_script
        if page is not None:
            self.page_hash = self.pages[page]
        cs.page_script_hash = self.page_hash
        if pause_zero:
            ws = cs.widget_states.widgets.add()
            ws.id = self.widgets["pause per iteration (s)"][0]
            ws.double_array_value.data.append(0.0)
        if trigger is not None:
            wid, fragment = self.widgets[trigger]
            ws = cs.widget_states.widgets.add()
            ws.id, ws.trigger_value = wid, True
            cs.fragment_id = fragment
        self.ws.send(msg.SerializeToString())

    def finish(self) -> None:
        """Read the server's messages until this rerun's ``script_finished``."""
        self.elements, self.alerts = {}, []
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            fm = ForwardMsg()
            fm.ParseFromString(self.ws.recv(timeout=max(1.0, deadline - time.monotonic())))
            kind = fm.WhichOneof("type")
            if kind == "navigation":
                self.pages = {p.url_pathname: p.page_script_hash for p in fm.navigation.app_pages}
                self.page_hash = fm.navigation.page_script_hash or self.page_hash
            elif kind == "delta" and fm.delta.WhichOneof("type") == "new_element":
                el = fm.delta.new_element
                what = el.WhichOneof("type")
                self.elements[what] = self.elements.get(what, 0) + 1
                if what == "alert":
                    self.alerts.append(el.alert.body)
                inner = getattr(el, what)
                label, wid = getattr(inner, "label", None), getattr(inner, "id", None)
                if label and wid:
                    self.widgets[label] = (wid, fm.delta.fragment_id)
            elif kind == "script_finished":
                self.status = ForwardMsg.ScriptFinishedStatus.Name(fm.script_finished)
                if fm.script_finished != ForwardMsg.FINISHED_EARLY_FOR_RERUN:
                    return

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()


def _open(s: Session) -> None:
    s.connect()
    s.send()
    s.finish()


STEP_ACTIONS = {
    "open Overview": _open,
    "Reproduce (Figure 6.1)": lambda s: (s.send(trigger="Reproduce the paper's example"), s.finish()),
    "to Identification": lambda s: (s.send(page="identification"), s.finish()),
    "Run (pause 0)": lambda s: (s.send(trigger="Run", pause_zero=True), s.finish()),
}
#: What a step's page must hold when it is done (element type: at least this many).
STEP_EXPECT = {"Reproduce (Figure 6.1)": {"plotly_chart": 2}, "Run (pause 0)": {"dataframe": 1}}
#: A text that one of the step's alerts must hold.
STEP_ALERT = {"Run (pause 0)": "converged"}


def lockstep(sessions: list[Session], step: str) -> list[float]:
    """Every session does ``step`` at once (released by one barrier); their waits, sorted."""
    waits: list[float] = [float("nan")] * len(sessions)
    errors: list[str] = []
    gate = threading.Barrier(len(sessions))

    def one(i: int, s: Session) -> None:
        gate.wait()
        t0 = time.perf_counter()
        try:
            STEP_ACTIONS[step](s)
            for what, least in STEP_EXPECT.get(step, {}).items():
                if s.elements.get(what, 0) < least:
                    raise RuntimeError(f"{step}: {s.elements.get(what, 0)} {what} (expected ≥ {least}); "
                                       f"drew {s.elements}")
            want = STEP_ALERT.get(step)
            if want and not any(want in a for a in s.alerts):
                raise RuntimeError(f"{step}: no alert says {want!r}: {s.alerts}")
        except Exception as exc:  # a benchmark reports what failed, for every session
            errors.append(f"session {i}: {exc!r}")
        waits[i] = time.perf_counter() - t0

    threads = [threading.Thread(target=one, args=(i, s)) for i, s in enumerate(sessions)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise SystemExit("\n".join(errors[:5]))
    return sorted(waits)


def _quantile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def one_class(students: int) -> dict[str, list[float]]:
    log = Path(tempfile.mkdtemp()) / "server.log"
    proc, base = start_streamlit(REPO / "app.py", log)
    try:
        warm = Session(base)
        _open(warm)  # the server warm (kernel loaded, page modules read), as a lecturer's own first look
        warm.close()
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
