"""α and β from data, and the model-based predictor β(θ) with its gradient ψ.

With ``C = V_l^{-1} U_l`` and ``P0 = D_l^{-1} N_l``, the measured signals give
``α = U_l r1 + V_l r2`` (6.8) and ``β = −N_l u + D_l y`` (4.2), (6.9); in the
noise-free case ``β = R α`` with R the Youla–Kučera parameter (4.1). R is
parametrized by a plant model P(θ) (5.2):

    β(θ) = D_l P(θ) z − N_l z,          (5.3)
    V_l z = α − U_l P(θ) z,             (5.4)

all at rest at t = 0; ψ = ∂β(θ)/∂θ follows from the sensitivity equations
(5.5)-(5.6), computed in the same sample loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as _signal

from . import _validate
from .experiment import DataSet
from .factors import CoprimeFactors
from .lti import TransferFunction
from .loop import GRADIENTS, LureLoop
from .model import ModelStructure
from .nonlinear import static_nonlinearity

__all__ = ["alpha_beta", "HansenPredictor", "Prediction"]


def alpha_beta(data: DataSet, factors: CoprimeFactors) -> tuple[np.ndarray, np.ndarray]:
    """``α = U_l r1 + V_l r2`` (6.8) and ``β = D_l y − N_l u`` (4.2), (6.9).

    With a nonlinear nominal model, ``N_l u = (n/f) φ0(u)``.

    Both filters start at rest. Since ``C`` is linear, ``α = V_l u + U_l y`` too,
    with or without noise.
    """
    alpha = factors.U_l.filter(data.r1) + factors.V_l.filter(data.r2)
    beta = factors.D_l.filter(data.y) - factors.apply_N_l(data.u)
    return alpha, beta


class _Difference:
    """``D y − N z`` for two stable filters, along the last axis, starting at rest.

    When D and N share their denominator (the computed factors do, D_l = d/f and
    N_l = n/f) this is one recursive filter, ``(d y − n z)/f``, with the numerators applied
    as short FIR sums: half the passes of filtering y and z separately.
    """

    def __init__(self, D: TransferFunction, N: TransferFunction) -> None:
        self.D, self.N = D, N
        (bd, ad), (bn, an) = D.aligned(), N.aligned()
        self.shared = ad.size == an.size and np.allclose(ad / ad[0], an / an[0], rtol=1e-14, atol=0)
        if self.shared:
            self.bd, self.bn, self.a = bd / ad[0], bn / ad[0], ad / ad[0]

    def __call__(self, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        if not self.shared:
            return self.D.filter(y, axis=-1) - self.N.filter(z, axis=-1)
        w = np.multiply(y, self.bd[0])
        tmp = np.empty_like(w)
        for b, x, sign in ((self.bd, y, 1.0), (self.bn, z, -1.0)):
            for k in range(b.size):
                if b[k] == 0.0 or (k == 0 and sign > 0):
                    continue
                n = x.shape[-1] - k
                np.multiply(x[..., :n], sign * b[k], out=tmp[..., :n])
                w[..., k:] += tmp[..., :n]
        return w if self.a.size == 1 else _signal.lfilter(np.ones(1), self.a, w, axis=-1)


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
    The loop ``V_l z = α − U_l y`` is run as ``d z = X α − c y`` with ``c/d = C``
    (:meth:`CoprimeFactors.loop_polynomials`), so ``X α`` is filtered once outside
    the sample loop and the controller's poles stay inside the stable model loop.
    Then ``β(θ) = D_l y − N_l z`` and ``ψ = D_l ∂y − N_l ∂z`` are filtered over whole
    arrays.
    """

    def __init__(self, alpha: np.ndarray, factors: CoprimeFactors,
                 structure: ModelStructure | None = None, gradient: str = "exact") -> None:
        _validate.choice("gradient", gradient, GRADIENTS)
        self.structure = structure or ModelStructure()
        self.factors = factors
        c, d, X = factors.loop_polynomials()
        self._loop = LureLoop(X.filter(np.asarray(alpha, float)), c, d, self.structure, gradient)
        self._beta_of = _Difference(factors.D_l, factors.N_l)

    def __call__(self, theta: np.ndarray, jacobian: bool = True) -> Prediction:
        out = self._loop(theta, jacobian=jacobian)
        if out.diverged_at is not None:
            return Prediction(np.full_like(out.y, np.nan), out.z, out.y, None, out.mode,
                              out.diverged_at)
        f = self.factors
        psi = None
        Z = out.Z
        if f.nominal_nonlinearity is not None:  # N_l = (n/f) ∘ φ0, ΔN_l = (n/f) φ0'(z) in (5.5)
            phi, slope = static_nonlinearity(*f.nominal_nonlinearity, out.z)
            Z = np.vstack([phi, slope * out.dz]) if jacobian else phi[None, :]
        B = self._beta_of(out.Y, Z)  # row 0: β(θ) (5.3); rows 1..: ψ (5.5), in one pass
        beta = B[0]
        if jacobian:
            psi = B[1:].T
        return Prediction(beta, out.z.copy(), out.y.copy(), psi, out.mode.copy(), None)
