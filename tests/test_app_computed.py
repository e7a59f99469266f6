"""What was computed is what is shown and exported (issue 23, item 1).

With invalid settings Run fitted the last valid experiment while its export and the URL
stated the invalid ones; the sidebar and the page named two different poles for one
mistake; a rejected upload left the previous file in use without saying so. Each test
here reproduces one of those and fails on the behaviour before the fix.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import downloads, kept
from hansen_app.compute import prepare
from hansen_app.settings import ExperimentSpec, FactorSpec
from hansen_core import write_data_csv

APP = str(Path(__file__).resolve().parent.parent / "app.py")
STORE = "_ident_result"

pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _ran_then_broke() -> AppTest:
    """a = 0.3, a run, then C = 5, which stabilises neither P0 nor the plant (the lecturer's case)."""
    at = AppTest.from_file(APP, default_timeout=90)
    at.query_params["a"] = "0.3"
    at.run()
    at.switch_page("views/identification.py").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert at.session_state[STORE].result.success
    assert kept.URL_PARAM in at.query_params
    at.switch_page("views/experiment.py").run()
    at.text_input(key="w_c_num").input("5").run()
    at.switch_page("views/identification.py").run()
    assert not at.exception
    return at


def test_with_invalid_settings_run_and_next_are_off_with_the_reason():
    at = _ran_then_broke()
    assert at.button(key="run").disabled and at.button(key="step_next").disabled
    assert "settings are invalid" in at.button(key="run").proto.help
    assert any(c.value.startswith("Run is off: the experiment's settings are invalid") for c in at.caption)
    # the data download would be the last valid experiment's: off too
    (data,) = [b for b in at.get("download_button") if b.proto.label == "Data CSV (with α, β)"]
    assert data.proto.disabled


def test_the_export_states_the_settings_the_run_was_computed_with():
    at = _ran_then_broke()
    saved = at.session_state[STORE]
    exported = json.loads(downloads.run_json(saved))["settings"]
    assert exported["a"] == pytest.approx(0.3) and exported["c_num"] == "1"  # not the 5 on screen
    assert exported["theta0_w"] == pytest.approx(0.0) and exported["gradient"] == "exact"
    theta = json.loads(downloads.run_json(saved))["result"]["theta"]
    assert list(theta.values()) == pytest.approx(list(saved.result.theta), rel=1e-15)
    assert any("the settings their JSON export states, are the earlier ones" in i.value for i in at.info)


def test_the_url_pairs_a_result_only_with_the_settings_it_was_computed_with():
    at = _ran_then_broke()
    assert at.query_params["c_num"] == "5" and kept.URL_PARAM not in at.query_params
    at.switch_page("views/experiment.py").run()
    at.text_input(key="w_c_num").input("1").run()  # back to the run's settings: the link has it again
    assert kept.URL_PARAM in at.query_params


def test_one_mistake_gets_one_message_on_the_page_and_in_the_sidebar():
    at = _ran_then_broke()
    (error,) = [e.value for e in at.error]
    sidebar = [c.value for c in at.sidebar.caption if "invalid" in c.value]
    assert sidebar == [f"⚠️ current settings are invalid: {error}"]
    assert "z = -2.8" in error  # the plant's pole; P0's (−3.1) is the second check, not a second message
    at.switch_page("views/experiment.py").run()
    assert [e.value for e in at.error] == [error]


def _paper_csv() -> bytes:
    prep = prepare(ExperimentSpec(sigma2=5e-6), FactorSpec())
    return write_data_csv(prep.data, alpha=prep.alpha, beta=prep.beta).encode()


@pytest.mark.parametrize("bad", [b"r1,r2,u,y\n" + b"1,2,3,4\n" * 5 + b"1,2,3,nan\n" + b"1,2,3,4\n" * 10,
                                 b""], ids=["nan", "empty"])
def test_a_rejected_upload_says_which_file_is_still_in_use(bad):
    at = AppTest.from_file(APP, default_timeout=90).run()
    at.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload("previous.csv", _paper_csv(), "text/csv").run()
    assert not at.warning
    at.file_uploader(key="upload_file").upload("broken.csv", bad, "text/csv").run()
    assert not at.exception
    assert any("broken.csv" in e.value for e in at.error)
    (warning,) = [w.value for w in at.warning]
    assert warning.startswith("`broken.csv` was not loaded. The page still uses `previous.csv` (2000 samples)")
    assert "Run fits that file" in warning


def test_your_data_export_states_the_file_not_the_experiment_page():
    at = AppTest.from_file(APP, default_timeout=90).run()
    at.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload("mine.csv", _paper_csv(), "text/csv").run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    exported = json.loads(downloads.run_json(at.session_state["_upload_result"]))["settings"]
    assert exported["data_file"] == "mine.csv" and exported["samples"] == 2000
    assert len(exported["data_sha256"]) == 64 and exported["c_num"] == "1"
    assert "a" not in exported and "sigma2" not in exported  # the simulated plant did not make these data


def test_your_data_has_the_report_the_cost_surface_and_step_mode():
    """Issue 23, item 6: the Your data page offers what the Identification page offers."""
    from hansen_app.live import STEPS
    at = AppTest.from_file(APP, default_timeout=90).run()
    at.switch_page("views/your_data.py").run()
    at.file_uploader(key="upload_file").upload("mine.csv", _paper_csv(), "text/csv").run()
    # step mode: one Gauss–Newton step per click, the surface the steps move on beside them
    for click in (1, 2):
        at.button(key="step_next").click().run()
        assert not at.exception and not at.error
        assert [r.iteration for r in at.session_state["_upload_result" + STEPS].records] == list(range(click + 1))
    assert any(c.proto.spec and "step mode" in c.proto.spec for c in at.get("plotly_chart"))
    at.button(key="step_reset").click().run()
    at.slider(key="w_pause").set_value(0.0).run()
    at.button(key="run").click().run()
    assert not at.exception and not at.error
    assert "Cost surface" in [t.label for t in at.tabs]
    report = [b for b in at.get("download_button") if b.proto.label == "Report (HTML)"]
    assert len(report) == 1 and not report[0].proto.disabled


# ---------------------------------------------------------------- studies kept for a reload (item 6)

def _fresh(link: dict[str, str], page: str) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=90)
    for k, v in link.items():
        at.query_params[k] = v
    at.run()
    return at.switch_page(page).run()


