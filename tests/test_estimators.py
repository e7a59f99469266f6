"""The estimator registry: one record per method, looked up by name everywhere.

A throwaway estimator registered here (a copy of the direct method under a name with a hyphen,
"two-stage-test") must reach the facade, the studies and the command line with no other edit:
that is what "adding a method is one module plus one registry entry" means.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from hansen_core import (ESTIMATORS, METHOD_LABELS, METHODS, DirectProblem, HansenError, Plant,
                         StudySettings, fit, identify, make_problem, run_study, simulate)
from hansen_core import estimators
from hansen_core.cli import main
from hansen_core.estimators import Estimator, estimator, method_names, refusal, register, split_method
from hansen_core.experiment import ExperimentSettings
from hansen_core.model import ModelStructure


@pytest.fixture
def throwaway():
    """A new estimator, registered for one test and removed again."""
    record = replace(ESTIMATORS["direct"], name="two-stage-test", label="two-stage (test)",
                     scheme="two-stage-test")
    register(record)
    try:
        yield record
    finally:
        ESTIMATORS.pop(record.name)
        METHOD_LABELS.pop(record.name)
        estimators.METHODS = tuple(ESTIMATORS)


def test_the_registry_is_what_the_package_exports():
    assert METHODS == tuple(ESTIMATORS) == ("hansen-exact", "hansen-paper", "direct", "direct-pem", "direct-pem2",
                                            "indirect", "two-stage", "projection")
    assert METHOD_LABELS == {name: e.label for name, e in ESTIMATORS.items()}
    assert method_names() == ("hansen", "direct", "direct-pem", "direct-pem2", "indirect", "two-stage", "projection",
                              "hansen-exact", "hansen-paper")
    for e in ESTIMATORS.values():
        assert isinstance(e, Estimator) and e.summary and e.label


@pytest.mark.parametrize("method, gradient, expected", [
    ("hansen-exact", "exact", ("hansen", "exact")),
    ("hansen-paper", "exact", ("hansen", "paper")),   # the name wins over the argument
    ("hansen", "paper", ("hansen", "paper")),
    ("hansen", "exact", ("hansen", "exact")),
    ("direct", "paper", ("direct", "paper")),         # "direct" is also a scheme: takes it
])
def test_split_method(method, gradient, expected):
    assert split_method(method, gradient) == expected


def test_unknown_names_are_refused_with_the_choices():
    with pytest.raises(HansenError, match="`method` must be one of hansen, direct, direct-pem"):
        estimator("joint-io")
    with pytest.raises(ValueError, match="gradient"):
        make_problem(simulate(ExperimentSettings(n=50)), "hansen", gradient="steepest")


def test_a_problem_knows_its_estimator_and_its_kernel():
    data = simulate(ExperimentSettings(n=100))
    for name in METHODS:
        problem = make_problem(data, name)
        assert problem.estimator is ESTIMATORS[name]
        assert problem.gradient == ESTIMATORS[name].gradient
        # the fitted map's input; the two-stage methods check ε against the references (r),
        # of which their map's input û is a function
        assert problem.input_name == ("r" if hasattr(problem, "map_input") else ESTIMATORS[name].input_name)
        assert len(problem.kernel_orders()) == 4
        assert problem.with_gradient("paper").estimator.scheme == ESTIMATORS[name].scheme
    hansen = make_problem(data, "hansen-exact")
    assert hansen.kernel_orders() != make_problem(data, "direct").kernel_orders()


def test_the_refusal_is_the_records():
    unstable = Plant(ModelStructure(), (-1.2, 0.5, 0.1))
    assert refusal("hansen-exact", unstable) is None
    why = refusal("direct", unstable)
    assert why.startswith("the plant is open-loop unstable (pole radius 1.2)")
    assert "direct output-error predictor" in why
    assert refusal("direct", Plant()) is None


def test_fit_returns_the_problem_and_the_result_identify_returns():
    data = simulate(ExperimentSettings(n=400, sigma2=1e-5, seed=3))
    f = fit(data, "hansen-exact")
    assert f.problem.estimator.name == "hansen-exact"
    np.testing.assert_array_equal(f.result.theta, identify(data).theta)
    again = fit(None, problem=f.problem, theta0=(0.1, 0.4, 0.0))
    np.testing.assert_array_equal(again.result.theta, f.result.theta)
    several = fit(data, "hansen", starts=3, check=False)
    assert several.result.minima and several.problem.estimator.name == "hansen-exact"
    with pytest.raises(HansenError, match="callback"):
        fit(data, starts=2, callback=lambda record: None)


def test_a_new_estimator_is_one_entry(throwaway, capsys):
    """Registered, it is a method of the facade, the studies and the command line."""
    assert "two-stage-test" in estimators.METHODS
    assert split_method("two-stage-test") == ("two-stage-test", "exact")  # not ("two", "stage-test")
    data = simulate(ExperimentSettings(n=300))
    f = fit(data, "two-stage-test", check=False)
    assert isinstance(f.problem, DirectProblem) and f.problem.estimator is throwaway
    assert f.result.success
    study = run_study(StudySettings(base=ExperimentSettings(n=200, sigma2=1e-6), runs=2,
                                    methods=("hansen-exact", "two-stage-test")))
    assert set(study.runs["method"]) == {"hansen-exact", "two-stage-test"}
    code = main(["identify", "--n", "300", "--method", "two-stage-test", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["status"] == "converged"


def test_registering_a_name_twice_is_refused():
    with pytest.raises(ValueError, match="registered already"):
        register(ESTIMATORS["direct"])
