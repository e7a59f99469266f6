"""Finished runs kept on the server so that a reload, or the link of a result, shows it again.

The Identification page keeps its runs here (URL ``result=…``), the Monte Carlo and Compare
pages their studies (``mc_result=…``, ``cmp_result=…``; :func:`hansen_app.state.keep`, one mechanism for all three).

Streamlit's session state ends with the browser tab's connection: a reload starts a new
session and would lose a run. When a run ends, the page stores it here under a random
token and puts the token in the URL (``result=…``, next to the settings); a session that
opens with a token it does not hold takes the run from here.

The token is 128 random bits, so a run is only found by a link that carries it (a class
on the same default settings does not see each other's results before pressing Run).
The store is one per server process and bounded in bytes (:data:`MAX_BYTES`, measured
as the pickled size of each run) and in entries; the oldest runs leave first.
"""

from __future__ import annotations

import pickle
import secrets
import threading
from collections import OrderedDict
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .runs import StoredRun

__all__ = ["URL_PARAM", "MAX_BYTES", "MAX_ENTRIES", "put", "get", "held_bytes", "clear"]

#: The query parameter that carries a run's token.
URL_PARAM = "result"
#: Bounds of the store: a run of the paper's example pickles to about 20 kB.
MAX_BYTES, MAX_ENTRIES = 64 * 2**20, 512

_lock = threading.Lock()
_runs: OrderedDict[str, tuple[int, bytes]] = OrderedDict()


def put(run: "StoredRun | Any") -> str | None:
    """Keep ``run`` (a page's :class:`~hansen_app.runs.StoredRun`, or a study's results);
    return its token, or None when it alone is larger than the store."""
    blob = pickle.dumps(run, protocol=pickle.HIGHEST_PROTOCOL)
    if len(blob) > MAX_BYTES:
        return None
    token = secrets.token_urlsafe(16)
    with _lock:
        _runs[token] = (len(blob), blob)
        total = sum(size for size, _ in _runs.values())
        while total > MAX_BYTES or len(_runs) > MAX_ENTRIES:
            _, (size, _) = _runs.popitem(last=False)
            total -= size
    return token


def get(token: str) -> "StoredRun | Any | None":
    """The run kept under ``token`` (a fresh copy), or None when it is not (or no longer) kept."""
    with _lock:
        entry = _runs.get(token)
        if entry is None:
            return None
        _runs.move_to_end(token)
    return pickle.loads(entry[1])


def held_bytes() -> int:
    """Bytes the store holds now."""
    with _lock:
        return sum(size for size, _ in _runs.values())


def clear() -> None:
    """Forget every kept run (tests)."""
    with _lock:
        _runs.clear()
