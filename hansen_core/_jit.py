"""The library's start-up machinery: numba's ``njit`` applied when a compiled function is first
used rather than on import, and the list of what else is imported on use, and why.

(The dashboard's own measures — the kernel's warm-up thread, the frontend chunks loaded ahead —
are :mod:`hansen_app.startup`, whose docstring lists every start-up measure of the project.)

**Imports on use.** ``import hansen_core`` is what a CSV read, a report and a first dashboard
page pay, so the library's top-level imports are numpy and the standard library only. Each
of these is imported inside the functions that use it, with the comment ``# imported on use``:

* pandas (0.3 s): data frames of histories, studies and CSV files (``data``, ``io``,
  ``optimizer``, ``study``, ``surface``, ``figures``);
* scipy's ``signal`` (``lti.TransferFunction.filter``, ``noise``: about 0.7 s of a 1.3 s
  import, which a first page that filters nothing need not wait for), ``linalg`` (the
  Gauss–Newton step's LAPACK call, ``noise``: 0.15–0.3 s, mostly numpy.f2py pulled in by
  scipy's array-API layer), ``stats`` (the Sobol starts) and ``special`` (normal quantiles);
* plotly: only :mod:`hansen_core.figures`, which only the report and the dashboard import.

**numba on first use.**

Importing numba takes 0.15–0.25 s, which a first dashboard page (and ``import hansen_core``
for a CSV or a report) paid although it runs no sample loop. :func:`njit` marks a function
for compilation and returns a :class:`Deferred` stand-in; the first call of any stand-in (or
any attribute of numba's dispatcher asked of it) imports numba, makes the dispatchers of
*all* marked functions at once, and writes each dispatcher over its stand-in in every
module namespace that holds one. That last step is what lets the compiled functions call
each other: numba resolves a callee through the caller's module globals when it compiles
the caller, and must find a dispatcher there, not a Python object. Compilation itself stays
lazy per signature, as with a plain ``@njit``, and ``cache=True`` finds the same on-disk
cache (it is keyed by the function's source, which is the same).

``py_func`` is the plain function before and after, as numba's own.
"""

from __future__ import annotations

import sys
import threading
from typing import Any, Callable

__all__ = ["njit", "Deferred", "materialize"]

_MARKED: list["Deferred"] = []
_LOCK = threading.Lock()


class Deferred:
    """A function marked for ``numba.njit(**options)``, compiled on first use; made by
    :func:`njit`, which registers it (one made otherwise is never given a dispatcher)."""

    def __init__(self, py_func: Callable, options: dict[str, Any]) -> None:
        self.py_func = py_func
        self.options = options
        self.dispatcher: Any = None
        self.__name__ = py_func.__name__
        self.__qualname__ = py_func.__qualname__
        self.__module__ = py_func.__module__
        self.__doc__ = py_func.__doc__
        self.__wrapped__ = py_func

    def __call__(self, *args):
        if self.dispatcher is None:  # set only once every namespace holds the dispatchers
            materialize()
        return self.dispatcher(*args)

    def __getattr__(self, name: str) -> Any:  # numba's dispatcher API: signatures, stats, …
        if name.startswith("__") or name in ("dispatcher", "py_func", "options"):
            raise AttributeError(name)
        materialize()
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        state = "compiled on first use" if self.dispatcher is None else repr(self.dispatcher)
        return f"<Deferred njit {self.__module__}.{self.__qualname__}: {state}>"


def njit(**options: Any) -> Callable[[Callable], Deferred]:
    """``numba.njit(**options)`` on first use; see the module docstring."""
    def mark(py_func: Callable) -> Deferred:
        deferred = Deferred(py_func, options)
        with _LOCK:
            _MARKED.append(deferred)
        return deferred
    return mark


def materialize() -> None:
    """Import numba, make every marked function's dispatcher, and put each in place of its
    stand-in in the namespaces of the modules that defined marked functions (a module imported
    later is swept when its first stand-in is called). Idempotent and thread-safe; every call
    sweeps the namespaces again."""
    with _LOCK:
        import numba

        # The stand-ins learn their dispatchers last: a thread that finds one set (and calls
        # it without the lock) must find the namespaces swept, or numba, compiling it, would
        # meet a callee that is still a stand-in.
        made = {id(d): d.dispatcher or numba.njit(**d.options)(d.py_func) for d in _MARKED}
        for name in {d.__module__ for d in _MARKED}:
            space = vars(sys.modules[name]) if name in sys.modules else {}
            for key, value in list(space.items()):
                if isinstance(value, Deferred) and id(value) in made:
                    space[key] = made[id(value)]
        for deferred in _MARKED:
            deferred.dispatcher = made[id(deferred)]
