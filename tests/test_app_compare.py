"""The Compare page as the closed-loop lecture (issue 25): every method side by side on a
chosen plant, with white and coloured noise, the consistency table and what to notice."""

from __future__ import annotations

from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from hansen_app.settings import CompareSpec, ExperimentSpec, Settings
from hansen_app.studies import compare_notes, consistency_table, method_table
from hansen_core import METHOD_LABELS, run_study

APP = str(Path(__file__).resolve().parent.parent / "app.py")
ALL = ("hansen-exact", "direct", "direct-pem", "indirect", "two-stage", "projection")

pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _compare(query: dict[str, str]) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=120)
    at.query_params.update(query)
    at.run()
    at.switch_page("views/compare.py").run()
    assert not at.exception
    return at


def test_every_method_on_a_linear_plant_with_the_consistency_table():
    at = _compare({"cmp_plant": "linear", "cmp_methods": ",".join(ALL), "cmp_runs": "3", "cmp_kind": "snr",
                   "cmp_snr": "20"})
    at.button(key="cmp_run").click().run()
    assert not at.exception and not at.error
    frames = {tuple(d.value.columns)[:2]: d.value for d in at.dataframe}
    table = next(v for k, v in frames.items() if k == ("method", "noise"))
    assert set(table["method"]) == {METHOD_LABELS[m] for m in ALL}
    assert set(table["parameter"]) == {"a", "b"}                       # a linear model for a linear plant
    assert (table["SNR (dB)"].round() == 20).all()                     # both noise models at 20 dB
    (consistency,) = [t.value for t in at.table]
    assert len(consistency) == len(ALL) and consistency.columns[0] == "consistent when (the textbook)"
    assert consistency.loc[METHOD_LABELS["direct"]].iloc[0].startswith("consistent only when")
    assert any(i.value.startswith("With white noise") for i in at.info)


def test_an_unstable_plant_leaves_the_open_loop_predictors_out_and_says_why():
    at = _compare({"cmp_plant": "unstable", "cmp_methods": "hansen-exact,direct,direct-pem,indirect,two-stage",
                   "cmp_runs": "2"})
    notes = [i.value for i in at.info if "is left out" in i.value]
    assert notes and all(METHOD_LABELS[m] in notes[0] for m in ("direct", "direct-pem", "two-stage"))
    at.button(key="cmp_run").click().run()
    assert not at.exception and not at.error
    frames = [d.value for d in at.dataframe if "noise" in d.value.columns]
    assert set(frames[0]["method"]) == {METHOD_LABELS["hansen-exact"], METHOD_LABELS["indirect"]}


def test_no_method_chosen_says_so():
    at = _compare({"cmp_methods": ""})
    at.multiselect(key="w_cmp_methods").set_value([]).run()
    assert any("Choose at least one method" in i.value for i in at.info)


def test_the_notes_are_computed_from_the_numbers():
    # the coloured-noise textbook case on the computed tables, without the page: the direct
    # method flips from unbiased to biased with the colour of the noise, and the note says why
    spec = CompareSpec(plant="linear", runs=12, methods=("hansen-exact", "direct"))
    settings = Settings(experiment=ExperimentSpec(), compare=spec)
    studies = spec.study_settings(settings.experiment.settings(), settings.coprime_factors(), settings.ident)
    results = {key: run_study(study) for key, study in studies.items()}
    labels = {"white": "white noise", "coloured": "coloured noise"}
    table = method_table(results, labels)
    notes = compare_notes(table, labels, nonlinear_plant=False)
    assert any("biased — direct method" in n for n in notes if n.startswith("With coloured noise"))
    assert any(n.startswith("Only the colour of the noise changed for direct method") for n in notes)
    rows = consistency_table(table, labels).set_index("method")
    assert rows.loc[METHOD_LABELS["direct"], "coloured noise: the numbers"].startswith("biased")
    assert rows.loc[METHOD_LABELS["hansen-exact"], "coloured noise: the numbers"].startswith("unbiased")
