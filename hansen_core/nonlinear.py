"""Static and hysteretic nonlinearities, as plain signal functions.

The backlash (6.2)-(6.3) has memory: it takes its initial edge ``s0`` and
returns its final edge, so running a signal in two chunks equals running it
whole. It is computed by the project's one sample loop
(:func:`hansen_core.kernels.lure_loop`, open loop); dead-zone and saturation are
memoryless and vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate
from .loop import LureLoop
from .model import ModelStructure

__all__ = ["BacklashOutput", "backlash", "deadzone", "saturation", "static_nonlinearity",
           "STATIC_NONLINEARITIES"]

#: Memoryless nonlinearities, usable in a nonlinear nominal model P0 = (n/d) ∘ φ0.
STATIC_NONLINEARITIES = ("deadzone", "saturation")


@dataclass(frozen=True)
class BacklashOutput:
    """Output ``p`` of a backlash, its final edge ``s_final`` and the mode per sample
    (+1 moving up, -1 moving down, 0 stuck)."""

    p: np.ndarray
    s_final: float
    mode: np.ndarray


_OPEN = (np.zeros(1), np.ones(1))


def backlash(q, w: float, s0: float | None = None) -> BacklashOutput:
    """Backlash of width ``w`` (6.2)-(6.3).

    Moving up when ``q_t > s_{t-1}`` (then ``s_t = q_t``), moving down when
    ``q_t < s_{t-1} − w`` (then ``s_t = q_t + w``), otherwise stuck; always
    ``p_t = s_t − w/2``.

    Parameters
    ----------
    q : array_like
        Input signal.
    w : float
        Width of the dead band, ``>= 0`` (``w = 0`` is the identity).
    s0 : float, optional
        Edge before the first sample; default ``w/2`` (centred, so ``p = 0`` at rest).

    Examples
    --------
    >>> backlash([0.0, 0.2, 0.1, -0.2], 0.1).p.round(3).tolist()
    [0.0, 0.15, 0.15, -0.15]
    """
    q = _validate.signal("q", q, min_length=0)
    w = _validate.real("w", w, lo=0.0)
    structure = ModelStructure(1, 1, "backlash")
    loop = LureLoop(q, *_OPEN, structure)
    out = loop(np.array([0.0, 0.0, w]), s0=None if s0 is None else _validate.real("s0", s0))
    return BacklashOutput(out.p.copy(), out.s_final, out.mode.copy())


def deadzone(q, w: float) -> np.ndarray:
    """Dead-zone of total width ``w``: ``q − w/2`` above ``w/2``, ``q + w/2`` below ``−w/2``, else 0."""
    q = _validate.signal("q", q, min_length=0)
    half = 0.5 * _validate.real("w", w, lo=0.0)
    return np.where(q > half, q - half, np.where(q < -half, q + half, 0.0))


def saturation(q, c: float) -> np.ndarray:
    """Saturation at level ``c > 0``: ``clip(q, −c, c)``."""
    q = _validate.signal("q", q, min_length=0)
    return np.clip(q, -(c := _validate.real("c", c, lo=0.0, lo_open=True)), c)


def static_nonlinearity(kind: str, par: float, q) -> tuple[np.ndarray, np.ndarray]:
    """``φ0(q)`` and its derivative ``φ0'(q)`` for a dead-zone (width) or saturation (level).

    The derivative is the linearization ΔX of (5.5) for a static φ0: 1 where the output
    follows the input, 0 in the dead band or in saturation (taken as 0 on the corners).
    """
    _validate.choice("nominal nonlinearity", kind, STATIC_NONLINEARITIES)
    q = np.asarray(q, dtype=float)
    if kind == "deadzone":
        return deadzone(q, par), (np.abs(q) > 0.5 * par).astype(float)
    return saturation(q, par), (np.abs(q) < par).astype(float)
