"""The facade: :func:`fit` and :func:`identify` data with any registered estimator.

:func:`fit` is the one entry the command line, the dashboard and the studies call: it
builds the problem of the estimator (:func:`hansen_core.estimators.make_problem`), takes the
initial θ (:meth:`ModelStructure.default_theta0`, the paper's (6.12) for its model) and runs
Gauss–Newton (:func:`hansen_core.optimizer.gauss_newton`) or, with several starts,
:func:`hansen_core.multistart.multi_start`; it returns the problem with the result, since
the checks, plots and exports of a result need both. :func:`identify` returns the result
alone. The names of those modules are re-exported here, where earlier versions defined them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from .estimators import make_problem
from .factors import CoprimeFactors
from .model import PAPER_THETA0, ModelStructure
from .multistart import Minimum, multi_start
from .optimizer import (STATUS_MESSAGES, IdentificationResult, IterationRecord, gauss_newton,
                        result_from_history)
from .problems import DirectProblem, HansenProblem, Problem, Residual

__all__ = ["Residual", "Problem", "HansenProblem", "DirectProblem", "IterationRecord",
           "IdentificationResult", "gauss_newton", "identify", "fit", "Fit", "result_from_history",
           "default_theta0", "STATUS_MESSAGES", "PAPER_THETA0", "make_problem", "multi_start", "Minimum"]


def default_theta0(structure: ModelStructure) -> tuple[float, ...]:
    """The initial θ of a model structure when none is given (:meth:`ModelStructure.default_theta0`)."""
    return structure.default_theta0()


@dataclass(frozen=True)
class Fit:
    """What :func:`fit` computed: the estimator's ``problem`` and the ``result`` on it."""

    problem: Problem
    result: IdentificationResult


def fit(data: Any, method: str = "hansen-exact", *, factors: CoprimeFactors | None = None,
        structure: ModelStructure | None = None, theta0: Any = None, gradient: str = "exact",
        data_filter: Any = None, starts: int = 1, jobs: int = 1,
        callback: Callable[[IterationRecord], bool | None] | None = None,
        progress: Callable[[int, int], None] | None = None, finished: list | None = None,
        problem: Problem | None = None, **options: Any) -> Fit:
    """Identify P(θ) from closed-loop data with the estimator ``method``: problem and result.

    Parameters
    ----------
    data : DataSet or a mapping / DataFrame with columns r1, r2, u, y
    method : str
        A name of :data:`hansen_core.estimators.METHODS`, or a scheme (``"hansen"``,
        ``"direct"``) with ``gradient``.
    factors, structure, gradient, data_filter :
        As :func:`hansen_core.estimators.make_problem` takes them.
    theta0 : sequence, optional
        Initial θ; default ``structure.default_theta0()``.
    starts, jobs : int
        1 start (default): one Gauss–Newton run (``callback`` sees each iteration). K > 1:
        :func:`~hansen_core.multistart.multi_start` (``progress(done, total)`` after each;
        each finished start appended to ``finished``, see
        :func:`~hansen_core.multistart.stopped_starts`).
    problem : Problem, optional
        A problem built before (e.g. cached with its α, β); then ``data``, ``method`` and
        the problem's options are not used.
    **options :
        Gauss–Newton's options (``iterations``, ``step``, ``tol``, ``ftol``, ``gtol``,
        ``fixed``, ``check``, ``confirm``, ...).
    """
    if problem is None:
        problem = make_problem(data, method, factors=factors, structure=structure, gradient=gradient,
                               data_filter=data_filter)
    if theta0 is None:
        theta0 = problem.structure.default_theta0()
    if starts != 1:
        if callback is not None:
            options["callback"] = callback  # which multi_start refuses, with the reason
        return Fit(problem, multi_start(problem, theta0, starts, jobs=jobs, progress=progress,
                                        finished=finished, **options))
    return Fit(problem, gauss_newton(problem, theta0, callback=callback, **options))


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
    method : str
        A name of :data:`hansen_core.estimators.METHODS` or a scheme (``"hansen"``,
        ``"direct"``); see :func:`fit`, which also returns the problem.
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
    return fit(data, method, factors=factors, structure=structure, theta0=theta0, gradient=gradient,
               data_filter=data_filter, starts=starts, jobs=jobs, **options).result
