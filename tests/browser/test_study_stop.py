"""The Stop button of the study pages in a real browser (issue 14: "Monte Carlo has no Stop").

A long study is stopped once realizations come back: the page must end it within seconds,
show what was finished as a partial study whose note counts it honestly ("stopped after k
of K realizations", k equal to the realizations in the runs CSV), and the next study on the
same (shared) pool must run to its end.
"""

from __future__ import annotations

import csv
import re
import time

from hansen_app.studies import partial_result, stop_note
from hansen_core import StudySettings

from helpers import (ALERT_CONTENT, DATAFRAME_SELECTOR, PROGRESS_SELECTOR, assert_no_streamlit_exception,
                     dataframe_rows, download, fill_number, go_to_page, main_button, open_app,
                     wait_for_app_idle)

#: Realizations per level of the study that is stopped: 3 levels × 2 estimators × 500 take
#: a minute or more on two cores, so it cannot end by itself before the Stop (and about 4 min of
#: the two workers, under the 5 min beyond which the page does not run a study, issue 24).
LONG_K = 500
LEVELS = 3  # the page's default σ² levels
#: From the click on Stop to the partial result on the page (the bug: no way to stop at all;
#: then 14.6 s with chunks that ran to their end; 2.1 s and 4.3 s measured with a 0.5 s wait).
STOP_S = 10.0
#: The progress bar shows a finished realization.
SOME_DONE_JS = """() => Array.from(document.querySelectorAll('[data-testid="stProgress"]'))
                  .some(e => / [1-9]\\d* of \\d+ realizations/.test(e.innerText))"""
WARNING = ALERT_CONTENT["warning"]


def _stop_once_running(page) -> float:
    """Wait for a finished realization, press the page's Stop (not Streamlit's own, in the
    header) and wait for the note of the stopped study; returns the seconds it took."""
    page.locator(PROGRESS_SELECTOR).wait_for(state="visible", timeout=90_000)
    page.wait_for_function(SOME_DONE_JS, timeout=90_000)
    start = time.monotonic()
    main_button(page, "Stop").click()
    wait_for_app_idle(page, 60_000, expect_selector=f"{WARNING} >> text=stopped")
    return time.monotonic() - start


def _table_when(page, ready, timeout_s: float = 120.0, nth: int = 0) -> list[dict[str, str]]:
    """The rows of the page's ``nth`` table once ``ready(rows)`` holds: the table of the study
    before stays on the page, stale, while the next one runs."""
    deadline = time.monotonic() + timeout_s
    while True:
        rows = dataframe_rows(page.locator(DATAFRAME_SELECTOR).nth(nth), timeout_ms=int(timeout_s * 1000))
        if ready(rows):
            return rows
        assert time.monotonic() < deadline, f"the table did not become the expected one: {rows}"
        page.wait_for_timeout(500)


