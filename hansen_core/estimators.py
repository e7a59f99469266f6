"""The estimators, one record each: which problem an estimator name builds, and what it needs.

Every place that asks "which method is this, and may it run here?" — the facade
(:func:`hansen_core.identify.fit`), the studies, the command line's choices, the pages'
refusals, the report — looks the name up in :data:`ESTIMATORS` and reads the record; nobody
compares a method name or checks a problem's class.

Adding a closed-loop method is one new module with its problem class (the
:class:`hansen_core.problems.Problem` protocol) and one :func:`register` call at the end of
this module; the command line, the studies, the Monte Carlo page and the report pick it up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from . import _validate
from .factors import CoprimeFactors, coprime_factors
from .loop import GRADIENTS
from .lti import STABILITY_RADIUS
from .model import ModelStructure
from .indirect import IndirectProblem
from .pem import PemProblem
from .problems import DirectProblem, HansenProblem
from .twostage import ProjectionProblem, TwoStageProblem

if TYPE_CHECKING:
    from .model import Plant
    from .problems import Problem

__all__ = ["Estimator", "ESTIMATORS", "METHODS", "METHOD_LABELS", "register", "estimator",
           "split_method", "make_problem", "refusal", "method_names",
           "estimator_of"]


@dataclass(frozen=True)
class Estimator:
    """One identification method.

    Attributes
    ----------
    name : str
        The name users type (``--method``, ``methods=``), e.g. ``"hansen-exact"``.
    label : str
        The name for people (legends, tables, reports).
    scheme : str
        The family the name belongs to, also accepted as a name with ``gradient=``
        (``"hansen"`` with ``gradient="paper"`` is ``"hansen-paper"``).
    gradient : str
        The gradient it uses: ``"exact"`` sensitivities (5.5)-(5.6) or the paper's (6.11).
    needs_factors : bool
        Whether it fits with the coprime factors U_l, V_l, N_l, D_l (else they are used
        only for the controller, to re-simulate its loop when its result is checked).
    stable_models_only : bool
        Whether its predictor runs the model open loop, so that an open-loop unstable plant
        (the case the Hansen scheme exists for) is outside its model set.
    input_name, target_name : str
        The exogenous input of the fitted map and the fitted signal, for people.
    build : callable
        ``build(data, factors, structure, gradient, data_filter) -> Problem``.
    summary : str
        One sentence on what it fits, with its equations.
    predictor : str
        What its predictor is, for people ("the direct output-error predictor").
    input_title, target_title : str
        The two signals with their equations, as a figure's panel titles.
    condition : str
        When it is consistent, as the textbooks state it (Forssell & Ljung 1999; for the
        Hansen scheme the paper's section 4.2), for the lecture's comparison.
    """

    name: str
    label: str
    scheme: str
    gradient: str
    needs_factors: bool
    stable_models_only: bool
    input_name: str
    target_name: str
    build: Callable[..., "Problem"]
    summary: str
    predictor: str = "predictor"
    input_title: str = ""
    target_title: str = ""
    condition: str = ""

    @property
    def signals_key(self) -> str:
        """An ASCII name of the fitted map's two signals ("alpha_beta", "u_y")."""
        ascii_name = {"α": "alpha", "β": "beta", "û": "uhat"}
        return "_".join(ascii_name.get(n, n) for n in (self.input_name, self.target_name))

    def with_gradient(self, gradient: str) -> "Estimator":
        """The estimator of the same scheme with ``gradient`` (itself when there is none:
        the direct method's paper gradient is a variant of "direct", not a name)."""
        return estimator(self.scheme, gradient) if self.scheme in _schemes() else self

    def refusal(self, plant: "Plant") -> str | None:
        """Why this estimator cannot identify ``plant``, or None.

        For a method that runs the model open loop: an open-loop unstable plant is outside
        its model set (the rule of its problem's ``infeasibility``, with the same radius).
        """
        if not self.stable_models_only:
            return None
        radius = plant.structure.open_loop_radius(np.asarray(plant.theta, dtype=float))
        if radius < STABILITY_RADIUS:
            return None
        return (f"the plant is open-loop unstable (pole radius {radius:.4g}): the {self.predictor} "
                "runs the model open loop and needs a stable model; the Hansen scheme does not")


#: The estimators by name, in the order they are offered.
ESTIMATORS: dict[str, Estimator] = {}
#: Their names, in order (kept up to date by :func:`register`).
METHODS: tuple[str, ...] = ()
#: One name per estimator for people.
METHOD_LABELS: dict[str, str] = {}


def register(record: Estimator) -> Estimator:
    """Add an estimator to :data:`ESTIMATORS` (and :data:`METHODS`, :data:`METHOD_LABELS`)."""
    global METHODS
    if record.name in ESTIMATORS or (record.name in _schemes() and record.scheme != record.name):
        raise ValueError(f"an estimator named {record.name!r} is registered already")
    _validate.choice(f"gradient of {record.name}", record.gradient, GRADIENTS)
    ESTIMATORS[record.name] = record
    METHODS = tuple(ESTIMATORS)
    METHOD_LABELS[record.name] = record.label
    return record


def estimator(method: str, gradient: str | None = None) -> Estimator:
    """The record of ``method``: a name of :data:`METHODS`, or a scheme (``"hansen"``,
    ``"direct"``) with ``gradient`` (default "exact")."""
    if isinstance(method, str) and method in ESTIMATORS and method not in _schemes():
        return ESTIMATORS[method]
    _validate.choice("method", method, method_names())
    grad = _validate.choice("gradient", "exact" if gradient is None else gradient, GRADIENTS)
    same = [e for e in ESTIMATORS.values() if e.scheme == method]
    return next((e for e in same if e.gradient == grad), same[0])


def _schemes() -> set[str]:
    return {e.scheme for e in ESTIMATORS.values()}


def method_names() -> tuple[str, ...]:
    """Every name :func:`estimator` takes: the schemes (which take a ``gradient``), then
    :data:`METHODS` — the choices of the command line's ``--method``."""
    schemes = tuple(dict.fromkeys(e.scheme for e in ESTIMATORS.values()))
    return schemes + tuple(m for m in METHODS if m not in schemes)


def split_method(method: str, gradient: str = "exact") -> tuple[str, str]:
    """``(scheme, gradient)`` of an estimator name: ``"hansen-paper"`` → ``("hansen", "paper")``;
    a plain scheme name (``"hansen"``, ``"direct"``) takes ``gradient``."""
    record = estimator(method, gradient)
    if method == record.scheme:  # a scheme's name (also "direct", a method of its own) takes it
        return record.scheme, _validate.choice("gradient", gradient, GRADIENTS)
    return record.scheme, record.gradient


def make_problem(data: Any, method: str = "hansen-exact", *, factors: CoprimeFactors | None = None,
                 structure: ModelStructure | None = None, gradient: str = "exact",
                 data_filter: Any = None) -> "Problem":
    """The one dispatch from an estimator name to its problem.

    ``method`` is one of :data:`METHODS`, or a scheme (``"hansen"`` / ``"direct"``) with
    ``gradient`` ("exact" or "paper"). ``factors`` default to the paper's (6.5)-(6.7); a
    method that does not fit with them takes their controller to re-simulate its loop when
    its result is checked (:mod:`hansen_core.uncertainty`).
    """
    record = estimator(method, gradient)
    _, grad = split_method(method, gradient)
    problem = record.build(data, factors, structure, grad, data_filter)
    problem.estimator = record
    return problem


def estimator_of(problem: "Problem") -> Estimator:
    """The record of ``problem``: the one ``make_problem`` gave it, else its scheme's with its
    gradient (a problem made from its class directly)."""
    record = getattr(problem, "estimator", None)
    return record if record is not None else estimator(problem.scheme, problem.gradient)


def refusal(method: str, plant: "Plant") -> str | None:
    """Why ``method`` cannot identify ``plant`` (None when it can): :meth:`Estimator.refusal`."""
    return estimator(method).refusal(plant)


def _hansen(data, factors, structure, gradient, data_filter) -> HansenProblem:
    return HansenProblem(data, factors if factors is not None else coprime_factors(), structure,
                         gradient, data_filter)


def _direct(data, factors, structure, gradient, data_filter) -> DirectProblem:
    return DirectProblem(data, structure, gradient, data_filter, _controller(data, factors))


_HANSEN = dict(scheme="hansen", needs_factors=True, stable_models_only=False, input_name="α",
               target_name="β", build=_hansen, predictor="Hansen predictor (5.4)",
               input_title="α = U_l r1 + V_l r2   (6.8)", target_title="β = −N_l u + D_l y   (6.9)")
_HANSEN["condition"] = ("consistent for any noise colour when the loop is linear: α depends on the references "
                       "only (6.8); for a nonlinear plant or controller biased at low SNR (section 4.2 b, (4.3))")
register(Estimator("hansen-exact", "Hansen (exact ψ)", gradient="exact",
                   summary="β(θ) (5.3) fitted to β (4.2) with the exact sensitivities (5.5)-(5.6)",
                   **_HANSEN))
register(Estimator("hansen-paper", "Hansen (paper's ψ, 6.11)", gradient="paper",
                   summary="β(θ) (5.3) fitted to β (4.2) with the paper's memoryless gradient (6.11)",
                   **_HANSEN))
register(Estimator("direct", "direct method", scheme="direct", gradient="exact", needs_factors=False,
                   stable_models_only=True, input_name="u", target_name="y", build=_direct,
                   summary="P(θ) u fitted to y by output error, ignoring the feedback",
                   predictor="direct output-error predictor", input_title="u, the measured plant input",
                   target_title="y, the measured output",
                   condition="consistent only when its noise model, H = 1 (output error), is the true one: white "
                             "noise; under feedback coloured noise biases it"))


def _controller(data, factors):
    """The controller that ran the loop: the factors', else a simulated experiment's own, else None."""
    if factors is not None:
        return factors.control_law
    settings = getattr(data, "settings", None)
    return getattr(settings, "control_law", None)


def _pem(order: int):
    def build(data, factors, structure, gradient, data_filter) -> PemProblem:
        return PemProblem(data, structure, gradient, data_filter, _controller(data, factors), noise_order=order)
    return build


def _two_stage(cls):
    def build(data, factors, structure, gradient, data_filter):
        return cls(data, structure, gradient, data_filter, _controller(data, factors))
    return build


def _indirect(data, factors, structure, gradient, data_filter) -> IndirectProblem:
    """The indirect method needs the controller: the factors', a simulated experiment's own, or
    the paper's C = 1 (6.4)."""
    controller = _controller(data, factors)
    return IndirectProblem(data, controller if controller is not None else coprime_factors().control_law,
                           structure, gradient, data_filter)


# The classical closed-loop methods (Forssell & Ljung 1999; Van den Hof & Schrama 1993), one
# module each: hansen_core.pem, hansen_core.indirect, hansen_core.twostage.
for _order, _name in ((1, "direct-pem"), (2, "direct-pem2")):
    register(Estimator(_name, f"direct PEM, ARMA({_order},{_order}) noise", scheme=_name, gradient="exact",
                       needs_factors=False, stable_models_only=True, input_name="u", target_name="y",
                       build=_pem(_order),
                       summary=(f"P(θ) u and a noise model H = C/D of order {_order} fitted to y by prediction "
                                "error, ε = (D/C)(y − P(θ) u): consistent under feedback when H can describe the "
                                "true noise"),
                       predictor="direct prediction-error predictor", input_title="u, the measured plant input",
                       target_title="y, the measured output",
                       condition=(f"consistent when the ARMA({_order},{_order}) noise model can describe the true "
                                  "noise (and the plant model is right): the prediction error is then white")))
register(Estimator("indirect", "indirect (closed-loop OE)", scheme="indirect", gradient="exact",
                   needs_factors=False, stable_models_only=False, input_name="r", target_name="y",
                   build=_indirect,
                   summary="the closed loop [P(θ), C] simulated from r1, r2 fitted to y (closed-loop output "
                           "error): r is independent of the noise",
                   predictor="indirect (closed-loop) predictor", input_title="r = r1 + r2, the references",
                   target_title="y, the measured output",
                   condition="consistent for any noise colour when the loop is linear (r is independent of v) and "
                             "the controller is known exactly; for a nonlinear plant biased at low SNR"))
register(Estimator("two-stage", "two-stage", scheme="two-stage", gradient="exact", needs_factors=False,
                   stable_models_only=True, input_name="û", target_name="y", build=_two_stage(TwoStageProblem),
                   summary="û = Ŝ r from a causal FIR of u on the references (order by BIC), then P(θ) û "
                           "fitted to y by output error",
                   predictor="two-stage output-error predictor",
                   input_title="û, the input explained by the references (causal FIR)",
                   target_title="y, the measured output",
                   condition="consistent for a linear loop whose first stage is (a FIR long enough for the "
                             "sensitivity); not for a nonlinear plant: û is only the linear part of u"))
register(Estimator("projection", "projection", scheme="projection", gradient="exact", needs_factors=False,
                   stable_models_only=True, input_name="û", target_name="y", build=_two_stage(ProjectionProblem),
                   summary="û from a non-causal FIR of u on the references (order by BIC), then P(θ) û fitted "
                           "to y by output error",
                   predictor="projection output-error predictor",
                   input_title="û, the input explained by the references (non-causal FIR)",
                   target_title="y, the measured output",
                   condition="as two-stage, also under a nonlinear controller (u − û uncorrelated with r at "
                             "every lag); not for a nonlinear plant"))
