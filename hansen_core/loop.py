"""A thin, allocation-aware wrapper around the compiled Lur'e loop kernel.

One :class:`LureLoop` is built per (input signal, loop controller, model
structure); calling it with a θ runs :func:`hansen_core.kernels.lure_loop` into
work arrays that are allocated once and reused on every call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .model import ModelStructure

__all__ = ["LureLoop", "LoopOutput", "GRADIENTS"]

GRADIENTS = ("exact", "paper")
_GRAD_CODE = {"exact": kernels.GRAD_EXACT, "paper": kernels.GRAD_PAPER}


@dataclass(frozen=True)
class LoopOutput:
    """Signals of one run. Arrays are views of the loop's work arrays: copy to keep them.

    Attributes
    ----------
    z : loop signal (plant/model input), ``p`` : nonlinearity output, ``y`` : linear output.
    dz, dy : (n_theta, N) sensitivities (one row per parameter), or None when not requested.
    mode : int8 array, +1/-1 moving up/down (or outside a dead band), 0 stuck/inside.
    diverged_at : first sample where the loop blew up, or None.
    s_final : backlash edge after the last sample.
    """

    z: np.ndarray
    p: np.ndarray
    y: np.ndarray
    dz: np.ndarray | None
    dy: np.ndarray | None
    mode: np.ndarray
    diverged_at: int | None
    s_final: float


class LureLoop:
    """``y = B/A p``, ``d z = x − c y``, ``p = φ(z)`` over a fixed input ``x``.

    Parameters
    ----------
    x : (N,) array
        Exogenous input (already filtered).
    c, d : arrays
        Aligned loop controller polynomials (``c = 0``, ``d = 1``: open loop).
    structure : ModelStructure
    gradient : {"exact", "paper"}
    """

    def __init__(self, x: np.ndarray, c: np.ndarray, d: np.ndarray, structure: ModelStructure,
                 gradient: str = "exact") -> None:
        self.x = np.ascontiguousarray(x, dtype=float)
        self.c = np.ascontiguousarray(c, dtype=float)
        self.d = np.ascontiguousarray(d, dtype=float)
        self.structure = structure
        self.grad_code = _GRAD_CODE[gradient]
        n = self.x.size
        self.limit = 1e10 * (float(np.max(np.abs(self.x))) + 1.0) if n else 1.0
        self._z = np.empty(n)
        self._p = np.empty(n)
        self._y = np.empty(n)
        self._mode = np.empty(n, np.int8)
        self._sens: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._nosens = np.empty((0, n))

    def _sensitivity_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._sens is None:
            shape = (self.structure.n_params, self.x.size)
            self._sens = (np.empty(shape), np.empty(shape), np.empty(shape))
        return self._sens

    def __call__(self, theta: np.ndarray, jacobian: bool = False,
                 s0: float | None = None) -> LoopOutput:
        theta = np.asarray(theta, dtype=float)
        st = self.structure
        a, b, par = st.split(theta)
        s_init, ds0 = st.initial_edge(theta)
        if s0 is not None:
            s_init = float(s0)
        if jacobian:
            dz, dp, dy = self._sensitivity_arrays()
        else:
            dz = dp = dy = self._nosens
            ds0 = ds0[:0]
        status, s_final = kernels.lure_loop(
            self.x, a, b, self.c, self.d, st.nl_code, par, s_init, ds0, self.grad_code,
            self.limit, self._z, self._p, self._y, dz, dp, dy, self._mode)
        return LoopOutput(self._z, self._p, self._y, dz if jacobian else None,
                          dy if jacobian else None, self._mode,
                          None if status == kernels.OK else int(status), float(s_final))
