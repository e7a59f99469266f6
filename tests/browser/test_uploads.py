"""The Your-data page in a real browser (issue 15): a file name shown verbatim, the browser's
size limit equal to the app's, and the data CSV built when its button is clicked."""

from __future__ import annotations

import numpy as np
import pandas as pd

from helpers import (ALERT_CONTENT, MAIN_SELECTOR, assert_no_streamlit_exception, download, go_to_page,
                     open_app, run_identification, set_slider_to_min, wait_for_app_idle)

from hansen_app.uploads import UPLOAD_LIMIT_BYTES, UPLOAD_LIMIT_MB
from hansen_core import ExperimentSettings, simulate, write_data_csv

#: Markdown would make a link, code, emphasis and math of this name.
HOSTILE = "[x](https://example.com) `tick` *b* $a$.csv"
UPLOADER = 'input[type="file"]'
DROPZONE = '[data-testid="stFileUploaderDropzone"]'


def _upload(page, name: str, body: bytes) -> None:
    page.locator(UPLOADER).set_input_files({"name": name, "mimeType": "text/csv", "buffer": body})


def test_your_data_shows_the_name_verbatim_and_builds_the_csv_on_click(page, streamlit_server, tmp_path):
    data = simulate(ExperimentSettings(sigma2=5e-6))
    open_app(page, streamlit_server)
    go_to_page(page, "Your data", expect_selector=DROPZONE)

    # one byte over the limit: refused by the browser, with the app's number
    _upload(page, "big.csv", b"r1,r2,u,y\n" + b"1" * (UPLOAD_LIMIT_BYTES + 1 - 10))
    page.get_by_text(f"File must be {UPLOAD_LIMIT_MB:.1f}MB or smaller.").wait_for(state="visible")

    _upload(page, HOSTILE, write_data_csv(data).encode())
    wait_for_app_idle(page, 60_000, expect_selector="text=2000 samples")
    main = page.locator(MAIN_SELECTOR)
    assert main.locator("code", has_text="[x](https://example.com)").first.inner_text() == HOSTILE
    assert main.locator('a[href="https://example.com"]').count() == 0
    assert main.locator(".katex").count() == 0  # no $…$ math

    set_slider_to_min(page, "pause per iteration (s)")
    message = run_identification(page)
    assert message.locator(ALERT_CONTENT["success"]).count() == 1, message.inner_text()
    suggested, path = download(page, "Data CSV (with α, β)", tmp_path)
    assert suggested == "hansen_your_data.csv"
    frame = pd.read_csv(path)
    assert list(frame.columns) == ["t", "r1", "r2", "u", "y", "alpha", "beta"]
    np.testing.assert_array_equal(frame["y"], data.y)  # full precision

    # the report of the run states the file it fitted, not the Experiment page's plant
    suggested, path = download(page, "Report (HTML)", tmp_path)
    report = path.read_text(encoding="utf-8")
    assert suggested == "hansen_report.html" and "The report could not be written" not in report
    assert "data_sha256" in report and "2000" in report and "sigma2" not in report
    assert report.count("class='plot'") >= 4  # convergence, α/β, validation, cost surface

    wait_for_app_idle(page)
    assert message.is_visible(), "the download must not rerun the page away"
    assert_no_streamlit_exception(page)
    assert page.errors == []
