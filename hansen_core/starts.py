"""Start points around a θ: θ itself and a scrambled Sobol design in a box around it, inside
the model set. Multi-start runs from them (:mod:`hansen_core.multistart`), and a converged
run is checked against a few of them (:mod:`hansen_core.optimizer`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import _validate
from .problems import Problem

__all__ = ["start_points", "MAX_STARTS"]

MAX_STARTS = 1024


def start_points(problem: Problem, theta0: Any, starts: int, *, seed: int = 0,
                 fixed: tuple[str, ...] = (), radius: float | None = None) -> np.ndarray:
    """θ0 and ``starts − 1`` points of a scrambled Sobol design in the box around it.

    The box is θ0_j ± max(0.5, |θ0_j|/2) for the linear parameters and
    [lower bound, θ0_w + max(0.2, θ0_w)] for each of the nonlinearity's (the lower bound 0 for
    a width, just above 0 for a saturation level);
    with ``radius`` it is θ0_j ± radius · max(|θ0_j|, 0.1) for every parameter instead (a
    narrow box, cut at the lower bounds). Fixed parameters stay at θ0. Points outside the
    model set are skipped; up to 16× the points needed are drawn.
    """
    st = problem.structure
    theta0 = st.theta(theta0, "theta0")
    starts = _validate.integer("starts", starts, lo=1, hi=MAX_STARTS)
    if radius is not None:
        half = radius * np.maximum(np.abs(theta0), 0.1)
        lo, hi = np.maximum(theta0 - half, st.lower_bounds()), theta0 + half
    else:
        half = np.maximum(0.5, np.abs(theta0) / 2)
        lo, hi = theta0 - half, theta0 + half
    if radius is None:  # the nonlinearity's parameters: from their lower bounds up
        i = st.nl_slice
        lo[i] = st.lower_bounds()[i]
        hi[i] = theta0[i] + np.maximum(0.2, theta0[i])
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
