"""What the noise does to θ̂: the scheme's bias at a finite SNR and the spread of θ̂, from
re-simulating the identified loop.

The small-noise theory behind the standard errors (section 4.2 b linearises R around its
trajectory) leaves out that the noise also passes through the plant's nonlinearity: the
noise in u dithers the backlash, so E[β | α] is not R(θ)α and the estimate is biased by an
amount of order σ² that does not shrink with N — at the paper's σ² = 5·10⁻⁵ about one
standard error of b̂ and ŵ, and there the 95 % interval covers the truth in 72–80 % of runs.

:func:`linear_response` measures that bias at θ̂. It estimates the noise model
(:func:`hansen_core.noise.estimate_noise`), draws K realizations v_k, re-simulates the loop
[P(θ̂), C] with the measured references and noise +v_k and −v_k
(:meth:`~hansen_core.problems.HansenProblem.resampled`), and takes one Gauss–Newton step
from θ̂ on each: ``δ± = Ψ⁺ ε*(±v)``, with Ψ⁺ the pseudo-inverse of ψ at θ̂. In the antithetic
pair the terms odd in v cancel in ``(δ+ + δ−)/2`` — what is left is the bias, with a
Monte Carlo error far below its size — and ``(δ+ − δ−)/2`` is the linear response of θ̂ to
v_k, whose second moment over the pairs is the covariance of θ̂ as the re-simulated loop
sees it (no lag window, unlike the sandwich of :func:`hansen_core.diagnostics.covariance`).

Measured on the paper's example (100 seeds, exact ψ): the bias of ŵ over the runs is
−1.0·10⁻⁴ at σ² = 5·10⁻⁶ and −9.1·10⁻⁴ at 5·10⁻⁵; this estimates −1.04·10⁻⁴ and
−8.5·10⁻⁴ from one data set each, ±0.1 standard errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .noise import NoiseModel, estimate_noise

__all__ = ["LinearResponse", "linear_response", "smoothed_hessian", "pooled_variance", "pairs_for",
           "PAIRS", "LARGE_N_PAIRS", "SANDWICH_WEIGHT", "SEED"]

#: Antithetic pairs of re-simulations: 64 for records of up to 4000 samples (about 15 ms at
#: N = 2000), 16 up to 50 000, 4 beyond (where each pair costs more and averages more samples).
PAIRS = 64
LARGE_N_PAIRS = 4
PAIRS_BY_LENGTH = ((4_000, 64), (50_000, 16))
#: The re-simulated covariance counts as this many pairs' worth against the sandwich's when
#: the two are pooled (:func:`pooled_variance`).
SANDWICH_WEIGHT = 16


def pairs_for(n: int) -> int:
    """The antithetic pairs :func:`linear_response` draws for a record of ``n`` samples."""
    for limit, k in PAIRS_BY_LENGTH:
        if n <= limit:
            return k
    return LARGE_N_PAIRS


def pooled_variance(sandwich: np.ndarray, simulated: np.ndarray, pairs: int) -> np.ndarray:
    """``(K var_sim + K0 var_sandwich) / (K + K0)`` with K the pairs and K0 =
    :data:`SANDWICH_WEIGHT`: the re-simulated variance has no lag window to miss a long memory
    of ψ (the sandwich's middle underestimates the spread by up to 20 % with a PI controller),
    but scatters by √(2/K); the sandwich scatters little but may be biased. With 64 pairs the
    re-simulation carries four fifths of the weight, with 4 one fifth."""
    return (pairs * simulated + SANDWICH_WEIGHT * sandwich) / (pairs + SANDWICH_WEIGHT)
#: The seed of the re-simulations' noise: the same data give the same check.
SEED = 20240607


@dataclass(frozen=True)
class LinearResponse:
    """The response of θ̂ to the noise, from :func:`linear_response` (free parameters only;
    fixed ones are 0).

    Attributes
    ----------
    bias : the estimate's bias at θ̂ (the mean of the pairs' even parts).
    bias_sd : the Monte Carlo standard error of ``bias``.
    second_order : the RMS of the pairs' even parts: the size of the response of θ̂ that is
        not linear in the noise (its mean is the bias; its scatter says more).
    snr_db : the SNR the noise model gives, ``10 log10(mean y₀² / var v)`` with y₀ the output
        of the re-simulated loop without noise (as :func:`hansen_core.study.sigma2_for_snr`
        defines it).
    covariance : the covariance of the linear response of θ̂ to the noise.
    noise : the noise model the re-simulations used.  pairs : pairs used (of those asked
    for, some may have diverged).
    """

    bias: np.ndarray
    bias_sd: np.ndarray
    covariance: np.ndarray
    noise: NoiseModel
    pairs: int
    second_order: np.ndarray | None = None
    snr_db: float = math.inf

    @property
    def std_errors(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))


def smoothed_hessian(problem, theta: np.ndarray, free: np.ndarray, steps: np.ndarray) -> np.ndarray | None:
    """The curvature of V_N at θ on the scale ``steps`` (one per free parameter, e.g. the
    standard errors): central differences of the gradient ``V_N' = −(1/N) ψᵀ ε`` (5.8),
    ``H[:, j] = (V_N'(θ + h_j e_j) − V_N'(θ − h_j e_j)) / 2h_j``, symmetrised (free × free).

    Gauss–Newton's H = (1/N) Σ ψψᵀ (5.10) is V_N's curvature where V_N is smooth; a backlash
    makes V_N piecewise smooth, with kinks where a mode switch moves past a sample, and over
    the range a noisy θ̂ wanders (a standard error) those kinks flatten V_N: the differences
    of the gradient see them, ψψᵀ does not. On the honesty benchmark at 24 dB this takes the
    spread of ŵ over its standard error from 1.33 to 1.15 (second-order plant), 1.35 to 1.22
    (integrator). None when a difference cannot be evaluated (a point outside the model set).
    """
    idx = np.flatnonzero(free)
    lower = problem.structure.lower_bounds()
    h_mat = np.empty((idx.size, idx.size))
    for col, (j, h) in enumerate(zip(idx, steps)):
        if not (np.isfinite(h) and h > 0):
            return None
        h = max(float(h), 1e-7 * max(abs(float(theta[j])), 0.1))  # above rounding, for tiny σ
        grads = []
        for sign in (1.0, -1.0):
            cand = np.array(theta, dtype=float)
            cand[j] += sign * h
            cand = np.maximum(cand, lower)
            if problem.infeasibility(cand) is not None:
                return None
            res = problem.residual(cand, jacobian=True)
            if not res.usable:
                return None
            grads.append(-(res.jac[:, idx].T @ res.eps) / res.eps.size)
        width = (float(np.maximum(theta[j] + h, lower[j])) - float(np.maximum(theta[j] - h, lower[j])))
        if not width > 0:
            return None
        h_mat[:, col] = (grads[0] - grads[1]) / width
    return 0.5 * (h_mat + h_mat.T)


def linear_response(problem, theta: np.ndarray, jac: np.ndarray, free: np.ndarray,
                    pairs: int | None = None, seed: int = SEED,
                    hessian: np.ndarray | None = None) -> LinearResponse | None:
    """Bias and covariance of θ̂ at ``theta`` by antithetic re-simulation (module docstring).

    ``jac`` is ψ at θ (all parameters), ``free`` the mask of the parameters that move;
    ``hessian`` (free × free) replaces ψᵀψ/N in the one step from θ (e.g. the
    :func:`smoothed_hessian`). Returns None when the problem cannot re-simulate its loop (the
    direct method without its controller) or every re-simulated loop diverged.
    """
    if not problem.can_resample:
        return None
    theta = np.asarray(theta, dtype=float)
    p = theta.size
    noise = estimate_noise(problem.data, problem.structure, theta)
    zeros = np.zeros(p)
    if not noise.sigma2 > 0:
        return LinearResponse(zeros, zeros.copy(), np.zeros((p, p)), noise, 0)
    n = problem.data.n
    clean = problem.resampled(theta, np.zeros(n))
    power = float(np.mean(clean.data.y ** 2)) if clean is not None else 0.0
    snr_db = 10.0 * math.log10(power / noise.variance) if power > 0 else -math.inf
    k = pairs if pairs is not None else pairs_for(n)
    jf = jac[:, free]
    if hessian is None:
        pinv = np.linalg.pinv(jf)
    else:
        pinv = np.linalg.solve(hessian, jf.T) / n
    # Where the fitted map's input carries the noise (α of a nonlinear controller, section
    # 4.2), ψ of a re-simulated data set differs from ψ at θ̂, and the product of the two
    # first-order errors — the errors-in-variables bias — is what a step with the fixed ψ would
    # miss: each step then takes its own data set's ψ.
    own = bool(getattr(problem, "noisy_input", False))

    def step(other_res) -> np.ndarray:
        if not own:
            return pinv @ other_res.eps
        j = other_res.jac[:, free]
        if hessian is None:
            return np.linalg.lstsq(j, other_res.eps, rcond=None)[0]
        return np.linalg.solve(hessian, j.T @ other_res.eps) / n
    rng = np.random.default_rng(seed)
    even, odd = [], []
    for _ in range(k):
        v = noise.sample(rng, n)
        steps = []
        for sign in (1.0, -1.0):
            other = problem.resampled(theta, sign * v)
            if other is None:
                break
            res = other.residual(theta, jacobian=own)
            if not res.usable or not np.isfinite(res.eps).all():
                break
            steps.append(step(res))
        if len(steps) == 2:
            even.append(0.5 * (steps[0] + steps[1]))
            odd.append(0.5 * (steps[0] - steps[1]))
    if not even:
        return None
    even_a, odd_a = np.array(even), np.array(odd)
    bias, bias_sd, cov = zeros.copy(), zeros.copy(), np.zeros((p, p))
    bias[free] = even_a.mean(axis=0)
    if len(even) > 1:
        bias_sd[free] = even_a.std(axis=0, ddof=1) / np.sqrt(len(even))
    cov[np.ix_(free, free)] = odd_a.T @ odd_a / len(odd)
    second = zeros.copy()
    second[free] = np.sqrt(np.mean(even_a ** 2, axis=0))
    return LinearResponse(bias, bias_sd, cov, noise, len(even), second, snr_db)
