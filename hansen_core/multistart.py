"""Multi-start Gauss–Newton: V_N of a backlash model has local minima; several starts find
them and keep the lowest.

The starts are θ0 and a scrambled Sobol design (:mod:`scipy.stats.qmc`) in a box around
it, restricted to the model set (C must stabilise each start's linear part). Each start
runs :func:`~hansen_core.optimizer.gauss_newton` to its end; the result is the run with the
lowest V_N among the successes (among all, when none succeeded), and it lists every
distinct minimum found with how many starts reached it and the Gauss–Newton path of the
run that represents it. A start that cannot be run (its model loop diverges, ψ overflows)
is a failed start, counted in the message, never an exception; when the best end point is
not a success (e.g. "inadequate": ε still depends on the input), the message says that
the global minimum may not have been found.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from . import _validate
from ._threads import map_on_copies
from .errors import HansenError
from .optimizer import STATUS_MESSAGES, IdentificationResult, assess_uncertainty, confirm_minimum, gauss_newton
from .problems import Problem, is_exact_fit
from .starts import MAX_STARTS, start_points

__all__ = ["Minimum", "multi_start", "stopped_starts", "start_points", "MAX_STARTS", "PATH_POINTS"]

#: Two minima are the same when their θ agree to this, relative to max(|θ_j|, 0.1)…
SAME_THETA = 1e-4
#: The most iterates a :attr:`Minimum.path` keeps: at most MAX_STARTS × 200 θ in all (about
#: 30 MB of tuples for 3 parameters if every one of 1024 starts ends apart, far less as a rule).
PATH_POINTS = 200


@dataclass(frozen=True)
class Minimum:
    """A distinct end point of the starts.

    Attributes
    ----------
    theta : the end point θ̂ of the lowest run that reached it.  cost : its V_N (5.7).
    status : "converged" when any of its runs converged, else the lowest run's status.
    count : how many starts reached it.  first_start : the first of those starts.
    path : the Gauss–Newton iterates θ[i] of the lowest run (it need not start at
        ``first_start``), from its start to ``theta``; a run of more than
        :data:`PATH_POINTS` iterates is thinned evenly to that many, its first and last kept.
    """

    theta: tuple[float, ...]
    cost: float
    status: str
    count: int
    first_start: tuple[float, ...]
    path: tuple[tuple[float, ...], ...] = ()

    def to_json_dict(self, names) -> dict[str, Any]:
        """The CLI's JSON object; ``path`` is a list of ``{name: value}``, like ``theta``."""
        return {"theta": dict(zip(names, self.theta)), "cost": self.cost, "status": self.status,
                "count": self.count, "first_start": dict(zip(names, self.first_start)),
                "path": [dict(zip(names, t)) for t in self.path]}


def _path(result: IdentificationResult) -> tuple[tuple[float, ...], ...]:
    """θ[i] of ``result.history``, thinned to :data:`PATH_POINTS` (first and last kept)."""
    thetas = [tuple(map(float, r.theta)) for r in result.history]
    if len(thetas) > PATH_POINTS:
        keep = np.unique(np.linspace(0, len(thetas) - 1, PATH_POINTS).round().astype(int))
        thetas = [thetas[k] for k in keep]
    return tuple(thetas)


def _distinct(results: list[IdentificationResult], points: np.ndarray) -> tuple[Minimum, ...]:
    groups: list[list[int]] = []
    for k, r in enumerate(results):
        for g in groups:
            ref = results[g[0]].theta
            if np.all(np.abs(r.theta - ref) <= SAME_THETA * np.maximum(np.abs(ref), 0.1)):
                g.append(k)
                break
        else:
            groups.append([k])
    minima = []
    for g in groups:
        best = min(g, key=lambda k: results[k].cost)
        r = results[best]
        status = "converged" if any(results[k].success for k in g) else r.status
        minima.append(Minimum(tuple(r.theta.tolist()), r.cost, status, len(g),
                              tuple(points[g[0]].tolist()), _path(r)))
    return tuple(sorted(minima, key=lambda m: m.cost))


