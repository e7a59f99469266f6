"""A thin, allocation-aware wrapper around the compiled Lur'e loop kernel.

One :class:`LureLoop` is built per (input signal, loop controller, model
structure); calling it with a θ runs :func:`hansen_core.kernels.lure_loop` into
work arrays that are allocated once and reused on every call — all but the gradient of
the output filter, which is new on every call (see :class:`LoopOutput`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .model import ModelStructure
from .nonlinear import NL_NONE

__all__ = ["LureLoop", "LoopOutput", "OutputFilter", "GRADIENTS"]

#: The two gradients of DESIGN.md: exact sensitivities, or the paper's memoryless (6.11).
GRADIENTS = ("exact", "paper")


def _coefficients(v: np.ndarray) -> tuple[float, ...]:
    """A polynomial as the kernel takes it: a tuple of floats (see :func:`kernels.lure_loop`)."""
    return tuple(np.asarray(v, dtype=float).ravel().tolist())


@dataclass(frozen=True, eq=False)
class OutputFilter:
    """The output ``ff β = fy y − fz φ0(z)`` that the loop also computes, in powers of z^-1.

    For the predictor, ``D_l = fy/ff`` and ``N_l = fz/ff`` (one denominator) and φ0 is the
    nominal nonlinearity (``NL_NONE`` for a linear nominal model).
    """

    fy: np.ndarray
    fz: np.ndarray
    ff: np.ndarray
    kind: int = NL_NONE
    par: float = 0.0

    def __post_init__(self) -> None:
        sizes = {np.size(self.fy), np.size(self.fz), np.size(self.ff)}
        if len(sizes) != 1 or not np.size(self.ff) or np.ravel(self.ff)[0] == 0.0:
            raise ValueError("the output filter needs fy, fz, ff of equal, nonzero length and "
                             f"ff[0] != 0, got {self.fy!r}, {self.fz!r}, {self.ff!r}")

    def kernel_arguments(self) -> kernels.OutputRecursion:
        """The :class:`kernels.OutputRecursion` of :func:`kernels.lure_loop`."""
        return kernels.OutputRecursion(True, _coefficients(self.fy), _coefficients(self.fz),
                                       _coefficients(self.ff), int(self.kind), float(self.par))


# LureLoop hands the kernel its groups as plain tuples in the order of the named ones
# (kernels.Linear, ...): numba types plain tuples in C, named ones in Python, which cost
# about 5 µs per call (a third of a residual at N = 2000).


@dataclass(frozen=True)
class LoopOutput:
    """Signals of one run. Arrays are views of the loop's work arrays: copy to keep them.

    Attributes
    ----------
    z : loop signal (plant/model input), ``p`` : nonlinearity output, ``y`` : linear output.
    dz, dp, dy : (n_theta, N) sensitivities (one row per parameter), or None when not requested.
    mode : int8 array, +1/-1 moving up/down (or outside a dead band), 0 stuck/inside.
    diverged_at : first sample where the loop blew up, or None.
    s_final : backlash edge after the last sample.
    beta, dbeta : the output of the :class:`OutputFilter` and its (n_theta, N)
        sensitivities, or None (no output filter, no sensitivities requested, or a diverged
        run). ``dbeta`` is a new array on every call, not a work array: it becomes the
        Jacobian that an optimizer keeps while it tries its next step, so it needs no copy.
    """

    z: np.ndarray
    p: np.ndarray
    y: np.ndarray
    dz: np.ndarray | None
    dy: np.ndarray | None
    mode: np.ndarray
    diverged_at: int | None
    s_final: float
    beta: np.ndarray | None = None
    dbeta: np.ndarray | None = None
    dp: np.ndarray | None = None


class LureLoop:
    """``y = B/A p``, ``d z = x − c y``, ``p = φ(z)`` over a fixed input ``x``.

    Parameters
    ----------
    x : (N,) array
        Exogenous input (already filtered).
    c, d : array_like
        Aligned loop controller polynomials (``c = 0``, ``d = 1``: open loop); kept as
        tuples of floats, the form the kernel takes.
    structure : ModelStructure
    gradient : {"exact", "paper"}
    output : OutputFilter, optional
        An output filter run in the same pass (the predictor's β(θ) (5.3) and ψ (5.5)).
    """

    def __init__(self, x: np.ndarray, c: np.ndarray, d: np.ndarray, structure: ModelStructure,
                 gradient: str = "exact", output: OutputFilter | None = None) -> None:
        self.x = np.ascontiguousarray(x, dtype=float)
        self.c, self.d = _coefficients(c), _coefficients(d)
        self._loop = tuple(kernels.Loop(self.c, self.d))
        self.structure = structure
        self.paper = gradient == "paper"
        self.output = output
        self._has_output = output is not None
        self._out_args = tuple(output.kernel_arguments() if output is not None else kernels.NO_OUTPUT)
        n = self.x.size
        self.limit = 1e10 * (float(np.max(np.abs(self.x))) + 1.0) if n else 1.0
        self._z, self._p, self._y = np.empty(n), np.empty(n), np.empty(n)
        self._mode = np.empty(n, np.int8)
        self._beta = np.empty(n if self._has_output else 0)
        self._signals = tuple(kernels.Signals(self._z, self._p, self._y, self._mode, self._beta))
        self._none = np.empty((0, n))
        self._sens: tuple[np.ndarray, ...] | None = None  # dz, dp, dy: allocated when first asked

    def _sensitivities(self) -> tuple[np.ndarray, ...]:
        shape = (self.structure.n_params, self.x.size)
        if self._sens is None:
            self._sens = (np.empty(shape), np.empty(shape), np.empty(shape))
        return (*self._sens, np.empty(shape) if self._has_output else self._none)

    def __call__(self, theta: np.ndarray, jacobian: bool = False,
                 s0: float | None = None) -> LoopOutput:
        theta = np.asarray(theta, dtype=float)
        st = self.structure
        a, b, par = st.split(theta)
        s_init, ds0 = st.initial_edge(theta)
        if s0 is not None:
            s_init = float(s0)
        if jacobian:
            dz, dp, dy, dbeta = self._sensitivities()
        else:
            dz = dp = dy = dbeta = self._none
            ds0 = ds0[:0]
        status, s_final = kernels.lure_loop(
            self.x, (tuple(a.tolist()), tuple(b.tolist())), self._loop,
            (st.nl_code, par, s_init, ds0, self.paper), self._out_args,
            self._signals, (dz, dp, dy, dbeta), self.limit)  # Linear, ..., Sensitivities
        diverged = status != kernels.OK
        return LoopOutput(self._z, self._p, self._y, dz if jacobian else None,
                          dy if jacobian else None, self._mode,
                          int(status) if diverged else None, float(s_final),
                          self._beta if self._has_output else None,
                          dbeta if jacobian and self._has_output and not diverged else None,
                          dp if jacobian else None)
