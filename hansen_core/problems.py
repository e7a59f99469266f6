"""The identification problems: residual ε(θ) and Jacobian of the Hansen scheme and of
the direct method, and the :class:`Problem` protocol every estimator's problem follows.

Each presents ``residual(θ) -> Residual(eps, jac)`` and ``infeasibility(θ)`` to the
optimizer (:mod:`hansen_core.optimizer`), and the signals and re-simulation the checks of a
result need. Which problem an estimator name builds is :mod:`hansen_core.estimators`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from . import _validate
from .data import DataSet, as_dataset
from .errors import HansenError
from .controller import Controller, as_controller
from .experiment import closed_loop
from .factors import CoprimeFactors
from .lti import STABILITY_RADIUS, TransferFunction, as_tf, poly_radius
from .loop import GRADIENTS, LureLoop
from .model import ModelStructure
from .youla import ALPHA_TITLE, ALPHA_TITLE_NONLINEAR, HansenPredictor, alpha_beta, beta_signal

__all__ = ["Residual", "Problem", "HansenProblem", "DirectProblem", "LoopRadius", "resimulated", "EXACT_FIT", "is_exact_fit"]

#: V_N at most this fraction of ``criterion_scale()`` (V_N of predicting nothing) is an
#: exact fit, to working precision: ε is below 1e-8 of the fitted signal (RMS), as far as a
#: run stopped by the default xtol = 1e-9 gets on noise-free data that the model reproduces.
#: (SNRs up to 160 dB are above it.)
EXACT_FIT = 1e-16

@dataclass(frozen=True)
class Residual:
    """``eps = target − prediction`` (filtered by L) and ``jac = ∂prediction/∂θ``.

    ``diverged_at`` is the first sample where the model loop left its bounds (then ``eps``
    is NaN and ``jac`` None); ``overflow`` says that ψ itself is not finite although the
    loop stayed bounded (the sensitivity grew past the floating-point range), so the
    point cannot be stepped from either.
    """

    eps: np.ndarray
    jac: np.ndarray | None
    diverged_at: int | None = None
    overflow: bool = False

    @property
    def usable(self) -> bool:
        """Whether the point can be evaluated and stepped from."""
        return self.diverged_at is None and not self.overflow


class Problem(Protocol):
    """What the optimizer and the checks of its result need of an identification problem.

    ``structure`` is the model P(θ); ``data`` the measured signals; ``target`` the signal
    fitted (β, or y) and ``input_signal`` the exogenous input of the fitted map (α, or u),
    named ``input_name``: a model that explains the data leaves ε independent of its past.
    ``resampled(θ, v)`` is the same problem on data re-simulated from the model at θ with
    output noise v (None when the loop diverges, or when the problem cannot re-simulate its
    loop, ``can_resample`` False). ``kernel_orders()`` names the compiled specialisation
    of the sample loop it runs, so that a caller can compile it ahead of a run.
    """

    structure: ModelStructure
    data: DataSet
    input_name: str
    #: The fitted signal, for people ("β", "y").
    target_name: str
    #: Whether the predictor runs the model in the loop with the controller (5.4), so that
    #: the loop's gain while a backlash is stuck matters for ψ (else it runs open loop).
    closes_loop: bool
    #: The controller that ran the loop, when the problem knows it (else None); its linear
    #: part ``C_lin`` when the controller is nonlinear.
    controller: TransferFunction | None
    #: The whole controller ``C_lin ∘ φ_c`` (:class:`hansen_core.controller.Controller`), the
    #: one a re-simulation of the loop runs (None when the problem does not know it).
    control_law: Controller | None
    #: Its record in :data:`hansen_core.estimators.ESTIMATORS` (set by ``make_problem``;
    #: :func:`hansen_core.estimators.estimator_of` also finds it for a problem made directly).
    estimator: Any
    #: The scheme it belongs to, a name of the registry.
    scheme: str
    gradient: str

    def kernel_orders(self) -> tuple[int, ...]:
        """The orders the compiled sample loop is specialised for (one compilation each)."""
        ...

    @property
    def target(self) -> np.ndarray: ...

    @property
    def input_signal(self) -> np.ndarray: ...

    @property
    def can_resample(self) -> bool: ...

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual: ...

    def infeasibility(self, theta: np.ndarray) -> str | None: ...

    def resampled(self, theta: np.ndarray, v: np.ndarray) -> "Problem | None": ...

    def criterion_scale(self) -> float: ...

    def prediction(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def is_exact_fit(problem: "Problem", cost: float) -> bool:
    """Whether V_N = ``cost`` is zero to rounding for this problem (:data:`EXACT_FIT`)."""
    scale = problem.criterion_scale()
    return cost <= EXACT_FIT * scale if scale > 0 else cost == 0.0


#: |ψ| beyond this is an overflow in all but name: H = ψᵀψ would leave the floating-point
#: range, and no step computed from it means anything.
PSI_LIMIT = 1e100


def _checked(eps: np.ndarray, jac: np.ndarray | None) -> Residual:
    """The residual, marked as overflowing when ψ is not finite (or beyond :data:`PSI_LIMIT`)."""
    if jac is not None and not (np.isfinite(jac).all() and float(np.abs(jac).max(initial=0.0)) < PSI_LIMIT):
        return Residual(eps, None, overflow=True)
    return Residual(eps, jac)


def _poly_add(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    if p.size < q.size:
        p, q = q, p
    out = p.copy()
    out[p.size - q.size:] += q
    return out


def _check_filter(data_filter: Any) -> TransferFunction | None:
    if data_filter is None:
        return None
    L = as_tf(data_filter, "L").renamed("L").require_stable("(the data filter of (5.7))")
    if L.is_zero:  # ε = L[β − β(θ)] would be 0 for every θ: a "fit" after no iteration
        raise HansenError("`L` must not be zero (the data filter of (5.7) multiplies the prediction "
                          "error); use L = 1 for no filter")
    return None if (L.order == 0 and L.num[0] / L.den[0] == 1.0) else L


class HansenProblem:
    """The Hansen scheme's open-loop problem: fit β(θ) to β (5.2)-(5.7).

    Parameters
    ----------
    data : DataSet
    factors : CoprimeFactors
    structure : ModelStructure
    gradient : {"exact", "paper"}
    data_filter : TransferFunction, optional
        The stable data filter L of (5.7).
    """

    def __init__(self, data: DataSet, factors: CoprimeFactors,
                 structure: ModelStructure | None = None, gradient: str = "exact",
                 data_filter: Any = None) -> None:
        self.data = as_dataset(data)
        self.factors = factors
        self.structure = structure or ModelStructure()
        self.gradient = _validate.choice("gradient", gradient, GRADIENTS)
        self.data_filter = _check_filter(data_filter)
        self.alpha, self.beta = alpha_beta(self.data, factors)
        self.predictor = HansenPredictor(self.alpha, factors, self.structure, gradient)
        self._controller: tuple | None = None  # C aligned, for resampled()
        self._loop_radius = LoopRadius(self.structure, factors.controller)

    input_name, target_name, closes_loop = "α", "β", True
    #: The scheme's name in :mod:`hansen_core.estimators` (with ``gradient``, its record).
    scheme = "hansen"
    estimator: Any = None

    @property
    def controller(self) -> TransferFunction:
        """C of the factors (3.4): C = V_l⁻¹ U_l (its linear part for a nonlinear controller)."""
        return self.factors.controller

    @property
    def control_law(self) -> Controller:
        """The whole controller of the factors, ``C_lin ∘ φ_c``."""
        return self.factors.control_law

    @property
    def input_title(self) -> str:
        """α's formula for people: (6.8) for a linear controller, section 4.2's for a nonlinear one."""
        return ALPHA_TITLE_NONLINEAR if self.factors.controller_nonlinearity is not None else ALPHA_TITLE

    @property
    def noisy_input(self) -> bool:
        """Whether α carries the noise: with a nonlinear controller it is computed from the
        measured y (section 4.2, (4.3)), so a re-simulation with other noise has another α."""
        return self.factors.controller_nonlinearity is not None

    def kernel_orders(self) -> tuple[int, ...]:
        """Model orders and the orders of the loop (5.4) and output (5.3) recursions."""
        f = self.factors
        return (self.structure.na, self.structure.nb, f.loop_polynomials()[1].size,
                f.beta_polynomials()[2].size)

    @property
    def target(self) -> np.ndarray:
        """β (4.2), the signal β(θ) is fitted to."""
        return self.beta

    @property
    def input_signal(self) -> np.ndarray:
        """α (6.8), the input of the Youla–Kučera parameter: independent of the noise."""
        return self.alpha

    can_resample = True

    def criterion_scale(self) -> float:
        """V_N of predicting nothing, ``(1/2N) Σ L[β]²``: the scale of an exact fit."""
        b = self._filtered(self.beta)
        return 0.5 * float(b @ b) / b.size

    def resampled(self, theta: np.ndarray, v: np.ndarray) -> "HansenProblem | None":
        """This problem on data re-simulated from P(θ): the loop [P(θ), C] (Figure 1.1) run
        by the measured r1, r2 and the output noise ``v``. α depends on r1, r2 only, so it
        and the predictor are shared; only β (4.2) is new. None if the loop diverges."""
        if self._controller is None:
            self._controller = (*self.factors.controller.aligned(), self.factors.control_law)
        data = resimulated(self.data, self._controller, self.structure, theta, v)
        if data is None:
            return None
        clone = copy.copy(self)
        clone.data = data
        if self.factors.controller_nonlinearity is None:
            clone.beta = beta_signal(clone.data, self.factors)
        else:  # α depends on the measured y too (section 4.2): a new α and predictor
            clone.alpha, clone.beta = alpha_beta(clone.data, self.factors)
            clone.predictor = HansenPredictor(clone.alpha, self.factors, self.structure, self.gradient)
        return clone

    def with_gradient(self, gradient: str) -> "HansenProblem":
        """The same problem (data, factors, model, filter L) with the gradient ``gradient``
        ("exact" or the paper's "paper" (6.11)); itself when it has that gradient already."""
        gradient = _validate.choice("gradient", gradient, GRADIENTS)
        if gradient == self.gradient:
            return self
        clone = HansenProblem(self.data, self.factors, self.structure, gradient, self.data_filter)
        clone.estimator = None if self.estimator is None else self.estimator.with_gradient(gradient)
        return clone

    def _filtered(self, x: np.ndarray) -> np.ndarray:
        return x if self.data_filter is None else self.data_filter.filter(x, axis=0)

    def prediction(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β(θ) (5.3) and the prediction error ε = L[β − β(θ)] (5.7), from one predictor run."""
        beta_hat = self.predictor(theta, jacobian=False).beta
        return beta_hat, self._filtered(self.beta - beta_hat)

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual:
        beta_hat, psi, diverged_at = self.predictor.beta_psi(theta, jacobian)  # the fast path, no copies
        if diverged_at is not None:
            return Residual(np.full_like(self.beta, np.nan), None, diverged_at)
        jac = self._filtered(psi) if jacobian else None
        return _checked(self._filtered(self.beta - beta_hat), jac)

    def infeasibility(self, theta: np.ndarray) -> str | None:
        reason = self.structure.infeasibility(theta)
        if reason:
            return reason
        return self._loop_radius.infeasibility(theta)


def resimulated(data: DataSet, control_law: Any, structure: ModelStructure, theta: np.ndarray,
                v: np.ndarray) -> DataSet | None:
    """The loop [P(θ), C] (Figure 1.1) re-run with the measured references of ``data`` and the
    output noise ``v``: the new data set, or None when the loop diverges."""
    u, y, out = closed_loop(data.r1, data.r2, np.asarray(v, dtype=float), control_law, structure,
                            np.asarray(theta, dtype=float))
    if out.diverged_at is not None or not (np.isfinite(u).all() and np.isfinite(y).all()):
        return None
    return DataSet._trusted(data.r1, data.r2, u, y)


class LoopRadius:
    """Whether C stabilises the model's linear part: the largest root of the closed-loop
    characteristic polynomial ``χ(θ) = B(θ) n_c + A(θ) d_c``, which is affine in θ,
    ``χ(θ) = χ(0) + M θ``, built once so that the check before every trial step is one small
    matrix product (the Hansen scheme's and the indirect method's model set)."""

    def __init__(self, structure: ModelStructure, controller: TransferFunction) -> None:
        nc, dc = np.asarray(controller.num, float), np.asarray(controller.den, float)

        def chi(theta: np.ndarray) -> np.ndarray:
            num, den = structure.linear_polynomials(theta)
            return _poly_add(np.convolve(num, nc), np.convolve(den, dc))

        zero = np.zeros(structure.n_params)
        self._chi0 = chi(zero)
        self._chi_map = np.column_stack([chi(e) - self._chi0 for e in np.eye(zero.size)])

    def radius(self, theta: np.ndarray) -> float:
        return poly_radius(self._chi0 + self._chi_map @ np.asarray(theta, dtype=float))

    def infeasibility(self, theta: np.ndarray) -> str | None:
        radius = self.radius(theta)
        if not radius < STABILITY_RADIUS:
            return f"C does not stabilize the model's linear part (closed-loop pole radius {radius:.4g})"
        return None


class DirectProblem:
    """The direct method: fit ``P(θ) u`` to ``y`` by output error, ignoring the feedback.

    The baseline a user tries first; under feedback with coloured noise it is biased,
    because u is correlated with the noise. It needs no factors, so it runs as it is under a
    nonlinear controller; ``controller`` (a transfer function or a
    :class:`~hansen_core.controller.Controller`) only serves to re-simulate the loop.
    """

    def __init__(self, data: DataSet, structure: ModelStructure | None = None,
                 gradient: str = "exact", data_filter: Any = None,
                 controller: TransferFunction | None = None) -> None:
        self.data = as_dataset(data)
        self.structure = structure or ModelStructure()
        self.gradient = _validate.choice("gradient", gradient, GRADIENTS)
        self.data_filter = _check_filter(data_filter)
        self.control_law = None if controller is None else as_controller(controller)
        self.controller = None if controller is None else self.control_law.linear
        self._loop = LureLoop(self.data.u, np.zeros(1), np.ones(1), self.structure, gradient)

    input_name, target_name, closes_loop = "u", "y", False
    scheme = "direct"
    estimator: Any = None
    #: Under feedback u carries the past noise, so ψ of a re-simulated data set is not ψ here:
    #: the bias estimate steps with each data set's own ψ (what catches the direct method's
    #: bias under coloured noise, an errors-in-variables one).
    noisy_input = True

    def kernel_orders(self) -> tuple[int, ...]:
        """Model orders; the loop is open (no controller, no output recursion)."""
        return (self.structure.na, self.structure.nb, 1, 0)

    @property
    def target(self) -> np.ndarray:
        """y, the signal P(θ) u is fitted to."""
        return self.data.y

    @property
    def input_signal(self) -> np.ndarray:
        """u, the measured plant input (under feedback it depends on past noise)."""
        return self.data.u

    @property
    def can_resample(self) -> bool:
        """Only with the controller that ran the loop (the method itself ignores it)."""
        return self.controller is not None

    def criterion_scale(self) -> float:
        """V_N of predicting nothing, ``(1/2N) Σ L[y]²``."""
        y = self.data.y if self.data_filter is None else self.data_filter.filter(self.data.y)
        return 0.5 * float(y @ y) / y.size

    def prediction(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P(θ) u (the model driven by the measured input) and ε = L[y − P(θ) u]."""
        out = self._loop(np.asarray(theta, dtype=float), False)
        if out.diverged_at is not None:
            nan = np.full(self.data.n, np.nan)
            return nan, nan.copy()
        y_hat = out.y.copy()
        eps = self.data.y - y_hat
        return y_hat, eps if self.data_filter is None else self.data_filter.filter(eps)

    def _like(self, data: DataSet, gradient: str) -> "DirectProblem":
        """The same problem (model, filter L, controller, and a subclass's own options) on
        ``data`` with ``gradient``: what :meth:`resampled` and :meth:`with_gradient` build."""
        return DirectProblem(data, self.structure, gradient, self.data_filter, self.control_law)

    def resampled(self, theta: np.ndarray, v: np.ndarray) -> "DirectProblem | None":
        """This problem on data re-simulated from P(θ) in the loop with the known controller
        (see :meth:`HansenProblem.resampled`); None without a controller or if it diverges."""
        if self.control_law is None:
            return None
        data = resimulated(self.data, self.control_law, self.structure, theta, v)
        if data is None:
            return None
        clone = self._like(data, self.gradient)
        clone.estimator = self.estimator
        return clone

    def with_gradient(self, gradient: str) -> "DirectProblem":
        """The same problem (data, model, filter L) with the gradient ``gradient`` ("exact" or
        the paper's "paper" (6.11)); itself when it has that gradient already."""
        gradient = _validate.choice("gradient", gradient, GRADIENTS)
        if gradient == self.gradient:
            return self
        clone = self._like(self.data, gradient)
        clone.estimator = None if self.estimator is None else self.estimator.with_gradient(gradient)
        return clone

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual:
        out = self._loop(theta, jacobian)
        if out.diverged_at is not None:
            return Residual(np.full(self.data.n, np.nan), None, out.diverged_at)
        L = self.data_filter
        eps = self.data.y - out.y
        jac = None
        if jacobian:  # the loop's work arrays are reused: the Jacobian must be a copy
            jac = (out.dy.copy() if L is None else L.filter(out.dy, axis=-1)).T
        return _checked(eps if L is None else L.filter(eps), jac)

    def infeasibility(self, theta: np.ndarray) -> str | None:
        reason = self.structure.infeasibility(theta)
        if reason:
            return reason
        radius = self.structure.open_loop_radius(theta)
        if not radius < STABILITY_RADIUS:
            return ("the model's linear part is unstable (pole radius "
                    f"{radius:.4g}): the direct output-error predictor runs the model open loop "
                    "and needs a stable model; the Hansen scheme does not")
        return None
