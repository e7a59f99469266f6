"""A thin, allocation-aware wrapper around the compiled Lur'e loop kernel.

One :class:`LureLoop` is built per (input signal, loop controller, model
structure); calling it with a θ runs :func:`hansen_core.kernels.lure_loop` into
work arrays that are allocated once and reused on every call — all but the gradient of
the output filter, which is new on every call (see :class:`LoopOutput`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernels
from .model import ModelStructure
from .nonlinear import MAX_PARAMETERS, NL_NONE, parameter_tuple

__all__ = ["LureLoop", "LoopOutput", "OutputFilter", "GRADIENTS"]

#: The two gradients: exact sensitivities (5.5)-(5.6), or the paper's memoryless (6.11).
GRADIENTS = ("exact", "paper")


def _coefficients(v: np.ndarray) -> tuple[float, ...]:
    """A polynomial as the kernel takes it: a tuple of floats (see :func:`kernels.lure_loop`)."""
    return tuple(np.asarray(v, dtype=float).ravel().tolist())


@dataclass(frozen=True, eq=False)
class OutputFilter:
    """The output ``ff β = fy y − fz φ0(z)`` that the loop also computes, in powers of z^-1.

    For the predictor, ``D_l = fy/ff`` and ``N_l = fz/ff`` (one denominator) and φ0 is the
    nominal nonlinearity, a static one (``NL_NONE`` for a linear nominal model) of code
    ``kind`` with parameters ``par`` (a number, or a sequence for several).
    """

    fy: np.ndarray
    fz: np.ndarray
    ff: np.ndarray
    kind: int = NL_NONE
    par: Any = 0.0

    def __post_init__(self) -> None:
        sizes = {np.size(self.fy), np.size(self.fz), np.size(self.ff)}
        if len(sizes) != 1 or not np.size(self.ff) or np.ravel(self.ff)[0] == 0.0:
            raise ValueError("the output filter needs fy, fz, ff of equal, nonzero length and "
                             f"ff[0] != 0, got {self.fy!r}, {self.fz!r}, {self.ff!r}")

    def kernel_arguments(self) -> kernels.OutputRecursion:
        """The :class:`kernels.OutputRecursion` of :func:`kernels.lure_loop`."""
        return kernels.OutputRecursion(True, _coefficients(self.fy), _coefficients(self.fz),
                                       _coefficients(self.ff), int(self.kind), parameter_tuple(self.par))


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
    state : the nonlinearity's state after the last sample ((n_state,) floats, a new array:
        the backlash edge), which a next chunk can start from; ``s_final`` is its first entry
        (0.0 for a static nonlinearity).
    beta, dbeta : the output of the :class:`OutputFilter` and its (n_theta, N)
        sensitivities, or None (no output filter, no sensitivities requested, or a diverged
        run). ``dbeta`` is a new array on every call, not a work array: it becomes the
        Jacobian that an optimizer keeps while it tries its next step, so it needs no copy.
    h, g : the controller's view of the output ``h = −φ_c(e − y)`` and the slope ``g`` of φ_c
        there (``h = y``, ``g = 1`` for a linear controller).
    """

    z: np.ndarray
    p: np.ndarray
    y: np.ndarray
    dz: np.ndarray | None
    dy: np.ndarray | None
    mode: np.ndarray
    diverged_at: int | None
    state: np.ndarray
    beta: np.ndarray | None = None
    dbeta: np.ndarray | None = None
    dp: np.ndarray | None = None
    h: np.ndarray | None = None
    g: np.ndarray | None = None

    @property
    def s_final(self) -> float:
        """The backlash edge after the last sample (the state's first entry; 0.0 without state)."""
        return float(self.state[0]) if self.state.size else 0.0


