"""The criterion V_N (5.7) over a grid of two parameters: the cost surface a Gauss–Newton
path runs on.

``cost_surface`` evaluates ``V_N(θ) = (1/2N) Σ ε_t²`` (5.7) at every point of a grid in two
chosen parameters, the others held at the values of a given θ (the estimate, or any fixed
point). Each grid point is one run of the problem's compiled predictor (5.3)-(5.4) without
ψ; points outside the model set (ŵ < 0, C not stabilising the model's linear part) or
whose model loop diverges have no V_N and are marked in an explicit ``feasible`` mask.

``step_directions`` gives the full Gauss–Newton step (5.9)-(5.10) at a point with the
exact sensitivities and with the paper's memoryless backlash derivative (6.11): the two
arrows that show where each gradient points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from . import _validate
from .errors import HansenError
from .optimizer import criterion, gauss_newton_direction
from .problems import Problem

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

__all__ = ["CostSurface", "cost_surface", "step_directions", "MIN_GRID", "MAX_GRID"]

#: Grid points per axis: at least 2 (the two ends), at most 401 (160 801 predictor runs).
MIN_GRID, MAX_GRID = 2, 401


@dataclass(frozen=True)
class CostSurface:
    """V_N (5.7) on a grid of two parameters.

    Attributes
    ----------
    names : (x, y) the two parameters of the grid, in the order of the axes.
    x, y : (nx,), (ny,) grid values of the two parameters (ascending).
    cost : (ny, nx) V_N at θ with ``θ[x] = x[j]``, ``θ[y] = y[i]`` in row i, column j (the
        layout of ``contour(x, y, cost)``). Where there is no V_N (``feasible`` False) the
        entry is ``+inf``, never NaN.
    feasible : (ny, nx) bool, True where θ is in the model set and its model loop stays
        bounded, so that ``cost`` is a finite V_N.
    diverged : (ny, nx) bool, True where θ is in the model set but the model loop (5.4)
        diverges (a subset of ``~feasible``; the rest of ``~feasible`` is outside the
        model set).
    theta : (p,) the point the other parameters are held at.
    param_names : the names of θ.
    """

    names: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    cost: np.ndarray
    feasible: np.ndarray
    diverged: np.ndarray
    theta: np.ndarray
    param_names: tuple[str, ...]

    @property
    def outside(self) -> np.ndarray:
        """(ny, nx) bool: grid points outside the model set."""
        return ~self.feasible & ~self.diverged

    def masked(self) -> np.ma.MaskedArray:
        """``cost`` as a masked array, the points without V_N masked."""
        return np.ma.masked_array(self.cost, mask=~self.feasible)

    def theta_at(self, i: int, j: int) -> np.ndarray:
        """θ of row ``i``, column ``j``: ``theta`` with the pair set to ``x[j]``, ``y[i]``."""
        ix, iy = (self.param_names.index(n) for n in self.names)
        theta = self.theta.copy()
        theta[ix], theta[iy] = self.x[j], self.y[i]
        return theta

    def minimum(self) -> tuple[float, float, float]:
        """``(x, y, V_N)`` of the lowest feasible grid point (a HansenError when none is)."""
        if not self.feasible.any():
            raise HansenError("no grid point of the cost surface is in the model set")
        i, j = np.unravel_index(int(np.argmin(np.where(self.feasible, self.cost, np.inf))),
                                self.cost.shape)
        return float(self.x[j]), float(self.y[i]), float(self.cost[i, j])

    def to_frame(self) -> pd.DataFrame:
        """One row per grid point: columns ``<x name>, <y name>, cost, feasible`` (cost is
        ``inf`` where ``feasible`` is False)."""
        import pandas as pd  # imported on use (hansen_core._jit)
        xx, yy = np.meshgrid(self.x, self.y)
        return pd.DataFrame({self.names[0]: xx.ravel(), self.names[1]: yy.ravel(),
                             "cost": self.cost.ravel(), "feasible": self.feasible.ravel()})


def _pair(names: Sequence[str], pair: Any) -> tuple[str, str]:
    if isinstance(pair, str) or len(tuple(pair)) != 2:
        raise HansenError(f"`pair` must name two parameters, got {pair!r}")
    pair = tuple(pair)
    unknown = [p for p in pair if p not in names]
    if unknown:
        raise HansenError(f"`pair` names unknown parameter {unknown[0]!r}; the parameters are "
                          f"{', '.join(names)}")
    if pair[0] == pair[1]:
        raise HansenError(f"`pair` must name two different parameters, got {pair[0]!r} twice")
    return pair  # type: ignore[return-value]


def _sizes(size: Any) -> tuple[int, int]:
    if isinstance(size, (tuple, list)):
        if len(size) != 2:
            raise HansenError(f"`size` must be one grid size or two (nx, ny), got {size!r}")
        return (_validate.integer("size", size[0], lo=MIN_GRID, hi=MAX_GRID),
                _validate.integer("size", size[1], lo=MIN_GRID, hi=MAX_GRID))
    n = _validate.integer("size", size, lo=MIN_GRID, hi=MAX_GRID)
    return n, n


def _axis(name: str, centre: float, lower: float, span: float,
          bounds: Mapping[str, Any], n: int) -> np.ndarray:
    if name in bounds:
        try:
            lo, hi = bounds[name]
        except (TypeError, ValueError):
            raise HansenError(f"`bounds[{name!r}]` must be a pair (low, high), "
                              f"got {bounds[name]!r}") from None
        lo = _validate.real(f"bounds[{name!r}] low", lo)
        hi = _validate.real(f"bounds[{name!r}] high", hi)
        if not hi > lo:
            raise HansenError(f"`bounds[{name!r}]` must have low < high, got ({lo:g}, {hi:g})")
    else:  # θ_j ± span, not below the parameter's bound (ŵ >= 0)
        lo, hi = max(centre - span, lower), centre + span
        if not hi > lo:
            lo, hi = lower, lower + span
    return np.linspace(lo, hi, n)


def cost_surface(problem: Problem, theta: Any, pair: Sequence[str], *, size: Any = 41,
                 bounds: Mapping[str, Any] | None = None, span: float = 0.2) -> CostSurface:
    """V_N (5.7) over a grid of two parameters, the others held at ``theta``.

    Parameters
    ----------
    problem : HansenProblem or DirectProblem
        Anything with ``structure``, ``residual(θ, jacobian)`` and ``infeasibility(θ)``.
    theta : sequence or mapping
        The point the other parameters are held at (e.g. the estimate θ̂); also the centre
        of the default ranges.
    pair : (str, str)
        The parameters of the x and the y axis, e.g. ``("b", "w")``.
    size : int or (int, int)
        Grid points per axis (or ``(nx, ny)``), from :data:`MIN_GRID` to :data:`MAX_GRID`.
    bounds : mapping, optional
        ``{name: (low, high)}`` of an axis; an axis not named here spans ``θ_j ± span``,
        cut at the parameter's lower bound (ŵ ≥ 0). Explicit bounds are not cut: points
        outside the model set are marked in ``feasible``.
    span : float
        Half-width of the default ranges, > 0, in the parameters' own units.

    Returns
    -------
    CostSurface
        ``cost[i, j] = V_N`` at ``(x[j], y[i])``; ``feasible`` is False (and ``cost`` is
        ``inf``, never NaN) where θ is outside the model set or the model loop diverges.

    Notes
    -----
    Each grid point is one run of the compiled predictor (5.3)-(5.4) without ψ and one
    model-set test (C stabilises the linear part: χ(θ) = B(θ) n_c + A(θ) d_c is affine in
    θ). At N = 2000 a 41 × 41 grid takes about 0.05 s on one core
    (``benchmarks/surface.py``).

    Examples
    --------
    >>> from hansen_core import simulate, make_problem
    >>> s = cost_surface(make_problem(simulate()), [0.2, 0.5, 0.1], ("b", "w"), size=5,
    ...                  bounds={"w": (0.0, 0.2)})
    >>> s.cost.shape, s.minimum()[:2]
    ((5, 5), (0.5, 0.1))
    """
    model = problem.structure
    names = model.param_names
    pair = _pair(names, pair)
    nx, ny = _sizes(size)
    span = _validate.real("span", span, lo=0.0, lo_open=True)
    bounds = dict(bounds or {})
    unknown = [k for k in bounds if k not in pair]
    if unknown:
        raise HansenError(f"`bounds` names {unknown[0]!r}, which is not one of `pair` "
                          f"({pair[0]}, {pair[1]})")
    base = model.theta(theta, "theta")
    ix, iy = names.index(pair[0]), names.index(pair[1])
    lower = model.lower_bounds()
    x = _axis(pair[0], float(base[ix]), float(lower[ix]), span, bounds, nx)
    y = _axis(pair[1], float(base[iy]), float(lower[iy]), span, bounds, ny)
    cost = np.full((ny, nx), math.inf)
    diverged = np.zeros((ny, nx), bool)
    point = base.copy()
    for i, yv in enumerate(y.tolist()):
        point[iy] = yv
        for j, xv in enumerate(x.tolist()):
            point[ix] = xv
            if problem.infeasibility(point) is not None:
                continue
            res = problem.residual(point, jacobian=False)
            c = criterion(res.eps) if res.diverged_at is None else math.inf
            if math.isfinite(c):
                cost[i, j] = c
            else:
                diverged[i, j] = True
    return CostSurface(pair, x, y, cost, np.isfinite(cost), diverged, base, names)


def step_directions(problem: Problem, theta: Any, fixed: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """The full Gauss–Newton step ``d = H⁻¹(−V_N')`` (5.9)-(5.10) at θ with the exact
    sensitivities (5.5)-(5.6) and with the paper's memoryless derivative (6.11).

    Returns ``{"exact": d, "paper": d}``, each a (p,) array with 0 for the ``fixed``
    parameters. ``d`` is the least-squares solution of ``ψ d ≈ ε`` (the minimum-norm one when
    H is singular), the very step of :func:`~hansen_core.optimizer.gauss_newton_direction`,
    so ``θ + d`` is where the Gauss–Newton model puts the minimum. The two differ only for a
    backlash model at a θ where the model's backlash sticks (ŵ > 0).

    ``problem`` is a HansenProblem or a DirectProblem, or anything else with their
    ``with_gradient(gradient)``, which gives the same problem with the other gradient.
    """
    model = problem.structure
    theta = model.theta(theta, "theta")
    fixed = (fixed,) if isinstance(fixed, str) else tuple(fixed)
    unknown = [n for n in fixed if n not in model.param_names]
    if unknown:
        raise HansenError(f"`fixed` names unknown parameter {unknown[0]!r}; the parameters are "
                          f"{', '.join(model.param_names)}")
    reason = problem.infeasibility(theta)
    if reason:
        raise HansenError(f"`theta` is outside the model set: {reason}")
    if not callable(getattr(problem, "with_gradient", None)):
        raise HansenError(f"`problem` must be a HansenProblem or a DirectProblem (with "
                          f"`with_gradient`) to change its gradient, got {type(problem).__name__}")
    free = np.array([n not in fixed for n in model.param_names])
    out = {}
    for gradient in ("exact", "paper"):
        res = problem.with_gradient(gradient).residual(theta, jacobian=True)
        if res.diverged_at is not None:
            raise HansenError(f"`theta`: the model loop diverges at sample {res.diverged_at}")
        d = np.zeros(theta.size)
        d[free] = gauss_newton_direction(res.jac[:, free], res.eps)[0]
        out[gradient] = d
    return out
