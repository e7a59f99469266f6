"""Number fields out of their bounds (issue 14): Streamlit's own field would refuse such a
value silently and keep saying "Press Enter to apply"; the dashboard refuses it with an
error that names the field and its bounds, and keeps the last value."""

from __future__ import annotations

from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from hansen_core import hat

APP = str(Path(__file__).resolve().parent.parent / "app.py")

pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


@pytest.fixture
def ident() -> AppTest:
    at = AppTest.from_file(APP, default_timeout=60).run()
    at.switch_page("views/identification.py").run()
    assert not at.exception
    return at


@pytest.mark.parametrize("value, words", [(9.0, f"{hat('a')}[0] must be <= 5"), (-7.0, f"{hat('a')}[0] must be >= -5")])
def test_an_out_of_range_entry_is_refused_by_name(ident, value, words):
    ident.number_input(key="w_theta0_a").set_value(value).run()
    assert not ident.exception
    errors = [e.value for e in ident.error]
    assert any(words in e and f"got {value:g}" in e and "kept 0.1" in e for e in errors), errors
    assert ident.number_input(key="w_theta0_a").value == pytest.approx(0.1)  # the field shows it again
    assert ident.session_state["_settings"].ident.value("theta0_a") == pytest.approx(0.1)
    ident.run()  # the message is about that entry: the next rerun does not repeat it
    assert not [e for e in ident.error if "must be" in e.value]


def test_an_entry_within_range_is_applied(ident):
    ident.number_input(key="w_theta0_a").set_value(0.3).run()
    assert not ident.error
    assert ident.session_state["_settings"].ident.theta0_a == pytest.approx(0.3)
    assert ident.query_params.get("theta0_a") in ("0.3", ["0.3"])


def test_an_integer_field_says_its_bound(ident):
    ident.number_input(key="w_iterations").set_value(0).run()
    assert any("most iterations must be >= 1" in e.value for e in ident.error), [e.value for e in ident.error]
