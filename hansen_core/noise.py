"""A model of the output noise v = H e of Figure 1.1, estimated from closed-loop data and a
plant model, for re-simulating the identified loop.

The noise is never measured. With the plant model P(θ) = B/A ∘ φ and the measured input u,
the equation error ``w = A(q) y − B(q) φ(u) = A(q) v`` is a stable FIR filtering of the data
for any θ, open-loop unstable plants included (no simulation of P(θ) runs open loop). The
estimate of v is ``v̂ = w / A_s(q)``, with ``A_s`` the polynomial A whose roots on or
outside the circle of radius :data:`NOISE_RADIUS` are pulled onto it: for a stable A that
is ``v̂ = y − P(θ) u`` exactly; for an integrator it keeps every frequency of v but the
lowest few, which a stabilising controller rejects in closed loop anyway.

v̂ is described by an autoregression ``v = e / F(q)``, ``F = 1 + f_1 q⁻¹ + … + f_k q⁻¹ᵏ``,
fitted by Yule–Walker (:func:`scipy.linalg.solve_toeplitz`) with the order k ≤
:data:`MAX_ORDER` that minimises Schwarz's criterion (BIC); e is white Gaussian with the variance of
the fit's innovations. :meth:`NoiseModel.sample` draws new realizations of v (stationary:
after a burn-in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate
from .data import DataSet
from .model import ModelStructure

__all__ = ["NoiseModel", "estimate_noise", "noise_estimate", "fit_autoregression", "innovation_kurtosis",
           "MAX_ORDER", "NOISE_RADIUS"]

#: The largest autoregression order tried.
MAX_ORDER = 8
#: Roots of A at or beyond this radius are pulled onto it before dividing by A.
NOISE_RADIUS = 0.98
#: Samples drawn and dropped before a realization starts, so that it is stationary.
BURN_IN = 500


@dataclass(frozen=True)
class NoiseModel:
    """``v = e / F(q)`` with e white Gaussian of variance ``sigma2``.

    Attributes
    ----------
    ar : ``(f_1, …, f_k)``, the coefficients of F after its leading 1 (empty: white noise).
    sigma2 : variance of e.  variance : variance of v (the stationary one).
    """

    ar: tuple[float, ...]
    sigma2: float

    @property
    def order(self) -> int:
        return len(self.ar)

    @property
    def variance(self) -> float:
        """The stationary variance of v, ``σ² Σ h_k²`` over the impulse response of 1/F."""
        if not self.ar:
            return self.sigma2
        from scipy.signal import lfilter  # imported on use (hansen_core._jit)

        h = lfilter([1.0], (1.0, *self.ar), np.eye(1, 4096)[0])
        return self.sigma2 * float(h @ h)

    def burn_in(self) -> int:
        """Samples drawn and dropped before a realization: :data:`BURN_IN`, or more for a slow
        pole ρ — 5/(1 − ρ), after which the start's variance deficit ρ^(2k) is below 1e-4."""
        if not self.ar:
            return 0
        rho = float(np.max(np.abs(np.roots(np.concatenate([[1.0], self.ar])))))
        return int(min(50_000, max(BURN_IN, math.ceil(5.0 / max(1.0 - rho, 1e-4)))))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """A stationary realization of v, ``n`` samples (after :meth:`burn_in` dropped ones)."""
        burn = self.burn_in()
        e = rng.standard_normal(n + burn) * math.sqrt(self.sigma2)
        if not self.ar:
            return e
        from scipy.signal import lfilter

        return lfilter([1.0], (1.0, *self.ar), e)[burn:]

    def describe(self) -> str:
        if not self.ar:
            return f"white, σ² = {self.sigma2:.3g}"
        return f"AR({self.order}) 1/F(q), σ²_e = {self.sigma2:.3g} (var v = {self.variance:.3g})"

    def to_dict(self) -> dict[str, Any]:
        return {"ar": list(self.ar), "sigma2": self.sigma2, "variance": self.variance}


def _pull_inside(den: np.ndarray, radius: float) -> np.ndarray:
    """``den`` (descending powers, leading 1) with roots beyond ``radius`` moved onto it."""
    if den.size <= 1:
        return den
    roots = np.roots(den)
    mag = np.abs(roots)
    if not np.any(mag >= radius):
        return den
    roots = np.where(mag >= radius, roots / np.maximum(mag, 1e-300) * radius, roots)
    return np.real(np.poly(roots))


