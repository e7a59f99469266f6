"""The nonlinearities φ of the model family, each defined once.

Each nonlinearity is one small compiled *step* function (one sample of φ) and one
*derivative* function (its sensitivity with respect to the input and to its own
parameter). The sample loop of :mod:`hansen_core.kernels` inlines them, and the numpy
paths below (:func:`backlash`, :func:`deadzone`, :func:`saturation`,
:func:`static_nonlinearity`) run them over arrays, so every path computes the very same
values, slopes and modes, also exactly at the breakpoints.

Backlash of width ``w`` (6.2)-(6.3), with the edge ``s`` as its memory: moving up when
``q_t > s_{t-1}`` (then ``s_t = q_t``), moving down when ``q_t < s_{t-1} − w`` (then
``s_t = q_t + w``), otherwise stuck; always ``p_t = s_t − w/2``. On the boundaries
(``q_t = s_{t-1}`` or ``q_t = s_{t-1} − w``) it counts as stuck, which gives the same
output either way.

Dead-zone of total width ``w``: ``q − w/2`` above ``w/2``, ``q + w/2`` below ``−w/2``,
else 0 (at ``|q| = w/2`` inside: output 0, slope 0).

Saturation at level ``c > 0``: ``clip(q, −c, c)`` (at ``|q| = c`` inside: slope 1).

The mode of a sample is +1 (moving up / above the band), −1 (moving down / below), 0
(stuck / inside the band). The slope ``∂p/∂q`` is a function of the mode only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ._jit import njit

from . import _validate

__all__ = ["NL_NONE", "NL_BACKLASH", "NL_DEADZONE", "NL_SATURATION", "NL_CODE", "NONLINEARITIES",
           "NL_PARAMETER", "STATIC_NONLINEARITIES", "step", "slope", "derivative",
           "BacklashOutput", "backlash", "deadzone", "saturation", "static_nonlinearity"]

NL_NONE, NL_BACKLASH, NL_DEADZONE, NL_SATURATION = 0, 1, 2, 3
NONLINEARITIES = ("backlash", "deadzone", "saturation", "none")
#: The integer code of each nonlinearity, as the compiled functions take it.
NL_CODE = {"none": NL_NONE, "backlash": NL_BACKLASH, "deadzone": NL_DEADZONE,
           "saturation": NL_SATURATION}
#: The name of each nonlinearity's parameter in θ (None: no parameter).
NL_PARAMETER = {"backlash": "w", "deadzone": "w", "saturation": "c", "none": None}
#: Memoryless nonlinearities, usable in a nonlinear nominal model P0 = (n/d) ∘ φ0.
STATIC_NONLINEARITIES = ("deadzone", "saturation")


@njit(cache=True, nogil=True, inline="always")
def step(kind, par, s, q):  # pragma: no cover - compiled; its py_func is tested
    """One sample of φ: ``(p, s_new, mode)`` for input ``q`` and memory ``s``.

    ``s`` is the backlash edge ``s_{t-1}`` (ignored, and returned unchanged, by the
    memoryless kinds). ``kind`` is one of the ``NL_*`` codes, ``par`` the width or level.
    """
    # One exit, no early returns: in the sample loop this compiles to selects (measured).
    m = 0
    p = q
    if kind == NL_NONE:  # first: the nominal φ0 of a linear P0, run several times per sample
        m = 1
    elif kind == NL_BACKLASH:  # (6.2)-(6.3); p = s − w/2 in every branch, so stuck repeats exactly
        if q > s:
            s = q
            m = 1
        elif q < s - par:
            s = q + par
            m = -1
        p = s - 0.5 * par
    elif kind == NL_DEADZONE:
        half = 0.5 * par
        m = 1 if q > half else (-1 if q < -half else 0)
        p = q - half if m == 1 else (q + half if m == -1 else 0.0)
    elif kind == NL_SATURATION:
        m = 1 if q > par else (-1 if q < -par else 0)
        p = par if m == 1 else (-par if m == -1 else q)
    return p, s, m


@njit(cache=True, nogil=True, inline="always")
def slope(kind, mode):  # pragma: no cover - compiled; its py_func is tested
    """``∂p/∂q`` of a sample in ``mode``: the linearization ΔX of (5.5) for a static φ.

    1 where the output follows the input (backlash and dead-zone moving, saturation inside),
    0 where it does not (stuck, in the dead band, saturated).
    """
    if kind == NL_NONE:
        return 1.0
    if kind == NL_SATURATION:
        return 1.0 if mode == 0 else 0.0
    return 0.0 if mode == 0 else 1.0  # backlash, dead-zone


@njit(cache=True, nogil=True, inline="always")
def derivative(kind, mode, dq, ds, e, paper):  # pragma: no cover - compiled; its py_func is tested
    """The sensitivity of one sample: ``(dp, ds_new)`` from the input's ``dq``.

    ``ds`` is the edge's derivative ``∂s_{t-1}`` and ``e`` is 1 for the derivative with
    respect to φ's own parameter (w or c), 0 otherwise. Backlash: moving up ``∂s = ∂q``,
    moving down ``∂s = ∂q + e``, stuck ``∂s = ∂s_{t-1}`` (exact); ``∂p = ∂s − e/2``. With
    ``paper`` the stuck derivative is the paper's memoryless (6.11): ``∂p = 0`` there,
    which for ``e = 1`` gives its −0.5 / 0.5 / 0. Dead-zone: ``∂p = ∂q ∓ e/2`` outside, 0
    inside; saturation: ``∂p = ∂q`` inside, ``±e`` outside.
    """
    # Written as selects, not jumps: this runs once per parameter and sample in the loop,
    # where branches that return early cost a factor of four (measured).
    moving = 0.0 if mode == 0 else 1.0
    if kind == NL_BACKLASH:
        ds = dq if mode == 1 else ds
        ds = dq + e if mode == -1 else ds
        dp = 0.0 if (paper and mode == 0) else ds - 0.5 * e
    elif kind == NL_DEADZONE:
        dp = moving * (dq - 0.5 * mode * e)
    elif kind == NL_SATURATION:
        dp = dq if mode == 0 else mode * e
    else:
        dp = dq
    return dp, ds


@njit(cache=True, nogil=True)
def _run(kind, par, s0, q, p, dp, mode):  # pragma: no cover - compiled; its py_func is tested
    """φ over a whole signal, open loop: ``p``, the slope ``∂p/∂q`` and the mode per sample.
    Returns the final edge."""
    s = s0
    for t in range(q.shape[0]):
        pt, s, mt = step(kind, par, s, q[t])
        p[t] = pt
        dp[t] = slope(kind, mt)
        mode[t] = mt
    return s


def _apply(kind: int, par: float, s0: float, q: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray, float]:
    q = np.ascontiguousarray(q, dtype=float)
    p, dp, mode = np.empty(q.size), np.empty(q.size), np.empty(q.size, np.int8)
    s = _run(kind, float(par), float(s0), q, p, dp, mode)
    return p, dp, mode, float(s)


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
    p, _, mode, s_final = _apply(NL_BACKLASH, w, s_init, q)
    return BacklashOutput(p, s_final, mode)


def deadzone(q, w: float) -> np.ndarray:
    """Dead-zone of total width ``w``: ``q − w/2`` above ``w/2``, ``q + w/2`` below ``−w/2``, else 0."""
    q = _validate.signal("q", q, min_length=0)
    return _apply(NL_DEADZONE, _validate.real("w", w, lo=0.0), 0.0, q)[0]


def saturation(q, c: float) -> np.ndarray:
    """Saturation at level ``c > 0``: ``clip(q, −c, c)``."""
    q = _validate.signal("q", q, min_length=0)
    return _apply(NL_SATURATION, _validate.real("c", c, lo=0.0, lo_open=True), 0.0, q)[0]


def static_nonlinearity(kind: str, par: float, q) -> tuple[np.ndarray, np.ndarray]:
    """``φ0(q)`` and its derivative ``φ0'(q)`` for a dead-zone (width) or saturation (level).

    The derivative is the linearization ΔX of (5.5) for a static φ0 (:func:`slope`): 1
    where the output follows the input, 0 in the dead band or in saturation.
    """
    _validate.choice("nominal nonlinearity", kind, STATIC_NONLINEARITIES)
    p, dp, _, _ = _apply(NL_CODE[kind], float(par), 0.0, np.asarray(q, dtype=float).ravel())
    shape = np.shape(q)
    return p.reshape(shape), dp.reshape(shape)
