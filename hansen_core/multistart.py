"""Multi-start Gauss–Newton: V_N of a backlash model has local minima; several starts find
them and keep the lowest.

The starts are θ0 and a scrambled Sobol design (:mod:`scipy.stats.qmc`) in a box around
it, restricted to the model set (C must stabilise each start's linear part). Each start
runs :func:`~hansen_core.optimizer.gauss_newton` to its end; the result is the run with the
lowest V_N among the converged ones (among all, when none converged), and it lists every
distinct minimum found with how many starts reached it and the Gauss–Newton path of the
run that represents it.
"""

from __future__ import annotations

import copy
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from . import _validate
from .errors import HansenError
from .optimizer import IdentificationResult, gauss_newton
from .problems import Problem

__all__ = ["Minimum", "multi_start", "start_points", "MAX_STARTS", "PATH_POINTS"]

MAX_STARTS = 1024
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


def start_points(problem: Problem, theta0: Any, starts: int, *, seed: int = 0,
                 fixed: tuple[str, ...] = ()) -> np.ndarray:
    """θ0 and ``starts − 1`` points of a scrambled Sobol design in the box around it.

    The box is θ0_j ± max(0.5, |θ0_j|/2) for the linear parameters and
    [0, θ0_w + max(0.2, θ0_w)] for the nonlinearity's (its lower bound for a saturation);
    fixed parameters stay at θ0. Points outside the model set are skipped; up to 16× the
    points needed are drawn.
    """
    st = problem.structure
    theta0 = st.theta(theta0, "theta0")
    starts = _validate.integer("starts", starts, lo=1, hi=MAX_STARTS)
    half = np.maximum(0.5, np.abs(theta0) / 2)
    lo, hi = theta0 - half, theta0 + half
    if st.nl_index is not None:
        i = st.nl_index
        lo[i] = st.lower_bounds()[i] if st.nonlinearity == "saturation" else 0.0
        hi[i] = theta0[i] + max(0.2, theta0[i])
    points = [theta0]
    if starts > 1:
        m = math.ceil(math.log2(16 * starts))
        from scipy.stats import qmc  # imported on use: scipy.stats is slow to import (lti.filter)

        unit = qmc.Sobol(d=theta0.size, scramble=True, seed=seed).random_base2(m)
        for p in qmc.scale(unit, lo, hi):
            for j, name in enumerate(st.param_names):
                if name in fixed:
                    p[j] = theta0[j]
            if problem.infeasibility(p) is None:
                points.append(p)
                if len(points) == starts:
                    break
    return np.array(points)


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
                progress: Callable[[int, int], None] | None = None,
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

    def run(chunk: list[int]) -> list[tuple[int, IdentificationResult | None]]:
        own = problem if jobs == 1 else copy.deepcopy(problem)
        out = []
        for k in chunk:
            try:
                out.append((k, gauss_newton(own, points[k], **options)))
            except HansenError:  # e.g. the loop diverges at this start: not a minimum
                out.append((k, None))
            if progress is not None and jobs == 1:
                progress(len(out), len(points))
        return out

    chunks = [list(range(len(points)))[i::jobs] for i in range(jobs)]
    if jobs == 1:
        pairs = run(chunks[0])
    else:
        with ThreadPoolExecutor(jobs) as pool:
            pairs = [p for part in pool.map(run, chunks) for p in part]
    pairs = sorted((k, r) for k, r in pairs if r is not None)
    if not pairs:
        raise HansenError("no start could be run: the model loop diverges at every start point")
    results = [r for _, r in pairs]
    used = points[[k for k, _ in pairs]]
    minima = _distinct(results, used)
    pool_ = [r for r in results if r.success] or results
    best = min(pool_, key=lambda r: r.cost)
    n_conv = sum(r.success for r in results)
    note = (f" [best of {len(results)} starts: {len(minima)} distinct end point(s), "
            f"{n_conv} start(s) converged; the lowest V_N = {minima[0].cost:.6g} was reached by "
            f"{minima[0].count}]")
    if minima[0].cost < best.cost * (1 - 1e-9):  # a lower point that did not converge
        note += (f"; a start that did not converge ended lower (V_N = {minima[0].cost:.6g}): "
                 "more iterations may help")
    return replace(best, message=best.message + note, minima=minima)
