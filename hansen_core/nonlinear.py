"""The nonlinearities φ of the model family: one record each, in one registry.

Each nonlinearity is one :class:`NonlinearityKind` in :data:`NONLINEARITY`: its name, the
integer code the compiled functions take, the names, bounds, defaults and labels of its
parameters, whether it is static (memoryless: usable in a nominal model P0 = (n/d) ∘ φ0)
or has a state (how many floats, and how that state starts), and its two small compiled
functions: *step* (one sample of φ) and *derivative* (its sensitivity with respect to the
input and to its own parameters). Everything else — the plant, the model structure, the
nominal model, the CLI's and the dashboard's choices, the diagnostics' messages — looks
the record up by name.

The sample loop of :mod:`hansen_core.kernels` and the numpy paths below (:func:`backlash`,
:func:`deadzone`, :func:`saturation`, :func:`static_nonlinearity`) call the compiled
dispatchers :func:`step`, :func:`static_step`, :func:`slope` and :func:`derivative`, which
branch on the code to the kinds' own functions. numba cannot call a Python record, so the
dispatchers are *generated* from the registry when this module is imported
(:func:`_dispatch_source`; the text is :data:`DISPATCH_SOURCE`): every path computes the very
same values, slopes and modes, also exactly at the breakpoints.

Adding a nonlinearity
---------------------
Write its step and derivative in this module, decorated like the others, and add one
:class:`NonlinearityKind` to :data:`KINDS` with a new code. Nothing else: the dispatchers,
:data:`NONLINEARITIES` (the CLI's ``--*-nonlinearity`` choices), :class:`ModelStructure`'s
parameters, bounds and θ0, the dashboard's choices and labels follow. The two signatures:

* static (``state_size = 0``): ``step(par, q) -> (p, mode)`` and
  ``derivative(par, q, mode, dq, k) -> dp``;
* with a state: ``step(par, state, q) -> (p, mode)``, which updates ``state`` (a float
  array of ``state_size``) in place, and ``derivative(par, state, q, mode, dq, dstate, j, k,
  paper) -> dp``, which updates row ``j`` of ``dstate`` (``∂state/∂θ_j``) in place; it is
  called after ``step`` of the same sample, so ``state`` is the new one.

``par`` is the tuple of the kind's parameters (padded with zeros to :data:`MAX_PARAMETERS`
floats, one type for every kind: a tuple stays in registers, where an array handed to the
inlined functions cost a factor of eight; measured), ``q`` the input sample, ``mode``
what ``step`` returned for the sample (+1 moving up / above a band, −1 moving down /
below, 0 stuck / inside; the sample loop stores it), ``dq = ∂q/∂θ_j`` and ``k`` the index
in ``par`` of θ_j (−1 when θ_j belongs to the linear part; with ``dq = 1`` and ``k = −1``
the derivative is the slope ``∂p/∂q``). ``paper`` asks for the paper's memoryless
approximation (6.11) where the kind has one. Write them with one exit and selects rather
than early returns (inlined into the sample loop, that compiles to selects; measured).

numba's on-disk cache of a compiled function is keyed on its own file only: after editing
this module, the cached sample loop of :mod:`hansen_core.kernels` still holds the old
dispatch. Touch ``kernels.py`` (or clear ``__pycache__``/``NUMBA_CACHE_DIR``) once.

The kinds
---------
Backlash of width ``w`` (6.2)-(6.3), with the edge ``s`` as its state: moving up when
``q_t > s_{t-1}`` (then ``s_t = q_t``), moving down when ``q_t < s_{t-1} − w`` (then
``s_t = q_t + w``), otherwise stuck; always ``p_t = s_t − w/2``. On the boundaries
(``q_t = s_{t-1}`` or ``q_t = s_{t-1} − w``) it counts as stuck, which gives the same
output either way. Its state starts centred, ``s_0 = w/2`` (so ``p_0 = 0``).

Dead-zone of total width ``w``: ``q − w/2`` above ``w/2``, ``q + w/2`` below ``−w/2``,
else 0 (at ``|q| = w/2`` inside: output 0, slope 0).

Saturation at level ``c > 0``: ``clip(q, −c, c)`` (at ``|q| = c`` inside: slope 1).

None: the identity (a linear model).
"""