@pytest.mark.parametrize(("page", "param", "button", "store", "query"), [
    ("views/monte_carlo.py", "mc_result", "mc_run", "_mc_result", {"mc_runs": "2", "mc_sigma2": "5e-5"}),
    ("views/compare.py", "cmp_result", "cmp_run", "_compare_result", {"cmp_runs": "2"}),
], ids=["monte-carlo", "compare"])
def test_a_study_survives_a_reload_and_its_link_only_with_its_settings(page, param, button, store, query):
    at = _fresh(query, page)
    at.button(key=button).click().run()
    assert not at.exception and not at.error
    link = dict(at.query_params)
    assert param in link
    shown = at.dataframe[0].value

    again = _fresh(link, page)  # a reload: a new session on the same URL
    assert not again.exception
    assert store in again.session_state
    assert again.dataframe[0].value.equals(shown)  # the same numbers, without pressing the button

    at.switch_page("views/experiment.py").run()
    at.number_input(key="w_seed").set_value(7).run()  # other data: the link no longer names the study
    assert param not in at.query_params


def test_a_study_the_server_no_longer_keeps_is_said():
    at = _fresh({"mc_result": "no-such-token"}, "views/monte_carlo.py")
    assert not at.exception
    assert any("no longer kept on this server" in i.value for i in at.info)
    assert "mc_result" not in at.query_params
