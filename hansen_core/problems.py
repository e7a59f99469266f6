"""The two identification problems: residual ε(θ) and Jacobian of the Hansen scheme and of
the direct method, and the one rule that picks a problem for an estimator name.

Both present ``residual(θ) -> Residual(eps, jac)`` and ``infeasibility(θ)`` to the
optimizer (:mod:`hansen_core.optimizer`), which needs nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from . import _validate
from .data import DataSet, as_dataset
from .errors import HansenError
from .factors import CoprimeFactors, coprime_factors
from .lti import STABILITY_RADIUS, TransferFunction, as_tf, poly_radius
from .loop import GRADIENTS, LureLoop
from .model import ModelStructure
from .youla import HansenPredictor, alpha_beta

__all__ = ["Residual", "Problem", "HansenProblem", "DirectProblem", "METHODS", "METHOD_LABELS",
           "make_problem", "split_method"]

#: The estimators: the Hansen scheme with exact sensitivities (5.5)-(5.6), with the paper's
#: memoryless gradient (6.11), and the direct method (output error on (u, y)).
METHODS = ("hansen-exact", "hansen-paper", "direct")
#: One name per estimator for people (legends, tables, reports).
METHOD_LABELS = {"hansen-exact": "Hansen (exact ψ)", "hansen-paper": "Hansen (paper's ψ, 6.11)",
                 "direct": "direct method"}


@dataclass(frozen=True)
class Residual:
    """``eps = target − prediction`` (filtered by L) and ``jac = ∂prediction/∂θ``."""

    eps: np.ndarray
    jac: np.ndarray | None
    diverged_at: int | None = None


class Problem(Protocol):
    structure: ModelStructure

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual: ...

    def infeasibility(self, theta: np.ndarray) -> str | None: ...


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
        # The closed-loop characteristic polynomial of C with the model's linear part,
        # χ(θ) = B(θ) n_c + A(θ) d_c, is affine in θ: χ(θ) = χ(0) + M θ, built once here so that
        # the stability check before every trial step is one small matrix product.
        controller = factors.controller
        nc, dc = np.asarray(controller.num, float), np.asarray(controller.den, float)

        def chi(theta: np.ndarray) -> np.ndarray:
            num, den = self.structure.linear_polynomials(theta)
            return _poly_add(np.convolve(num, nc), np.convolve(den, dc))

        zero = np.zeros(self.structure.n_params)
        self._chi0 = chi(zero)
        self._chi_map = np.column_stack([chi(e) - self._chi0 for e in np.eye(zero.size)])

    def with_gradient(self, gradient: str) -> "HansenProblem":
        """The same problem (data, factors, model, filter L) with the gradient ``gradient``
        ("exact" or the paper's "paper" (6.11)); itself when it has that gradient already."""
        gradient = _validate.choice("gradient", gradient, GRADIENTS)
        if gradient == self.gradient:
            return self
        return make_problem(self.data, "hansen", factors=self.factors, structure=self.structure,
                            gradient=gradient, data_filter=self.data_filter)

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
        return Residual(self._filtered(self.beta - beta_hat), jac)

    def infeasibility(self, theta: np.ndarray) -> str | None:
        reason = self.structure.infeasibility(theta)
        if reason:
            return reason
        radius = poly_radius(self._chi0 + self._chi_map @ theta)
        if not radius < STABILITY_RADIUS:
            return f"C does not stabilize the model's linear part (closed-loop pole radius {radius:.4g})"
        return None


class DirectProblem:
    """The direct method: fit ``P(θ) u`` to ``y`` by output error, ignoring the feedback.

    The baseline a user tries first; under feedback with coloured noise it is biased,
    because u is correlated with the noise.
    """

    def __init__(self, data: DataSet, structure: ModelStructure | None = None,
                 gradient: str = "exact", data_filter: Any = None) -> None:
        self.data = as_dataset(data)
        self.structure = structure or ModelStructure()
        self.gradient = _validate.choice("gradient", gradient, GRADIENTS)
        self.data_filter = _check_filter(data_filter)
        self._loop = LureLoop(self.data.u, np.zeros(1), np.ones(1), self.structure, gradient)

    def with_gradient(self, gradient: str) -> "DirectProblem":
        """The same problem (data, model, filter L) with the gradient ``gradient`` ("exact" or
        the paper's "paper" (6.11)); itself when it has that gradient already."""
        gradient = _validate.choice("gradient", gradient, GRADIENTS)
        if gradient == self.gradient:
            return self
        return make_problem(self.data, "direct", structure=self.structure, gradient=gradient,
                            data_filter=self.data_filter)

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual:
        out = self._loop(theta, jacobian)
        if out.diverged_at is not None:
            return Residual(np.full(self.data.n, np.nan), None, out.diverged_at)
        L = self.data_filter
        eps = self.data.y - out.y
        jac = None
        if jacobian:  # the loop's work arrays are reused: the Jacobian must be a copy
            jac = (out.dy.copy() if L is None else L.filter(out.dy, axis=-1)).T
        return Residual(eps if L is None else L.filter(eps), jac)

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


def split_method(method: str, gradient: str = "exact") -> tuple[str, str]:
    """``(scheme, gradient)`` of an estimator name: ``"hansen-paper"`` → ``("hansen", "paper")``;
    a plain ``"hansen"`` or ``"direct"`` takes ``gradient``."""
    if method in ("hansen", "direct"):
        return method, _validate.choice("gradient", gradient, GRADIENTS)
    _validate.choice("method", method, ("hansen", "direct") + METHODS[:2])
    scheme, _, grad = method.partition("-")
    return scheme, grad or gradient


def make_problem(data: Any, method: str = "hansen-exact", *, factors: CoprimeFactors | None = None,
                 structure: ModelStructure | None = None, gradient: str = "exact",
                 data_filter: Any = None) -> "HansenProblem | DirectProblem":
    """The one dispatch from an estimator to its problem.

    ``method`` is one of :data:`METHODS`, or ``"hansen"`` / ``"direct"`` with ``gradient``
    ("exact" or "paper"). ``factors`` default to the paper's (6.5)-(6.7); the direct
    method does not use them.
    """
    scheme, grad = split_method(method, gradient)
    if scheme == "hansen":
        return HansenProblem(data, factors if factors is not None else coprime_factors(),
                             structure, grad, data_filter)
    return DirectProblem(data, structure, grad, data_filter)
