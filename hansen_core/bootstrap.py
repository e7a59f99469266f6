"""A parametric bootstrap of the identified closed loop: intervals that hold where the
small-noise theory behind the standard errors does not (low SNR, where the scheme is biased;
a backlash whose stuck loop gain makes ψ explode).

Each of B resamples re-simulates the loop [P(θ̂), C] (Figure 1.1) with the measured
references and a new realization of the estimated noise (:mod:`hansen_core.noise`), and
identifies it again by Gauss–Newton from θ̂ with the same model, gradient and data filter.
The spread of the B estimates θ̂* is the standard error; their mean minus θ̂ the bias; the
95 % interval is the basic bootstrap interval ``[2θ̂ − q*_0.975, 2θ̂ − q*_0.025]``, which
corrects for the bias and for a skewed distribution, cut at the model set's bounds (ŵ ≥ 0).
The compiled kernel runs every refit, so B = 200 takes about a second at N = 2000.

References: Efron & Tibshirani, *An Introduction to the Bootstrap* (1993), ch. 6 and 13
(the parametric bootstrap, the basic interval); for closed-loop identification, resampling
the loop rather than the data keeps the dependence of u on the noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from . import _validate
from ._threads import map_on_copies
from .errors import HansenError
from .noise import NoiseModel, estimate_noise
from .optimizer import IdentificationResult, gauss_newton

__all__ = ["BootstrapResult", "bootstrap", "MAX_RESAMPLES", "MIN_CONVERGED_SHARE"]

MAX_RESAMPLES = 10_000
#: The share of resamples whose refit must converge for the intervals to be trusted.
MIN_CONVERGED_SHARE = 0.9


@dataclass(frozen=True)
class BootstrapResult:
    """The parametric bootstrap of one estimate (:func:`bootstrap`).

    Attributes
    ----------
    theta : θ̂, the estimate that was resampled.  param_names : names in θ order.
    samples : (B', p) the estimates θ̂* of the resamples whose refit converged.
    resamples : B, the resamples drawn.  failed : those whose loop diverged or whose refit
        did not converge.  noise : the noise model of the resamples.
    fixed : parameters held fixed (no interval).  lower_bounds : the model set's bounds.
    """

    theta: np.ndarray
    param_names: tuple[str, ...]
    samples: np.ndarray
    resamples: int
    failed: int
    noise: NoiseModel
    fixed: tuple[str, ...] = ()
    lower_bounds: np.ndarray | None = None

    @property
    def converged(self) -> int:
        return int(self.samples.shape[0])

    @property
    def bias(self) -> np.ndarray:
        """Mean of θ̂* minus θ̂ (NaN without samples)."""
        if not self.converged:
            return np.full(self.theta.size, np.nan)
        return self.samples.mean(axis=0) - self.theta

    @property
    def std_errors(self) -> np.ndarray:
        """The standard deviation of θ̂* (NaN for fixed parameters, or with fewer than 2)."""
        if self.converged < 2:
            return np.full(self.theta.size, np.nan)
        sd = self.samples.std(axis=0, ddof=1)
        return np.where([n in self.fixed for n in self.param_names], np.nan, sd)

    @property
    def trusted(self) -> bool:
        """Whether at least :data:`MIN_CONVERGED_SHARE` of the refits converged (and 20 or more)."""
        return self.converged >= max(20, math.ceil(MIN_CONVERGED_SHARE * self.resamples))

    @property
    def note(self) -> str:
        """Why the bootstrap's intervals cannot be trusted, or ""."""
        if self.trusted:
            return ""
        return (f"only {self.converged} of {self.resamples} refits converged: the bootstrap distribution is "
                "that of the refits that did, which may not be that of the estimate; the loop is hard to "
                "identify near θ̂ (see the run's warnings)")

    def corrected(self) -> np.ndarray:
        """θ̂ minus the bootstrap bias, inside the model set's bounds."""
        lower = self.lower_bounds if self.lower_bounds is not None else np.full(self.theta.size, -np.inf)
        return np.maximum(self.theta - np.nan_to_num(self.bias), lower)

    def intervals(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Basic bootstrap intervals ``[2θ̂ − q*_{1−α/2}, 2θ̂ − q*_{α/2}]`` of the free parameters,
        cut at the model set's lower bounds (none with fewer than 2 converged refits).

        Where the refits pile up on a bound (at least (1 − level)/2 of them on it, e.g. ŵ = 0 of a
        backlash model of a nearly linear plant) the basic interval fails — it mirrors the pile
        onto the bound and shrinks to a point (Andrews, Econometrica 68, 2000) — and the
        percentile interval ``[bound, q*_{1−α/2}]`` is given instead."""
        level = _validate.real("level", level, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        if self.converged < 2:
            return {}
        tail = (1 - level) / 2
        lo_q, hi_q = np.quantile(self.samples, [tail, 1 - tail], axis=0)
        lower = self.lower_bounds if self.lower_bounds is not None else np.full(self.theta.size, -np.inf)
        out = {}
        for j, name in enumerate(self.param_names):
            if name in self.fixed:
                continue
            bound = float(lower[j])
            if np.isfinite(bound) and np.mean(self.samples[:, j] <= bound + 1e-12 * max(1.0, abs(bound))) >= tail:
                out[name] = (bound, float(max(hi_q[j], bound)))
                continue
            a, b = 2 * self.theta[j] - hi_q[j], 2 * self.theta[j] - lo_q[j]
            out[name] = (float(max(a, bound)), float(max(b, bound)))
        return out

    def to_json_dict(self) -> dict[str, Any]:
        sd, bias = self.std_errors, self.bias
        return {"resamples": self.resamples, "converged": self.converged, "failed": self.failed,
                "trusted": self.trusted, "note": self.note, "noise": self.noise.to_dict(),
                "bias": {k: float(b) for k, b in zip(self.param_names, bias) if np.isfinite(b)},
                "std_errors": {k: float(s) for k, s in zip(self.param_names, sd) if np.isfinite(s)},
                "intervals_95": {k: list(v) for k, v in self.intervals(0.95).items()}}


def bootstrap(problem, result: IdentificationResult, resamples: int = 200, *, seed: int = 0,
              jobs: int = 1, iterations: int = 50,
              progress: Callable[[int, int], Any] | None = None,
              stop: Callable[[], bool] | None = None) -> BootstrapResult:
    """Resample the identified loop ``resamples`` times and refit each (module docstring).

    Parameters
    ----------
    problem : the problem ``result`` was fitted on (it must be able to re-simulate its loop:
        the Hansen scheme, or the direct method given the controller).
    result : the estimate to resample (its θ̂, fixed parameters and noise model).
    resamples : B, 1 … :data:`MAX_RESAMPLES` (a few hundred for 95 % intervals).
    seed : seed of the resamples' noise (one stream per resample: the same for any ``jobs``).
    jobs : threads (the compiled loop releases the GIL); each refits on its own copy.
    iterations : most Gauss–Newton steps of a refit (it starts at θ̂).
    progress : called as ``progress(done, total)`` from the calling thread (``jobs == 1``).
    stop : called between resamples; True ends the bootstrap with the resamples done so far.
    """
    resamples = _validate.integer("resamples", resamples, lo=1, hi=MAX_RESAMPLES)
    jobs = _validate.integer("jobs", jobs, lo=1, hi=64)
    seed = _validate.integer("seed", seed, lo=0)
    if not problem.can_resample:
        raise HansenError("the bootstrap re-simulates the closed loop, which needs the controller that "
                          "ran it; this problem has none (give the direct method the factors of C)")
    theta = np.asarray(result.theta, dtype=float)
    noise = result.noise if result.noise is not None else estimate_noise(problem.data, problem.structure,
                                                                         theta)
    fixed = tuple(result.fixed)
    streams = np.random.SeedSequence(seed).spawn(resamples)
    n = problem.data.n

    def one(own, k: int) -> np.ndarray | None:
        v = noise.sample(np.random.default_rng(streams[k]), n)
        other = own.resampled(theta, v)
        if other is None:
            return None
        try:
            refit = gauss_newton(other, theta, fixed=fixed, iterations=iterations, check=False, confirm=False)
        except (HansenError, ArithmeticError, np.linalg.LinAlgError):
            return None
        return refit.theta if refit.success else None

    pairs = map_on_copies(problem, resamples, one, jobs, progress=progress, stop=stop)
    done = len(pairs)
    samples = np.array([t for _, t in pairs if t is not None]).reshape(-1, theta.size)
    return BootstrapResult(theta=theta, param_names=result.param_names, samples=samples, resamples=done,
                           failed=done - samples.shape[0], noise=noise, fixed=fixed,
                           lower_bounds=problem.structure.lower_bounds())
