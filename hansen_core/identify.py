"""The facade users call: :func:`identify` data with the Hansen scheme or the direct method.

It picks the problem (:func:`hansen_core.problems.make_problem`), the initial θ
(:meth:`ModelStructure.default_theta0`, the paper's (6.12) for its model) and runs
Gauss–Newton (:func:`hansen_core.optimizer.gauss_newton`). The names of those modules are
re-exported here, where earlier versions defined them.
"""

from __future__ import annotations

from typing import Any

from .factors import CoprimeFactors
from .model import PAPER_THETA0, ModelStructure
from .multistart import Minimum, multi_start
from .optimizer import (STATUS_MESSAGES, IdentificationResult, IterationRecord, gauss_newton,
                        result_from_history)
from .problems import DirectProblem, HansenProblem, Problem, Residual, make_problem

__all__ = ["Residual", "Problem", "HansenProblem", "DirectProblem", "IterationRecord",
           "IdentificationResult", "gauss_newton", "identify", "result_from_history", "default_theta0",
           "STATUS_MESSAGES", "PAPER_THETA0", "make_problem", "multi_start", "Minimum"]


def default_theta0(structure: ModelStructure) -> tuple[float, ...]:
    """The initial θ of a model structure when none is given (:meth:`ModelStructure.default_theta0`)."""
    return structure.default_theta0()


def identify(data: Any, factors: CoprimeFactors | None = None, *,
             structure: ModelStructure | None = None, theta0: Any = None,
             method: str = "hansen", gradient: str = "exact", data_filter: Any = None,
             starts: int = 1, jobs: int = 1, **options: Any) -> IdentificationResult:
    """Identify P(θ) from closed-loop data: the Hansen scheme (default) or the direct method.

    Parameters
    ----------
    data : DataSet or a mapping / DataFrame with columns r1, r2, u, y
    factors : CoprimeFactors, optional
        Default: the paper's (6.5)-(6.7). Unused by the direct method.
    structure : ModelStructure, optional
        The model P(θ); default the paper's (6.10).
    theta0 : sequence or mapping, optional
        Initial θ; default ``structure.default_theta0()`` (the paper's (6.12) for its model).
    method : {"hansen", "direct", "hansen-exact", "hansen-paper"}
    gradient : {"exact", "paper"}
        ψ by exact sensitivities (5.5)-(5.6) or the paper's (6.11), for ``"hansen"``.
    data_filter : the stable data filter L of (5.7), optional.
    starts : int
        1 (default): one run from θ0. K > 1: θ0 and K − 1 space-filling starts around it
        (:func:`~hansen_core.multistart.multi_start`), the lowest V_N kept and the distinct
        minima listed in ``result.minima``. ``jobs`` threads run them.
    **options : passed to :func:`~hansen_core.optimizer.gauss_newton`.

    Examples
    --------
    >>> from hansen_core import simulate
    >>> result = identify(simulate())
    >>> result.status, [round(v, 6) for v in result.theta.tolist()]
    ('converged', [0.2, 0.5, 0.1])
    """
    problem = make_problem(data, method, factors=factors, structure=structure, gradient=gradient,
                           data_filter=data_filter)
    if theta0 is None:
        theta0 = problem.structure.default_theta0()
    if starts != 1:
        return multi_start(problem, theta0, starts, jobs=jobs, **options)
    return gauss_newton(problem, theta0, **options)
