"""A Streamlit client without a browser: the dashboard's websocket protocol, spoken directly.

A :class:`Session` connects to ``/_stcore/stream`` as the browser does and exchanges the
same protobuf messages (``BackMsg`` from the client: a rerun with the widgets' states;
``ForwardMsg`` from the server: the page's elements, then ``script_finished``). It finds
widgets by their label in what the server drew, presses buttons (in their fragment, as the
browser does), switches pages and sets the identification's pause to 0.

For measuring the server alone and for many sessions at once: on a 2-core machine twenty
Chromium pages spend the CPU the server is measured on. Used by ``benchmarks/lockstep.py``
and ``tests/browser/test_protocol.py``. ``websockets`` is a dependency of streamlit.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from streamlit.proto.BackMsg_pb2 import BackMsg
from streamlit.proto.ForwardMsg_pb2 import ForwardMsg
from websockets.sync.client import ClientConnection, connect

__all__ = ["Session", "STEPS", "lockstep", "TIMEOUT_S"]

STEPS = ("open Overview", "Reproduce (Figure 6.1)", "to Identification", "Run (pause 0)")
#: Seconds a session may wait for one rerun's script_finished.
TIMEOUT_S = 300.0


@dataclass
class Session:
    """One protocol client: what the server last drew, and the widgets found in it."""

    base: str
    ws: ClientConnection | None = None
    pages: dict[str, str] = field(default_factory=dict)  # url path → page script hash
    page_hash: str = ""
    widgets: dict[str, tuple[str, str]] = field(default_factory=dict)  # label → (id, fragment id)
    elements: dict[str, int] = field(default_factory=dict)  # element type → count, last run
    status: str = ""
    alerts: list[str] = field(default_factory=list)  # the alerts' texts, last run

    def connect(self) -> None:
        host = urlsplit(self.base).netloc
        # no keep-alive pings: a browser sends none, and under load a missed pong made the
        # client, not the server, close the connection (benchmarks/classroom.py)
        self.ws = connect(f"ws://{host}/_stcore/stream", subprotocols=["streamlit"], max_size=None,
                          open_timeout=60, ping_interval=None, legacy=True)

    def send(self, *, trigger: str | None = None, pause_zero: bool = False, page: str | None = None,
             query: str | None = None) -> None:
        """A rerun as the browser asks for it: the current page (or ``page``), the button
        ``trigger`` pressed (its fragment only, if it is in one), the pause slider at 0;
        ``query`` is the URL's query string (a shared link's settings, without the "?")."""
        msg = BackMsg()
        cs = msg.rerun_script
        if page is not None:
            self.page_hash = self.pages[page]
        cs.page_script_hash = self.page_hash
        if query is not None:
            cs.query_string = query
        if pause_zero:
            ws = cs.widget_states.widgets.add()
            ws.id = self._widget("pause per iteration (s)")[0]
            ws.double_array_value.data.append(0.0)
        if trigger is not None:
            wid, fragment = self._widget(trigger)
            ws = cs.widget_states.widgets.add()
            ws.id, ws.trigger_value = wid, True
            cs.fragment_id = fragment
        self.ws.send(msg.SerializeToString())

    def _widget(self, label: str) -> tuple[str, str]:
        try:
            return self.widgets[label]
        except KeyError:
            raise RuntimeError(f"no widget {label!r} has been drawn (seen: {sorted(self.widgets)})") from None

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

    def open(self, path: str = "", query: str = "") -> None:
        """Connect and load the page at URL ``/path?query`` as a browser opening a link does
        (the first rerun names the page by its URL path; the app reads the settings of the
        query on a session's first run); returns once the page is drawn."""
        self.connect()
        msg = BackMsg()
        msg.rerun_script.page_name = path
        msg.rerun_script.query_string = query
        self.ws.send(msg.SerializeToString())
        self.finish()

    def clear_cache(self) -> None:
        """What the browser's "Clear cache" menu item sends: any client may send it."""
        msg = BackMsg()
        msg.clear_cache = True
        self.ws.send(msg.SerializeToString())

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
            errors.append(f"{step}, session {i}: {exc}")
        waits[i] = time.perf_counter() - t0

    threads = [threading.Thread(target=one, args=(i, s)) for i, s in enumerate(sessions)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise RuntimeError("\n".join(errors[:5]))
    return sorted(waits)
