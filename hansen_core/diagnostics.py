"""What a residual and its Jacobian say about an estimate: optimality, identifiability,
the reliability of ψ, and the covariance of θ̂ under a coloured prediction error.

These are the numbers behind the optimizer's status (:mod:`hansen_core.optimizer`) and
the uncertainty it reports. Each function takes ``ε`` and ``ψ`` (the columns of the
parameters that move) and knows nothing of the problem that made them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .model import ModelStructure, hat

__all__ = ["optimality", "rank_deficiency", "identifiability_message", "unbounded_message", "covariance",
           "covariance_lags", "gradient_warnings", "RANK_TOLERANCE", "PSI_GROWTH_LIMIT",
           "ABSOLUTE_TOLERANCE", "InputDependence", "input_dependence", "DEPENDENCE_TESTS",
           "DEPENDENCE_LEVEL"]

#: A direction v of θ with vᵀ H̃ v below this (H̃ = H scaled to a unit diagonal) is not
#: determined by the data: V_N changes along it by less than 1e-12 of what it does along
#: a parameter alone, far below the noise and near the rounding of a 2000-sample sum.
RANK_TOLERANCE = 1e-12
#: A parameter whose typical change (max(|θ_j|, 0.1)) moves β(θ) by less than this fraction
#: of the size of the fitted signal is not determined by the data, whatever the other
#: columns of ψ: e.g. â and ŵ when b̂ ≈ 1e-18, where ψ's scale-free tests above see nothing.
ABSOLUTE_TOLERANCE = 1e-8
#: A linear part with a pole at this radius or beyond takes more than about 20 samples to
#: settle; its static gain does not describe a stuck backlash's loop (:func:`_stuck_gain`).
SETTLING_RADIUS = 0.9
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


def rank_deficiency(jac: np.ndarray, names: Sequence[str], scales: np.ndarray | None = None,
                    size: float | None = None) -> tuple[str, ...]:
    """The parameters V_N does not determine at this θ: ``()`` when H (5.10) has full rank.

    A column of ψ that is zero — or, given the parameters' typical changes ``scales`` and
    the norm ``size`` of the fitted signal, one whose ``‖ψ_j‖ scale_j`` is below
    :data:`ABSOLUTE_TOLERANCE` × ``size`` — names its parameter alone. Otherwise H is scaled
    to a unit diagonal and each eigenvector with an eigenvalue below :data:`RANK_TOLERANCE`
    names the parameters that carry it (|component| ≥ 0.3): a combination of them changes
    β(θ) by nothing the data can see.
    """
    norms = np.linalg.norm(jac, axis=0)
    negligible = ~(norms > 0)
    if scales is not None and size is not None and size > 0:
        negligible |= norms * np.asarray(scales, dtype=float) <= ABSOLUTE_TOLERANCE * size
    zero = [n for n, z in zip(names, negligible) if z]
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
    """Why ``names`` are not identifiable, in the model's terms (the nonlinearity's record
    says why its parameter may not be), with what to try."""
    kind = structure.kind
    listed = ", ".join(hat(n) for n in names)
    text = f"V_N does not depend on {listed} at this θ"
    first = structure.nl_index
    ours = [i for i, par in enumerate(kind.parameters) if par in names]
    if ours:
        i = ours[0]
        text += " — " + kind.unidentified.format(label=hat(kind.parameters[i]),
                                                 value=float(theta[first + i]))
    else:
        text += " — the excitation does not separate them; excite the loop more, or hold one fixed"
    return text


def unbounded_message(name: str, side: int, structure: ModelStructure, theta: np.ndarray) -> str:
    """Why the data do not bound the parameter ``name`` on one ``side`` (+1: from above) —
    V_N does not change at all when it moves that way —, in the model's terms, with what to try."""
    j = structure.param_names.index(name)
    value = float(theta[j])
    label = hat(name)
    way = "above" if side > 0 else "below"
    if name in structure.kind.parameters and side > 0:
        return structure.kind.unbounded.format(label=label, value=value)
    return (f"the data do not bound {label} from {way}: V_N does not change when {label} moves {way} "
            f"{value:.4g}; excite the loop more, or hold it fixed")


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


