"""The server's memory returns to the system when large arrays are freed.

At N = 10⁶ an experiment's signals are arrays of 8 MB each. glibc's malloc serves such a
request by mmap only while it is above its *dynamic* threshold, which it raises to the
size of every mmapped block freed (up to 32 MB): after the first experiment, the next
ones' arrays come from the heap, whose freed pages stay in the process. With each script
thread in its own malloc arena the heaps multiply. Measured with four sessions of
N = 10⁶ under AppTest, the server kept growing with every rerun (benchmarks/soak.py).

:func:`tune` fixes the threshold (large arrays always mmapped, so freeing them returns
the pages at once) and bounds the arenas; :func:`trim` hands the heaps' free pages back
after a script run, and :func:`release` collects the garbage first: some of a large run's
arrays are only freed by the cycle collector (a full collection takes 0.15–0.4 s here, so
the dashboard calls it after runs of large experiments only). Measured under AppTest, four
sessions of N = 10⁶ with three reruns each: 2660 MB, 1408 MB kept once the sessions and
caches were gone; with :func:`tune` and :func:`release` after each run, 1105 MB and 332 MB.
The C-library calls do nothing where it is not glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc

__all__ = ["tune", "trim", "release", "MMAP_THRESHOLD", "ARENAS"]

#: Blocks from this size up are mmapped (glibc's default starts at 128 KiB but drifts).
MMAP_THRESHOLD = 256 * 1024
#: Malloc arenas at most (glibc's default: 8 per core).
ARENAS = 2
_M_MMAP_THRESHOLD, _M_ARENA_MAX = -3, -8


def _libc():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc if hasattr(libc, "mallopt") and hasattr(libc, "malloc_trim") else None
    except OSError:
        return None


_LIBC = _libc()


def tune() -> bool:
    """Fix the mmap threshold and bound the arenas; whether it took effect (glibc only)."""
    if _LIBC is None:
        return False
    return bool(_LIBC.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(_LIBC.mallopt(_M_ARENA_MAX, ARENAS))


def trim() -> None:
    """Return the free pages of the heaps to the system (``malloc_trim(0)``; glibc only)."""
    if _LIBC is not None:
        _LIBC.malloc_trim(0)


def release() -> None:
    """Collect cyclic garbage, then :func:`trim`."""
    gc.collect()
    trim()
