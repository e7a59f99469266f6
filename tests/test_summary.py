"""The one estimate table (hansen_core.summary) that the command line, the report and the
dashboard format."""

from __future__ import annotations

import numpy as np

from hansen_core import ExperimentSettings, identify, simulate
from hansen_core.summary import parameter_table, shows_bias


def test_rows_carry_estimate_std_error_bias_interval_and_the_truth():
    result = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=1)))
    rows = parameter_table(result, {"a": 0.2, "b": 0.5, "w": 0.1})
    assert [r.name for r in rows] == ["a", "b", "w"] and rows[2].label == "w\u0302"
    assert shows_bias(rows)
    for r, s, b, (name, iv) in zip(rows, result.std_errors, result.bias, result.intervals().items()):
        assert r.std_error == s and r.bias == b and r.interval == iv and r.note == ""
        assert np.isclose(r.error, r.estimate - r.true)


def test_a_row_without_std_error_says_why_and_has_no_numbers_for_it():
    result = identify(simulate(ExperimentSettings(sigma2=5e-6, seed=1)), fixed=("w",), theta0=(0.1, 0.4, 0.1))
    rows = parameter_table(result)
    w = rows[2]
    assert (w.std_error, w.bias, w.interval, w.true, w.error) == (None, None, None, None, None)
    assert w.note == "held fixed"


def test_an_exact_fit_has_no_bias_column():
    rows = parameter_table(identify(simulate()))
    assert not shows_bias(rows) and all(r.interval is not None for r in rows)