class LureLoop:
    """``y = B/A p``, ``d z = x − c h``, ``h = −φ_c(e − y)``, ``p = φ(z)`` over a fixed input ``x``
    (``h = y`` for a linear controller).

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
    control : (code, parameters), optional
        The static nonlinearity φ_c of a nonlinear controller ``C = (c/d) ∘ φ_c`` on the
        control error (a code of :data:`hansen_core.nonlinear.NL_CODE` and its parameters);
        default the identity, a linear controller.
    error : (N,) array, optional
        The control error's exogenous part ``e`` (φ_c acts on ``e − y``): ``r1 − v`` for the
        experiment with a nonlinear controller; default 0 (the predictor (5.4)).
    """

    def __init__(self, x: np.ndarray, c: np.ndarray, d: np.ndarray, structure: ModelStructure,
                 gradient: str = "exact", output: OutputFilter | None = None,
                 control: tuple[int, Any] | None = None, error: np.ndarray | None = None) -> None:
        self.x = np.ascontiguousarray(x, dtype=float)
        n = self.x.size
        self.c, self.d = _coefficients(c), _coefficients(d)
        code, cpar = control if control is not None else (NL_NONE, ())
        e = np.zeros(n) if error is None else np.ascontiguousarray(error, dtype=float)
        if e.shape != (n,):
            raise ValueError(f"`error` must have the input's {n} samples, got shape {e.shape}")
        self.control = (int(code), parameter_tuple(cpar))
        self._loop = tuple(kernels.Loop(self.c, self.d, self.control[0], self.control[1], e))
        self.structure = structure
        self.paper = gradient == "paper"
        self._code = structure.nl_code
        self._par = structure.nl_slice
        self._pad = (0.0,) * (MAX_PARAMETERS - len(structure.kind.parameters))
        self._kind = structure.kind
        self._no_state, self._no_dstate = np.empty(0), np.empty((0, structure.kind.state_size))
        self.output = output
        self._has_output = output is not None
        self._out_args = tuple(output.kernel_arguments() if output is not None else kernels.NO_OUTPUT)
        scale = max(float(np.max(np.abs(self.x))), float(np.max(np.abs(e)))) if n else 0.0
        self.limit = 1e10 * (scale + 1.0) if n else 1.0
        self._z, self._p, self._y = np.empty(n), np.empty(n), np.empty(n)
        self._mode = np.empty(n, np.int8)
        self._beta = np.empty(n if self._has_output else 0)
        self._h, self._g = np.empty(n), np.empty(n)
        self._signals = tuple(kernels.Signals(self._z, self._p, self._y, self._mode, self._beta,
                                              self._h, self._g))
        self._none = np.empty((0, n))
        self._sens: tuple[np.ndarray, ...] | None = None  # dz, dp, dy: allocated when first asked

    def _sensitivities(self) -> tuple[np.ndarray, ...]:
        shape = (self.structure.n_params, self.x.size)
        if self._sens is None:
            self._sens = (np.empty(shape), np.empty(shape), np.empty(shape))
        return (*self._sens, np.empty(shape) if self._has_output else self._none)

    def __call__(self, theta: np.ndarray, jacobian: bool = False,
                 state0: Any = None) -> LoopOutput:
        """Run the loop at θ (with its sensitivities when ``jacobian``), the nonlinearity
        from its initial state (:meth:`ModelStructure.initial_state`) or from ``state0``
        (e.g. the ``state`` of the run of the previous chunk, whose derivative is then
        taken as zero)."""
        theta = np.asarray(theta, dtype=float)
        st = self.structure
        a, b = theta[: st.na].tolist(), theta[st.na: st.na + st.nb].tolist()
        par = theta[self._par]
        if jacobian:
            state, dstate = st.initial_state(theta, par)
            dz, dp, dy, dbeta = self._sensitivities()
        else:  # a static kind's empty state can be shared: nothing writes it
            state = self._kind.initial_state(par)[0] if self._kind.state_size else self._no_state
            dstate = self._no_dstate
            dz = dp = dy = dbeta = self._none
        if state0 is not None:
            state = np.array(state0, dtype=float).ravel()
            if state.size != dstate.shape[1]:
                raise ValueError(f"`state0` must have {dstate.shape[1]} values for a "
                                 f"{st.kind.label}, got {state.size}")
            dstate = np.zeros_like(dstate)
        status = kernels.lure_loop(
            self.x, (tuple(a), tuple(b)), self._loop,
            (self._code, tuple(par.tolist()) + self._pad, state, dstate, self.paper), self._out_args,
            self._signals, (dz, dp, dy, dbeta), self.limit)  # Linear, ..., Sensitivities
        diverged = status != kernels.OK
        return LoopOutput(self._z, self._p, self._y, dz if jacobian else None,
                          dy if jacobian else None, self._mode,
                          int(status) if diverged else None, state,
                          self._beta if self._has_output else None,
                          dbeta if jacobian and self._has_output and not diverged else None,
                          dp if jacobian else None, self._h, self._g)
