"""Tests of hansen_app.uploads (issue 15, item 6): uploaded file names are shown verbatim,
not as Markdown, and the browser's and the app's size limits are one number. The Your-data
page that uses them is tested in test_app.py and tests/browser/test_uploads.py."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from hansen_app.uploads import UPLOAD_LIMIT_BYTES, UPLOAD_LIMIT_MB, code_span, size_problem

ROOT = Path(__file__).resolve().parent.parent
#: A file name that Markdown would turn into a link, code, emphasis and math.
HOSTILE = "[x](https://example.com) `tick` ``two`` *b* $a$ _c_.csv"


@pytest.mark.parametrize("text, span", [
    ("data.csv", "`data.csv`"),
    ("a`b.csv", "``a`b.csv``"),
    ("x ``y`` z", "```x ``y`` z```"),
    ("`start.csv", "`` `start.csv ``"),
    ("two\nlines.csv", "`two lines.csv`"),
    (HOSTILE, "```[x](https://example.com) `tick` ``two`` *b* $a$ _c_.csv```"),
], ids=["plain", "one-backtick", "double-backticks", "leading-backtick", "newline", "hostile"])
def test_code_span_fences_any_text(text, span):
    # CommonMark 6.1: a code span ends at the first backtick run as long as its opening run.
    assert code_span(text) == span


def test_the_size_limit_is_the_servers_and_counted_as_the_browser_counts():
    config = tomllib.loads((ROOT / ".streamlit" / "config.toml").read_text())
    assert config["server"]["maxUploadSize"] == UPLOAD_LIMIT_MB
    assert UPLOAD_LIMIT_BYTES == UPLOAD_LIMIT_MB * 10**6
    assert size_problem("a.csv", UPLOAD_LIMIT_BYTES) is None
    assert size_problem("a`b.csv", UPLOAD_LIMIT_BYTES + 1) == (
        f"``a`b.csv`` is 5,000,001 bytes; the limit is {UPLOAD_LIMIT_MB} MB (5,000,000 bytes).")
