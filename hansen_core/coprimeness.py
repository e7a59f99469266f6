"""The factor check of a nonlinear controller: differential coprimeness (section 2) along the data.

For a linear controller the Bezout identity ``N_l U_l + D_l V_l = 1`` is the whole check
(:attr:`hansen_core.factors.CoprimeFactors.bezout_residual`). With ``C = C_lin ∘ φ_c`` the
left factors ``U_l = U_lin ∘ φ_c``, ``V_l`` must be *uniformly differentially coprime*
(Assumption 3.2, Remark 2.1): with the nominal model's right factors ``N_r = N_l``,
``D_r = D_l`` (SISO, linear parts),

    W_x = ΔU_l(x) N_r + V_l D_r = U_lin Γ_x N_l + V_l D_l,      Γ_x = diag φ_c'(x_t),

must be a unit, with ``‖W_x‖`` and ``‖W_x⁻¹‖`` bounded independently of the trajectory x.
Along the data x is taken on two trajectories: ``x = −y``, the argument of ``∂U_l(−y)`` in
α (section 4.2) and of ``ΔU_l`` in (5.6), and ``x = r1 − y``, the error the controller acted
on. (For
the dead-zone and the saturation the increment ``φ_c(x + δ) − φ_c(x)`` is ``γ δ`` with ``γ``
in [0, 1] as well, so the increment operators of section 2 lie in the same family as these
linearizations.)

This module evaluates two things:

* **at zero** (Remark 2.2): ``W_0 = φ_c'(0) N_l U_lin + D_l V_l`` — 1 (the Bezout identity)
  for a saturation, ``D_l V_l`` for a dead-zone (slope 0 at the origin), a unit only when P0
  and C_lin are stable; its H∞ norm and that of its inverse;
* **along the data**: ``W_x`` as a matrix on windows of :data:`WINDOW` samples (from rest)
  spread over the record, and its largest and smallest singular values there — the finite
  sections' ``‖W_x‖`` and ``1/‖W_x⁻¹‖``. A smallest singular value below
  :data:`UNIT_FLOOR` of the largest says that ``W_x`` is not uniformly a unit on these data
  (the loop linearized along the trajectory grows), which the scheme's assumption needs.

The nominal model's own nonlinearity φ0 (a nonlinear ``N_l``) is left out of ``W``: its
right factors are not computed here; the check is that of the linear parts with φ_c.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data import DataSet
from .factors import CoprimeFactors
from .lti import TransferFunction

__all__ = ["Coprimeness", "differential_coprimeness", "WINDOW", "WINDOWS", "UNIT_FLOOR"]

#: Samples per window of the check along the data (a WINDOW × WINDOW matrix each).
WINDOW = 400
#: At most this many windows, spread evenly over the record.
WINDOWS = 8
#: ``σ_min(W) / σ_max(W)`` below this: W is not (uniformly) a unit on these data.
UNIT_FLOOR = 1e-6


@dataclass(frozen=True)
class Coprimeness:
    """What the check found; :meth:`describe` says it in one line.

    Attributes
    ----------
    kind : φ_c's name ("none" for a linear controller).
    slope_at_zero : φ_c'(0).
    bezout_at_zero : ``sup |W_0 − 1|`` on the unit circle (the Bezout residual when φ_c'(0) = 1).
    w0_norm, w0_inverse_norm : H∞ norms of ``W_0`` and ``W_0⁻¹`` (inf if ``W_0`` is not a unit).
    sigma_min, sigma_max : the smallest and largest singular value of ``W_x`` over the
        windows along the data (None without data).
    samples : how many samples the windows covered; ``active`` the fraction of them where
        φ_c's slope at the control error ``r1 − y`` is not 1 (the controller acted nonlinearly).
    """

    kind: str
    slope_at_zero: float
    bezout_at_zero: float
    w0_norm: float
    w0_inverse_norm: float
    sigma_min: float | None = None
    sigma_max: float | None = None
    samples: int = 0
    active: float = 0.0

    @property
    def unit_at_zero(self) -> bool:
        return bool(np.isfinite(self.w0_inverse_norm))

    @property
    def unit_along_data(self) -> bool | None:
        """Whether W_x is a unit along the data within :data:`UNIT_FLOOR` (None: not evaluated)."""
        if self.sigma_min is None or self.sigma_max is None:
            return None
        return bool(self.sigma_min > UNIT_FLOOR * self.sigma_max)

    @property
    def holds(self) -> bool:
        """Whether every evaluated condition holds."""
        return self.unit_at_zero and self.unit_along_data is not False

    def describe(self) -> str:
        if self.kind == "none":
            return f"linear controller: the Bezout identity holds to {self.bezout_at_zero:.2g}"
        at_zero = (f"at zero φ_c'(0) = {self.slope_at_zero:g}: W_0 = "
                   + ("N_l U_l + D_l V_l" if self.slope_at_zero else "D_l V_l")
                   + (f" is a unit (‖W_0‖ = {self.w0_norm:.3g}, ‖W_0⁻¹‖ = {self.w0_inverse_norm:.3g})"
                      if self.unit_at_zero else " is not a unit (its inverse is unstable: "
                      "P0 or the controller's linear part has a pole on or outside the unit circle)"))
        if self.sigma_min is None:
            return at_zero
        along = (f"along the data ({self.samples} samples, φ_c's slope not 1 at the control error on "
                 f"{100 * self.active:.0f} % of them): W_x has singular values in [{self.sigma_min:.3g}, "
                 f"{self.sigma_max:.3g}]")
        along += (", a unit" if self.unit_along_data else
                  " — not uniformly a unit (the loop linearized along the data grows): "
                  "the factors' differential coprimeness (Assumption 3.2) fails here")
        return f"{at_zero}; {along}"

    def to_json_dict(self) -> dict:
        return {"kind": self.kind, "slope_at_zero": self.slope_at_zero,
                "bezout_at_zero": self.bezout_at_zero, "w0_norm": _finite(self.w0_norm),
                "w0_inverse_norm": _finite(self.w0_inverse_norm), "sigma_min": self.sigma_min,
                "sigma_max": self.sigma_max, "samples": self.samples, "active": self.active,
                "holds": self.holds, "message": self.describe()}


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _hinf(tf: TransferFunction, n_points: int = 1024) -> float:
    zz = np.exp(1j * np.linspace(0.0, np.pi, n_points))
    return float(np.max(np.abs(tf(zz))))


def differential_coprimeness(factors: CoprimeFactors, data: DataSet | None = None) -> Coprimeness:
    """Check the differential coprimeness of section 2 for the factors' controller, at zero
    and (with ``data``) along the measured trajectory; see the module docstring."""
    law = factors.control_law
    slope0 = float(law.slope(np.zeros(1))[0])
    W0 = (factors.N_l * factors.U_l * TransferFunction((slope0,), (1.0,))) + factors.D_l * factors.V_l
    zz = np.exp(1j * np.linspace(0.0, np.pi, 1024))
    residual = float(np.max(np.abs(W0(zz) - 1.0)))
    w0_norm = _hinf(W0)
    w0_inv = _hinf(W0.inverse()) if (W0.is_stable and not np.any(np.abs(W0.zeros()) >= 1.0 - 1e-9)
                                     and W0.relative_degree == 0) else float("inf")
    if law.is_linear or data is None:
        return Coprimeness(law.kind, slope0, residual, w0_norm, w0_inv)
    y = np.asarray(data.y, dtype=float)
    # Two trajectories: x = −y, where α's ∂U_l(−y) and the model loop's ΔU_l (5.6) are taken,
    # and x = r1 − y, the error the controller acted on in the experiment.
    gammas = (law.slope(-y), law.slope(np.asarray(data.r1, dtype=float) - y))
    n = y.size
    size = min(WINDOW, n)
    starts = np.unique(np.linspace(0, n - size, max(1, min(WINDOWS, n // size))).astype(int))
    eye = np.eye(size)
    vd = (factors.D_l * factors.V_l).filter(eye, axis=0)
    nl = factors.N_l.filter(eye, axis=0)
    lo, hi = np.inf, 0.0
    from scipy.linalg import svdvals  # imported on use (hansen_core._jit)

    for gamma in gammas:
        for t0 in starts:
            g = gamma[t0:t0 + size]
            W = vd + factors.U_l.filter(g[:, None] * nl, axis=0)
            s = svdvals(W)
            lo, hi = min(lo, float(s[-1])), max(hi, float(s[0]))
    covered = np.concatenate([np.arange(t0, t0 + size) for t0 in starts])
    return Coprimeness(law.kind, slope0, residual, w0_norm, w0_inv, lo, hi, int(covered.size),
                       float(np.mean(gammas[1][covered] != 1.0)))
