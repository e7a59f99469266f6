"""The direct prediction-error method with a noise model (Box–Jenkins form).

Ljung, *System Identification* (2nd ed., 1999), sections 4.2 and 7.3; Forssell & Ljung,
"Closed-loop identification revisited" (Automatica 35, 1999), section 4: the direct method
applied to (u, y) as if the loop were open is consistent under feedback **if the noise model
can describe the true one**, because the one-step prediction error is then the white
innovation e, uncorrelated with the past of u. With the output-error model (H = 1, the
``direct`` estimator) coloured noise under feedback biases the estimate; this estimator adds

    y = P(θ) u + H(η) e,      H(η) = C(q)/D(q) = (1 + c_1 q⁻¹ + … + c_k q⁻ᵏ)/(1 + d_1 q⁻¹ + … + d_k q⁻ᵏ),

an ARMA(k, k) noise model, with the prediction error ``ε(θ, η) = (D/C)(y − P(θ) u)``.

**The noise model is concentrated out.** For each θ, η minimises ``Σ ε²`` (an inner
Gauss–Newton on the k + k coefficients, started from the previous θ's optimum, or the first
time from a Hannan–Rissanen estimate: a long autoregression of w = y − P(θ) u for the
innovations, then a regression on the lagged w and innovations; C and D are kept
minimum-phase and stable), so θ alone is the optimizer's parameter vector and
every check of a result sees the plant's parameters only. By the envelope theorem the gradient
of the concentrated criterion is ``V_N'(θ) = −(1/N) Σ ε ψ`` with ``ψ = (D/C) ∂ŷ/∂θ`` at the
inner optimum — the partial derivative with η held — which is what :meth:`PemProblem.residual`
returns as the Jacobian (``tests/test_methods.py`` checks V_N' against central differences of
the concentrated V_N). ∂ŷ/∂θ are the direct method's sensitivities from the compiled loop.

The predictor runs P(θ) open loop (on the measured u), so the model must be stable, as for the
direct method.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .data import DataSet
from .model import ModelStructure
from .problems import DirectProblem, Residual, _checked

__all__ = ["PemProblem", "arma_fit", "ARMA_ITERATIONS"]

#: Inner Gauss–Newton steps of the noise model at most (it stops when V no longer falls by
#: more than 1e-12 of itself).
ARMA_ITERATIONS = 30
#: Roots of C and D are kept inside this radius (the noise model stays stable and invertible).
ROOT_RADIUS = 0.99


def _lfilter(b, a, x, axis=-1):
    from scipy.signal import lfilter  # imported on use (hansen_core._jit)

    return lfilter(b, a, x, axis=axis)


def _stable(poly: np.ndarray, radius: float = ROOT_RADIUS) -> bool:
    """Whether every root of ``1 + p_1 q⁻¹ + …`` lies inside ``radius``: the first- and
    second-order conditions directly (the triangle ``|a_2| < 1, |a_1| < 1 + a_2`` of the scaled
    polynomial), np.roots beyond."""
    if poly.size == 1:
        return abs(float(poly[0])) < radius
    if poly.size == 2:
        a1, a2 = float(poly[0]) / radius, float(poly[1]) / radius ** 2
        return abs(a2) < 1.0 and abs(a1) < 1.0 + a2
    return bool(np.all(np.abs(np.roots(np.concatenate([[1.0], poly]))) < radius))


def _inside(poly: np.ndarray) -> np.ndarray:
    """``1 + p_1 q⁻¹ + …`` with its roots pulled inside :data:`ROOT_RADIUS` (reflected)."""
    if poly.size == 0 or _stable(poly):
        return poly
    full = np.concatenate([[1.0], poly])
    roots = np.roots(full)
    if roots.size == 0 or np.all(np.abs(roots) < ROOT_RADIUS):
        return poly
    fixed = np.where(np.abs(roots) < ROOT_RADIUS, roots,
                     ROOT_RADIUS * roots / np.maximum(np.abs(roots), 1e-300))
    return np.real(np.poly(fixed))[1:]


def _hannan_rissanen(w: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Initial (c, d) of ``D w = C e``: innovations from a long autoregression of w, then the
    least-squares regression ``w_t = −Σ d_j w_{t−j} + Σ c_j ê_{t−j} + e_t``."""
    n = w.size
    m = int(min(20, max(2 * k + 2, n // 20)))
    lag = lambda x, j: np.concatenate([np.zeros(j), x[:n - j]])  # noqa: E731
    phi = np.column_stack([lag(w, j) for j in range(1, m + 1)])
    ar = np.linalg.lstsq(phi, w, rcond=None)[0]
    e_hat = w - phi @ ar
    reg = np.column_stack([-lag(w, j) for j in range(1, k + 1)] + [lag(e_hat, j) for j in range(1, k + 1)])
    coef = np.linalg.lstsq(reg, w, rcond=None)[0]
    return _inside(coef[k:]), _inside(coef[:k])


def arma_fit(w: np.ndarray, k: int, start: tuple[np.ndarray, np.ndarray] | None = None,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(c, d, ε)``: the ARMA(k, k) model ``w = (C/D) e`` that minimises Σ ε², ε = (D/C) w
    (the module docstring), and its prediction error. ``start`` (c, d) replaces the
    Hannan–Rissanen start where it fits w better (a previous θ's optimum: a warm start)."""
    w = np.asarray(w, dtype=float)
    if not np.any(w):
        return np.zeros(k), np.zeros(k), w.copy()
    one = np.ones(1)

    def eps_of(c: np.ndarray, d: np.ndarray) -> np.ndarray:
        return _lfilter(np.concatenate([one, d]), np.concatenate([one, c]), w)

    if start is not None:
        c, d = start
    else:
        c, d = _hannan_rissanen(w, k)
    eps = eps_of(c, d)
    cost = float(eps @ eps)
    mu = 1e-3
    for _ in range(ARMA_ITERATIONS):
        cpoly = np.concatenate([one, c])
        fw = _lfilter(one, cpoly, w)      # (1/C) w:  ∂ε/∂d_j = q⁻ʲ (1/C) w
        fe = _lfilter(one, cpoly, eps)    # (1/C) ε:  ∂ε/∂c_j = −q⁻ʲ (1/C) ε
        n = w.size
        lag = lambda x, j: np.concatenate([np.zeros(j), x[:n - j]])  # noqa: E731
        jac = np.column_stack([-lag(fe, j) for j in range(1, k + 1)] + [lag(fw, j) for j in range(1, k + 1)])
        g, h = jac.T @ eps, jac.T @ jac
        improved = False
        for _ in range(8):  # Levenberg–Marquardt: a smaller step until V falls
            step = np.linalg.solve(h + mu * np.diag(np.diag(h) + 1e-300), -g)
            c_new, d_new = _inside(c + step[:k]), _inside(d + step[k:])
            e_new = eps_of(c_new, d_new)
            new = float(e_new @ e_new)
            if new < cost:
                improved = True
                break
            mu *= 10.0
        if not improved:
            break
        done = cost - new <= 1e-12 * cost
        c, d, eps, cost = c_new, d_new, e_new, new
        mu = max(mu / 10.0, 1e-9)
        if done:
            break
    return c, d, eps


class PemProblem(DirectProblem):
    """The direct prediction-error method with an ARMA(k, k) noise model (module docstring).

    Parameters
    ----------
    noise_order : int
        k, the order of C and D (1: ARMA(1, 1), which holds a first-order coloured noise).
    """


    def __init__(self, data: DataSet, structure: ModelStructure | None = None, gradient: str = "exact",
                 data_filter: Any = None, controller: Any = None, noise_order: int = 1) -> None:
        super().__init__(data, structure, gradient, data_filter, controller)
        if int(noise_order) < 1:
            raise ValueError(f"`noise_order` must be >= 1, got {noise_order}")
        self.noise_order = int(noise_order)
        self._eta: tuple[np.ndarray, np.ndarray] | None = None  # the last inner optimum

    @property
    def scheme(self) -> str:
        """Its name in :mod:`hansen_core.estimators`: "direct-pem", "direct-pem2", …"""
        return "direct-pem" if self.noise_order == 1 else f"direct-pem{self.noise_order}"

    def _output_error(self, out) -> np.ndarray:
        w = self.data.y - out.y
        return w if self.data_filter is None else self.data_filter.filter(w)

    def noise_model(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(c, d)`` of the noise model at θ, ``H = C/D`` (None if the model diverges)."""
        out = self._loop(np.asarray(theta, dtype=float), False)
        if out.diverged_at is not None:
            return None
        c, d, _ = arma_fit(self._output_error(out), self.noise_order)
        return c, d

    def prediction(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The one-step-ahead prediction ``y − ε`` and ε = (D/C) L[y − P(θ) u]."""
        out = self._loop(np.asarray(theta, dtype=float), False)
        if out.diverged_at is not None:
            nan = np.full(self.data.n, np.nan)
            return nan, nan.copy()
        _, _, eps = arma_fit(self._output_error(out), self.noise_order)
        return self.data.y - eps, eps

    def residual(self, theta: np.ndarray, jacobian: bool = True) -> Residual:
        out = self._loop(np.asarray(theta, dtype=float), jacobian)
        if out.diverged_at is not None:
            return Residual(np.full(self.data.n, np.nan), None, out.diverged_at)
        c, d, eps = arma_fit(self._output_error(out), self.noise_order, self._eta)
        self._eta = (c, d)  # the next θ's inner fit starts here (a new tuple: copies share none)
        jac = None
        if jacobian:  # ψ = (D/C) L ∂ŷ/∂θ, the partial derivative with the noise model held
            dy = out.dy if self.data_filter is None else self.data_filter.filter(out.dy, axis=-1)
            jac = _lfilter(np.concatenate([[1.0], d]), np.concatenate([[1.0], c]), dy, axis=-1).T
        return _checked(eps, jac)

    def _like(self, data: DataSet, gradient: str) -> "PemProblem":
        """The same problem, its noise order included, on ``data`` with ``gradient``."""
        return type(self)(data, self.structure, gradient, self.data_filter, self.control_law, self.noise_order)
