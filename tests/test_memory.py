"""The server gives large arrays' memory back (hansen_app.memory): glibc's dynamic mmap
threshold would otherwise keep them in the heap after the first one is freed."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from hansen_app import memory

#: A process that frees 8 MB arrays one after the other (as the reruns of an N = 10⁶
#: experiment do) while holding small objects allocated in between, and prints how much
#: of the memory it freed it still holds.
_CHILD = textwrap.dedent("""
    import sys
    import numpy as np
    from hansen_app import memory
    if sys.argv[1] == "1":
        assert memory.tune()
    def rss():
        return int(open("/proc/self/statm").read().split()[1]) * 4096 / 2**20
    keep = []
    np.ones(2**20).sum()  # one 8 MB block freed: glibc raises its threshold to 8 MB
    start = rss()
    for k in range(40):
        big = [np.ones(2**20) for _ in range(4)]  # 32 MB
        keep.append([str(i) for i in range(2000)])  # small objects between them
        del big
    if sys.argv[2] == "1":
        memory.release()
    print(rss() - start)
""")


def _kept_mb(tuned: bool, release: bool) -> float:
    out = subprocess.run([sys.executable, "-c", _CHILD, str(int(tuned)), str(int(release))], capture_output=True,
                         text=True, check=True, timeout=120)
    return float(out.stdout.split()[-1])


@pytest.mark.skipif(not memory.tune(), reason="not glibc: mallopt is not available")
def test_freed_large_arrays_go_back_to_the_system():
    # the control: untuned, glibc keeps the last 32 MB of freed arrays in its heap
    assert _kept_mb(tuned=False, release=False) > 24
    # a fixed threshold gives them back as they are freed; a release after the run does too
    assert _kept_mb(tuned=True, release=False) < 16
    assert _kept_mb(tuned=False, release=True) < 16


def test_release_runs_anywhere():
    memory.release()  # gc and, on glibc, malloc_trim: never raises
