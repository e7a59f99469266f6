"""What a residual and its Jacobian say about an estimate: optimality, identifiability,
the reliability of ψ, and the covariance of θ̂ under a coloured prediction error.

These are the numbers behind the optimizer's status (:mod:`hansen_core.optimizer`) and
the uncertainty it reports. Each function takes ``ε`` and ``ψ`` (the columns of the
parameters that move) and knows nothing of the problem that made them.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .model import ModelStructure, hat

__all__ = ["optimality", "rank_deficiency", "identifiability_message", "covariance",
           "covariance_lags", "gradient_warnings", "RANK_TOLERANCE", "PSI_GROWTH_LIMIT"]

#: A direction v of θ with vᵀ H̃ v below this (H̃ = H scaled to a unit diagonal) is not
#: determined by the data: V_N changes along it by less than 1e-12 of what it does along
#: a parameter alone, far below the noise and near the rounding of a 2000-sample sum.
RANK_TOLERANCE = 1e-12
#: ψ growing by this factor from the first to the last tenth of the record is not a
#: sensitivity a step can trust: the loop amplifies it on every cycle.
PSI_GROWTH_LIMIT = 1e3


def optimality(jac: np.ndarray, eps: np.ndarray) -> float:
    """The first-order optimality measure of MINPACK's ``gtol``: the largest cosine
    ``|ψ_jᵀ ε| / (‖ψ_j‖ ‖ε‖)`` between the prediction error and a column of ψ.

    It is 0 exactly at a stationary point of V_N (5.8) and is invariant to the scale of the
    data and of each parameter. Columns that are zero (a parameter V_N does not depend on)
    are left out; they are :func:`rank_deficiency`'s concern. Zero when ε = 0.
    """
    e = float(np.linalg.norm(eps))
    if e == 0.0 or jac.shape[1] == 0:
        return 0.0
    norms = np.linalg.norm(jac, axis=0)
    keep = norms > 0
    if not keep.any():
        return 0.0
    cos = np.abs(jac[:, keep].T @ eps) / (norms[keep] * e)
    return float(cos.max())


def rank_deficiency(jac: np.ndarray, names: Sequence[str]) -> tuple[str, ...]:
    """The parameters V_N does not determine at this θ: ``()`` when H (5.10) has full rank.

    A zero column of ψ names its parameter alone. Otherwise H is scaled to a unit
    diagonal and each eigenvector with an eigenvalue below :data:`RANK_TOLERANCE` names
    the parameters that carry it (|component| ≥ 0.3): a combination of them changes
    β(θ) by nothing the data can see.
    """
    norms = np.linalg.norm(jac, axis=0)
    zero = [n for n, s in zip(names, norms) if not s > 0]
    if zero:
        return tuple(zero)
    scaled = jac / norms
    lam, vecs = np.linalg.eigh(scaled.T @ scaled)
    out: list[str] = []
    for k in np.flatnonzero(lam < RANK_TOLERANCE * max(float(lam[-1]), 1.0)):
        out += [n for n, v in zip(names, vecs[:, k]) if abs(v) >= 0.3 and n not in out]
    return tuple(out)


def identifiability_message(names: Sequence[str], structure: ModelStructure,
                            theta: np.ndarray) -> str:
    """Why ``names`` are not identifiable, in the model's terms, with what to try."""
    par = structure.param_names[structure.nl_index] if structure.nl_index is not None else None
    listed = ", ".join(hat(n) for n in names)
    text = f"V_N does not depend on {listed} at this θ"
    if par is not None and par in names:
        value = float(theta[structure.nl_index])
        kind = structure.nonlinearity
        if kind == "backlash":
            text += (f" — the model's backlash never moves: {hat(par)} = {value:.4g} is wider than "
                     f"the excitation; start from a smaller {hat(par)}")
        elif kind == "deadzone":
            text += (f" — the model's dead-zone passes nothing: {hat(par)} = {value:.4g} is wider "
                     f"than its input; start from a smaller {hat(par)}")
        else:
            text += (f" — the model never saturates: ĉ = {value:.4g} is above its input, so the "
                     "data say nothing about the level; start from a smaller ĉ or hold it fixed")
    else:
        text += " — the excitation does not separate them; excite the loop more, or hold one fixed"
    return text


def covariance_lags(n: int) -> int:
    """The lag window M of :func:`covariance`: ``⌈√N⌉``, at most N − 1.

    The score's correlation must have died out within M lags (the prediction error is
    MA(na) for white v with the paper's factors); the Bartlett window's variance grows like
    M/N, about 2 % at N = 2000. M = 45, 100 and 200 at N = 2000 gave spread/std.err of
    1.03-1.04, 1.02-1.06 and 1.07-1.11 on the paper's example (benchmarks/calibration.py).
    """
    return max(1, min(n - 1, math.ceil(math.sqrt(n))))


