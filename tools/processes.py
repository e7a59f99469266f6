"""Processes seen through ``/proc`` (Linux): the children of a process and whether one is alive.

Used by the tests of the study pool (its workers are children of the server) and handy
when checking a running server by hand: ``python -m tools.processes PID`` lists its
children.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["children", "alive", "LOKY_WORKER"]

#: A loky worker's command line holds this (``python -m loky.backend.popen_loky_posix``).
LOKY_WORKER = "loky.backend.popen_loky_posix"


def _state_and_parent(pid: int | str) -> tuple[str, int] | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    state, ppid = stat.rsplit(")", 1)[1].split()[:2]  # the name in (…) may hold spaces
    return state, int(ppid)


def alive(pid: int) -> bool:
    """Whether ``pid`` is a running process (a zombie, dead but not reaped, is not)."""
    found = _state_and_parent(pid)
    return found is not None and found[0] != "Z"


def children(pid: int) -> dict[int, str]:
    """PID → command line of the live children of ``pid``."""
    out = {}
    for entry in filter(str.isdigit, os.listdir("/proc")):
        found = _state_and_parent(entry)
        if found is None or found[1] != pid or found[0] == "Z":
            continue
        try:
            out[int(entry)] = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
    return out


if __name__ == "__main__":
    for child, cmd in sorted(children(int(sys.argv[1])).items()):
        print(child, cmd)