from __future__ import annotations

import linecache
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from ._jit import njit

from . import _validate
from .errors import HansenError

__all__ = ["NonlinearityKind", "KINDS", "NONLINEARITY", "NL_NONE", "NL_BACKLASH", "NL_DEADZONE",
           "NL_SATURATION", "NL_CODE", "NONLINEARITIES", "NL_PARAMETER", "STATIC_NONLINEARITIES",
           "NONLINEARITY_LABEL", "MAX_PARAMETERS", "parameter_tuple", "step", "static_step", "slope",
           "derivative", "BacklashOutput", "backlash", "deadzone", "saturation", "static_nonlinearity"]

NL_NONE, NL_BACKLASH, NL_DEADZONE, NL_SATURATION = 0, 1, 2, 3


# --- the kinds' compiled functions (signatures: the module docstring) --------------------

@njit(cache=True, nogil=True, inline="always")
def identity_step(par, q):  # pragma: no cover - compiled; its py_func is tested
    """No nonlinearity: ``p = q``, always "moving"."""
    return q, 1


@njit(cache=True, nogil=True, inline="always")
def identity_derivative(par, q, mode, dq, k):  # pragma: no cover - compiled; its py_func is tested
    """``∂p = ∂q``."""
    return dq


@njit(cache=True, nogil=True, inline="always")
def backlash_step(par, state, q):  # pragma: no cover - compiled; its py_func is tested
    """(6.2)-(6.3) with the edge ``s = state[0]``; ``p = s − w/2`` in every branch, so stuck
    repeats the last output exactly."""
    w = par[0]
    s = state[0]
    m = 0
    if q > s:
        s = q
        m = 1
    elif q < s - w:
        s = q + w
        m = -1
    state[0] = s
    return s - 0.5 * w, m


@njit(cache=True, nogil=True, inline="always")
def backlash_derivative(par, state, q, mode, dq, dstate, j, k, paper):  # pragma: no cover - compiled
    """Moving up ``∂s = ∂q``, moving down ``∂s = ∂q + e``, stuck ``∂s = ∂s_{t-1}`` (exact);
    ``∂p = ∂s − e/2``, with ``e = ∂w/∂θ_j``. With ``paper`` the stuck derivative is the
    paper's memoryless (6.11): ``∂p = 0`` there, which for ``e = 1`` gives its −0.5 / 0.5 / 0."""
    # Selects, not jumps: this runs once per parameter and sample in the loop, where
    # branches that return early cost a factor of four (measured).
    e = 1.0 if k == 0 else 0.0
    ds = dstate[j, 0]
    ds = dq if mode == 1 else ds
    ds = dq + e if mode == -1 else ds
    dstate[j, 0] = ds
    return 0.0 if (paper and mode == 0) else ds - 0.5 * e


@njit(cache=True, nogil=True, inline="always")
def deadzone_step(par, q):  # pragma: no cover - compiled; its py_func is tested
    """Dead-zone of total width ``w = par[0]``."""
    half = 0.5 * par[0]
    m = 1 if q > half else (-1 if q < -half else 0)
    return (q - half if m == 1 else (q + half if m == -1 else 0.0)), m


@njit(cache=True, nogil=True, inline="always")
def deadzone_derivative(par, q, mode, dq, k):  # pragma: no cover - compiled; its py_func is tested
    """``∂p = ∂q ∓ e/2`` outside the band, 0 inside."""
    e = 1.0 if k == 0 else 0.0
    moving = 0.0 if mode == 0 else 1.0
    return moving * (dq - 0.5 * mode * e)


@njit(cache=True, nogil=True, inline="always")
def saturation_step(par, q):  # pragma: no cover - compiled; its py_func is tested
    """Saturation at level ``c = par[0]``."""
    c = par[0]
    m = 1 if q > c else (-1 if q < -c else 0)
    return (c if m == 1 else (-c if m == -1 else q)), m


