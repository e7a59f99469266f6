"""Damped Gauss–Newton (5.7)-(5.10) for any identification problem, and its result.

The criterion is ``V_N(θ) = (1/2N) Σ ε_t²`` (5.7) with ``ε = L[β − β(θ)]`` and a
stable data filter L (default 1). Each iteration takes the step (5.9)

    θ[i+1] = θ[i] − γ H_i⁻¹ V_N'(θ[i]),   V_N' = −(1/N) Σ ε ψ  (5.8),
    H_i = (1/N) Σ ψ ψᵀ                                        (5.10),

with ψ = L ∂β(θ)/∂θ. Safeguards: the nonlinearity parameter is projected onto
its bound (ŵ ≥ 0); a step that leaves the model set (unstable linear part, a
model loop with C that is unstable or diverges) or raises V_N is halved until
it does not; a singular H is pseudo-inverted. Not converging is a status of the
result, never an exception or a NaN.

The problem is anything with ``structure``, ``residual(θ, jacobian)`` and
``infeasibility(θ)`` (:class:`hansen_core.problems.Problem`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, NamedTuple, Sequence

import numpy as np

from . import _validate, diagnostics
from .errors import HansenError
from .problems import Problem, Residual

if TYPE_CHECKING:  # pandas is imported where it is used: it takes 0.3 s to import
    import pandas as pd

__all__ = ["IterationRecord", "IdentificationResult", "gauss_newton", "result_from_history",
           "STATUS_MESSAGES", "criterion", "gauss_newton_direction"]

STATUS_MESSAGES = {
    "converged": "converged",
    "stalled": "stalled: V_N stopped falling before the optimality tests were met",
    "not_identifiable": "not identifiable",
    "diverged": "diverged: every step along the Gauss–Newton direction leaves the model set or "
                "makes the model loop diverge",
    "max_iterations": "stopped: the iteration limit was reached before convergence",
    "stopped": "stopped by the user",
}
#: A remaining Gauss–Newton step no larger than this many standard errors (in every
#: parameter) is statistically nothing: a run that cannot take it, and whose probes find no
#: lower V_N, has converged as far as the data can tell ("noise"). Measured on the paper's
#: example over 40 seeds at σ² = 5e-6 and 5e-5: such stalls end 0.003-0.07 σ from the
#: Gauss–Newton minimum; a noise-free run stalled 1.1 away from the truth ends 0.125 σ from
#: it (noise-free data have tiny standard errors, which keeps this test from excusing them).
NOISE_STEP = 0.1
#: Which test ended a converged run, as :attr:`IdentificationResult.termination` names it.
TERMINATION_MESSAGES = {
    "xtol": "the Gauss–Newton step is below xtol relative to θ",
    "ftol": "V_N fell by less than ftol of itself and the Gauss–Newton model predicts no more",
    "gtol": "the prediction error is orthogonal to ψ (first-order optimality below gtol)",
    "zero_cost": "the prediction error is zero",
    "noise": "no step lowers V_N and the remaining Gauss–Newton step is below "
             f"{NOISE_STEP:g} standard errors of θ̂ (V_N has kinks at its noise floor, where backlash "
             "modes switch, that the Gauss–Newton model does not see)",
    "bound": "every free parameter is held on its bound",
}
#: What to try, per status that is not a success.
ADVICE = {
    "stalled": "try another θ0 or several starts (--starts), a smaller step γ, or the exact gradient",
    "diverged": "θ is at the edge of the model set: try another θ0",
    "max_iterations": "raise the iteration limit, or start closer",
    "not_identifiable": "",
    "stopped": "",
}
#: V_N at most this fraction of V_N(θ0) is an exact fit, to rounding: no probe is needed.
EXACT_FIT = 1e-20
#: The relative sizes of the probes that check a converged or stalled run against V_N.
PROBE_SCALES = (1e-5, 1e-4, 1e-3)
#: Consecutive accepted steps that lower V_N by less than ftol of itself while the
#: Gauss–Newton model predicts more, before the run is called stalled.
FLAT_STEPS = 5


@dataclass(frozen=True)
class IterationRecord:
    """One Gauss–Newton iterate: θ[i], V_N(θ[i]), the step size used, how often it was
    halved, whether H was singular, and the predictor runs so far (``nfev``)."""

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
    termination : for a converged run the test that ended it (:data:`TERMINATION_MESSAGES`),
        else "".
    optimality : MINPACK's first-order measure at θ (:func:`~hansen_core.diagnostics.optimality`).
    n_iter : Gauss–Newton steps taken.  nfev : predictor runs.
    fixed : names held at their initial value.
    std_errors : standard errors of the free parameters from the sandwich covariance of
        :func:`~hansen_core.diagnostics.covariance`, which holds for a coloured ε; NaN where
        there is none, and :attr:`std_error_notes` says why ("held fixed", "not identifiable").
    covariance : that covariance, p × p (NaN rows and columns where there is none).
    warnings : sentences about the result a user must read (an unreliable gradient, …).
    unidentifiable : the parameters V_N does not determine at θ (empty when H has full rank).
    minima : with several starts (:func:`hansen_core.multistart.multi_start`), the distinct
        end points, lowest V_N first; empty for one start.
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

    @property
    def converged(self) -> bool:
        return self.success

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

    def intervals(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Normal confidence intervals ``θ̂ ± z σ̂`` of the parameters that have a std.err."""
        level = _validate.real("level", level, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        from scipy.special import ndtri  # the normal quantile; imported on use, see lti.filter

        z = float(ndtri(0.5 + level / 2))
        return {k: (float(v - z * s), float(v + z * s))
                for k, v, s in zip(self.param_names, self.theta, self.std_errors) if np.isfinite(s)}

    def theta_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.param_names, self.theta)}

    def to_frame(self) -> pd.DataFrame:
        """The iteration history: columns ``iteration, <parameters>, cost``."""
        import pandas as pd  # imported on use: 0.3 s of a first page's import
        rows = [{"iteration": r.iteration, **dict(zip(self.param_names, r.theta)), "cost": r.cost}
                for r in self.history]
        return pd.DataFrame(rows, columns=["iteration", *self.param_names, "cost"])

    def to_json_dict(self) -> dict[str, Any]:
        """The CLI's JSON object: theta, history, status, converged, and more.

        ``std_errors`` and ``intervals_95`` hold the parameters that have them;
        ``std_error_notes`` says why the others do not — no null where a number belongs.
        """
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
            "intervals_95": {k: list(v) for k, v in self.intervals(0.95).items()},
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
    gets the minimum-norm step from its eigen-decomposition.
    """
    from scipy.linalg import lapack  # imported on use: scipy.linalg takes 0.15-0.3 s to import,
    # most of it numpy.f2py pulled in by scipy's array-API layer; a first page needs none of it
    H = _gram(jac)  # one matrix product
    g = jac.T @ eps
    chol, d, info = lapack.dposv(H, g, lower=True)
    singular = not (info == 0 and min(chol.diagonal().tolist()) ** 2 > 1e-12 * max(H.diagonal().tolist()))
    if singular:
        lam, vecs = np.linalg.eigh(H)
        top = float(lam[-1]) if lam.size else 0.0
        keep = lam > 1e-12 * top if top > 0 else np.zeros_like(lam, bool)
        inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
        d = vecs @ (inv * (vecs.T @ g))
        singular = bool(not np.all(keep))
    return d, 0.5 * float(d @ g) / eps.size, singular


def gauss_newton(problem: Problem, theta0: Any, *, iterations: int = 50, step: float = 1.0,
                 tol: float = 1e-9, ftol: float = 1e-8, gtol: float = 1e-8, fixed: Sequence[str] = (),
                 max_halvings: int = 30,
                 callback: Callable[[IterationRecord], bool | None] | None = None,
                 ) -> IdentificationResult:
    """Minimize V_N (5.7) by damped Gauss–Newton steps (5.9)-(5.10).

    The run ends on the tests of MINPACK's ``lmder`` (as in ``scipy.optimize.least_squares``),
    with one change for a line-search method: the step tested by ``tol`` is the full
    Gauss–Newton step, not the one the line search shortened, so a run whose steps are
    halved to nothing is a stall and never a convergence.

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

    Returns
    -------
    IdentificationResult
        ``success`` only when a test above ended the run and H has full rank at θ̂;
        a rank-deficient H there is "not_identifiable", naming the parameters.
    """
    st = problem.structure
    theta = st.theta(theta0, "theta0")
    iterations = _validate.integer("iterations", iterations, lo=1, hi=100_000)
    step = _validate.real("step", step, lo=0.0, hi=1.0, lo_open=True)
    tol = _validate.real("tol", tol, lo=0.0)
    ftol = _validate.real("ftol", ftol, lo=0.0)
    gtol = _validate.real("gtol", gtol, lo=0.0)
    max_halvings = _validate.integer("max_halvings", max_halvings, lo=0, hi=200)
    fixed = (fixed,) if isinstance(fixed, str) else tuple(fixed)
    free = _free_mask(st.param_names, fixed)
    res = _initial_residual(problem, theta, free)
    nfev = 1
    lower = st.lower_bounds()
    cost = criterion(res.eps)
    history = [IterationRecord(0, tuple(theta.tolist()), cost, 0.0, 0, nfev=nfev)]
    status, termination = "max_iterations", ""
    any_singular = False
    flat_steps = 0
    remaining = math.inf  # the last Gauss–Newton step of a stalled run, in standard errors
    if callback is not None and callback(history[0]):
        status = "stopped"
    elif not np.any(res.eps):
        status, termination = "converged", "zero_cost"
    while status == "max_iterations" and len(history) <= iterations:
        d, active, predicted, singular = _direction(res, theta, free, lower)
        if d is None:  # every free parameter is held on its bound
            status, termination = "converged", "bound"
            break
        any_singular |= singular
        verdict: tuple[str, str] | None = None
        if diagnostics.optimality(res.jac[:, active], res.eps) <= gtol:
            verdict = ("converged", "gtol")
        else:
            step_small = float(abs(step * d).max()) <= tol * (float(abs(theta).max()) + tol)
            model_flat = predicted <= ftol * cost
            accepted, tries, evaluated = _line_search(problem, theta, d, active, lower, cost, step,
                                                      max_halvings)
            nfev += tries
            if accepted is None:
                if step_small or model_flat:  # no step can lower V_N, and none is predicted to
                    verdict = ("converged", "xtol" if step_small else "ftol")
                else:
                    verdict = ("stalled", "") if evaluated else ("diverged", "")
            else:
                cand, res, new_cost, gamma, h = accepted
                achieved_flat = cost - new_cost <= ftol * cost
                theta, cost = cand, new_cost
                record = IterationRecord(len(history), tuple(theta.tolist()), cost, gamma, h,
                                         singular, nfev)
                history.append(record)
                stop_requested = callback is not None and bool(callback(record))
                flat_steps = flat_steps + 1 if achieved_flat and not model_flat else 0
                if not np.any(res.eps):  # (V_N can underflow to 0 first)
                    status, termination = "converged", "zero_cost"
                    break
                if step_small:
                    verdict = ("converged", "xtol")
                elif achieved_flat and model_flat:
                    verdict = ("converged", "ftol")
                elif flat_steps >= FLAT_STEPS:
                    verdict = ("stalled", "")
                elif stop_requested:
                    status = "stopped"
                    break
        if verdict is None:
            continue
        if verdict[0] == "diverged":
            status = "diverged"
            break
        # A converged or stalled verdict is checked against V_N itself: backlash mode switches
        # put kinks into V_N that ψ does not see, and a lower point next to θ means the run
        # is not at a minimum. It moves there and goes on.
        if verdict[0] == "converged" and cost <= EXACT_FIT * history[0].cost:
            status, termination = verdict  # an exact fit (to rounding) has no kinks to probe
            break
        lower_point, tries = _probe(problem, theta, cost, free, lower)
        nfev += tries
        if lower_point is None:
            status, termination = verdict
            if status == "stalled":
                remaining = _steps_in_sigma(res, active, d)
                if remaining <= NOISE_STEP:
                    status, termination = "converged", "noise"
            break
        if len(history) > iterations:
            break  # the iteration limit: status stays "max_iterations"
        theta, res, cost = lower_point
        flat_steps = 0
        record = IterationRecord(len(history), tuple(theta.tolist()), cost, 0.0, 0, False, nfev)
        history.append(record)
        if callback is not None and bool(callback(record)):
            status = "stopped"
    return _result(problem, _ResultRun(theta, cost, res, history, nfev, any_singular),
                   _ResultEnding(status, termination, remaining), free, fixed)


class _ResultRun(NamedTuple):
    """What a finished run hands to :func:`_result`: θ̂, V_N(θ̂) (5.7), the residual with ψ
    at θ̂, the iterates, the predictor runs (``nfev``), and whether H was singular at any
    iteration (``any_singular``)."""

    theta: np.ndarray
    cost: float
    res: Residual
    history: list[IterationRecord]
    nfev: int
    any_singular: bool


class _ResultEnding(NamedTuple):
    """How a run ended: its status (:data:`STATUS_MESSAGES`), for a converged run the test
    that ended it (:data:`TERMINATION_MESSAGES`, else ""), and for a stall the remaining
    Gauss–Newton step in standard errors (inf when not measured)."""

    status: str
    termination: str = ""
    remaining: float = math.inf


def _result(problem: Problem, run: _ResultRun, ending: _ResultEnding, free: np.ndarray,
            fixed: tuple[str, ...]) -> IdentificationResult:
    """The result at θ̂: identifiability, covariance, warnings and the message."""
    theta, cost, res, history, nfev, any_singular = run
    status, termination, remaining = ending
    st = problem.structure
    names = st.param_names
    free_names = tuple(n for n, f in zip(names, free) if f)
    jac = res.jac if free.all() else res.jac[:, free]
    opt = diagnostics.optimality(jac, res.eps)
    missing = diagnostics.rank_deficiency(jac, free_names)
    if missing and status == "converged":
        status, termination = "not_identifiable", ""
    warnings = list(diagnostics.gradient_warnings(jac, free_names, st, theta))
    message = STATUS_MESSAGES[status]
    if status == "converged":
        message += ": " + TERMINATION_MESSAGES[termination]
    elif status == "not_identifiable":
        message += ": " + diagnostics.identifiability_message(missing, st, theta)
    elif status == "stalled":
        facts = [f"optimality {opt:.2g}"]
        if math.isfinite(remaining):
            facts.append(f"the remaining Gauss–Newton step is {remaining:.2g} standard errors")
        message += " (" + "; ".join(facts) + ")"
        if getattr(problem, "gradient", "exact") == "paper":
            message += (" — with the paper's memoryless gradient (6.11) the step is not always a "
                        "descent direction near the minimum; the exact gradient does not have this issue")
    if ADVICE.get(status):
        message += "; " + ADVICE[status]
    if missing and status != "not_identifiable":
        warnings.append("not identifiable at the end: " + diagnostics.identifiability_message(missing, st, theta))
    elif any_singular and not missing:
        message += " (H was singular at some iteration: a minimum-norm step was used)"
    cov = _covariance(jac, res.eps, free, missing)
    return IdentificationResult(
        theta=theta, param_names=names, cost=cost, history=tuple(history),
        status=status, message=message, success=status == "converged",
        n_iter=len(history) - 1, nfev=nfev, fixed=tuple(fixed),
        std_errors=np.sqrt(np.clip(cov.diagonal(), 0.0, None)), termination=termination,
        optimality=opt, covariance=cov, warnings=tuple(warnings), unidentifiable=missing)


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
    n = res.eps.size
    if n < free.sum() + 1:
        raise HansenError(f"the data need more samples than free parameters ({free.sum()}), got {n}")
    if not np.isfinite(criterion(res.eps)):
        raise HansenError("V_N is not finite at `theta0`: the signals are too large; rescale the data")
    return res


def _direction(res: Residual, theta: np.ndarray, free: np.ndarray, lower: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray, float, bool]:
    """The Gauss–Newton direction of the parameters that move this step:
    ``(d, active, predicted decrease, singular)``; ``d`` is None when none can move.

    Active set of the bound ŵ >= 0: a parameter on its bound whose step points out of the
    model set is held there for this step, and the others are re-solved (projected
    Gauss–Newton); clipping alone stalls when the minimum is on the bound.
    """
    all_free = bool(free.all())
    d, predicted, singular = gauss_newton_direction(res.jac if all_free else res.jac[:, free], res.eps)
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
    d, predicted, singular = gauss_newton_direction(res.jac[:, active], res.eps)
    return d, active, predicted, singular


def _steps_in_sigma(res: Residual, active: np.ndarray, d: np.ndarray) -> float:
    """The largest |d_j| / σ_j: the Gauss–Newton step of the ``active`` parameters in
    standard errors of the sandwich covariance (inf when there is none). Noise-free data
    have tiny standard errors, so there a stall is never taken for the noise floor."""
    try:
        sigma = np.sqrt(np.diag(diagnostics.covariance(res.jac[:, active], res.eps)))
    except np.linalg.LinAlgError:
        return math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(d) / sigma
    return float(ratio.max()) if np.all(np.isfinite(ratio)) else math.inf


def _probe(problem: Problem, theta: np.ndarray, cost: float, free: np.ndarray, lower: np.ndarray):
    """The lowest point below ``cost`` among θ ± δ e_j, δ = s · max(|θ_j|, 0.1) for each free
    parameter j and s in :data:`PROBE_SCALES`: ``((θ, residual, V_N) or None, predictor runs)``.

    Six predictor runs per scale for the paper's three parameters: about the cost of two
    Gauss–Newton iterations, spent only when a run is about to end.
    """
    best, tries = None, 0
    for scale in PROBE_SCALES:
        for j in np.flatnonzero(free):
            delta = scale * max(abs(float(theta[j])), 0.1)
            for sign in (1.0, -1.0):
                cand = theta.copy()
                cand[j] += sign * delta
                cand = np.maximum(cand, lower)
                if np.array_equal(cand, theta) or problem.infeasibility(cand) is not None:
                    continue
                trial = problem.residual(cand, jacobian=False)
                tries += 1
                if trial.diverged_at is None:
                    c = criterion(trial.eps)
                    if c < (cost if best is None else best[1]):
                        best = (cand, c)
    if best is None:
        return None, tries
    res = problem.residual(best[0], jacobian=True)
    return (best[0], res, criterion(res.eps)), tries + 1


def _line_search(problem: Problem, theta: np.ndarray, d: np.ndarray, active: np.ndarray,
                 lower: np.ndarray, cost: float, step: float, max_halvings: int):
    """Halve γ from ``step`` until θ + γd is in the model set, its loop stays bounded and V_N
    does not rise (5.9). Returns ``((θ, residual, V_N, γ, halvings) or None, predictor runs,
    whether any trial gave a finite V_N)``."""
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
                if c <= cost:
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
        std_errors=np.full(p, np.nan), covariance=np.full((p, p), np.nan))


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
    out[np.ix_(free, free)] = cov
    return out
