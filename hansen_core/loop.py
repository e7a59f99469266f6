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
    Z, Y : the blocks ``[z; dz]`` and ``[y; dy]`` (one row each without sensitivities).
    """

    z: np.ndarray
    p: np.ndarray
    y: np.ndarray
    dz: np.ndarray | None
    dy: np.ndarray | None
    mode: np.ndarray
    diverged_at: int | None
    s_final: float
    Z: np.ndarray | None = None
    Y: np.ndarray | None = None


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
        # y and its sensitivities share one block (row 0 = y, rows 1.. = ∂y/∂θ), z likewise,
        # so that the filters after the loop treat a signal and its gradient in one pass.
        self._Z = np.empty((1, n))
        self._Y = np.empty((1, n))
        self._p = np.empty(n)
        self._mode = np.empty(n, np.int8)
        self._dp: np.ndarray | None = None
        self._nosens = np.empty((0, n))

    def _blocks(self, jacobian: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = 1 + self.structure.n_params if jacobian else 1
        if self._Z.shape[0] < rows:
            n = self.x.size
            self._Z, self._Y = np.empty((rows, n)), np.empty((rows, n))
            self._dp = np.empty((rows - 1, n))
        return self._Z[:rows], self._Y[:rows], (self._dp if jacobian else self._nosens)

    def __call__(self, theta: np.ndarray, jacobian: bool = False,
                 s0: float | None = None) -> LoopOutput:
        theta = np.asarray(theta, dtype=float)
        st = self.structure
        a, b, par = st.split(theta)
        s_init, ds0 = st.initial_edge(theta)
        if s0 is not None:
            s_init = float(s0)
        Z, Y, dp = self._blocks(jacobian)
        if not jacobian:
            ds0 = ds0[:0]
        z, y, dz, dy = Z[0], Y[0], Z[1:], Y[1:]
        status, s_final = kernels.lure_loop(
            self.x, a, b, self.c, self.d, st.nl_code, par, s_init, ds0, self.grad_code,
            self.limit, z, self._p, y, dz, dp, dy, self._mode)
        return LoopOutput(z, self._p, y, dz if jacobian else None, dy if jacobian else None,
                          self._mode, None if status == kernels.OK else int(status), float(s_final),
                          Z, Y)
