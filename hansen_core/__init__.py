"""Nonlinear closed-loop identification with the Hansen scheme.

A library for the method of "Implementation issues for a nonlinear version of the
Hansen scheme": closed-loop simulation (Figure 1.1), left coprime factors, the
signals α and β (4.2), the model-based predictor of the Youla–Kučera parameter
(5.2)-(5.6) and Gauss–Newton identification (5.7)-(5.10).

>>> from hansen_core import simulate, identify
>>> identify(simulate()).theta_dict()  # doctest: +SKIP
{'a': 0.2, 'b': 0.5, 'w': 0.1}
"""

from .data import MAX_SAMPLES, MIN_SAMPLES, DataSet
from .errors import DataError, HansenError, StabilityError
from .experiment import ExperimentData, ExperimentSettings, simulate
from .controller import CONTROLLER_NONLINEARITIES, Controller
from .coprimeness import Coprimeness, differential_coprimeness
from .factors import CoprimeFactors, coprime_factors, explicit_factors
from .estimators import ESTIMATORS, METHOD_LABELS, METHODS, Estimator, make_problem
from .identify import Fit, fit, identify
from .io import read_data_csv, write_data_csv, write_history_csv
from .lti import TransferFunction
from .model import ModelStructure, Plant, hat
from .nonlinear import NONLINEARITIES, NONLINEARITY, NonlinearityKind, backlash, deadzone, saturation
from .multistart import Minimum, multi_start
from .bootstrap import BootstrapResult, bootstrap
from .noise import NoiseModel, estimate_noise
from .optimizer import (STATUS_MESSAGES, TERMINATION_MESSAGES, GaussNewtonRun, IdentificationResult,
                        IterationRecord, RunState, check_termination, gauss_newton, result_from_history)
from .problems import DirectProblem, HansenProblem
from .validation import Validation, validate
from .report import report_html
from .surface import CostSurface, cost_surface, step_directions
from .study import StudyResult, StudySettings, run_study, sigma2_for_snr
from .warmup import warm_up
from .youla import HansenPredictor, alpha_beta

__version__ = "0.1.0"

__all__ = [
    "DataError", "HansenError", "StabilityError",
    "DataSet", "MIN_SAMPLES", "MAX_SAMPLES", "ExperimentData", "ExperimentSettings", "simulate",
    "CoprimeFactors", "coprime_factors", "explicit_factors", "Controller", "CONTROLLER_NONLINEARITIES",
    "Coprimeness", "differential_coprimeness",
    "DirectProblem", "HansenProblem", "METHODS", "METHOD_LABELS", "ESTIMATORS", "Estimator",
    "make_problem", "fit", "Fit",
    "IdentificationResult", "IterationRecord", "STATUS_MESSAGES", "gauss_newton",
    "result_from_history", "identify", "TERMINATION_MESSAGES", "multi_start", "Minimum",
    "GaussNewtonRun", "RunState", "check_termination", "bootstrap", "BootstrapResult",
    "NoiseModel", "estimate_noise",
    "Validation", "validate", "report_html", "CostSurface", "cost_surface", "step_directions",
    "TransferFunction", "ModelStructure", "Plant", "hat",
    "NONLINEARITIES", "NONLINEARITY", "NonlinearityKind", "backlash", "deadzone", "saturation",
    "HansenPredictor", "alpha_beta",
    "StudySettings", "StudyResult", "run_study", "sigma2_for_snr",
    "read_data_csv", "write_data_csv", "write_history_csv", "warm_up",
]