def multi_start(problem: Problem, theta0: Any, starts: int, *, seed: int = 0, jobs: int = 1,
                progress: Callable[[int, int], None] | None = None, finished: list | None = None,
                **options: Any) -> IdentificationResult:
    """Run Gauss–Newton from ``starts`` points (:func:`start_points`); keep the lowest V_N.

    Parameters
    ----------
    problem, theta0, options : as :func:`~hansen_core.optimizer.gauss_newton` (no callback).
    starts : int
        Number of starts, θ0 included, 1 … :data:`MAX_STARTS`.
    seed : int
        Seed of the Sobol scrambling.
    jobs : int
        Threads (the compiled loop releases the GIL); each gets its own copy of the problem,
        whose loop reuses work arrays.
    progress : called as ``progress(done, total)`` after each start (from the calling
        thread only, so only with ``jobs=1``).
    finished : list, optional
        Each start, when it ends, appends ``(start point, result or the reason it could not
        be run)`` here, so that a caller whose run is cut short (a Stop on a page) keeps the
        starts that finished: :func:`stopped_starts` makes their result.

    Returns
    -------
    IdentificationResult
        The best run, with :attr:`~IdentificationResult.minima` listing the distinct end
        points (:class:`Minimum`, lowest V_N first, each with the path of its lowest run)
        and a message that says how many starts found what.
    """
    if options.get("callback") is not None:
        raise HansenError("`callback` is not supported with several starts")
    jobs = _validate.integer("jobs", jobs, lo=1, hi=64)
    fixed = options.get("fixed", ())
    fixed = (fixed,) if isinstance(fixed, str) else tuple(fixed)
    points = start_points(problem, theta0, starts, seed=seed, fixed=fixed)

    def run(own, k: int) -> IdentificationResult | str:
        try:
            out = gauss_newton(own, points[k], **{**options, "check": False, "confirm": False})
        except (HansenError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out = str(exc)  # e.g. the loop diverges at this start: not a minimum
        if finished is not None:
            finished.append((tuple(points[k].tolist()), out))  # list.append is atomic
        return out

    pairs = map_on_copies(problem, len(points), run, jobs, progress=progress)
    outcomes = [r for _, r in pairs]
    if not any(not isinstance(r, str) for r in outcomes):
        failed = [r for r in outcomes if isinstance(r, str)]
        raise HansenError(f"no start could be run ({len(failed)} tried): " + (failed[0] if failed else ""))
    best, note = _best_of(points, outcomes, f"best of {len(points)} starts")
    exact = is_exact_fit(problem, best.cost)  # a global minimum: nothing to confirm or correct
    if options.get("confirm", True) and best.success and not exact:
        lower, _ = confirm_minimum(problem, best.theta, best.cost, fixed)
        if lower is not None:
            other, other_cost = lower
            best = replace(best, status="local_minimum", success=False, message=(
                f"{STATUS_MESSAGES['local_minimum']}: V_N = {other_cost:.4g} at θ = "
                f"[{', '.join(f'{v:.4g}' for v in other)}], below the best of the starts, "
                f"V_N = {best.cost:.4g}{note}; use more starts, or a wider box around θ0"))
    if options.get("check", True) and best.success and not exact:
        best = assess_uncertainty(problem, best)
    elif best.success and not exact:
        best = replace(best, interval_note="the scheme's bias at this noise level was not checked "
                                           "(check=False); the interval is the small-noise theory's")
    return best


def _best_of(points: np.ndarray, outcomes: list, what: str) -> tuple[IdentificationResult, str]:
    """The best run of the starts (the lowest V_N among the successes, else among all) with
    the starts' summary appended to its message, and that summary."""
    failed = [r for r in outcomes if isinstance(r, str)]
    keep = [k for k, r in enumerate(outcomes) if not isinstance(r, str)]
    results = [outcomes[k] for k in keep]
    minima = _distinct(results, np.asarray(points)[keep])
    pool_ = [r for r in results if r.success] or results
    best = min(pool_, key=lambda r: r.cost)
    n_conv = sum(r.success for r in results)
    costs = [m.cost for m in minima]
    note = (f" [{what}: {len(minima)} distinct end point(s)"
            + (f" with V_N from {min(costs):.6g} to {max(costs):.6g}" if len(minima) > 1 else "")
            + f", {n_conv} start(s) converged"
            + (f", {len(failed)} could not be run" if failed else "")
            + f"; the lowest V_N = {minima[0].cost:.6g} was reached by {minima[0].count}]")
    if minima[0].cost < best.cost * (1 - 1e-9):  # a lower point that did not converge
        note += (f"; a start that did not converge ended lower (V_N = {minima[0].cost:.6g}): "
                 "more iterations may help")
    if not best.success:
        note += ("; no start reached an adequate minimum: the global minimum may not have been found, "
                 "or the model structure is wrong — try more starts, a wider box around θ0, or another model")
    return replace(best, message=best.message + note, minima=minima), note


def stopped_starts(finished: list, starts: int, why: str = "stopped by the user") -> IdentificationResult | None:
    """The result of a multi-start cut short: the best of the starts that had finished
    (``finished`` as :func:`multi_start` fills it), status "stopped", and a message that says
    how many of the ``starts`` finished; None when none of them could be run.

    Its end point was not confirmed and its interval's bias not checked (there was no time):
    the message says so, and it is no success whatever the best start's status was.
    """
    finished = list(finished)  # a snapshot: threads may still append
    if not any(not isinstance(r, str) for _, r in finished):
        return None
    points = np.array([p for p, _ in finished], dtype=float)
    best, _ = _best_of(points, [r for _, r in finished],
                       f"best of the {len(finished)} of {starts} starts that finished")
    return replace(best, status="stopped", success=False,
                   message=(f"stopped: {why} after {len(finished)} of {starts} starts had finished; "
                            f"the best of them ended {best.status} — {best.message}; press Run to "
                            "run every start"),
                   interval_note="a stopped multi-start: its best end point was not checked, "
                                 "and its interval is not to be trusted")
