"""The Identification page says what happened: the status colour, the warnings, std.err
and intervals with no None or NaN, multi-start minima, and the validation panel."""

from __future__ import annotations

import re

from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import live

APP = str(Path(__file__).resolve().parent.parent / "app.py")


#: Each test starts with empty Streamlit caches (the fixture is in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _run(query: dict[str, str]) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=90)
    for k, v in query.items():
        at.query_params[k] = v
    at.run()
    at.switch_page("views/identification.py").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception
    return at


def _cells(at: AppTest) -> list[str]:
    table = at.dataframe[0].value
    return [str(v) for v in table.to_numpy().ravel()]


def test_a_converged_run_is_green_with_std_errors_intervals_and_validation():
    at = _run({"sigma2": "5e-06"})
    assert any(s.value.startswith("converged") for s in at.success)
    table = at.dataframe[0].value
    assert list(table.columns) == ["parameter", "true", "estimate", "error", "± std. error", "bias",
                                   "95 % interval"]
    assert all(c.startswith("[") for c in table["95 % interval"])
    assert not any(c in ("None", "nan") for c in _cells(at))
    assert not any(h.value == "Validation" for h in at.subheader)  # drawn when its tab is opened
    at.session_state[live.tab_key("_ident_result")] = "Validation"
    at.run()
    assert any(h.value == "Validation" for h in at.subheader)
    assert any(s.value.startswith("adequate: ε is independent of the past of α") for s in at.success)


def test_a_run_that_is_not_identifiable_is_not_green_and_says_why():
    at = _run({"theta0_a": "-0.5", "theta0_b": "1.0", "theta0_w": "0.3"})
    assert not any(s.value.startswith("converged") for s in at.success)
    assert any("backlash never moves" in w.value for w in at.warning)
    assert any("gradient" in w.value for w in at.warning)  # the loop gain 2 warning
    table = at.dataframe[0].value
    assert all(c == "— (not identifiable)" for c in table["± std. error"])
    assert not any(c in ("None", "nan") for c in _cells(at))


def test_the_bootstrap_runs_on_click_and_keeps_its_table_with_the_run():
    at = _run({"sigma2": "5e-05"})  # the paper's low SNR: the default intervals are not trusted
    assert any(w.value.startswith("Intervals: ") for w in at.warning)
    assert not any(d.value.columns[0] == "parameter" and "bias" in d.value.columns and len(d.value.columns) == 4
                   for d in at.dataframe)
    at.button(key="boot__ident_result").click().run()
    assert not at.exception and not at.error
    boot = at.session_state["_ident_result_bootstrap"][1]
    assert boot.resamples == 200 and boot.converged >= 180
    table = at.dataframe[1].value
    assert list(table.columns) == ["parameter", "± std. error", "bias", "95 % interval"]
    assert all(c.startswith("[") for c in table["95 % interval"])
    at.run()  # a rerun keeps it
    assert at.session_state["_ident_result_bootstrap"][1] is boot


def test_fixed_parameters_say_held_fixed():
    at = _run({"fix": "w", "sigma2": "5e-06"})
    table = at.dataframe[0].value
    assert table["± std. error"].iloc[2] == "— (held fixed)"


def test_several_starts_find_the_truth_from_the_poor_start_and_list_the_minima():
    at = _run({"theta0_a": "-0.5", "theta0_b": "1.0", "theta0_w": "0.3", "starts": "8"})
    result = at.session_state["_ident_result"].result
    assert result.success and abs(result.theta[0] - 0.2) < 1e-8
    assert any("best of 8 starts" in s.value for s in at.success)
    minima = at.dataframe[1].value
    failed = re.search(r"(\d+) could not be run", result.message)  # ψ overflows at a start
    assert minima["starts"].sum() + (int(failed.group(1)) if failed else 0) == 8
    assert minima["status"].iloc[0] == "converged"


def test_the_validation_is_computed_once_per_run_and_kept_as_drawn(monkeypatch):
    """At N = 10⁶ validate() takes about a second: switching tabs must not pay it again, and a
    new run must not show the old run's validation."""
    from hansen_app import validation_view
    calls = []
    real = validation_view.validate
    monkeypatch.setattr(validation_view, "validate", lambda *a: calls.append(1) or real(*a))
    at = _run({"sigma2": "5e-06"})
    assert len(calls) == 1  # as the run ended
    for tab in ("Validation", "β and ε", "Validation"):
        at.session_state[live.tab_key("_ident_result")] = tab
        at.run()
    assert not at.exception and len(calls) == 1
    first = at.get("plotly_chart")[0].proto.spec
    at.run()
    assert at.get("plotly_chart")[0].proto.spec == first  # drawing it again changes nothing
    at.button(key="run").click().run()  # a new run: validated anew
    at.session_state[live.tab_key("_ident_result")] = "Validation"
    at.run()
    assert len(calls) == 2
