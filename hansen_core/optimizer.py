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

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd
from scipy.linalg import lapack as _lapack

from . import _validate
from .errors import HansenError
from .problems import Problem, Residual

__all__ = ["IterationRecord", "IdentificationResult", "gauss_newton", "result_from_history",
           "STATUS_MESSAGES"]

STATUS_MESSAGES = {
    "converged": "converged: the relative change of θ fell below the tolerance",
    "ftol": "converged: V_N stopped decreasing (by less than ftol = 1e-8 of itself per step); "
            "with noise this is the floor the data allow",
    "zero_cost": "converged: the prediction error is zero",
    "max_iterations": "stopped: the iteration limit was reached before convergence",
    "stalled": "stalled: no step along the Gauss–Newton direction lowers V_N",
    "stopped": "stopped by the user",
}


_SUCCESS = ("converged", "ftol", "zero_cost")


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
    status : one of :data:`STATUS_MESSAGES`.  message : a sentence for people.
    success : converged (``status`` is "converged", "ftol" or "zero_cost").
    n_iter : Gauss–Newton steps taken.  nfev : predictor runs.
    fixed : names held at their initial value.
    std_errors : approximate standard errors ``sqrt(diag(λ̂ (ΣψψᵀT)⁻¹))`` of the free
        parameters (NaN for fixed ones), with ``λ̂ = Σε²/(N − n_free)``. They assume white
        ε, which β's filtered noise is not exactly: read them as an order of magnitude.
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

    @property
    def converged(self) -> bool:
        return self.success

    def theta_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.param_names, self.theta)}

    def to_frame(self) -> pd.DataFrame:
        """The iteration history: columns ``iteration, <parameters>, cost``."""
        rows = [{"iteration": r.iteration, **dict(zip(self.param_names, r.theta)), "cost": r.cost}
                for r in self.history]
        return pd.DataFrame(rows, columns=["iteration", *self.param_names, "cost"])

    def to_json_dict(self) -> dict[str, Any]:
        """The CLI's JSON object: theta, history, status, converged, and more."""
        return {
            "theta": self.theta_dict(),
            "history": [{"iteration": r.iteration, **dict(zip(self.param_names, r.theta)),
                         "cost": r.cost} for r in self.history],
            "status": self.status,
            "converged": bool(self.success),
            "message": self.message,
            "cost": self.cost,
            "n_iter": self.n_iter,
            "nfev": self.nfev,
            "fixed": list(self.fixed),
            "std_errors": {k: (None if not np.isfinite(s) else float(s))
                           for k, s in zip(self.param_names, self.std_errors)},
        }


def _cost(eps: np.ndarray) -> float:
    return 0.5 * float(np.dot(eps, eps)) / eps.size


def _gram(jac: np.ndarray) -> np.ndarray:
    """``JᵀJ`` in one product: einsum for up to four columns (1.4-1.8× faster than BLAS gemm
    for the paper's three at N = 2000), gemm for more, where it wins."""
    return np.einsum("ji,jk->ik", jac, jac) if jac.shape[1] <= 4 else jac.T @ jac


