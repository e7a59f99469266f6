"""Damped Gauss–Newton (5.7)-(5.10) for any identification problem, and its result.

The criterion is ``V_N(θ) = (1/2N) Σ ε_t²`` (5.7) with ``ε = L[β − β(θ)]`` and a
stable data filter L (default 1). Each iteration takes the step (5.9)

    θ[i+1] = θ[i] − γ H_i⁻¹ V_N'(θ[i]),   V_N' = −(1/N) Σ ε ψ  (5.8),
    H_i = (1/N) Σ ψ ψᵀ                                        (5.10),

with ψ = L ∂β(θ)/∂θ. Safeguards: the nonlinearity parameter is projected onto
its bound (ŵ ≥ 0); a step that leaves the model set (unstable linear part, a
model loop with C that is unstable or diverges, a ψ that overflows) or raises V_N is
halved until it does not; a singular H is pseudo-inverted. Not converging is a status of
the result, never an exception or a NaN.

The pieces, laid out as in ``scipy.optimize.least_squares``:

* :func:`gauss_newton_direction` — the step (5.9)-(5.10) at one point;
* :func:`check_termination` — the pure stopping test of one step (MINPACK's xtol, ftol,
  gtol, and the stall);
* :class:`GaussNewtonRun` — an iterator of Gauss–Newton iterates whose whole state
  (:class:`RunState`, a few numbers and the history) can be kept and resumed: a whole run,
  step mode (one iterate per click), multi-start and the command line all step through it;
* the assessment of the end point, which a *success* must pass: V_N is probed next to θ̂
  (backlash mode switches put kinks into V_N that ψ does not see), every parameter must
  change V_N — on both sides —, and ε must not depend on the past of the map's input
  (:func:`hansen_core.diagnostics.input_dependence`: a converged point that fails it is a
  local minimum or a wrong model, status "inadequate"); then the standard errors, and the
  scheme's bias at this SNR (:mod:`hansen_core.uncertainty`), which corrects the intervals.

The problem is anything with the :class:`hansen_core.problems.Problem` protocol.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, Iterator, NamedTuple, Sequence

import numpy as np

from . import _validate, diagnostics
from .errors import HansenError
from .estimators import estimator_of
from .noise import innovation_kurtosis
from .problems import Problem, Residual, is_exact_fit
from .starts import start_points
from .uncertainty import LinearResponse, linear_response, pooled_variance, smoothed_hessian

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

    from .noise import NoiseModel

__all__ = ["IterationRecord", "IdentificationResult", "gauss_newton", "result_from_history",
           "STATUS_MESSAGES", "TERMINATION_MESSAGES", "criterion", "gauss_newton_direction",
           "check_termination", "StepOutcome", "GaussNewtonRun", "RunState", "Options",
           "assess_uncertainty", "confirm_minimum"]

STATUS_MESSAGES = {
    "converged": "converged",
    "inadequate": "not adequate: Gauss–Newton converged, but ε still depends on the input of "
                  "the fitted map, so this is a local minimum of V_N or the model structure is wrong",
    "local_minimum": "local minimum: Gauss–Newton converged, but from a start near θ̂ it reaches a "
                     "markedly lower V_N",
    "stalled": "stalled: V_N no longer fell before the optimality tests were met",
    "not_identifiable": "not identifiable",
    "diverged": "diverged: every step along the Gauss–Newton direction leaves the model set or "
                "makes the model loop diverge",
    # not "stopped": that word is the user's Stop alone, in every interface
    "max_iterations": "iteration limit: the most iterations allowed were taken before convergence",
    "stopped": "stopped by the user",
}
#: A remaining Gauss–Newton step no larger than this many standard errors (in every
#: parameter) is statistically nothing: a run that cannot take it, whose probes find no
#: lower V_N and whose ε is independent of the input (so that it is noise, and the
#: standard errors are those of noise), has converged as far as the data can tell
#: ("noise"). Measured on the paper's example over 40 seeds at σ² = 5e-6 and 5e-5: such
#: stalls end 0.003-0.07 σ from the Gauss–Newton minimum.
NOISE_STEP = 0.1
#: Which test ended a converged run, as :attr:`IdentificationResult.termination` names it.
TERMINATION_MESSAGES = {
    "xtol": "the Gauss–Newton step is below xtol relative to θ",
    "ftol": "V_N fell by less than ftol of itself and the Gauss–Newton model predicts no more",
    "gtol": "the prediction error is orthogonal to ψ (first-order optimality below gtol)",
    "zero_cost": "the prediction error is zero",
    "noise": "no step lowers V_N, ε is independent of the input and looks like Gaussian noise, and the "
             "remaining Gauss–Newton "
             f"step is below {NOISE_STEP:g} standard errors of θ̂ (V_N has kinks at its noise floor, "
             "where backlash modes switch, that the Gauss–Newton model does not see)",
    "bound": "every free parameter is held on its bound",
}
#: What to try, per status that is not a success.
ADVICE = {
    # worded for every interface: "starts" is the option's name in the library (starts=K),
    # on the command line (--starts K) and on the dashboard's Identification page
    "stalled": "try another θ0 or several starts, or a smaller step γ",
    "inadequate": "try several starts to look for a lower minimum, or another model "
                  "structure; the validation shows which test fails",
    "local_minimum": "use several starts (the option starts = K), which keep the lowest",
    "diverged": "θ is at the edge of the model set: try another θ0",
    "max_iterations": "raise the iteration limit, or start closer",
    "not_identifiable": "",
    "stopped": "",
}
#: The relative sizes of the probes that check a converged or stalled run against V_N: the
#: small ones find the kinks next to θ that ψ does not see, the large ones the lower V_N just
#: past a local minimum's rim (on the honesty benchmark, noise-free loops whose runs stopped
#: 1–10 % from the truth at a V_N far above the exact fit).
PROBE_SCALES = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
#: From this scale on the probes leave out the random directions (the axes, the principal
#: axes of H and the steepest descent find a local minimum's rim; the random ones the kinks).
WIDE_PROBE = 1e-2
#: Random directions the probes try besides the axes, the principal axes of H and the
#: steepest descent (a fixed seed: the same data give the same run).
PROBE_RANDOM = 6
#: A probe counts as lower when V_N falls by more than this fraction of itself (rounding
#: of a 2000-sample sum is about 1e-16 of it).
PROBE_GAIN = 1e-12
#: The relative size of the change of a parameter that must change V_N, on each side, for a
#: success: a side along which V_N does not change at all is not bounded by the data.
FLAT_SCALE = 1e-3
#: Below this SNR (dB, as :attr:`hansen_core.uncertainty.LinearResponse.snr_db` estimates it)
#: the intervals are not trusted: the honesty benchmark found them calibrated, or said
#: untrusted by the bias test, on every loop at 16 dB and above, and one loop (a PI
#: controller) whose intervals cover the truth in 87 % of runs at 14 dB with no bias to see.
LOW_SNR_DB = 15.0
#: The joint level at which a converged run whose ε depends on the input's past is called
#: "inadequate" rather than a success: strong evidence only (a right model is flagged in about
#: 1 in 10 000 data sets; local minima and wrong models on the honesty benchmark give
#: z-values far beyond it). The validation's verdict (:class:`hansen_core.validation.Validation`)
#: is taken at the usual 99 % and so flags about 1 % of right models.
ADEQUACY_LEVEL = 0.9999
#: A converged V_N at least this fraction of V_N of predicting nothing (the model explains
#: less than 1 % of the fitted signal's energy) is not an adequate fit, whatever the
#: correlations say (on the honesty benchmark: an unstable plant's limit cycle, which no
#: reference drives, fitted by b̂ ≈ 0).
NOTHING_EXPLAINED = 0.99
#: A converged run is checked against this many starts around θ̂ (:func:`~hansen_core.starts.start_points`,
#: a fixed seed), each taken :data:`CONFIRM_ITERATIONS` plain Gauss–Newton steps: a V_N lower
#: by more than :data:`CONFIRM_GAIN` of θ̂'s makes the run a "local_minimum". On the honesty
#: benchmark's noise-free scan, 8 such starts found a lower V_N for 49 of 54 local minima that
#: passed every other check; at right models' minima with noise, 432 starts found nothing more
#: than 2e-4 lower (the kinks of V_N's noise floor).
CONFIRM_STARTS = 16
#: … and this many in a narrow box, ± :data:`CONFIRM_RADIUS` × max(|θ̂_j|, 0.1): the local
#: minima a few per cent from the global one, past the probes' reach.
CONFIRM_NEAR = 8
CONFIRM_RADIUS = 0.1
CONFIRM_ITERATIONS = 20
CONFIRM_GAIN = 1e-3
#: A stall is excused as the noise floor ("noise") only if ε's innovations look like the
#: Gaussian noise the scheme assumes: kurtosis at most this (3 for Gaussian noise). Right
#: models with noise gave at most 4.3 on the honesty benchmark's calibration loops; the
#: noise-free stalls it called "noise" before, far from the truth, gave a median of 25.
NOISE_KURTOSIS = 8.0
#: Consecutive accepted steps that lower V_N by less than ftol of itself while the
#: Gauss–Newton model predicts more, before the run is called stalled.
FLAT_STEPS = 5
#: A bias of the estimate (:mod:`hansen_core.uncertainty`) above this many standard errors
#: means the small-noise theory is stretched: the interval is corrected for the bias, but is
#: not trusted. At the paper's σ² = 5·10⁻⁶ the bias of ŵ is 0.3 σ, at 5·10⁻⁵ 0.85 σ.
BIAS_LIMIT = 0.5


@dataclass(frozen=True)
class IterationRecord:
    """One Gauss–Newton iterate: θ[i], V_N(θ[i]), the step size used, how often it was
    halved, whether H was singular, and the predictor runs so far (``nfev``). A step size
    of 0 marks a probe's move (see :class:`GaussNewtonRun`)."""

    iteration: int
    theta: tuple[float, ...]
    cost: float
    step: float
    halvings: int
    singular: bool = False
    nfev: int = 0


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`gauss_newton`.

    Attributes
    ----------
    theta : final estimate (the best θ found).  param_names : names in θ order.
    cost : V_N(theta) (5.7).  history : one :class:`IterationRecord` per iteration (0 = θ0).
    status : one of :data:`STATUS_MESSAGES`.  message : what happened and what to try.
    success : True only for ``status == "converged"``.
    termination : for a converged (or inadequate) run the test that ended it
        (:data:`TERMINATION_MESSAGES`), else "".
    optimality : MINPACK's first-order measure at θ (:func:`~hansen_core.diagnostics.optimality`).
    n_iter : Gauss–Newton steps taken.  nfev : predictor runs.
    fixed : names held at their initial value.
    std_errors : standard errors of the free parameters; NaN where there is none, and
        :attr:`std_error_notes` says why ("held fixed", "not identifiable"). From the
        sandwich of :func:`~hansen_core.diagnostics.covariance`, which holds for a coloured ε,
        pooled with the spread of the re-simulated loop's linear response
        (:mod:`hansen_core.uncertainty`) when that was computed (:func:`assess_uncertainty`).
    covariance : that covariance, p × p (NaN rows and columns where there is none).
    warnings : sentences about the result a user must read (an unreliable gradient, …).
    unidentifiable : the parameters V_N does not determine at θ (empty when H has full rank
        and every parameter changes V_N on both sides).
    minima : with several starts (:func:`hansen_core.multistart.multi_start`), the distinct
        end points, lowest V_N first; empty for one start.
    bias : the estimate's bias at this noise level, estimated by re-simulating the identified
        loop (:func:`hansen_core.uncertainty.linear_response`); NaN where not estimated.
    interval_note : why the intervals cannot be trusted as they stand, and what to try; ""
        when nothing the checks look at speaks against them.
    noise : the noise model the bias check used (None when there was none).
    lower_bounds : the model set's lower bounds of θ (ŵ ≥ 0), which the intervals respect.
    """

    theta: np.ndarray
    param_names: tuple[str, ...]
    cost: float
    history: tuple[IterationRecord, ...]
    status: str
    message: str
    success: bool
    n_iter: int
    nfev: int
    fixed: tuple[str, ...] = ()
    std_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    termination: str = ""
    optimality: float = math.nan
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    warnings: tuple[str, ...] = ()
    unidentifiable: tuple[str, ...] = ()
    minima: tuple[Any, ...] = ()
    bias: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interval_note: str = ""
    noise: "NoiseModel | None" = None
    lower_bounds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bias_sd: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def converged(self) -> bool:
        return self.success

    @property
    def intervals_trusted(self) -> bool:
        """Whether the checks found nothing against :meth:`intervals` (:attr:`interval_note`)."""
        return not self.interval_note

    @property
    def std_error_notes(self) -> dict[str, str]:
        """Why a parameter has no standard error: "held fixed", "not identifiable", …"""
        notes = {}
        for name, s in zip(self.param_names, self.std_errors):
            if name in self.fixed:
                notes[name] = "held fixed"
            elif name in self.unidentifiable:
                notes[name] = "not identifiable"
            elif not np.isfinite(s):
                notes[name] = "not computed" if self.status == "stopped" else "H is singular"
        return notes

    def _bias(self) -> np.ndarray:
        p = len(self.param_names)
        b = np.asarray(self.bias, dtype=float) if np.size(self.bias) == p else np.full(p, np.nan)
        return np.where(np.isfinite(b), b, 0.0)

    def corrected(self) -> np.ndarray:
        """θ̂ minus its estimated bias (:attr:`bias`; θ̂ where there is none), kept inside the
        model set's bounds."""
        lower = (np.asarray(self.lower_bounds, dtype=float) if np.size(self.lower_bounds) == self.theta.size
                 else np.full(self.theta.size, -np.inf))
        return np.maximum(self.theta - self._bias(), lower)

    def intervals(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Confidence intervals of the parameters that have a standard error:
        ``θ̂ − bias ± z √(σ̂² + σ_bias²)`` (the bias and its Monte Carlo error from
        :attr:`bias`, zero where it was not estimated), cut at the model set's lower bounds
        (ŵ ≥ 0). Read :attr:`interval_note` first."""
        level = _validate.real("level", level, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        from scipy.special import ndtri  # the normal quantile; imported on use (hansen_core._jit)

        z = float(ndtri(0.5 + level / 2))
        p = self.theta.size
        centre = self.theta - self._bias()
        sd_b = (np.asarray(self.bias_sd, dtype=float) if np.size(self.bias_sd) == p else np.zeros(p))
        sd_b = np.where(np.isfinite(sd_b), sd_b, 0.0)
        lower = (np.asarray(self.lower_bounds, dtype=float) if np.size(self.lower_bounds) == p
                 else np.full(p, -np.inf))
        out = {}
        for k, c, s, sb, lo in zip(self.param_names, centre, self.std_errors, sd_b, lower):
            if np.isfinite(s):
                half = z * math.sqrt(float(s) ** 2 + float(sb) ** 2)
                a, b = max(float(c - half), float(lo)), max(float(c + half), float(lo))
                out[k] = (a, b)
        return out

    def theta_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.param_names, self.theta)}

    def to_frame(self) -> pd.DataFrame:
        """The iteration history: columns ``iteration, <parameters>, cost``."""
        import pandas as pd  # imported on use (hansen_core._jit)
        rows = [{"iteration": r.iteration, **dict(zip(self.param_names, r.theta)), "cost": r.cost}
                for r in self.history]
        return pd.DataFrame(rows, columns=["iteration", *self.param_names, "cost"])

    def to_json_dict(self) -> dict[str, Any]:
        """The CLI's JSON object: theta, history, status, converged, and more.

        ``std_errors``, ``bias`` and ``intervals_95`` hold the parameters that have them;
        ``std_error_notes`` says why the others do not — no null where a number belongs.
        """
        bias = np.asarray(self.bias, dtype=float) if np.size(self.bias) == self.theta.size else []
        return {
            "theta": self.theta_dict(),
            "history": [{"iteration": r.iteration, **dict(zip(self.param_names, r.theta)),
                         "cost": r.cost} for r in self.history],
            "status": self.status,
            "converged": bool(self.success),
            "termination": self.termination,
            "message": self.message,
            "warnings": list(self.warnings),
            "cost": self.cost,
            "optimality": float(self.optimality) if np.isfinite(self.optimality) else None,
            "n_iter": self.n_iter,
            "nfev": self.nfev,
            "fixed": list(self.fixed),
            "unidentifiable": list(self.unidentifiable),
            "std_errors": {k: float(s) for k, s in zip(self.param_names, self.std_errors)
                           if np.isfinite(s)},
            "std_error_notes": self.std_error_notes,
            "bias": {k: float(b) for k, b in zip(self.param_names, bias) if np.isfinite(b)},
            "intervals_95": {k: list(v) for k, v in self.intervals(0.95).items()},
            "intervals_trusted": self.intervals_trusted,
            "interval_note": self.interval_note,
            "noise": self.noise.to_dict() if self.noise is not None else None,
            "starts": [m.to_json_dict(self.param_names) for m in self.minima],
        }


def criterion(eps: np.ndarray) -> float:
    """``V_N = (1/2N) Σ ε_t²`` (5.7) of a prediction error ε ((N,) floats, N >= 1)."""
    return 0.5 * float(np.dot(eps, eps)) / eps.size


def _gram(jac: np.ndarray) -> np.ndarray:
    """``JᵀJ`` in one product: einsum for up to four columns (1.4-1.8× faster than BLAS gemm
    for the paper's three at N = 2000), gemm for more, where it wins."""
    return np.einsum("ji,jk->ik", jac, jac) if jac.shape[1] <= 4 else jac.T @ jac


def gauss_newton_direction(jac: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """The Gauss–Newton step ``H⁻¹ (−V_N')`` (5.9)-(5.10), the decrease of V_N it predicts,
    ``½ dᵀ H d``, and whether H was singular (then the minimum-norm step is taken).

    With ``H = JᵀJ / N`` and ``−V_N' = Jᵀε / N`` the 1/N cancels in the step; and since
    ``H d = −V_N'`` on the range of H, the predicted decrease is ``½ dᵀ(−V_N')``. The common,
    well-conditioned case is one LAPACK Cholesky solve (``dposv``: factor and solution
    in one call, the cheapest exact route for a small H); a singular or ill-conditioned H
    gets the minimum-norm step from its eigen-decomposition. ``jac`` and ``eps`` must be
    finite (:attr:`hansen_core.problems.Residual.usable`).
    """
    from scipy.linalg import lapack  # imported on use (hansen_core._jit)
    H = _gram(jac)  # one matrix product
    g = jac.T @ eps
    chol, d, info = lapack.dposv(H, g, lower=True)
    singular = not (info == 0 and min(chol.diagonal().tolist()) ** 2 > 1e-12 * max(H.diagonal().tolist()))
    if singular:
        lam, vecs = np.linalg.eigh(H)  # finite H (ψ is checked); LinAlgError is the caller's
        top = float(lam[-1]) if lam.size else 0.0
        keep = lam > 1e-12 * top if top > 0 else np.zeros_like(lam, bool)
        inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
        d = vecs @ (inv * (vecs.T @ g))
        singular = bool(not np.all(keep))
    return d, 0.5 * float(d @ g) / eps.size, singular


# ------------------------------------------------------------------------- termination

class StepOutcome(NamedTuple):
    """What one Gauss–Newton step found, for :func:`check_termination`.

    ``optimality`` at the current point; ``step_norm`` = max |γ d| of the full step and
    ``theta_norm`` = max |θ| before it; ``predicted`` = ½ dᵀHd; ``cost`` = V_N before it.
    ``tried``: the line search has run (False: the test before it, on optimality alone).
    ``new_cost``: V_N after the accepted step (None: no step was accepted); ``evaluated``:
    some trial gave a finite V_N; ``flat_steps``: consecutive accepted steps, this one
    included, that lowered V_N by less than ftol of itself while more was predicted.
    """

    optimality: float
    step_norm: float = math.inf
    theta_norm: float = 0.0
    predicted: float = math.inf
    cost: float = math.inf
    tried: bool = False
    new_cost: float | None = None
    evaluated: bool = False
    flat_steps: int = 0


def check_termination(outcome: StepOutcome, tol: float, ftol: float, gtol: float,
                      flat_limit: int = FLAT_STEPS) -> tuple[str, str] | None:
    """The status and test that end a run after ``outcome``, or None to go on.

    The tests of MINPACK's ``lmder`` (as in ``scipy.optimize.least_squares``), with one change
    for a line-search method: the step tested by ``tol`` is the full Gauss–Newton step, not
    the one the line search shortened, so a run whose steps are halved to nothing is a stall
    and never a convergence. A pure function: the same outcome gives the same verdict.

    * before the line search: converged ("gtol") when the optimality is at most ``gtol``;
    * no step accepted: converged ("xtol") when the full step is at most ``tol (‖θ‖∞ + tol)``,
      ("ftol") when the predicted decrease is at most ``ftol · V_N``; else "stalled" if some
      trial was evaluated, "diverged" if every trial left the model set;
    * a step accepted: "zero_cost" when V_N is 0; "xtol" as above; "ftol" when both the
      achieved and the predicted decrease are at most ``ftol · V_N``; "stalled" after
      ``flat_limit`` flat steps in a row.
    """
    if not outcome.tried:
        return ("converged", "gtol") if outcome.optimality <= gtol else None
    step_small = outcome.step_norm <= tol * (outcome.theta_norm + tol)
    model_flat = outcome.predicted <= ftol * outcome.cost
    if outcome.new_cost is None:
        if step_small or model_flat:
            return "converged", "xtol" if step_small else "ftol"
        return ("stalled", "") if outcome.evaluated else ("diverged", "")
    if outcome.new_cost == 0.0:
        return "converged", "zero_cost"
    if step_small:
        return "converged", "xtol"
    if outcome.cost - outcome.new_cost <= ftol * outcome.cost and model_flat:
        return "converged", "ftol"
    if outcome.flat_steps >= flat_limit:
        return "stalled", ""
    return None


# ------------------------------------------------------------------------- the run

@dataclass(frozen=True)
class Options:
    """The options of a Gauss–Newton run, validated (see :func:`gauss_newton`)."""

    iterations: int = 50
    step: float = 1.0
    tol: float = 1e-9
    ftol: float = 1e-8
    gtol: float = 1e-8
    fixed: tuple[str, ...] = ()
    max_halvings: int = 30
    check: bool = True
    confirm: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "iterations", _validate.integer("iterations", self.iterations, lo=1,
                                                                 hi=100_000))
        object.__setattr__(self, "step", _validate.real("step", self.step, lo=0.0, hi=1.0, lo_open=True))
        object.__setattr__(self, "tol", _validate.real("tol", self.tol, lo=0.0))
        object.__setattr__(self, "ftol", _validate.real("ftol", self.ftol, lo=0.0))
        object.__setattr__(self, "gtol", _validate.real("gtol", self.gtol, lo=0.0))
        object.__setattr__(self, "max_halvings", _validate.integer("max_halvings", self.max_halvings,
                                                                   lo=0, hi=200))
        fixed = (self.fixed,) if isinstance(self.fixed, str) else tuple(self.fixed)
        object.__setattr__(self, "fixed", fixed)
        object.__setattr__(self, "check", bool(self.check))
        object.__setattr__(self, "confirm", bool(self.confirm))


@dataclass(frozen=True)
class RunState:
    """Everything a Gauss–Newton run needs to go on, and nothing of size N: the current θ
    and V_N, the iterates, the counters, and how the run ended ("" while it runs). Keep it
    (e.g. in a session) and resume with ``GaussNewtonRun(problem, state=…)``: the residual
    at θ is recomputed, so the continued run takes the very same iterates as an unbroken one.
    """

    theta: tuple[float, ...]
    cost: float
    history: tuple[IterationRecord, ...]
    nfev: int
    emitted: int = 0
    flat_steps: int = 0
    any_singular: bool = False
    pending: tuple[str, str] | None = None
    status: str = ""
    termination: str = ""
    remaining: float = math.inf

    @property
    def done(self) -> bool:
        return bool(self.status)


class GaussNewtonRun:
    """Gauss–Newton on ``problem`` from ``theta0``, one iterate at a time.

    Iterating yields :class:`IterationRecord` s: θ[0] first, then each accepted step and each
    probe's move (a record with ``step == 0``). The run ends when a test of
    :func:`check_termination` holds and the end point passes its checks, the step limit is
    reached, or :meth:`stop` is called; :meth:`result` is then the
    :class:`IdentificationResult`. :attr:`state` is all of the run, to keep and resume::

        run = GaussNewtonRun(problem, theta0)
        for record in run: ...                      # a whole run
        result = run.result()
        run = GaussNewtonRun(problem, state=saved)  # step mode: one next(run) per click
    """

    def __init__(self, problem: Problem, theta0: Any = None, *, state: RunState | None = None,
                 options: Options | None = None, **kwargs: Any) -> None:
        self.problem = problem
        self.options = options if options is not None else Options(**kwargs)
        model = problem.structure
        self._free = _free_mask(model.param_names, self.options.fixed)
        self._lower = model.lower_bounds()
        if state is None:
            theta = model.theta(theta0, "theta0")
            self._res = _initial_residual(problem, theta, self._free)
            cost = criterion(self._res.eps)
            record = IterationRecord(0, tuple(theta.tolist()), cost, 0.0, 0, nfev=1)
            state = RunState(record.theta, cost, (record,), 1)
            if not np.any(self._res.eps):
                state = replace(state, pending=("converged", "zero_cost"))
        else:
            self._res = problem.residual(np.asarray(state.theta, dtype=float), jacobian=True)
            if not self._res.usable:
                raise HansenError("the run's state is not a point of this problem's model set")
        self._state = state
        self._dependence: tuple[tuple[float, ...], bool] | None = None

    # --- the iterator -------------------------------------------------------------------
    def __iter__(self) -> Iterator[IterationRecord]:
        return self

    def __next__(self) -> IterationRecord:
        s = self._state
        if s.emitted < len(s.history):
            self._state = replace(s, emitted=s.emitted + 1)
            return s.history[s.emitted]
        while not self._state.done:
            record = self._advance()
            if record is not None:
                self._state = replace(self._state, emitted=len(self._state.history))
                return record
        raise StopIteration

    @property
    def state(self) -> RunState:
        return self._state

    @property
    def done(self) -> bool:
        return self._state.done

    def stop(self) -> None:
        """End the run now (status "stopped"), keeping what was done."""
        if not self._state.done:
            self._state = replace(self._state, status="stopped", pending=None)

    def settle(self) -> None:
        """Check a pending stopping verdict now, as the next step would: the run ends here if
        the verdict holds, and a probe's move, if the check finds a lower point next to θ, is
        kept for the next iterate. Step mode calls it after each click, so that the click that
        takes the last step also says that the run has ended; the iterates stay those of an
        unbroken run."""
        if not self._state.done and self._state.pending is not None:
            self._advance()

    def run(self) -> IdentificationResult:
        """Iterate to the end and return :meth:`result`."""
        for _ in self:
            pass
        return self.result()

    def result(self) -> IdentificationResult:
        """The :class:`IdentificationResult` at the current θ (after :meth:`stop`, or at the
        end); a run that has not ended is stopped first."""
        self.stop()
        s = self._state
        return _result(self.problem, self._res, s, self._free, self.options)

    # --- one step -------------------------------------------------------------------------
    def _theta(self) -> np.ndarray:
        return np.array(self._state.theta)

    def _append(self, theta: np.ndarray, res: Residual, cost: float, gamma: float, halvings: int,
                singular: bool, nfev: int, **changes: Any) -> IterationRecord:
        s = self._state
        record = IterationRecord(len(s.history), tuple(theta.tolist()), cost, gamma, halvings, singular, nfev)
        self._res = res
        self._state = replace(s, theta=record.theta, cost=cost, history=s.history + (record,), nfev=nfev,
                              **changes)
        return record

    def _advance(self) -> IterationRecord | None:
        """Take one step: a new iterate, or None when the run ended (its status set) or a
        verdict is now pending."""
        s, o = self._state, self.options
        problem, theta, res = self.problem, self._theta(), self._res
        if s.pending is None:
            if len(s.history) > o.iterations:
                self._state = replace(s, status="max_iterations")
                return None
            d, active, predicted, singular = _direction(res, theta, self._free, self._lower)
            if d is None:  # every free parameter is held on its bound, or H defeated LAPACK
                self._state = replace(s, pending=("diverged", "") if math.isnan(predicted)
                                      else ("converged", "bound"))
                return None
            any_singular = s.any_singular or singular
            opt = diagnostics.optimality(res.jac[:, active], res.eps)
            verdict = check_termination(StepOutcome(opt), o.tol, o.ftol, o.gtol)
            if verdict is not None:
                self._state = replace(s, pending=verdict, any_singular=any_singular)
                return None
            accepted, tries, evaluated = _line_search(problem, theta, d, active, self._lower, s.cost,
                                                      o.step, o.max_halvings)
            nfev = s.nfev + tries
            outcome = StepOutcome(opt, float(abs(o.step * d).max()), float(abs(theta).max()), predicted,
                                  s.cost, True, None, evaluated)
            if accepted is None:
                verdict = check_termination(outcome, o.tol, o.ftol, o.gtol)
                self._state = replace(s, pending=verdict, nfev=nfev, any_singular=any_singular)
                return None
            cand, new_res, new_cost, gamma, h = accepted
            achieved_flat = s.cost - new_cost <= o.ftol * s.cost
            model_flat = predicted <= o.ftol * s.cost
            flat = s.flat_steps + 1 if achieved_flat and not model_flat else 0
            verdict = check_termination(outcome._replace(new_cost=new_cost, flat_steps=flat),
                                        o.tol, o.ftol, o.gtol)
            if verdict is None and not np.any(new_res.eps):  # (V_N can underflow to 0 first)
                verdict = ("converged", "zero_cost")
            return self._append(cand, new_res, new_cost, gamma, h, singular, nfev, flat_steps=flat,
                                any_singular=any_singular, pending=verdict)
        # A verdict is pending: check it against V_N itself before the run ends.
        verdict = s.pending
        self._state = s = replace(s, pending=None)
        if verdict[0] == "diverged":
            self._state = replace(s, status="diverged")
            return None
        if verdict[0] == "converged" and (verdict[1] == "zero_cost" or is_exact_fit(problem, s.cost)):
            self._state = replace(s, status=verdict[0], termination=verdict[1])
            return None  # an exact fit (to rounding) has no lower point to probe
        # The wide probes look past a local minimum's rim; where the data do not determine θ
        # (H rank-deficient: e.g. a backlash wider than the excitation never moves) there is no
        # minimum to look past, and the run ends with that diagnosis and its advice.
        names = tuple(n for n, f in zip(problem.structure.param_names, self._free) if f)
        flat_here = bool(diagnostics.rank_deficiency(res.jac[:, self._free], names,
                                                     np.maximum(np.abs(theta[self._free]), 0.1),
                                                     math.sqrt(2.0 * problem.criterion_scale() * res.eps.size)))
        lower_point, tries = _probe(problem, theta, s.cost, res, self._free, self._lower, wide=not flat_here)
        nfev = s.nfev + tries
        if lower_point is not None:
            cand, new_res, new_cost = lower_point
            tiny = s.cost - new_cost <= o.ftol * s.cost
            if not (tiny and verdict[0] == "stalled"):  # a stalled run does not creep on
                if len(s.history) > o.iterations:
                    self._state = replace(s, status="max_iterations", nfev=nfev)
                    return None
                # A move that lowers V_N by less than ftol of itself counts as a flat step: a run
                # that only creeps along kinks (e.g. across a plateau where the backlash never
                # moves) stalls after FLAT_STEPS of them instead of spending its iterations.
                flat = s.flat_steps + 1 if tiny else 0
                return self._append(cand, new_res, new_cost, 0.0, 0, False, nfev, flat_steps=flat,
                                    pending=("stalled", "") if flat >= FLAT_STEPS else None)
        status, termination, remaining = verdict[0], verdict[1], math.inf
        if status == "stalled":
            d, active = _direction(res, theta, self._free, self._lower)[:2]
            if d is not None:
                remaining = _steps_in_sigma(res, active, d)
            if remaining <= NOISE_STEP and self._independent(res) and self._noise_like(res):
                status, termination = "converged", "noise"
        self._state = replace(s, status=status, termination=termination, remaining=remaining, nfev=nfev)
        return None

    def _noise_like(self, res: Residual) -> bool:
        """Whether ε's innovations have the kurtosis of Gaussian noise (:data:`NOISE_KURTOSIS`)."""
        k = innovation_kurtosis(res.eps)
        return bool(k <= NOISE_KURTOSIS)

    def _independent(self, res: Residual) -> bool:
        """Whether ε at the current θ is independent of the past of the map's input at the
        validation's own 99 % (not the stricter level of a converged run's check): the noise
        stop is an exception for the noise floor, so it asks for the evidence a user would."""
        key = self._state.theta
        if self._dependence is None or self._dependence[0] != key:
            dep = diagnostics.input_dependence(res.eps, res.jac[:, self._free], self.problem.input_signal)
            self._dependence = (key, dep.independent)
        return self._dependence[1]


def gauss_newton(problem: Problem, theta0: Any, *, iterations: int = 50, step: float = 1.0,
                 tol: float = 1e-9, ftol: float = 1e-8, gtol: float = 1e-8, fixed: Sequence[str] = (),
                 max_halvings: int = 30,
                 callback: Callable[[IterationRecord], bool | None] | None = None,
                 check: bool = True, confirm: bool = True) -> IdentificationResult:
    """Minimize V_N (5.7) by damped Gauss–Newton steps (5.9)-(5.10).

    A :class:`GaussNewtonRun` taken to its end (see there, and :func:`check_termination` for
    the stopping tests).

    Parameters
    ----------
    problem : HansenProblem or DirectProblem
    theta0 : sequence or mapping
        Initial θ (paper: [0.1, 0.4, 0] (6.12)); must be inside the model set.
    iterations : int
        Most Gauss–Newton steps, ``>= 1``.
    step : float
        Step size γ in (0, 1] of (5.9).
    tol : float
        xtol: converged when the full Gauss–Newton step is at most ``tol (‖θ‖∞ + tol)``.
    ftol : float
        Converged when both the decrease of V_N an accepted step achieved and the decrease
        the Gauss–Newton model predicts, ``½ dᵀ H d``, are at most ``ftol · V_N``. An achieved
        decrease that small while the model predicts more, for :data:`FLAT_STEPS` steps in
        a row, is a stall (V_N has kinks, where backlash modes switch, that the model does
        not see).
    gtol : float
        Converged when the first-order optimality measure (the largest cosine between ε and
        a column of ψ, :func:`~hansen_core.diagnostics.optimality`) is at most ``gtol``.
    fixed : names of parameters held at their value in ``theta0``.
    max_halvings : how often a step may be halved before the run is declared stalled.
    callback : called with each :class:`IterationRecord` (iteration 0 included);
        returning True stops the run (status "stopped") and keeps what was done.
    check : estimate the scheme's bias and the re-simulated spread at θ̂ for the intervals
        (:func:`assess_uncertainty`); False leaves the sandwich alone (e.g. in studies, which
        report no intervals) and says so in :attr:`IdentificationResult.interval_note`.
    confirm : check a converged θ̂ against :data:`CONFIRM_STARTS` starts around it; a markedly
        lower V_N from one of them makes the run a "local_minimum", not a success. False only
        where the caller explores itself (multi-start confirms its best run).

    Returns
    -------
    IdentificationResult
        ``success`` only when a test above ended the run at a point that passes the checks
        of the end point (module docstring); a parameter V_N does not determine there is
        "not_identifiable", named; ε that depends on the input there is "inadequate".
    """
    run = GaussNewtonRun(problem, theta0, iterations=iterations, step=step, tol=tol, ftol=ftol,
                         gtol=gtol, fixed=fixed, max_halvings=max_halvings, check=check, confirm=confirm)
    for record in run:
        if callback is not None and callback(record):
            run.stop()
            break
    return run.result()


# ------------------------------------------------------------------------- the end point

def _result(problem: Problem, res: Residual, state: RunState, free: np.ndarray,
            options: Options) -> IdentificationResult:
    """The result at θ̂: identifiability, adequacy, covariance, bias, warnings, message."""
    theta = np.array(state.theta)
    cost, history, nfev = state.cost, state.history, state.nfev
    status, termination, remaining = state.status, state.termination, state.remaining
    model = problem.structure
    names = model.param_names
    fixed = options.fixed
    free_names = tuple(n for n, f in zip(names, free) if f)
    jac = res.jac if free.all() else res.jac[:, free]
    opt = diagnostics.optimality(jac, res.eps)
    exact = is_exact_fit(problem, cost)
    scales = np.maximum(np.abs(theta), 0.1)
    size = math.sqrt(2.0 * problem.criterion_scale() * res.eps.size)
    missing = list(diagnostics.rank_deficiency(jac, free_names, scales[free], size))
    unbounded: list[tuple[str, int]] = []
    if status == "converged" and not missing:
        unbounded, tries = _flat_sides(problem, theta, cost, free, exact)
        nfev += tries
        missing += [n for n, _ in unbounded if n not in missing]
    dependence = None
    explains_nothing = False
    if status == "converged" and not missing and not exact:
        explains_nothing = cost >= NOTHING_EXPLAINED * problem.criterion_scale()
        dependence = diagnostics.input_dependence(res.eps, jac, problem.input_signal, level=ADEQUACY_LEVEL)
        if explains_nothing or not dependence.independent:
            status = "inadequate"
    if missing and status in ("converged", "stalled"):  # no step can make progress where the data
        status, termination = "not_identifiable", ""     # do not determine θ: say why
    lower_minimum = None
    if status == "converged" and not exact and options.confirm:
        lower_minimum, tries = _confirm(problem, theta, cost, free, options)
        nfev += tries
        if lower_minimum is not None:
            status = "local_minimum"
    warnings = list(diagnostics.gradient_warnings(jac, free_names, model, theta, problem.controller,
                                                  closed_loop=problem.closes_loop))
    message = STATUS_MESSAGES[status]
    if status == "converged":
        message += ": " + TERMINATION_MESSAGES[termination]
    elif status == "local_minimum":
        other, other_cost = lower_minimum
        message += (f": V_N = {other_cost:.4g} at θ = [{', '.join(f'{v:.4g}' for v in other)}], "
                    f"{100 * (1 - other_cost / cost):.3g} % below V_N = {cost:.4g} here")
    elif status == "inadequate" and explains_nothing:
        message += (f" (V_N = {cost:.4g} is {100 * cost / problem.criterion_scale():.3g} % of predicting nothing: "
                    f"the model explains almost none of {problem.target_name}; on data "
                    "that the references do not drive — a limit cycle, a drift — no model of this family can)")
    elif status == "inadequate":
        bad = dependence.outside() if dependence is not None else []
        kinds = sorted({t for t, _ in bad}, key=diagnostics.DEPENDENCE_TESTS.index)
        lags = sorted({lag for _, lag in bad})
        message += (f" ({', '.join(kinds)} correlation of ε with the past of {problem.input_name} outside "
                    f"the joint {100 * ADEQUACY_LEVEL:g} % band at lag(s) {', '.join(map(str, lags[:6]))}"
                    f"{' …' if len(lags) > 6 else ''}; V_N = {cost:.4g})")
    elif status == "not_identifiable":
        message += ": " + _identifiability(missing, unbounded, model, theta)
    elif status == "stalled":
        facts = [f"optimality {opt:.2g}"]
        if math.isfinite(remaining):
            facts.append(f"the remaining Gauss–Newton step is {remaining:.3g} standard errors"
                         + (f", above the {NOISE_STEP:g} that counts as noise" if remaining > NOISE_STEP
                            else ", but ε still depends on the input, so it is not noise"))
        message += " (" + "; ".join(facts) + ")"
        if getattr(problem, "gradient", "exact") == "paper":
            message += (" — with the paper's memoryless gradient (6.11) the step is not always a "
                        "descent direction near the minimum; the exact gradient does not have this issue")
    advice = ADVICE.get(status, "")
    if status == "stalled" and getattr(problem, "gradient", "exact") == "paper":
        advice += ", or the exact gradient"
    if advice:
        message += "; " + advice
    if missing and status != "not_identifiable":
        warnings.append("not identifiable at the end: " + _identifiability(missing, unbounded, model, theta))
    elif state.any_singular and not missing:
        message += " (H was singular at some iteration: a minimum-norm step was used)"
    cov = _covariance(jac, res.eps, free, missing)
    result = IdentificationResult(
        theta=theta, param_names=names, cost=cost, history=tuple(history),
        status=status, message=message, success=status == "converged",
        n_iter=len(history) - 1, nfev=nfev, fixed=tuple(fixed),
        std_errors=np.sqrt(np.clip(cov.diagonal(), 0.0, None)), termination=termination,
        optimality=opt, covariance=cov, warnings=tuple(warnings), unidentifiable=tuple(missing),
        bias=np.full(theta.size, np.nan), lower_bounds=model.lower_bounds(),
        bias_sd=np.full(theta.size, np.nan))
    if status == "converged" and not exact and options.check:
        return assess_uncertainty(problem, result, res)
    return replace(result, interval_note=_base_note(result, exact, options.check))


def _base_note(result: IdentificationResult, exact: bool, checked: bool) -> str:
    """Why the intervals of a result without the bias check cannot be trusted ("" if they can)."""
    status = result.status
    if status == "stopped":
        return "the run was stopped: θ̂ is where it stopped, not a minimum of V_N"
    if status == "not_identifiable":
        return "the data do not determine θ here: there is no interval for what they do not determine"
    if status == "inadequate":
        return ("the model does not explain the data (not adequate): an interval of a wrong fit says "
                "nothing about the plant")
    if status == "local_minimum":
        return "θ̂ is a local minimum (a lower V_N exists): its interval describes the wrong minimum"
    if status != "converged":
        return (f"the run did not converge ({status.replace('_', ' ')}): θ̂ is not a minimum of V_N, so "
                "its interval describes nothing")
    if any("unreliable gradient" in w or "gradient may be unreliable" in w for w in result.warnings):
        return ("ψ cannot be trusted at θ̂ (see the warning), and the standard errors are built on it; "
                "use the bootstrap (--bootstrap B), which refits re-simulated data")
    if exact:
        return ""
    if not checked:
        return ("the scheme's bias at this noise level was not checked (check=False); the interval is "
                "the small-noise theory's")
    return ""


def assess_uncertainty(problem: Problem, result: IdentificationResult,
                       res: Residual | None = None) -> IdentificationResult:
    """``result`` with its bias, standard errors and interval note from the curvature of V_N
    on the scale of the standard errors and from re-simulating the identified loop
    (:mod:`hansen_core.uncertainty`).

    1. The bread of the sandwich, ψᵀψ/N, becomes V_N's curvature over ± one standard error
       (:func:`~hansen_core.uncertainty.smoothed_hessian`), which sees the kinks a backlash
       puts into V_N.
    2. The loop is re-simulated in antithetic pairs (:func:`~hansen_core.uncertainty.linear_response`):
       the bias of θ̂ at this noise level, and a second covariance that needs no lag window.
    3. The variance of each parameter pools the two (:func:`~hansen_core.uncertainty.pooled_variance`,
       the covariance scaled accordingly): the sandwich's middle underestimates the spread by
       up to 20 % where ψ has a long memory (a PI controller); the re-simulation does not, but
       scatters with its number of pairs.
    4. The intervals are corrected for the estimated bias, and
       :attr:`IdentificationResult.interval_note` says when they still cannot be trusted: a bias
       above :data:`BIAS_LIMIT` standard errors (the noise is too large for the small-noise
       theory of section 4.2 b), an unreliable ψ, or a V_N that is not convex over ± one
       standard error.
    """
    if res is None:
        res = problem.residual(result.theta, jacobian=True)
    free = np.array([n not in result.fixed for n in result.param_names])
    names = result.param_names
    note = _base_note(result, False, True)
    sigma = np.asarray(result.std_errors, dtype=float)
    if not (res.usable and result.success and np.all(np.isfinite(sigma[free]))):
        return replace(result, interval_note=note)
    n = res.eps.size
    jf = res.jac[:, free]
    gram = jf.T @ jf / n
    cov_s = result.covariance[np.ix_(free, free)]
    hessian = smoothed_hessian(problem, result.theta, free, sigma[free])
    convex = hessian is not None and bool(np.all(np.linalg.eigvalsh(hessian) > 0))
    if not convex:
        hessian = gram
        if not note:
            note = ("V_N is not convex over ± one standard error of θ̂ (kinks where backlash modes "
                    "switch dominate its curvature there): the small-noise theory behind the interval "
                    "does not hold; use the bootstrap (--bootstrap B)")
    else:
        meat = gram @ cov_s @ gram
        h_inv = np.linalg.inv(hessian)
        cov_s = h_inv @ meat @ h_inv
        cov_s = 0.5 * (cov_s + cov_s.T)
    lr: LinearResponse | None = linear_response(problem, result.theta, res.jac, free, hessian=hessian)
    p = result.theta.size
    if lr is None:
        if not note:
            note = ("the scheme's bias at this noise level could not be checked (the loop cannot be "
                    "re-simulated without the controller that ran it); the interval is the small-noise "
                    "theory's")
        cov = np.full((p, p), np.nan)
        cov[np.ix_(free, free)] = cov_s
        return replace(result, covariance=cov, std_errors=np.sqrt(np.clip(np.diag(cov), 0.0, None)),
                       interval_note=note)
    var_s = np.clip(np.diag(cov_s), 0.0, None)
    var_m = np.diag(lr.covariance)[free]
    pooled = pooled_variance(var_s, var_m, lr.pairs)
    scale = np.sqrt(np.where(var_s > 0, pooled / np.where(var_s > 0, var_s, 1.0), 1.0))
    cov = np.full((p, p), np.nan)
    cov[np.ix_(free, free)] = cov_s * np.outer(scale, scale)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    bias = np.where(free, lr.bias, np.nan)
    ratio = np.where(free & (std > 0), np.abs(lr.bias) / np.where(std > 0, std, 1.0), 0.0)
    if not note and lr.snr_db < LOW_SNR_DB:
        note = (f"the SNR is about {lr.snr_db:.0f} dB, below the {LOW_SNR_DB:g} dB from which these "
                "intervals were checked to hold (benchmarks/honesty.py): the small-noise theory of "
                "section 4.2 b is stretched; use the bootstrap (--bootstrap B), or more SNR")
    if not note and np.any(ratio > BIAS_LIMIT):
        worst = int(np.argmax(ratio))
        record = estimator_of(problem)
        if record.scheme == "hansen":
            why = ("the noise passes through the plant's nonlinearity, and through the controller's into α, "
                   "(4.3)" if getattr(problem, "noisy_input", False) else
                   "the noise passes through the plant's nonlinearity")
            who = f"the scheme is biased (section 4.2 b: {why})"
        else:  # another estimator: its own textbook condition says when it is not
            who = f"the {record.label} is biased ({record.condition or 'its consistency condition does not hold'})"
        note = (f"at this noise level {who}: {names[worst]} by about {lr.bias[worst]:.3g}, {ratio[worst]:.2g} "
                "standard errors. The intervals are corrected for the estimated bias, but the small-noise "
                "theory behind their width is stretched: use the bootstrap (--bootstrap B) for intervals "
                "that hold, or more SNR")
    return replace(result, covariance=cov, std_errors=std, bias=bias,
                   bias_sd=np.where(free, lr.bias_sd, np.nan), noise=lr.noise, interval_note=note)


def _identifiability(missing: Sequence[str], unbounded: Sequence[tuple[str, int]], structure,
                     theta: np.ndarray) -> str:
    """The message for parameters V_N does not determine (both ways, or on one side)."""
    sides = dict(unbounded)
    rest = [n for n in missing if n not in sides]
    parts = []
    if rest:
        parts.append(diagnostics.identifiability_message(rest, structure, theta))
    for name, side in sides.items():
        parts.append(diagnostics.unbounded_message(name, side, structure, theta))
    return "; ".join(parts)


def confirm_minimum(problem: Problem, theta: np.ndarray, cost: float, fixed: Sequence[str] = (),
                    starts: int = CONFIRM_STARTS, iterations: int = CONFIRM_ITERATIONS,
                    ) -> tuple[tuple[np.ndarray, float] | None, int]:
    """A point that plain Gauss–Newton reaches from one of ``starts`` points around θ or
    :data:`CONFIRM_NEAR` close to it (:func:`~hansen_core.starts.start_points`, fixed seeds) in
    ``iterations`` steps with V_N below ``cost`` by more than :data:`CONFIRM_GAIN` of it — the
    first found: ``((θ', V_N') or None, predictor runs)``."""
    model = problem.structure
    free = _free_mask(model.param_names, tuple(fixed))
    lower = model.lower_bounds()
    points = np.concatenate([
        start_points(problem, theta, starts + 1, seed=0, fixed=tuple(fixed))[1:],
        start_points(problem, theta, CONFIRM_NEAR + 1, seed=1, fixed=tuple(fixed), radius=CONFIRM_RADIUS)[1:]])
    best, nfev = None, 0
    target = cost * (1.0 - CONFIRM_GAIN)
    home = (np.asarray(theta, dtype=float), 1e-3 * np.maximum(np.abs(theta), 0.1))
    for q in points:
        try:
            other, c, k = _descend(problem, q, free, lower, iterations, target, home)
        except (HansenError, ArithmeticError, np.linalg.LinAlgError):
            continue
        nfev += k
        if c < target:
            return (other, c), nfev  # one markedly lower point is enough to tell
    return best, nfev


def _confirm(problem: Problem, theta: np.ndarray, cost: float, free: np.ndarray, options: Options):
    return confirm_minimum(problem, theta, cost, options.fixed)


def _descend(problem: Problem, theta: np.ndarray, free: np.ndarray, lower: np.ndarray,
             iterations: int, target: float = -math.inf,
             home: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, float, int]:
    """Plain damped Gauss–Newton from θ: no probes, no checks of the end point, the default
    tolerances; it stops early once V_N is below ``target``, or once it is back within
    ``home = (θ̂, radius)`` (the minimum being confirmed: nothing lower that way).
    ``(θ, V_N, predictor runs)``; V_N is inf where θ cannot be evaluated."""
    res = problem.residual(theta, jacobian=True)
    if not res.usable or problem.infeasibility(theta) is not None:
        return theta, math.inf, 1
    cost, nfev = criterion(res.eps), 1
    tol, ftol, gtol = 1e-9, 1e-8, 1e-8
    for _ in range(iterations):
        d, active, predicted, _ = _direction(res, theta, free, lower)
        if d is None:
            break
        opt = diagnostics.optimality(res.jac[:, active], res.eps)
        if check_termination(StepOutcome(opt), tol, ftol, gtol) is not None:
            break
        accepted, tries, evaluated = _line_search(problem, theta, d, active, lower, cost, 1.0, 30)
        nfev += tries
        if accepted is None:
            break
        new_theta, res, new_cost, _, _ = accepted
        outcome = StepOutcome(opt, float(abs(d).max()), float(abs(theta).max()), predicted, cost, True,
                              new_cost, evaluated)
        theta, cost = new_theta, new_cost
        if cost < target or check_termination(outcome, tol, ftol, gtol) is not None:
            break
        if home is not None and np.all(np.abs(theta - home[0]) <= home[1]):
            break
    return theta, cost, nfev


def _flat_sides(problem: Problem, theta: np.ndarray, cost: float, free: np.ndarray,
                exact: bool) -> tuple[list[tuple[str, int]], int]:
    """The parameters along which V_N does not change at all on one side of θ: ``[(name,
    +1 or −1)]``, and the predictor runs it took. The change tried is :data:`FLAT_SCALE` ×
    max(|θ_j|, 0.1); "no change" is equality to rounding (1e-12 of V_N), or both exact fits."""
    names = problem.structure.param_names
    lower = problem.structure.lower_bounds()
    out, tries = [], 0
    for j in np.flatnonzero(free):
        delta = FLAT_SCALE * max(abs(float(theta[j])), 0.1)
        for sign in (1, -1):
            cand = theta.copy()
            cand[j] += sign * delta
            if cand[j] < lower[j] or problem.infeasibility(cand) is not None:
                continue
            trial = problem.residual(cand, jacobian=False)
            tries += 1
            if trial.diverged_at is not None:
                continue
            c = criterion(trial.eps)
            same = (is_exact_fit(problem, c) if exact else abs(c - cost) <= 1e-12 * max(cost, 1e-300))
            if same:
                out.append((names[j], sign))
                break
    return out, tries


def _free_mask(names: Sequence[str], fixed: Sequence[str]) -> np.ndarray:
    """Which parameters move, after checking the names in ``fixed``."""
    unknown = [name for name in fixed if name not in names]
    if unknown:
        raise HansenError(f"`fixed` names unknown parameter(s) {', '.join(map(str, unknown))}; "
                          f"the parameters are {', '.join(names)}")
    free = np.array([name not in fixed for name in names])
    if not free.any():
        raise HansenError("`fixed` holds every parameter: nothing left to identify")
    return free


def _initial_residual(problem: Problem, theta: np.ndarray, free: np.ndarray) -> Residual:
    """The residual at θ0, or an error that says why the run cannot start there."""
    reason = problem.infeasibility(theta)
    if reason:
        raise HansenError(f"`theta0` is outside the model set: {reason}")
    res = problem.residual(theta, jacobian=True)
    if res.diverged_at is not None:
        raise HansenError(f"`theta0`: the model loop diverges at sample {res.diverged_at}")
    if res.overflow:
        raise HansenError("`theta0`: the gradient ψ overflows (the sensitivity of the model loop "
                          "grows without bound at this θ); start elsewhere")
    n = res.eps.size
    if n < free.sum() + 1:
        raise HansenError(f"the data need more samples than free parameters ({free.sum()}), got {n}")
    if not np.isfinite(criterion(res.eps)):
        raise HansenError("V_N is not finite at `theta0`: the signals are too large; rescale the data")
    return res


def _direction(res: Residual, theta: np.ndarray, free: np.ndarray, lower: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray, float, bool]:
    """The Gauss–Newton direction of the parameters that move this step:
    ``(d, active, predicted decrease, singular)``; ``d`` is None when none can move (then the
    predicted decrease is NaN if LAPACK could not solve H, 0 if every parameter is on its bound).

    Active set of the bound ŵ >= 0: a parameter on its bound whose step points out of the
    model set is held there for this step, and the others are re-solved (projected
    Gauss–Newton); clipping alone stalls when the minimum is on the bound.
    """
    all_free = bool(free.all())
    try:
        d, predicted, singular = gauss_newton_direction(res.jac if all_free else res.jac[:, free], res.eps)
    except np.linalg.LinAlgError:  # LAPACK gave up on H: no direction from here (predicted NaN)
        return None, np.zeros_like(free), math.nan, True
    on_bound = free & np.isfinite(lower) & (theta <= lower)
    if not on_bound.any():
        return d, free, predicted, singular
    blocked = on_bound[free] & (d < 0)
    if not blocked.any():
        return d, free, predicted, singular
    active = free.copy()
    active[np.flatnonzero(free)[blocked]] = False
    if not active.any():
        return None, active, 0.0, singular
    try:
        d, predicted, singular = gauss_newton_direction(res.jac[:, active], res.eps)
    except np.linalg.LinAlgError:
        return None, np.zeros_like(free), math.nan, True
    return d, active, predicted, singular


def _steps_in_sigma(res: Residual, active: np.ndarray, d: np.ndarray) -> float:
    """The largest |d_j| / σ_j: the Gauss–Newton step of the ``active`` parameters in
    standard errors of the sandwich covariance (inf when there is none)."""
    try:
        cov = diagnostics.covariance(res.jac[:, active], res.eps)
    except np.linalg.LinAlgError:
        return math.inf
    var = np.diag(cov)
    if not np.all(var > 0):
        return math.inf
    ratio = np.abs(d) / np.sqrt(var)
    return float(ratio.max()) if np.all(np.isfinite(ratio)) else math.inf


def _probe_directions(res: Residual, theta: np.ndarray, free: np.ndarray) -> list[np.ndarray]:
    """Unit directions (in θ scaled by max(|θ_j|, 0.1)) to probe V_N along: each free axis, the
    principal axes of the scaled H, the steepest descent, and :data:`PROBE_RANDOM` fixed
    random ones."""
    idx = np.flatnonzero(free)
    k = idx.size
    dirs = list(np.eye(k))
    scale = np.maximum(np.abs(theta[idx]), 0.1)
    jac = res.jac[:, idx] * scale
    try:
        _, vecs = np.linalg.eigh(jac.T @ jac)
        dirs += list(vecs.T)
    except np.linalg.LinAlgError:
        pass
    g = jac.T @ res.eps  # −∇V_N · N, in the scaled coordinates
    if np.linalg.norm(g) > 0:
        dirs.append(g / np.linalg.norm(g))
    rng = np.random.default_rng(0)
    for _ in range(PROBE_RANDOM):
        u = rng.standard_normal(k)
        dirs.append(u / np.linalg.norm(u))
    out = []
    for u in dirs:
        full = np.zeros(theta.size)
        full[idx] = u * scale
        out.append(full)
    return out


def _probe(problem: Problem, theta: np.ndarray, cost: float, res: Residual, free: np.ndarray,
           lower: np.ndarray, wide: bool = True):
    """The lowest point below ``cost`` among θ ± s·u for the directions of
    :func:`_probe_directions` and the scales s of :data:`PROBE_SCALES` below
    :data:`WIDE_PROBE`; only if there is none, and ``wide``, among the wide ones:
    ``((θ, residual, V_N) or None, predictor runs)``.

    About 130 predictor runs without ψ for the paper's three parameters (at N = 2000 about
    3 ms, a dozen Gauss–Newton iterations' worth), spent only when a run is about to end.
    """
    best, tries = None, 0
    threshold = cost * (1.0 - PROBE_GAIN)
    directions = _probe_directions(res, theta, free)
    structured = directions[:len(directions) - PROBE_RANDOM]
    for scale in PROBE_SCALES:
        if scale >= WIDE_PROBE:
            if best is not None or not wide:
                break  # the lowest point next to θ wins; the wide probes only where there is none
        for u in (structured if scale >= WIDE_PROBE else directions):
            for sign in (1.0, -1.0):
                cand = np.maximum(theta + sign * scale * u, lower)
                if np.array_equal(cand, theta) or problem.infeasibility(cand) is not None:
                    continue
                trial = problem.residual(cand, jacobian=False)
                tries += 1
                if trial.diverged_at is None:
                    c = criterion(trial.eps)
                    if c < (threshold if best is None else best[1]):
                        best = (cand, c)
    if best is None:
        return None, tries
    res = problem.residual(best[0], jacobian=True)
    if not res.usable:
        return None, tries + 1
    return (best[0], res, criterion(res.eps)), tries + 1


def _line_search(problem: Problem, theta: np.ndarray, d: np.ndarray, active: np.ndarray,
                 lower: np.ndarray, cost: float, step: float, max_halvings: int):
    """Halve γ from ``step`` until θ + γd is in the model set, its loop stays bounded, ψ is
    finite and V_N does not rise (5.9). Returns ``((θ, residual, V_N, γ, halvings) or None,
    predictor runs, whether any trial gave a finite V_N)``."""
    full = bool(active.all())
    gamma = step
    tries = 0
    evaluated = False
    for h in range(max_halvings + 1):
        if full:
            cand = np.maximum(theta + gamma * d, lower)
        else:
            cand = theta.copy()
            cand[active] += gamma * d
            cand = np.maximum(cand, lower)
        if problem.infeasibility(cand) is None:
            trial = problem.residual(cand, jacobian=True)
            tries += 1
            if trial.diverged_at is None:
                c = criterion(trial.eps)
                evaluated |= math.isfinite(c)
                if c <= cost and trial.usable:
                    return (cand, trial, c, gamma, h), tries, True
        gamma *= 0.5
    return None, tries, evaluated


def result_from_history(param_names: Sequence[str], history: Sequence[IterationRecord], *,
                        status: str = "stopped", fixed: Sequence[str] = (),
                        message: str | None = None) -> IdentificationResult:
    """The result of a run that was interrupted (e.g. a dashboard run stopped mid-way).

    ``message`` replaces the status's standard message (e.g. to say that the run was cut
    short by something other than the user's Stop).

    The estimate is the last iterate, which has the lowest cost (costs never increase). It
    has no standard errors (:attr:`IdentificationResult.std_error_notes` says "not computed").
    """
    if not history:
        raise HansenError("`history` must contain at least the initial iterate")
    last = history[-1]
    p = len(param_names)
    return IdentificationResult(
        theta=np.array(last.theta), param_names=tuple(param_names), cost=last.cost,
        history=tuple(history), status=status, message=message or STATUS_MESSAGES[status],
        success=False, n_iter=len(history) - 1, nfev=last.nfev, fixed=tuple(fixed),
        std_errors=np.full(p, np.nan), covariance=np.full((p, p), np.nan),
        bias=np.full(p, np.nan), bias_sd=np.full(p, np.nan),
        interval_note="the run was interrupted: θ̂ is where it stopped, not a minimum")


def _covariance(jac: np.ndarray, eps: np.ndarray, free: np.ndarray,
                missing: Sequence[str]) -> np.ndarray:
    """The sandwich covariance (:func:`~hansen_core.diagnostics.covariance`) of the free
    parameters in a p × p matrix, NaN for fixed ones and all NaN when H is singular."""
    out = np.full((free.size, free.size), np.nan)
    if missing:
        return out
    try:
        cov = diagnostics.covariance(jac, eps)
    except np.linalg.LinAlgError:
        return out
    if not np.isfinite(cov).all():
        return out
    out[np.ix_(free, free)] = cov
    return out
