"""The controller C of the loop (Figure 1.1): linear, or nonlinear ``C = C_lin ∘ φ_c``.

The paper's setting is a plant under *possibly nonlinear* feedback, ``C = V_l⁻¹ U_l`` (3.4).
A :class:`Controller` is a proper linear ``C_lin = nc/dc`` after a static nonlinearity φ_c on
the control error (an error limiter ``saturation LEVEL``, a controller that ignores small
errors ``deadzone WIDTH``; one of :data:`CONTROLLER_NONLINEARITIES`, the static kinds of the
registry :data:`hansen_core.nonlinear.NONLINEARITY`, the same definitions the plant's use):

    u = r2 + C_lin φ_c(r1 − y).

Its left factors are those of ``C_lin``, with φ_c on ``U_l``: ``U_l = U_lin ∘ φ_c`` is
nonlinear and ``V_l = V_lin`` stays linear (:meth:`hansen_core.factors.CoprimeFactors.
with_controller_nonlinearity`); the scheme then computes α from the data (first line of
section 4.2) and runs the model loop (5.4) and its sensitivity (5.6) through φ_c.

Why φ_c sits on the error, not on the controller's output: ``C = φ ∘ C_lin`` needs
``V_l = V_lin ∘ φ⁻¹`` (Assumption 3.2: V_l invertible, of the form ``aI + S``), so φ must be
strictly monotone and invertible; a saturation or a dead-zone on the output is neither (its
slope is 0 on a whole band, so ``ΔV_l⁻¹`` of (5.6) does not exist there). No kind of the
registry is strictly monotone besides the identity, so an output nonlinearity is not offered.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate
from .errors import HansenError
from .lti import TransferFunction, as_tf
from .nonlinear import NL_CODE, NONLINEARITY, STATIC_NONLINEARITIES, parameter_tuple, static_nonlinearity

__all__ = ["Controller", "CONTROLLER_NONLINEARITIES", "as_controller", "controller_nonlinearity"]

#: The nonlinearities a controller may have on its control error (static kinds with a
#: parameter), and "none" for a linear controller.
CONTROLLER_NONLINEARITIES = STATIC_NONLINEARITIES + ("none",)


def controller_nonlinearity(kind: str, parameter: Any = ()) -> tuple[str, Any] | None:
    """``(kind, parameter)`` validated, the parameter a float (a tuple for a kind with several);
    None for "none". The message names `controller nonlinearity` and what was expected."""
    _validate.choice("controller nonlinearity", kind, CONTROLLER_NONLINEARITIES)
    if kind == "none":
        return None
    par = NONLINEARITY[kind].check(parameter, "controller nonlinearity ")
    return kind, (float(par[0]) if par.size == 1 else tuple(float(v) for v in par))


@dataclass(frozen=True)
class Controller:
    """``C = C_lin ∘ φ_c``: a proper linear part after a static nonlinearity on the error.

    Parameters
    ----------
    linear : TransferFunction
        ``C_lin = nc/dc``, proper.
    nonlinearity : (kind, parameter) or None
        φ_c, e.g. ``("saturation", 0.05)``; None (default) for a linear controller.

    Examples
    --------
    >>> C = Controller(TransferFunction((1.0,), (1.0,), "C"), ("saturation", 0.05))
    >>> C.error_map(np.array([0.01, 0.2, -0.2])).tolist()
    [0.01, 0.05, -0.05]
    >>> str(C)
    '1 ∘ saturation(c = 0.05)'
    """

    linear: TransferFunction
    nonlinearity: tuple[str, Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "linear", as_tf(self.linear, "C").renamed("C"))
        nl = self.nonlinearity
        if nl is not None:
            if not (isinstance(nl, (tuple, list)) and len(nl) == 2):
                raise HansenError("`controller nonlinearity` must be (kind, parameter), e.g. "
                                  f"('saturation', 0.05), got {nl!r}")
            object.__setattr__(self, "nonlinearity", controller_nonlinearity(*nl))

    @property
    def is_linear(self) -> bool:
        return self.nonlinearity is None

    @property
    def kind(self) -> str:
        """φ_c's name ("none" for a linear controller)."""
        return "none" if self.nonlinearity is None else self.nonlinearity[0]

    @property
    def parameter(self) -> Any:
        """φ_c's parameter (``()`` for a linear controller)."""
        return () if self.nonlinearity is None else self.nonlinearity[1]

    def kernel_arguments(self) -> tuple[int, tuple[float, ...]]:
        """``(code, parameter tuple)`` of φ_c as the sample loop takes it."""
        return NL_CODE[self.kind], parameter_tuple(self.parameter)

    def error_map(self, e: Any) -> np.ndarray:
        """φ_c(e) (the identity for a linear controller)."""
        e = np.asarray(e, dtype=float)
        return e.copy() if self.nonlinearity is None else static_nonlinearity(self.kind, self.parameter, e)[0]

    def slope(self, e: Any) -> np.ndarray:
        """φ_c'(e): the linearization of φ_c along ``e`` (1 for a linear controller)."""
        e = np.asarray(e, dtype=float)
        return np.ones_like(e) if self.nonlinearity is None else static_nonlinearity(self.kind, self.parameter, e)[1]

    def __call__(self, e: Any) -> np.ndarray:
        """``C_lin φ_c(e)`` from rest: the controller's output for the error ``e``."""
        return self.linear.filter(self.error_map(e))

    def describe_nonlinearity(self) -> str:
        """"saturation(c = 0.05)", or "" for a linear controller."""
        if self.nonlinearity is None:
            return ""
        kind = NONLINEARITY[self.kind]
        values = np.atleast_1d(self.parameter)
        return f"{kind.name}(" + ", ".join(f"{n} = {v:g}" for n, v in zip(kind.parameters, values)) + ")"

    def __str__(self) -> str:
        text = str(self.linear)
        return text if self.nonlinearity is None else f"{text} ∘ {self.describe_nonlinearity()}"

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.linear.to_dict())
        if self.nonlinearity is not None:
            out["nonlinearity"] = {"kind": self.kind,
                                   "parameter": list(np.atleast_1d(self.parameter).tolist())}
        return out


def as_controller(value: Any, nonlinearity: tuple[str, Any] | None = None) -> Controller:
    """A :class:`Controller` from one, or from a transfer function (or ``(num, den)``) and
    an optional φ_c."""
    if isinstance(value, Controller):
        if nonlinearity is not None and Controller(value.linear, nonlinearity) != value:
            raise HansenError("the controller has a nonlinearity of its own; give it once")
        return value
    return Controller(as_tf(value, "C"), nonlinearity)
