"""hansen_core._jit: numba's njit on first use. Each check runs in a fresh interpreter, where
nothing has imported numba or compiled the kernel yet (in this process earlier tests have)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys


def _fresh(code: str, tmp_path=None, timeout: float = 600):
    """Run ``code`` in a new interpreter with the JIT on (and, with ``tmp_path``, an empty
    numba cache) and return the value of its last line of output."""
    env = {**os.environ, "NUMBA_DISABLE_JIT": "0"}
    if tmp_path is not None:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return ast.literal_eval(proc.stdout.strip().splitlines()[-1])


def test_numba_is_imported_on_the_first_run_and_every_stand_in_is_replaced():
    # Importing the library leaves numba unimported and the kernels as stand-ins; the first
    # run imports it and puts a dispatcher in every namespace, the kernel's imported helpers
    # included (numba finds a compiled function's callees there when it compiles it).
    before, after = _fresh("""
import sys
from hansen_core import kernels, nonlinear, simulate
before = ("numba" in sys.modules, type(kernels.lure_loop).__name__, type(kernels.step).__name__)
simulate()  # the first run of the sample loop
print(repr((before, ("numba" in sys.modules, type(kernels.lure_loop).__name__,
                     type(kernels.step).__name__, type(nonlinear.step).__name__,
                     kernels.step is nonlinear.step))))
""")
    assert before == (False, "Deferred", "Deferred")
    assert after == (True, "CPUDispatcher", "CPUDispatcher", "CPUDispatcher", True)


def test_a_stand_in_is_the_plain_function_until_numba_is_asked_for():
    looks, asked = _fresh("""
import sys
from hansen_core import kernels
f = kernels.lure_loop
looks = (f.__name__, f.py_func.__name__, "compiled on first use" in repr(f),
         hasattr(f, "__array__"), "numba" in sys.modules)  # none of these imports numba
signatures = f.signatures  # numba's dispatcher API: makes the dispatchers
print(repr((looks, (signatures, "numba" in sys.modules, type(kernels.lure_loop).__name__,
                    f.dispatcher is kernels.lure_loop))))
""")
    assert looks == ("lure_loop", "lure_loop", True, False, False)
    assert asked == ([], True, "CPUDispatcher", True)


def test_a_thread_that_calls_a_compiled_function_while_another_makes_the_dispatchers(tmp_path):
    # numba.njit is slowed down so that one thread is still making the dispatchers while the
    # other calls a compiled function from Python (nonlinear.backlash runs nonlinear._run,
    # which calls nonlinear.step) and, the cache being empty, compiles it. The caller is given
    # no dispatcher before every namespace holds them (materialize assigns them last), and
    # numba, typing a callee that is still a stand-in, asks it for numba's attributes, which
    # wait for the dispatchers too: the call succeeds either way.
    result = _fresh("""
import threading, time
import numpy as np
import numba
slow = numba.njit
def njit(*args, **options):
    if args:  # numba's own uses, @njit and njit(signature)
        return slow(*args, **options)
    make = slow(**options)
    def marked(f):
        d = make(f)
        time.sleep(0.05)
        return d
    return marked
numba.njit = njit
from hansen_core import _jit, nonlinear
maker = threading.Thread(target=_jit.materialize)
maker.start()
time.sleep(0.3)  # nonlinear's four dispatchers are made (0.05 s each), the kernel's five not yet
out = nonlinear.backlash(np.linspace(-1.0, 1.0, 50), 0.2)
maker.join()
print(repr((bool(np.isfinite(out.p).all()), type(nonlinear.step).__name__)))
""", tmp_path)
    assert result == (True, "CPUDispatcher")