def noise_estimate(data: DataSet, structure: ModelStructure, theta: np.ndarray) -> np.ndarray:
    """``v̂ = (A(q) y − B(q) φ(u)) / A_s(q)``: the output noise the model P(θ) leaves in the
    data (see the module docstring). Exactly ``y − P(θ) u`` when every root of A is inside
    :data:`NOISE_RADIUS`; a root on or beyond it (an integrator, or a pole in [0.98, 1)) is
    pulled onto that circle first."""
    from scipy.signal import lfilter  # imported on use (hansen_core._jit)

    theta = np.asarray(theta, dtype=float)
    num, den = structure.linear_polynomials(theta)  # descending powers of z, strictly proper
    p = structure.nonlinearity_output(theta, np.asarray(data.u, dtype=float))
    # In powers of q^-1: A = den, B = [0, num] (the delay of a strictly proper part).
    b = np.concatenate([np.zeros(den.size - num.size), num])
    w = lfilter(den, [1.0], data.y) - lfilter(b, [1.0], p)
    return lfilter([1.0], _pull_inside(den, NOISE_RADIUS), w)


def _yule_walker(x: np.ndarray, order: int, acov: np.ndarray) -> tuple[np.ndarray, float]:
    if order == 0:
        return np.zeros(0), float(acov[0])
    from scipy.linalg import solve_toeplitz  # imported on use (hansen_core._jit)

    phi = solve_toeplitz(acov[:order], acov[1:order + 1])
    return -phi, float(acov[0] - phi @ acov[1:order + 1])


def fit_autoregression(x: np.ndarray, max_order: int = MAX_ORDER) -> NoiseModel:
    """``x = e / F(q)``: the Yule–Walker autoregression of the (demeaned) signal x with the
    order ≤ ``max_order`` that minimises Schwarz's criterion (BIC); white with variance 0
    for a constant x."""
    v = _validate.signal("x", x, min_length=1)
    max_order = _validate.integer("max_order", max_order, lo=0, hi=1000)
    v = v - v.mean()
    n = v.size
    top = min(max_order, max(0, n // 10))
    acov = np.array([float(v[: n - k] @ v[k:]) / n for k in range(top + 1)])
    if not acov[0] > 0:
        return NoiseModel((), 0.0)
    best: tuple[float, np.ndarray, float] | None = None
    for k in range(top + 1):
        try:
            f, s2 = _yule_walker(v, k, acov)
        except np.linalg.LinAlgError:
            break
        if not s2 > 0:
            break
        bic = n * math.log(s2) + k * math.log(n)
        if best is None or bic < best[0]:
            best = (bic, f, s2)
    assert best is not None
    _, f, s2 = best
    if f.size:  # Yule–Walker's F is stable; keep it strictly so under rounding
        f = _pull_inside(np.concatenate([[1.0], f]), 0.999)[1:]
    return NoiseModel(tuple(float(c) for c in f), float(s2))


def estimate_noise(data: DataSet, structure: ModelStructure, theta: np.ndarray,
                   max_order: int = MAX_ORDER) -> NoiseModel:
    """The :class:`NoiseModel` of the noise that P(θ) leaves in ``data``
    (:func:`noise_estimate`), its order chosen by Schwarz's criterion (BIC)."""
    return fit_autoregression(noise_estimate(data, structure, theta), max_order)


def innovation_kurtosis(x: np.ndarray, max_order: int = 20) -> float:
    """The kurtosis of the innovations of x after an autoregressive prewhitening
    (:func:`fit_autoregression`): 3 for a Gaussian stationary process, far above for a signal
    with rare jumps (e.g. the residual of a fit that misses the few moves of a mostly stuck
    backlash). NaN for a constant x."""
    model = fit_autoregression(x, max_order)
    if not model.sigma2 > 0:
        return math.nan
    from scipy.signal import lfilter  # imported on use (hansen_core._jit)

    v = np.asarray(x, dtype=float) - float(np.mean(x))
    u = lfilter((1.0, *model.ar), [1.0], v)[model.order:]
    u = u - u.mean()
    m2 = float(np.mean(u ** 2))
    return float(np.mean(u ** 4)) / (m2 * m2) if m2 > 0 else math.nan