def test_monte_carlo_stop_keeps_the_finished_realizations_and_the_next_study_runs(page, streamlit_server,
                                                                                  tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Monte Carlo", expect_selector=".st-key-mc_run")
    fill_number(page, "realizations K per level", LONG_K, expect_query={"mc_runs": str(LONG_K)})
    main_button(page, "Run study").click()
    took = _stop_once_running(page)
    print(f"Stop -> partial result: {took:.2f} s")
    assert took < STOP_S, f"the study took {took:.1f} s to stop"
    assert page.locator(PROGRESS_SELECTOR).count() == 0 and main_button(page, "Stop").count() == 0

    note = page.locator(WARNING, has_text="stopped").inner_text()
    total = LONG_K * LEVELS
    found = re.search(rf"Monte Carlo: stopped after (\d+) of {total} realizations", note)
    assert found, note
    k = int(found.group(1))
    assert 0 < k < total, note
    per_level = [int(n) for n in re.findall(rf"σ² = [0-9.e+-]+: (\d+) of {LONG_K}", note)]
    assert len(per_level) == LEVELS and sum(per_level) == k, note
    # realizations are run across the levels (run k at every level, then k + 1): a study cut
    # short has runs of every level, not only of the first ones
    assert min(per_level) > 0 and max(per_level) - min(per_level) <= k // 2 + 2, note

    # The partial study is what the note says: k realizations, each with both estimators.
    _, path = download(page, "Runs CSV (one row per run)", tmp_path)
    runs = list(csv.DictReader(path.read_text().splitlines()))
    assert len({(r["sigma2"], r["run"]) for r in runs}) == k
    assert len(runs) == 2 * k and {r["method"] for r in runs} == {"hansen-exact", "direct"}
    page.screenshot(path=str(tmp_path / "stopped.png"))

    # A new study on the same pool runs to its end, and is not labelled partial.
    fill_number(page, "realizations K per level", 2, expect_query={"mc_runs": "2"})
    main_button(page, "Run study").click()
    rows = _table_when(page, lambda rows: len(rows) == LEVELS * 2 * 3 and all(r["n"] == "2" for r in rows))
    wait_for_app_idle(page, 60_000)
    assert page.locator(WARNING, has_text="stopped").count() == 0, rows
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_compare_stop_keeps_the_finished_part_and_says_what_did_not_run(page, streamlit_server, tmp_path):
    open_app(page, streamlit_server)
    go_to_page(page, "Compare methods", expect_selector=".st-key-cmp_run")
    fill_number(page, "realizations K", LONG_K, expect_query={"cmp_runs": str(LONG_K)})
    main_button(page, "Compare").click()
    took = _stop_once_running(page)  # during the white-noise study, the first of the two
    print(f"Stop -> partial result: {took:.2f} s")
    assert took < STOP_S, f"the comparison took {took:.1f} s to stop"

    notes = page.locator(WARNING).all_inner_texts()
    white = [n for n in notes if "white noise: stopped after" in n]
    assert len(white) == 1, notes
    k = int(re.search(rf"stopped after (\d+) of {LONG_K} realizations", white[0]).group(1))
    assert 0 < k < LONG_K, white
    assert any("coloured noise: not run" in n for n in notes), notes
    # the white-noise bias table, and every method side by side with the white-noise rows only
    rows = dataframe_rows(page.locator(DATAFRAME_SELECTOR).first)
    assert page.locator(DATAFRAME_SELECTOR).count() == 2 and [r["parameter"] for r in rows] == ["a", "b", "w"]
    assert {r["noise"] for r in dataframe_rows(page.locator(DATAFRAME_SELECTOR).nth(1))} == {"white noise"}
    page.screenshot(path=str(tmp_path / "compare_stopped.png"))

    fill_number(page, "realizations K", 2, expect_query={"cmp_runs": "2"})
    main_button(page, "Compare").click()
    # the stopped comparison's two tables stay on the page, stale, until the whole new one is
    # there: both bias tables, then every method side by side with both noises
    page.locator(DATAFRAME_SELECTOR).nth(2).wait_for(state="visible", timeout=120_000)
    _table_when(page, lambda rows: {r.get("noise", "").split(" (")[0] for r in rows}
                == {"white noise", "coloured noise"}, nth=2)
    wait_for_app_idle(page, 120_000)
    assert page.locator(WARNING, has_text="stopped").count() == 0
    assert_no_streamlit_exception(page)
    assert page.errors == []


def test_the_note_counts_the_realizations_the_partial_study_holds():
    # No browser needed: the note's k is counted from the rows kept, per level.
    settings = StudySettings(sigma2=(5e-6, 5e-5), runs=10, methods=("hansen-exact", "direct"))
    done = [(5e-6, 0), (5e-6, 1), (5e-6, 2), (5e-5, 0)]
    rows = [{"method": m, "sigma2": s, "snr_db": 25.0, "run": k, "seed": k, "a": 0.2, "b": 0.5, "w": 0.1,
             "cost": 1e-6, "n_iter": 5, "status": "converged", "success": True}
            for s, k in done for m in settings.methods]
    partial = partial_result(settings, rows)
    assert len(partial.runs) == 8 and set(partial.summary["n"]) == {3, 1}
    note = stop_note("Monte Carlo", settings, partial)
    assert note.startswith("**Monte Carlo: stopped after 4 of 20 realizations** "
                           "(σ² = 5.0e-06: 3 of 10, σ² = 5.0e-05: 1 of 10)"), note
    assert partial_result(settings, []) is None
    assert "stopped before any of its 20 realizations had finished" in stop_note("Monte Carlo", settings, None)
