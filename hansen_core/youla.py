"""α and β from data, and the model-based predictor β(θ) with its gradient ψ.

With ``C = V_l^{-1} U_l`` and ``P0 = D_l^{-1} N_l``, the measured signals give
``α = U_l r1 + V_l r2`` (6.8) and ``β = −N_l u + D_l y`` (4.2), (6.9); in the
noise-free case ``β = R α`` with R the Youla–Kučera parameter (4.1). R is
parametrized by a plant model P(θ) (5.2):

    β(θ) = D_l P(θ) z − N_l z,          (5.3)
    V_l z = α + U_l(−P(θ) z),           (5.4)

(``U_l(−y) = −U_l y`` for a linear controller; ``U_lin φ_c(−y)`` for ``C = C_lin ∘ φ_c``)
all at rest at t = 0; ψ = ∂β(θ)/∂θ follows from the sensitivity equations
(5.5)-(5.6), computed in the same sample loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate
from .data import DataSet
from .factors import CoprimeFactors
from .loop import GRADIENTS, LureLoop, OutputFilter
from .model import ModelStructure
from .nonlinear import NL_CODE

__all__ = ["ALPHA_TITLE", "ALPHA_TITLE_NONLINEAR", "alpha_beta", "alpha_linear", "beta_signal", "HansenPredictor", "Prediction"]


#: α's formula for people: for a linear controller (6.8), for a nonlinear one (section 4.2).
ALPHA_TITLE = "α = U_l r1 + V_l r2   (6.8)"
ALPHA_TITLE_NONLINEAR = "α = V_l u − U_l(−y)   (section 4.2)"


def alpha_beta(data: DataSet, factors: CoprimeFactors) -> tuple[np.ndarray, np.ndarray]:
    """α (section 4.2, (6.8)) and ``β = D_l y − N_l u`` (4.2), (6.9).

    With a nonlinear nominal model, ``N_l u = (n/f) φ0(u)``.

    For a linear controller ``α = U_l r1 + V_l r2`` (6.8), which equals ``V_l u + U_l y``
    with or without noise. For a nonlinear controller ``C = C_lin ∘ φ_c``
    (``U_l = U_lin ∘ φ_c``) it is the first line of section 4.2,
    ``α = V_l u − U_l(−y) = ∂U_l(−y) r1 + V_l r2``, computed from the measured u and y:
    then α depends on the measured y, and so on the noise — the noise enters in two places
    (4.3)-(4.4), and the open-loop problem is biased at low SNR.

    All filters start at rest.
    """
    if factors.controller_nonlinearity is None:
        alpha = alpha_linear(data, factors)
    else:
        alpha = factors.V_l.filter(data.u) - factors.apply_U_l(-data.y)
    return alpha, beta_signal(data, factors)


def alpha_linear(data: DataSet, factors: CoprimeFactors) -> np.ndarray:
    """``U_l r1 + V_l r2`` (6.8) with the linear parts of the factors: α of a linear
    controller, which for ``C = C_lin ∘ φ_c`` differs from :func:`alpha_beta`'s α where φ_c
    acts (and by the noise it feeds into α)."""
    return factors.U_l.filter(data.r1) + factors.V_l.filter(data.r2)


def beta_signal(data: DataSet, factors: CoprimeFactors) -> np.ndarray:
    """``β = D_l y − N_l u`` (4.2), (6.9) alone (with a nonlinear nominal model ``N_l u =
    (n/f) φ0(u)``), at rest."""
    return factors.D_l.filter(data.y) - factors.apply_N_l(data.u)


@dataclass(frozen=True)
class Prediction:
    """β(θ) and what produced it.

    Attributes
    ----------
    beta : β(θ) (5.3).  z : model input (5.4).  y : model output P(θ) z.
    psi : (N, n_theta) gradient ∂β(θ)/∂θ (5.5), or None.
    mode : backlash mode of the model per sample (0 = stuck).
    diverged_at : sample where the model loop blew up, or None.
    """

    beta: np.ndarray
    z: np.ndarray
    y: np.ndarray
    psi: np.ndarray | None
    mode: np.ndarray
    diverged_at: int | None


class HansenPredictor:
    """The predictor (5.2)-(5.4) and its gradient (5.5)-(5.6) for one data set.

    Parameters
    ----------
    alpha : (N,) array
        α from :func:`alpha_beta`.
    factors : CoprimeFactors
    structure : ModelStructure
        The model family of P(θ); default the paper's (6.10).
    gradient : {"exact", "paper"}
        ``exact`` carries the backlash edge derivative through stuck samples (the true
        derivative almost everywhere); ``paper`` is the memoryless (6.11).

    Notes
    -----
    The loop (5.4) ``V_l z = α + U_l(−y)`` is run as ``d z = X α − c h`` with ``c/d = C``
    (the linear part, ``h = −φ_c(−y)``: ``h = y`` for a linear controller)
    (:meth:`CoprimeFactors.loop_polynomials`), so ``X α`` is filtered once outside
    the sample loop and the controller's poles stay inside the stable model loop.
    ``β(θ) = D_l y − N_l z`` and ``ψ = D_l ∂y − N_l ∂z`` are computed in the same pass
    (:meth:`CoprimeFactors.beta_polynomials`): filtering them afterwards with
    ``lfilter`` cost as much as the loop itself, since ψ has one row per parameter.
    """

    def __init__(self, alpha: np.ndarray, factors: CoprimeFactors,
                 structure: ModelStructure | None = None, gradient: str = "exact") -> None:
        _validate.choice("gradient", gradient, GRADIENTS)
        self.structure = structure or ModelStructure()
        self.factors = factors
        c, d, X = factors.loop_polynomials()
        kind, par = factors.nominal_nonlinearity or ("none", ())
        output = OutputFilter(*factors.beta_polynomials(), NL_CODE[kind], par)
        control = factors.control_law.kernel_arguments()
        self._loop = LureLoop(X.filter(np.asarray(alpha, float)), c, d, self.structure, gradient,
                              output, control=control)

    def __call__(self, theta: np.ndarray, jacobian: bool = True) -> Prediction:
        out = self._loop(theta, jacobian=jacobian)
        if out.diverged_at is not None:
            return Prediction(np.full_like(out.y, np.nan), out.z.copy(), out.y.copy(), None,
                              out.mode.copy(), out.diverged_at)
        # The loop's work arrays are reused by the next call: the prediction keeps copies
        # (dbeta is new on every call).
        psi = out.dbeta.T if jacobian else None  # (N, n_theta), column-major
        return Prediction(out.beta.copy(), out.z.copy(), out.y.copy(), psi, out.mode.copy(), None)

    def beta_psi(self, theta: np.ndarray, jacobian: bool = True
                 ) -> tuple[np.ndarray | None, np.ndarray | None, int | None]:
        """``(β(θ), ψ, diverged_at)`` only: the residual's path, without the copies of the
        model's signals that a :class:`Prediction` keeps.

        β(θ) is a view of a work array, valid until the next call; ψ is a new array (an
        optimizer keeps the Jacobian of its current iterate while it tries a step).
        Both are None when the model loop diverged.
        """
        out = self._loop(theta, jacobian=jacobian)
        if out.diverged_at is not None:
            return None, None, out.diverged_at
        return out.beta, (out.dbeta.T if jacobian else None), None