def covariance(jac: np.ndarray, eps: np.ndarray, lags: int | None = None) -> np.ndarray:
    """The covariance of θ̂ by the sandwich with a heteroscedasticity- and autocorrelation-
    consistent middle (Newey–West):

        Cov θ̂ ≈ (ΨᵀΨ)⁻¹ S (ΨᵀΨ)⁻¹,   S = Σ_{|τ| ≤ M} w(τ) Σ_t g_t g_{t+τ}ᵀ,   g_t = ψ_t ε_t,

    with Ψ = [ψ_1 … ψ_N]ᵀ the Jacobian of β(θ), w the Bartlett window of M lags
    (:func:`covariance_lags`) and a factor N/(N − p) for the p parameters fitted.

    Assumptions: θ̂ is at a minimum of V_N and near its limit (a linearization), and the
    scores g_t are stationary with correlation shorter than the window. Nothing is assumed
    about ε being white, or independent of ψ. Both fail here: ε is the noise filtered by
    D_l (lag-1 correlation about −0.36 on the paper's example), and the noise also moves
    the true plant's backlash, so its effect on β is not additive. Measured over 200 seeded
    runs at σ² = 5e-6 (benchmarks/calibration.py), the white formula λ̂ (ΨᵀΨ)⁻¹ gave a
    spread/std.err of 1.3-1.6, a middle Σ ψ_t ψ_sᵀ R̂_ε(t − s) that only accounts for the
    colour 1.2-1.4, and this one 1.0-1.05.

    The lagged products come from one FFT per column, so the cost is O(N log N) for any
    window. Raises ``numpy.linalg.LinAlgError`` for a singular ΨᵀΨ.
    """
    n, p = jac.shape
    m = covariance_lags(n) if lags is None else max(0, min(int(lags), n - 1))
    g = jac * eps[:, None]
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(g, size, axis=0)
    # lagged[τ, i, j] = Σ_t g_{t,i} g_{t+τ,j} for τ = 0 … M, one pair at a time (memory O(N))
    lagged = np.empty((m + 1, p, p))
    for i in range(p):
        for j in range(p):
            lagged[:, i, j] = np.fft.irfft(np.conj(spec[:, i]) * spec[:, j], size)[:m + 1]
    w = 1.0 - np.arange(m + 1) / (m + 1)
    middle = lagged[0] + np.tensordot(w[1:], lagged[1:] + lagged[1:].transpose(0, 2, 1), axes=1)
    middle = 0.5 * (middle + middle.T) * (n / max(n - p, 1))
    bread = np.linalg.inv(jac.T @ jac)
    cov = bread @ middle @ bread
    return 0.5 * (cov + cov.T)


def _stuck_gain(structure: ModelStructure, theta: np.ndarray) -> float:
    """|b̂(1)/â(1)|, the static gain of the linear part, for a backlash model (else 0)."""
    if structure.nonlinearity != "backlash":
        return 0.0
    num, den = structure.linear_polynomials(theta)
    dc = float(np.sum(den))
    return math.inf if dc == 0 else abs(float(np.sum(num)) / dc)


def gradient_warnings(jac: np.ndarray, names: Sequence[str], structure: ModelStructure,
                      theta: np.ndarray) -> tuple[str, ...]:
    """A warning when ψ grows without bound over the record, so V_N is practically not
    differentiable and Gauss–Newton steps (and the standard errors) cannot be trusted.

    The test is empirical: the RMS of a column of ψ over the last tenth of the samples
    against the largest RMS of a tenth in the first half, with :data:`PSI_GROWTH_LIMIT` as
    the bound (a column that is zero early, as ψ of ŵ is until the backlash first moves,
    gives no evidence of growth). For a
    backlash model the message names the mechanism: while the backlash is stuck the loop
    runs open with the static gain b̂(1)/â(1) of the linear part, and a gain of 1 or more
    amplifies the edge sensitivity on every stick/move cycle.
    """
    n = jac.shape[0]
    tenth = max(1, n // 10)
    chunks = np.array([np.sqrt(np.mean(jac[i:i + tenth] ** 2, axis=0))
                       for i in range(0, max(n - tenth, 0) + 1, tenth)])
    early = chunks[: max(1, len(chunks) // 2)].max(axis=0)  # the largest tenth of the first half
    last = np.sqrt(np.mean(jac[-tenth:] ** 2, axis=0))
    peak = np.max(np.abs(jac), axis=0)
    growing = [nm for nm, e, lt, pk in zip(names, early, last, peak)
               if not np.isfinite(pk) or (e > 0 and lt > PSI_GROWTH_LIMIT * e)]
    gain = _stuck_gain(structure, theta)
    if not growing:
        if gain < 1:
            return ()
        return (f"gradient may be unreliable: while the model's backlash is stuck its loop runs with "
                f"the static gain |b̂(1)/â(1)| = {gain:.3g} ≥ 1, which can amplify the edge "
                "sensitivity on every stick/move cycle (ψ stayed bounded on this record). If the run "
                "stalls, try the paper's memoryless gradient (6.11) or a shorter record",)
    worst = max(float(np.nanmax(peak)), 0.0) if np.isfinite(peak).any() else math.inf
    text = (f"unreliable gradient: ψ of {', '.join(hat(g) for g in growing)} grows without bound "
            f"over the record (largest |ψ| = {worst:.3g}), so V_N is practically not differentiable "
            "here and neither the steps nor the standard errors can be trusted")
    if gain >= 1:
        text += (f"; while the backlash is stuck the loop runs with the static gain "
                 f"|b̂(1)/â(1)| = {gain:.3g} ≥ 1, which amplifies the edge sensitivity on every "
                 "stick/move cycle")
    return (text + ". Try the paper's memoryless gradient (6.11), which does not carry the "
            "edge sensitivity through stuck samples, or a shorter record",)
