"""Nonlinear closed-loop identification with the Hansen scheme.

A library for the method of "Implementation issues for a nonlinear version of the
Hansen scheme": closed-loop simulation (Figure 1.1), left coprime factors, the
signals α and β (4.2), the model-based predictor of the Youla–Kučera parameter
(5.2)-(5.6) and Gauss–Newton identification (5.7)-(5.10).

>>> from hansen_core import simulate, identify
>>> identify(simulate()).theta_dict()  # doctest: +SKIP
{'a': 0.2, 'b': 0.5, 'w': 0.1}
"""

from .errors import DataError, HansenError, StabilityError
from .experiment import DataSet, ExperimentData, ExperimentSettings, simulate
from .factors import CoprimeFactors, coprime_factors, explicit_factors
from .identify import (DirectProblem, HansenProblem, IdentificationResult, IterationRecord,
                       gauss_newton, identify)
from .lti import TransferFunction
from .model import ModelStructure, Plant
from .nonlinear import backlash, deadzone, saturation
from .youla import HansenPredictor, alpha_beta

__version__ = "0.1.0"

__all__ = [
    "DataError", "HansenError", "StabilityError",
    "DataSet", "ExperimentData", "ExperimentSettings", "simulate",
    "CoprimeFactors", "coprime_factors", "explicit_factors",
    "DirectProblem", "HansenProblem", "IdentificationResult", "IterationRecord",
    "gauss_newton", "identify",
    "TransferFunction", "ModelStructure", "Plant",
    "backlash", "deadzone", "saturation",
    "HansenPredictor", "alpha_beta",
]
