"""The indirect method: the closed loop [P(θ), C] simulated from the references, fitted to y.

Forssell & Ljung, "Closed-loop identification revisited" (Automatica 35, 1999), section 5.2:
identify the closed loop from the reference to the output, and obtain the plant from it with
the known controller. Parametrised through the plant, as here, the closed-loop model is
``ŷ(θ) = [P(θ), C](r1, r2)`` — the loop of Figure 1.1 run with the measured references and no
noise,

    u(θ) = r2 + C(r1 − ŷ(θ)),    ŷ(θ) = P(θ) u(θ),

and θ minimises ``V_N = (1/2N) Σ (y − ŷ(θ))²`` (a closed-loop output error). The references
are independent of the noise, so for a linear plant the estimate is consistent for any noise
colour (the error is the noise filtered by the sensitivity, uncorrelated with r); the loop is
stable, so an open-loop unstable plant is in its model set. For a nonlinear plant the noise in
the loop moves the backlash differently from the noise-free model loop: a bias of order σ²,
as the Hansen scheme's (section 4.2 b). With a linear model this is the classical route
through the closed-loop transfer function ``P C / (1 + P C)`` solved for P, with the plant's
parametrisation kept (Forssell & Ljung's "indirect method with the plant parametrised").

The model loop and its sensitivities ∂ŷ/∂θ are the one compiled sample loop
(:func:`hansen_core.kernels.lure_loop`) with the controller's polynomials in the loop, the
same recursion as (5.6) with ``c/d = C``: a nonlinear controller ``C_lin ∘ φ_c`` included.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _validate
from .controller import Controller, as_controller
from .data import DataSet, as_dataset
from .loop import GRADIENTS, LureLoop
from .lti import TransferFunction
from .model import ModelStructure
from .problems import LoopRadius, Residual, _check_filter, _checked, resimulated

__all__ = ["IndirectProblem"]


class IndirectProblem:
    """The indirect method's problem: fit the simulated closed loop ŷ(θ) to y (module docstring).

    Parameters
    ----------
    data : DataSet
    controller : TransferFunction or Controller
        The controller that ran the loop (its nonlinearity φ_c included).
    structure : ModelStructure
    gradient : {"exact", "paper"}
    data_filter : TransferFunction, optional
        A stable filter L on the output error.
    """

    input_name, target_name, closes_loop = "r", "y", True
    scheme = "indirect"
    estimator: Any = None
    can_resample = True

    def __init__(self, data: DataSet, controller: TransferFunction | Controller,
                 structure: ModelStructure | None = None, gradient: str = "exact",
                 data_filter: Any = None) -> None:
        self.data = as_dataset(data)
        self.structure = structure or ModelStructure()
        self.gradient = _validate.choice("gradient", gradient, GRADIENTS)
        self.data_filter = _check_filter(data_filter)
        self.control_law = as_controller(controller)
        self.controller = self.control_law.linear
        nc, dc = self.controller.aligned()
        n = self.data.n
        r1, r2 = self.data.r1, self.data.r2
        # the model loop of the experiment (experiment.closed_loop) without noise
        if self.control_law.is_linear:
            x = np.convolve(dc, r2)[:n] + np.convolve(nc, r1)[:n]
            self._loop = LureLoop(x, nc, dc, self.structure, self.gradient)
        else:
            self._loop = LureLoop(np.convolve(dc, r2)[:n], nc, dc, self.structure, self.gradient,
                                  control=self.control_law.kernel_arguments(), error=r1)
        self._radius = LoopRadius(self.structure, self.controller)

    def kernel_orders(self) -> tuple[int, ...]:
        """Model orders and the controller's loop; no output recursion."""
        return (self.structure.na, self.structure.nb, len(self.controller.den), 0)

    @property
    def target(self) -> np.ndarray:
        """y, the output the simulated loop is fitted to."""
        return self.data.y

    @property
    def input_signal(self) -> np.ndarray:
        """r = r1 + r2, the references that drive the model loop (independent of the noise)."""
        return self.data.r1 + self.data.r2

    def _filtered(self, x: np.ndarray, axis: int = -1) -> np.ndarray:
        return x if self.data_filter is None else self.data_filter.filter(x, axis=axis)

    def criterion_scale(self) -> float:
        """V_N of predicting nothing, ``(1/2N) Σ L[y]²``."""
        y = self._filtered(self.data.y)
        return 0.5 * float(y @ y) / y.size

    def prediction(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ŷ(θ), the noise-free closed loop, and ε = L[y − ŷ(θ)] (NaN where it diverges)."""
        out = self._loop(np.asarray(theta, dtype=float), False)
        if out.diverged_at is not None:
            nan = np.full(self.data.n, np.nan)
            return nan, nan.copy()
        y_hat = out.y.copy()
        return y_hat, self._filtered(self.data.y - y_hat)

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual:
        out = self._loop(np.asarray(theta, dtype=float), jacobian)
        if out.diverged_at is not None:
            return Residual(np.full(self.data.n, np.nan), None, out.diverged_at)
        eps = self._filtered(self.data.y - out.y)
        jac = None
        if jacobian:  # the loop's work arrays are reused: the Jacobian must be a copy
            jac = (out.dy.copy() if self.data_filter is None else self.data_filter.filter(out.dy, axis=-1)).T
        return _checked(eps, jac)

    def infeasibility(self, theta: np.ndarray) -> str | None:
        reason = self.structure.infeasibility(theta)
        return reason or self._radius.infeasibility(theta)

    def resampled(self, theta: np.ndarray, v: np.ndarray) -> "IndirectProblem | None":
        """This problem on the loop [P(θ), C] re-simulated with the measured references and
        the output noise ``v``; None if it diverges. The model loop is the same (it depends on
        r1, r2 only), so only y is new."""
        data = resimulated(self.data, self.control_law, self.structure, theta, v)
        if data is None:
            return None
        clone = IndirectProblem(data, self.control_law, self.structure, self.gradient, self.data_filter)
        clone.estimator = self.estimator
        return clone

    def with_gradient(self, gradient: str) -> "IndirectProblem":
        """The same problem with the gradient ``gradient``; itself when it has that one."""
        gradient = _validate.choice("gradient", gradient, GRADIENTS)
        if gradient == self.gradient:
            return self
        clone = IndirectProblem(self.data, self.control_law, self.structure, gradient, self.data_filter)
        clone.estimator = None if self.estimator is None else self.estimator.with_gradient(gradient)
        return clone
