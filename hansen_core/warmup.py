"""Compile the sample loop ahead of a first real run: the top of the layers."""

from __future__ import annotations

import numpy as np

from .experiment import ExperimentSettings, simulate
from .factors import coprime_factors
from .estimators import METHODS, make_problem

__all__ = ["warm_up"]


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the kernel for the paper's example.

    Runs the experiment and every estimator's problem with its gradient on a few samples,
    through the same code as a real run, so that exactly the signatures they use are compiled. Other model orders compile on first use.
    """
    data = simulate(ExperimentSettings(n=16))
    theta = np.array([0.2, 0.5, 0.1])
    for method in METHODS:  # each estimator's own kernel specialisation
        problem = make_problem(data, method, factors=coprime_factors())
        problem.residual(theta)  # a run without the gradient has the same signature