def _stuck_gain(structure: ModelStructure, theta: np.ndarray, controller=None) -> float:
    """The loop gain while a backlash model is stuck, |C(1) b̂(1)/â(1)| (C = 1 when not
    given), or 0 where that gain does not describe the loop: no backlash, no feedback (the
    direct method), a linear part whose output does not settle while the backlash is stuck
    (a pole at radius :data:`SETTLING_RADIUS` or beyond, e.g. an integrator: it ramps, and
    the loop moves the backlash again long before the static gain is reached), or a
    controller with integral action (its output ramps likewise)."""
    if not structure.kind.holds:
        return 0.0
    num, den = structure.linear_polynomials(theta)
    if not structure.open_loop_radius(theta) < SETTLING_RADIUS:
        return 0.0
    c_gain = 1.0
    if controller is not None:
        dc = float(np.sum(controller.den))
        if abs(dc) <= 1e-9 * float(np.sum(np.abs(controller.den))):
            return 0.0
        c_gain = abs(float(np.sum(controller.num)) / dc)
    return c_gain * abs(float(np.sum(num)) / float(np.sum(den)))


def gradient_warnings(jac: np.ndarray, names: Sequence[str], structure: ModelStructure,
                      theta: np.ndarray, controller=None, closed_loop: bool = True) -> tuple[str, ...]:
    """A warning when ψ grows without bound over the record, so V_N is practically not
    differentiable and Gauss–Newton steps (and the standard errors) cannot be trusted.

    The test is empirical: the RMS of a column of ψ over the last tenth of the samples
    against the largest RMS of a tenth in the first half, with :data:`PSI_GROWTH_LIMIT` as
    the bound (a column that is zero early, as ψ of ŵ is until the backlash first moves,
    gives no evidence of growth). For a
    backlash model in a closed model loop (the Hansen scheme: ``closed_loop``, with the loop's
    ``controller`` C) the message names the mechanism: while the backlash is stuck the loop runs
    with the static gain |C(1) b̂(1)/â(1)| (:func:`_stuck_gain`), and a gain of 1 or more
    amplifies the edge sensitivity on every stick/move cycle; that gain alone gives a milder
    warning. The direct method's model runs open loop and gets neither.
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
    gain = _stuck_gain(structure, theta, controller) if closed_loop else 0.0
    if not growing:
        if gain < 1:
            return ()
        return (f"gradient may be unreliable: while the model's backlash is stuck its loop runs with "
                f"the static gain |C(1) b̂(1)/â(1)| = {gain:.3g} ≥ 1, which can amplify the edge "
                "sensitivity on every stick/move cycle (ψ stayed bounded on this record). If the run "
                "stalls, try the paper's memoryless gradient (6.11) or a shorter record",)
    worst = max(float(np.nanmax(peak)), 0.0) if np.isfinite(peak).any() else math.inf
    text = (f"unreliable gradient: ψ of {', '.join(hat(g) for g in growing)} grows without bound "
            f"over the record (largest |ψ| = {worst:.3g}), so V_N is practically not differentiable "
            "here and neither the steps nor the standard errors can be trusted")
    if gain >= 1:
        text += (f"; while the backlash is stuck the loop runs with the static gain "
                 f"|C(1) b̂(1)/â(1)| = {gain:.3g} ≥ 1, which amplifies the edge sensitivity on every "
                 "stick/move cycle")
    return (text + ". Try the paper's memoryless gradient (6.11), which does not carry the "
            "edge sensitivity through stuck samples, or a shorter record",)


#: The functions of the standardised input x whose past ε must not depend on, after Billings
#: and Voon ("Structure detection and model validity tests in the identification of
#: nonlinear systems", IEE Proc. D 130, 1983; "Correlation based model validity tests for
#: non-linear models", Int. J. Control 44, 1986): x itself (the linear test of MATLAB's
#: ``resid``), and x² − 1 and x³ − 3x (Hermite polynomials: for a Gaussian x uncorrelated
#: with x and with each other), which see an even and an odd nonlinearity the model misses.
#: (Their ε² tests are left out: in the Hansen scheme the noise reaches ε through the plant's
#: nonlinearity, so ε² depends on α even for the right model.)
DEPENDENCE_TESTS = ("linear", "quadratic", "cubic")
#: The joint level of :class:`InputDependence`: a right model is flagged in about 1 % of
#: data sets, whatever the number of lags and tests (Bonferroni).
DEPENDENCE_LEVEL = 0.99


def _standard_normal_quantile(p: float) -> float:
    from scipy.special import ndtri  # imported on use, like the other scipy modules (lti.filter)

    return float(ndtri(p))


@dataclass(frozen=True)
class InputDependence:
    """Whether the prediction error ε depends on the past of the input x of the fitted map.

    Attributes
    ----------
    lags : 0 … M: the correlation at lag τ is that of ε_t with f(x)_{t−τ}, the input's past.
    tests : the functions f (:data:`DEPENDENCE_TESTS`).
    correlation : (tests, M + 1) normalized cross-correlations ``Σ ε_t f_{t−τ} / (N σ_ε σ_f)``.
    sigma : their standard deviations if ε were independent of x, after the fit (see
        :func:`input_dependence`).
    level : the joint level of :attr:`independent`.
    """

    lags: np.ndarray
    tests: tuple[str, ...]
    correlation: np.ndarray
    sigma: np.ndarray
    level: float = DEPENDENCE_LEVEL

    def joint_z(self, tests: int | None = None) -> float:
        """The multiple of σ that all ``tests`` × (M + 1) correlations stay within together with
        probability :attr:`level` (Bonferroni)."""
        m = (tests or len(self.tests)) * self.lags.size
        return _standard_normal_quantile(1 - (1 - self.level) / (2 * m))

    def outside(self, test: str | None = None) -> list[tuple[str, int]]:
        """``(test, lag)`` of the correlations outside the joint band (of ``test`` alone: its
        own joint band over the lags)."""
        rows = range(len(self.tests)) if test is None else [self.tests.index(test)]
        z = self.joint_z(1 if test is not None else None)
        return [(self.tests[i], int(self.lags[k])) for i in rows
                for k in np.flatnonzero(np.abs(self.correlation[i]) > z * self.sigma[i])]

    @property
    def independent(self) -> bool:
        """No correlation of any test outside the joint band."""
        return not self.outside()


def _lagged(spec_a: np.ndarray, spec_b: np.ndarray, size: int, n: int, lo: int, hi: int) -> np.ndarray:
    """``(1/N) Σ_t a_t b_{t+m}`` for m = lo … hi from the two spectra (rfft of length ``size``)."""
    full = np.fft.irfft(np.conj(spec_a) * spec_b, size) / n
    m = np.arange(lo, hi + 1)
    return full[m % size]


def input_dependence(eps: np.ndarray, jac: np.ndarray | None, x: np.ndarray, lags: int = 25,
                     tests: Sequence[str] = DEPENDENCE_TESTS,
                     level: float = DEPENDENCE_LEVEL) -> InputDependence:
    """Cross-correlations of ε with functions of the past of x, with the bands they would
    have if ε did not depend on x.

    For a statistic ``S_τ = (1/N) Σ ε_t f_{t−τ}`` of two independent stationary series the
    variance is ``(1/N) Σ_k r_ε(k) r_f(k)`` (Bartlett), here with a Bartlett window of
    W = max(2M, ⌈√N⌉) lags. ε comes from a fit, though: at θ̂ it is orthogonal to the columns
    of ψ (5.8), so ``S_τ`` equals the correlation of ε with ``f̃_τ``, the lagged f with its
    projection on the columns of ψ removed, and that is the series whose autocorrelation
    enters the variance. Without it, a lightly filtered ε against a high-pass α (a PI
    controller's V_l) gets a band several times too narrow: 60 % false alarms on right models
    in benchmarks/honesty.py. Every term comes from FFTs of ε, f and ψ, so memory is O(N p).

    Parameters
    ----------
    eps : (N,) prediction error at θ̂.  jac : (N, p) ψ at θ̂ (None: no fit to account for).
    x : (N,) the input of the fitted map (α for the Hansen scheme).  lags : M.
    """
    n = eps.size
    e0 = np.asarray(eps, dtype=float) - float(np.mean(eps))
    xs = np.asarray(x, dtype=float) - float(np.mean(x))
    sd = float(np.sqrt(np.mean(xs ** 2)))
    xs = xs / sd if sd > 0 else xs
    basis = {"linear": xs, "quadratic": xs ** 2 - 1.0, "cubic": xs ** 3 - 3.0 * xs}
    fs = np.array([basis[t] for t in tests])
    fs -= fs.mean(axis=1, keepdims=True)
    m = int(lags)
    w_lags = max(2 * m, math.ceil(math.sqrt(n)))
    w_lags = min(w_lags, n - 1)
    size = 1 << (n + m + w_lags + 1).bit_length()
    spec_e = np.fft.rfft(e0, size)
    spec_f = np.fft.rfft(fs, size, axis=1)
    r_e = _lagged(spec_e, spec_e, size, n, 0, w_lags)
    window = 1.0 - np.arange(w_lags + 1) / (w_lags + 1)
    weights = np.concatenate([[1.0], 2.0 * window[1:]]) * r_e  # Σ over ±k as 2 Σ over k > 0
    corr = np.empty((len(tests), m + 1))
    sigma = np.empty((len(tests), m + 1))
    use_jac = jac is not None and jac.size and np.isfinite(jac).all()
    if use_jac:
        spec_p = np.fft.rfft(np.asarray(jac, dtype=float).T, size, axis=1)
        p = spec_p.shape[0]
        gram = np.asarray(jac, dtype=float).T @ np.asarray(jac, dtype=float)
        ginv = np.linalg.pinv(gram)
        c_pp = np.array([[_lagged(spec_p[i], spec_p[j], size, n, 0, w_lags) for j in range(p)]
                         for i in range(p)])  # (p, p, W+1)
        taus = np.arange(m + 1)[:, None]
        ks = np.arange(w_lags + 1)[None, :]
    for i in range(len(tests)):
        s_tau = _lagged(spec_f[i], spec_e, size, n, 0, m)
        r_f = _lagged(spec_f[i], spec_f[i], size, n, 0, w_lags)
        r_x = np.broadcast_to(r_f, (m + 1, w_lags + 1)).copy()
        if use_jac:
            c_fp = np.array([_lagged(spec_f[i], spec_p[j], size, n, -w_lags, m + w_lags)
                             for j in range(p)])  # (p, 2W + M + 1), m = −W … M + W
            b = n * c_fp[:, w_lags:w_lags + m + 1].T @ ginv  # (M+1, p): G⁻¹ Ψᵀ f_τ per lag
            plus = c_fp[:, (taus + ks) + w_lags]  # (p, M+1, W+1)
            minus = c_fp[:, (taus - ks) + w_lags]
            r_x -= np.einsum("tj,jtk->tk", b, plus + minus)
            r_x += np.einsum("tj,tl,jlk->tk", b, b, c_pp)
        var = (r_x @ weights) / n
        scale = math.sqrt(max(float(r_e[0]) * float(r_f[0]), 0.0))
        if scale > 0:
            corr[i] = s_tau / scale
            sigma[i] = np.sqrt(np.maximum(var, 1e-30 * scale ** 2 / n)) / scale
        else:
            corr[i] = 0.0
            sigma[i] = 1.0
    return InputDependence(np.arange(m + 1), tuple(tests), corr, sigma, level)