@njit(cache=True, nogil=True, inline="always")
def saturation_derivative(par, q, mode, dq, k):  # pragma: no cover - compiled; its py_func is tested
    """``∂p = ∂q`` inside, ``±e`` outside."""
    e = 1.0 if k == 0 else 0.0
    return dq if mode == 0 else mode * e


# --- the record and the registry -------------------------------------------------------

def _no_state(par: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(0), np.zeros((par.size, 0))


def _backlash_start(par: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centred: ``s_0 = w/2``, so ``p_0 = 0``; ``∂s_0/∂w = 1/2``."""
    return np.array([0.5 * float(par[0])]), np.array([[0.5]])


@dataclass(frozen=True)
class NonlinearityKind:
    """One nonlinearity φ: everything the library, the CLI and the dashboard need to know.

    Attributes
    ----------
    name : str
        Its name in settings, files and the CLI (``"backlash"``).
    code : int
        The integer the compiled functions branch on (unique).
    label : str
        For people (``"dead-zone"``).
    parameters : tuple of str
        The names of its parameters in θ, in order (may be empty or several).
    parameter_labels : tuple of str
        What each parameter is, for people (``"backlash width"``).
    lower : tuple of float
        Each parameter's lower bound; ``lower_open`` says which are strict (``c > 0``).
    default : tuple of float
        Each parameter's initial value in θ[0] when none is given.
    example : tuple of float
        Each parameter's value in a simulated plant when none is given (CLI, dashboard).
    state_size : int
        Floats of state (0: static, memoryless: usable in a nominal model P0 = (n/d) ∘ φ0).
    initial_state : callable
        ``par -> (state_0, ∂state_0/∂par)``, shapes ``(state_size,)`` and
        ``(len(parameters), state_size)``: how the state starts when none is given.
    step, derivative : compiled functions
        One sample of φ and its sensitivity (signatures: the module docstring).
    breakpoints : callable or None
        ``par -> inputs`` where a static φ changes piece (for tests and figures).
    holds : bool
        Whether it has a mode in which its output is held (a stuck backlash): the loop is
        open while it is, which :mod:`hansen_core.diagnostics` checks.
    unidentified, unbounded : str
        Why its parameter is not identifiable / not bounded from above by the data, with
        what to try; ``{label}`` (the estimate's name) and ``{value}`` are filled in.
    """

    name: str
    code: int
    label: str
    parameters: tuple[str, ...]
    parameter_labels: tuple[str, ...]
    lower: tuple[float, ...]
    lower_open: tuple[bool, ...]
    default: tuple[float, ...]
    example: tuple[float, ...]
    step: Any = field(repr=False)
    derivative: Any = field(repr=False)
    state_size: int = 0
    initial_state: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] = field(default=_no_state,
                                                                               repr=False)
    breakpoints: Callable[[np.ndarray], tuple[float, ...]] | None = field(default=None, repr=False)
    holds: bool = False
    unidentified: str = ("its parameter {label} = {value:.4g} does not change the model's output; "
                         "start from another {label}")
    unbounded: str = ("the data do not bound {label} from above: every {label} above {value:.4g} fits "
                      "as well; excite the loop more, or hold it fixed")

    def __post_init__(self) -> None:
        n = len(self.parameters)
        sizes = {len(self.parameter_labels), len(self.lower), len(self.lower_open), len(self.default),
                 len(self.example)}
        if sizes != {n}:
            raise ValueError(f"nonlinearity {self.name!r}: every per-parameter tuple needs {n} entries")

    @property
    def static(self) -> bool:
        """Memoryless (no state): usable as the nominal model's φ0."""
        return self.state_size == 0

    @property
    def projection_lower(self) -> np.ndarray:
        """The lower bounds a Gauss–Newton step is projected onto (a strict bound nudged in)."""
        return np.array([lo + 1e-12 if strict else lo for lo, strict in zip(self.lower, self.lower_open)])

    def check(self, par: Any, label: str = "") -> np.ndarray:
        """The parameters (a number, or a sequence for several) as a float array, validated:
        finite and within the bounds; a message names ``label`` + the parameter, e.g.
        "`theta0.c` must be > 0, got 0"."""
        values = list(par) if np.ndim(par) else [par]
        if len(values) != len(self.parameters):
            raise HansenError(f"`{label.rstrip('.') or self.name}` must have {len(self.parameters)} "
                              f"value(s) ({', '.join(self.parameters) or 'none'}) for a {self.label}, "
                              f"got {len(values)}")
        return np.array([_validate.real(label + name, v, lo=lo, lo_open=strict)
                         for name, v, lo, strict in zip(self.parameters, values, self.lower,
                                                        self.lower_open)], dtype=float)

    def infeasibility(self, par: np.ndarray) -> str | None:
        """Why ``par`` is outside the parameter box (None if inside)."""
        for name, label, v, lo, strict in zip(self.parameters, self.parameter_labels, par, self.lower,
                                              self.lower_open):
            if strict and not v > lo:
                return f"{label} {name} must be > {lo:g}"
            if not v >= lo:
                return f"{name} must be >= {lo:g}"
        return None


#: Every nonlinearity, in the order the CLI and the dashboard offer them.
KINDS = (
    NonlinearityKind(
        "backlash", NL_BACKLASH, "backlash", ("w",), ("backlash width",), (0.0,), (False,), (0.0,), (0.1,),
        backlash_step, backlash_derivative, state_size=1, initial_state=_backlash_start, holds=True,
        unidentified=("the model's backlash never moves: {label} = {value:.4g} is wider than the "
                      "excitation; start from a smaller {label}"),
        unbounded=("the data do not bound {label} from above: a wider backlash than {label} = {value:.4g} "
                   "fits as well — the excitation does not move the plant's backlash enough to tell; "
                   "excite the loop more, or hold it fixed")),
    NonlinearityKind(
        "deadzone", NL_DEADZONE, "dead-zone", ("w",), ("dead-zone width",), (0.0,), (False,), (0.0,), (0.1,),
        deadzone_step, deadzone_derivative, breakpoints=lambda par: (0.5 * par[0], -0.5 * par[0]),
        unidentified=("the model's dead-zone passes nothing: {label} = {value:.4g} is wider than its "
                      "input; start from a smaller {label}"),
        unbounded=("the data do not bound {label} from above: a wider dead band than {label} = {value:.4g} "
                   "fits as well; excite the loop more, or hold it fixed")),
    NonlinearityKind(
        "saturation", NL_SATURATION, "saturation", ("c",), ("saturation level",), (0.0,), (True,), (1.0,),
        (0.1,), saturation_step, saturation_derivative, breakpoints=lambda par: (par[0], -par[0]),
        unidentified=("the model never saturates: {label} = {value:.4g} is above its input, so the data "
                      "say nothing about the level; start from a smaller {label} or hold it fixed"),
        unbounded=("the data do not bound {label} from above: no sample of the model's input reaches the "
                   "saturation beyond {label} = {value:.4g}, so every larger level fits as well — the "
                   "plant's saturation may never be reached; excite the loop more, or hold it fixed")),
    NonlinearityKind(
        "none", NL_NONE, "none (linear)", (), (), (), (), (), (), identity_step, identity_derivative,
        breakpoints=lambda par: ()),
)

#: The registry: name → record.
NONLINEARITY: dict[str, NonlinearityKind] = {k.name: k for k in KINDS}
if len({k.code for k in KINDS}) != len(KINDS) or len(NONLINEARITY) != len(KINDS):
    raise RuntimeError("every nonlinearity needs a name and a code of its own")

# The old tables, derived from the registry (exported, used by callers and tests).
NONLINEARITIES = tuple(NONLINEARITY)
#: The integer code of each nonlinearity, as the compiled functions take it.
NL_CODE = {k.name: k.code for k in KINDS}
#: The name of each nonlinearity's (first) parameter in θ (None: no parameter).
NL_PARAMETER = {k.name: (k.parameters[0] if k.parameters else None) for k in KINDS}
#: Memoryless nonlinearities with a parameter, usable in a nonlinear nominal model P0 = (n/d) ∘ φ0.
STATIC_NONLINEARITIES = tuple(k.name for k in KINDS if k.static and k.parameters)
#: The label of each nonlinearity for people.
NONLINEARITY_LABEL = {k.name: k.label for k in KINDS}
#: Length of the parameter tuple the compiled functions take (the most any kind has).
MAX_PARAMETERS = max([1] + [len(k.parameters) for k in KINDS])


def parameter_tuple(par: Any) -> tuple[float, ...]:
    """A kind's parameters as the compiled functions take them: a tuple of floats padded with
    zeros to :data:`MAX_PARAMETERS`."""
    values = np.atleast_1d(np.asarray(par, dtype=float)).ravel().tolist()
    return tuple(values) + (0.0,) * (MAX_PARAMETERS - len(values))


# --- the dispatchers, generated from the registry --------------------------------------

def _dispatch_source(kinds: tuple[NonlinearityKind, ...]) -> str:
    """The source of :func:`step`, :func:`static_step`, :func:`slope` and :func:`derivative`:
    one branch per kind (by code, the identity first: it is the nominal φ0 of a linear P0,
    run several times per sample, and written out rather than called, which the plain-Python
    kernel of :func:`hansen_core.kernels.uncompiled` notices), one exit, so that inlined they
    compile to selects."""
    ordered = sorted(kinds, key=lambda k: k.code)
    deco = '@njit(nogil=True, inline="always")\n'

    def chain(head: str, init: str, out: str, call: Callable[[NonlinearityKind], str | None]) -> str:
        body, first = [f"    {init}"], True
        for k in ordered:
            line = "pass  # the identity: the default above" if k.step is identity_step else call(k)
            if line is None:
                continue
            body += [f"    {'if' if first else 'elif'} kind == {k.code}:  # {k.name}", f"        {line}"]
            first = False
        return deco + head + "\n".join(body) + f"\n    return {out}\n\n\n"

    def fn(f: Any) -> str:
        name = f.__name__
        if globals().get(name) is not f:
            raise RuntimeError(f"{name} must be defined in {__name__} (the dispatchers call it by name)")
        return name

    return (
        chain('def step(kind, par, state, q):\n    """One sample of φ ``kind``: ``(p, mode)``; '
              'updates ``state``."""\n', "p, m = q, 1", "p, m",
              lambda k: (f"p, m = {fn(k.step)}(par, q)" if k.static
                         else f"p, m = {fn(k.step)}(par, state, q)"))
        + chain('def static_step(kind, par, q):\n    """One sample of a static φ ``kind``: '
                '``(p, mode)``."""\n', "p, m = q, 1", "p, m",
                lambda k: f"p, m = {fn(k.step)}(par, q)" if k.static else None)
        + chain('def slope(kind, par, q, mode):\n    """``∂p/∂q`` of a static φ ``kind`` at ``q`` in '
                '``mode``: the linearization ΔX of (5.5)."""\n', "d = 1.0", "d",
                lambda k: f"d = {fn(k.derivative)}(par, q, mode, 1.0, -1)" if k.static else None)
        + chain('def derivative(kind, par, state, q, mode, dq, dstate, j, k, paper):\n    """The '
                'sensitivity ``∂p`` of one sample to θ_j (``k``: its index in ``par``, −1 for none); '
                'updates row ``j`` of ``dstate``."""\n', "dp = dq", "dp",
                lambda k: (f"dp = {fn(k.derivative)}(par, q, mode, dq, k)" if k.static else
                           f"dp = {fn(k.derivative)}(par, state, q, mode, dq, dstate, j, k, paper)")))


#: The generated dispatchers' source (what :func:`step` and the others are).
DISPATCH_SOURCE = _dispatch_source(KINDS)
_GENERATED = f"<{__name__} dispatchers>"
linecache.cache[_GENERATED] = (len(DISPATCH_SOURCE), None, DISPATCH_SOURCE.splitlines(True), _GENERATED)
_made: dict[str, Any] = {}
exec(compile(DISPATCH_SOURCE, _GENERATED, "exec"), globals(), _made)  # their globals: this module's
step, static_step, slope, derivative = (_made[n] for n in ("step", "static_step", "slope", "derivative"))
#: The compiled functions of this module by name (what :func:`hansen_core.kernels.uncompiled` swaps).
COMPILED = ("step", "static_step", "slope", "derivative", "_run") + tuple(
    f.__name__ for k in KINDS for f in (k.step, k.derivative))


@njit(cache=True, nogil=True)
def _run(kind, par, state, q, p, dp, mode):  # pragma: no cover - compiled; its py_func is tested
    """φ over a whole signal, open loop: ``p``, the slope ``∂p/∂q`` (input moved alone, the
    state's past held) and the mode per sample; ``state`` is updated to the final state."""
    dstate = np.zeros((1, state.shape[0]))
    for t in range(q.shape[0]):
        pt, mt = step(kind, par, state, q[t])
        p[t] = pt
        dstate[0, :] = 0.0
        dp[t] = derivative(kind, par, state, q[t], mt, 1.0, dstate, 0, -1, False)
        mode[t] = mt


def _apply(kind: int, par: Any, state0: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray, np.ndarray]:
    """``(p, slope, mode, final state)`` of φ ``kind`` over ``q`` from ``state0``."""
    q = np.ascontiguousarray(q, dtype=float)
    p, dp, mode = np.empty(q.size), np.empty(q.size), np.empty(q.size, np.int8)
    state = np.array(state0, dtype=float).ravel()  # a copy: the run updates it
    _run(kind, parameter_tuple(par), state, q, p, dp, mode)
    return p, dp, mode, state


@dataclass(frozen=True)
class BacklashOutput:
    """Output ``p`` of a backlash, its final edge ``s_final`` and the mode per sample
    (+1 moving up, -1 moving down, 0 stuck)."""

    p: np.ndarray
    s_final: float
    mode: np.ndarray


def backlash(q, w: float, s0: float | None = None) -> BacklashOutput:
    """Backlash of width ``w`` (6.2)-(6.3), see the module docstring.

    Parameters
    ----------
    q : array_like
        Input signal.
    w : float
        Width of the dead band, ``>= 0`` (``w = 0`` is the identity).
    s0 : float, optional
        Edge before the first sample; default ``w/2`` (centred, so ``p = 0`` at rest).
        The final edge is returned, so running a signal in two chunks equals running it whole.

    Examples
    --------
    >>> backlash([0.0, 0.2, 0.1, -0.2], 0.1).p.round(3).tolist()
    [0.0, 0.15, 0.15, -0.15]
    """
    q = _validate.signal("q", q, min_length=0)
    w = _validate.real("w", w, lo=0.0)
    s_init = 0.5 * w if s0 is None else _validate.real("s0", s0)
    p, _, mode, state = _apply(NL_BACKLASH, w, [s_init], q)
    return BacklashOutput(p, float(state[0]), mode)


def deadzone(q, w: float) -> np.ndarray:
    """Dead-zone of total width ``w``: ``q − w/2`` above ``w/2``, ``q + w/2`` below ``−w/2``, else 0."""
    q = _validate.signal("q", q, min_length=0)
    return _apply(NL_DEADZONE, _validate.real("w", w, lo=0.0), (), q)[0]


def saturation(q, c: float) -> np.ndarray:
    """Saturation at level ``c > 0``: ``clip(q, −c, c)``."""
    q = _validate.signal("q", q, min_length=0)
    return _apply(NL_SATURATION, _validate.real("c", c, lo=0.0, lo_open=True), (), q)[0]


def static_nonlinearity(kind: str, par: Any, q) -> tuple[np.ndarray, np.ndarray]:
    """``φ0(q)`` and its derivative ``φ0'(q)`` for a static nonlinearity (one of
    :data:`STATIC_NONLINEARITIES`, e.g. a dead-zone of width ``par`` or a saturation at level
    ``par``; ``par`` a number, or a sequence for a kind with several parameters).

    The derivative is the linearization ΔX of (5.5) for a static φ0 (:func:`slope`): 1
    where the output follows the input, 0 in the dead band or in saturation.
    """
    _validate.choice("nominal nonlinearity", kind, STATIC_NONLINEARITIES)
    p, dp, _, _ = _apply(NL_CODE[kind], par, (), np.asarray(q, dtype=float).ravel())
    shape = np.shape(q)
    return p.reshape(shape), dp.reshape(shape)