def _gn_direction(jac: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """The Gauss–Newton step ``H⁻¹ (−V_N')`` (5.9)-(5.10), the decrease of V_N it predicts,
    ``½ dᵀ H d``, and whether H was singular (then the minimum-norm step is taken).

    With ``H = JᵀJ / N`` and ``−V_N' = Jᵀε / N`` the 1/N cancels in the step; and since
    ``H d = −V_N'`` on the range of H, the predicted decrease is ``½ dᵀ(−V_N')``. The common,
    well-conditioned case is one LAPACK Cholesky solve (``dposv``: factor and solution
    in one call, the cheapest exact route for a small H); a singular or ill-conditioned H
    gets the minimum-norm step from its eigen-decomposition.
    """
    H = _gram(jac)  # one matrix product
    g = jac.T @ eps
    chol, d, info = _lapack.dposv(H, g, lower=True)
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
                 tol: float = 1e-9, ftol: float = 1e-8, fixed: Sequence[str] = (),
                 max_halvings: int = 30,
                 callback: Callable[[IterationRecord], bool | None] | None = None,
                 ) -> IdentificationResult:
    """Minimize V_N (5.7) by damped Gauss–Newton steps (5.9)-(5.10).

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
        Stop when ``‖Δθ‖∞ <= tol (‖θ‖∞ + tol)``.
    ftol : float
        Stop when the decrease of V_N that the full Gauss–Newton step predicts,
        ``½ dᵀ H d``, or the decrease an accepted step achieved, is at most
        ``ftol · V_N``: with noise V_N has reached its floor, and smaller steps only
        chase rounding and the kinks that backlash mode switches put into V_N.
    fixed : names of parameters held at their value in ``theta0``.
    max_halvings : how often a step may be halved before the run is declared stalled.
    callback : called with each :class:`IterationRecord` (iteration 0 included);
        returning True stops the run (status "stopped") and keeps what was done.

    Returns
    -------
    IdentificationResult
    """
    st = problem.structure
    theta = st.theta(theta0, "theta0")
    iterations = _validate.integer("iterations", iterations, lo=1, hi=100_000)
    step = _validate.real("step", step, lo=0.0, hi=1.0, lo_open=True)
    tol = _validate.real("tol", tol, lo=0.0)
    ftol = _validate.real("ftol", ftol, lo=0.0)
    max_halvings = _validate.integer("max_halvings", max_halvings, lo=0, hi=200)
    fixed = (fixed,) if isinstance(fixed, str) else tuple(fixed)
    free = _free_mask(st.param_names, fixed)
    res = _initial_residual(problem, theta, free)
    nfev = 1
    lower = st.lower_bounds()
    cost = _cost(res.eps)
    history = [IterationRecord(0, tuple(theta.tolist()), cost, 0.0, 0, nfev=nfev)]
    status = "max_iterations"
    any_singular = False
    if callback is not None and callback(history[0]):
        status = "stopped"
    elif not np.any(res.eps):
        status = "zero_cost"
    else:
        for it in range(1, iterations + 1):
            d, active, predicted, singular = _direction(res, theta, free, lower)
            if d is None:  # every free parameter is held on its bound
                status = "converged"
                break
            any_singular |= singular
            if predicted <= ftol * cost:
                status = "ftol"
                break
            accepted, tries = _line_search(problem, theta, d, active, lower, cost, step, max_halvings)
            nfev += tries
            scale = tol * (float(abs(theta).max()) + tol)
            if accepted is None:
                status = "converged" if float(abs(step * d).max()) <= scale else "stalled"
                break
            cand, res, new_cost, gamma, h = accepted
            delta = float(abs(cand - theta).max())
            flat = cost - new_cost <= ftol * cost
            theta, cost = cand, new_cost
            record = IterationRecord(it, tuple(theta.tolist()), cost, gamma, h, singular, nfev)
            history.append(record)
            stop_requested = callback is not None and bool(callback(record))
            stop = _termination(res, new_cost, delta, scale, flat, stop_requested)
            if stop is not None:
                status = stop
                break
    message = STATUS_MESSAGES[status]
    if status == "stalled" and getattr(problem, "gradient", "exact") == "paper":
        message += (" — with the paper's memoryless gradient (6.11) the step is not always a "
                    "descent direction near the minimum; the exact gradient does not have this issue")
    if any_singular:
        message += " (H was singular at some iteration: a minimum-norm step was used)"
    return IdentificationResult(
        theta=theta, param_names=st.param_names, cost=cost, history=tuple(history),
        status=status, message=message, success=status in _SUCCESS,
        n_iter=len(history) - 1, nfev=nfev, fixed=tuple(fixed),
        std_errors=_std_errors(res, free, cost))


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
    if not np.isfinite(_cost(res.eps)):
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
    d, predicted, singular = _gn_direction(res.jac if all_free else res.jac[:, free], res.eps)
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
    d, predicted, singular = _gn_direction(res.jac[:, active], res.eps)
    return d, active, predicted, singular


def _line_search(problem: Problem, theta: np.ndarray, d: np.ndarray, active: np.ndarray,
                 lower: np.ndarray, cost: float, step: float, max_halvings: int):
    """Halve γ from ``step`` until θ + γd is in the model set, its loop stays bounded and V_N
    does not rise (5.9). Returns ``((θ, residual, V_N, γ, halvings) or None, predictor runs)``."""
    full = bool(active.all())
    gamma = step
    tries = 0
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
                c = _cost(trial.eps)
                if c <= cost:
                    return (cand, trial, c, gamma, h), tries
        gamma *= 0.5
    return None, tries


def _termination(res: Residual, cost: float, delta: float, scale: float, flat: bool,
                 stop_requested: bool) -> str | None:
    """The status after an accepted step, or None to go on."""
    if cost == 0.0 and not np.any(res.eps):  # (V_N can underflow to 0 first)
        return "zero_cost"
    if delta <= scale:
        return "converged"
    if flat:
        return "ftol"
    if stop_requested:
        return "stopped"
    return None


def result_from_history(param_names: Sequence[str], history: Sequence[IterationRecord], *,
                        status: str = "stopped", fixed: Sequence[str] = ()) -> IdentificationResult:
    """The result of a run that was interrupted (e.g. a dashboard run stopped mid-way).

    The estimate is the last iterate, which has the lowest cost (costs never increase).
    """
    if not history:
        raise HansenError("`history` must contain at least the initial iterate")
    last = history[-1]
    return IdentificationResult(
        theta=np.array(last.theta), param_names=tuple(param_names), cost=last.cost,
        history=tuple(history), status=status, message=STATUS_MESSAGES[status], success=False,
        n_iter=len(history) - 1, nfev=last.nfev, fixed=tuple(fixed),
        std_errors=np.full(len(param_names), np.nan))


def _std_errors(res: Residual, free: np.ndarray, cost: float) -> np.ndarray:
    out = np.full(free.size, np.nan)
    if res.jac is None:
        return out
    J = res.jac if free.all() else res.jac[:, free]
    n = res.eps.size
    dof = n - int(free.sum())
    try:
        cov = np.linalg.inv(_gram(J)) * (2.0 * cost * n / max(dof, 1))
    except np.linalg.LinAlgError:
        return out
    diag = cov.diagonal()
    out[free] = np.where(diag >= 0, np.sqrt(np.abs(diag)), np.nan)
    return out
