"""Issue 27: a URL value that overflows, underflows or is not finite gives a clear message on
every page, never an exception box.

A property test over every shared URL parameter of every settings group (a vector's elements
included), huge, tiny and non-finite values, and every page; derandomized, so a failure is
the same on every run.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st
from streamlit.testing.v1 import AppTest

from hansen_app.settings import Settings

APP = str(Path(__file__).resolve().parent.parent / "app.py")
PAGES = ("views/overview.py", "views/experiment.py", "views/identification.py", "views/your_data.py",
         "views/monte_carlo.py", "views/compare.py")
VALUES = ("1e308", "-1e308", "1e-320", "-1e-320", "inf", "-inf", "nan", "1e999", "5e-324")


def _url_keys() -> list[str]:
    keys = []
    for spec in Settings.groups().values():
        for f in fields(spec):
            if not f.metadata.get("shared"):
                continue
            if f.metadata.get("vector"):
                keys += [f.metadata["url"] + k for k in ("a", "a2", "b", "b2", "w")]
            else:
                keys.append(f.metadata["url"])
    return sorted(set(keys))


KEYS = _url_keys()
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def test_the_keys_cover_the_pages_settings():
    assert {"a", "b", "w", "c_num", "c_den", "sigma2", "n", "theta0_a", "l_num", "starts"} <= set(KEYS)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@example(key="c_den", other="c_den", value="1e308", page="views/experiment.py")  # the two
@example(key="b", other="c_num", value="1e308", page="views/experiment.py")
@given(key=st.sampled_from(KEYS), other=st.sampled_from(KEYS), value=st.sampled_from(VALUES),
       page=st.sampled_from(PAGES))
def test_an_overflowing_url_value_is_a_message_on_every_page(key, other, value, page):
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params[key] = value
    at.query_params[other] = value  # two at once: b = c_num = 1e308 overflowed their product
    at.run()
    at.switch_page(page).run()
    assert not at.exception, (key, other, value, page, [e.value for e in at.exception])
