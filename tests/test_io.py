"""Tests of hansen_core.io: the tidy CSV format (issue item 6)."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from hansen_core.errors import DataError
from hansen_core.experiment import ExperimentSettings, simulate
from hansen_core.identify import identify
from hansen_core.io import (data_frame, history_frame, read_data_csv, safe_cell, safe_cells, write_data_csv,
                            write_history_csv)


def _csv(rng, n=12, header="r1,r2,u,y", sep=","):
    """A small valid data file (text) with random values, one row per sample."""
    cols = header.split(",")
    values = rng.standard_normal((n, len(cols)))
    lines = [sep.join(cols)] + [sep.join(repr(float(v)) for v in row) for row in values]  # exact
    return "\n".join(lines) + "\n", values


@pytest.fixture(scope="module")
def noisy_data():
    return simulate(ExperimentSettings(sigma2=5e-6, seed=4, n=300))


@pytest.mark.parametrize("target", ["path", "text", "buffer"])
def test_round_trip_is_exact(tmp_path, noisy_data, target):
    # float_format %.17g: every double survives the text round trip unchanged
    if target == "path":
        path = tmp_path / "data.csv"
        assert write_data_csv(noisy_data, path) is None
        back = read_data_csv(path)
    elif target == "text":
        back = read_data_csv(write_data_csv(noisy_data).encode("utf-8"))
    else:
        buf = io.StringIO()
        write_data_csv(noisy_data, buf)
        buf.seek(0)
        back = read_data_csv(buf)
    for name in ("r1", "r2", "u", "y"):
        np.testing.assert_array_equal(getattr(back, name), getattr(noisy_data, name))


def test_written_header_and_export_with_alpha_beta(noisy_data):
    text = write_data_csv(noisy_data)
    assert text.splitlines()[0] == "t,r1,r2,u,y"
    assert len(text.splitlines()) == noisy_data.n + 1
    a = np.arange(noisy_data.n, dtype=float)
    exported = write_data_csv(noisy_data, alpha=a, beta=-a)
    assert exported.splitlines()[0] == "t,r1,r2,u,y,alpha,beta"
    frame = pd.read_csv(io.StringIO(exported))
    np.testing.assert_array_equal(frame["beta"], -a)
    np.testing.assert_array_equal(frame["t"], np.arange(noisy_data.n))


def test_reference_r_is_split_in_halves(rng):
    # (6.4): r1 = r2 = r/2
    text, values = _csv(rng, header="t,r,u,y")
    d = read_data_csv(text.encode(), reference="r")
    np.testing.assert_allclose(d.r1, values[:, 1] / 2, rtol=1e-15)
    np.testing.assert_array_equal(d.r1, d.r2)
    np.testing.assert_array_equal(d.u, values[:, 2])


def test_t_and_extra_columns_are_ignored_in_any_order(rng):
    text, values = _csv(rng, header="y,extra,t,u,r2,comment,r1")
    d = read_data_csv(text.encode())
    np.testing.assert_array_equal(d.y, values[:, 0])
    np.testing.assert_array_equal(d.u, values[:, 3])
    np.testing.assert_array_equal(d.r2, values[:, 4])
    np.testing.assert_array_equal(d.r1, values[:, 6])


@pytest.mark.parametrize("raw", [
    lambda t: t.replace("\n", "\r\n").encode(),
    lambda t: b"\xef\xbb\xbf" + t.encode(),
    lambda t: t.replace(",", " , ").encode(),
], ids=["crlf", "utf8-bom", "spaces-around-fields"])
def test_common_variants_are_read(rng, raw):
    text, values = _csv(rng)
    d = read_data_csv(raw(text))
    np.testing.assert_array_equal(d.u, values[:, 2])


def _replace_cell(text, line, col, value):
    """Put ``value`` in 1-based file ``line``, 0-based field ``col``."""
    lines = text.split("\n")
    fields = lines[line - 1].split(",")
    fields[col] = value
    lines[line - 1] = ",".join(fields)
    return "\n".join(lines)


MALFORMED = {
    "missing-column": (lambda t: t.replace("r1,r2,u,y", "r1,r2,x,y", 1),
                       r"missing column\(s\) u; found r1, r2, x, y"),
    "nan": (lambda t: _replace_cell(t, 5, 1, "nan"),
            r"line 5 \(data row 4\), column r2: 'nan' is not a finite number"),
    "inf": (lambda t: _replace_cell(t, 3, 0, "-inf"), r"line 3 \(data row 2\), column r1: '-inf'"),
    "non-numeric": (lambda t: _replace_cell(t, 11, 2, "abc"),
                    r"line 11 \(data row 10\), column u: 'abc' is not a finite number"),
    "empty-cell": (lambda t: _replace_cell(t, 7, 3, ""),
                   r"line 7 \(data row 6\), column y: an empty cell is not a finite number"),
    "empty-file": (lambda t: "", r"the file is empty"),
    "blank-file": (lambda t: " \n\n", r"the file is empty"),
    "semicolons": (lambda t: t.replace(",", ";"),
                   r"missing column\(s\) r1, r2, u, y.*another delimiter; use commas"),
    "tabs": (lambda t: t.replace(",", "\t"), r"another delimiter; use commas"),
    "too-few-rows": (lambda t: "\n".join(t.split("\n")[:6]) + "\n",
                     r"has 5 data rows; at least 10 are needed"),
    "header-only": (lambda t: t.split("\n")[0] + "\n", r"has 0 data rows; at least 10 are needed"),
    "extra-field-mid-file": (lambda t: _replace_cell(t, 7, 3, "1.0,2.0"),
                             r"not a valid CSV file.*Expected 4 fields in line 7, saw 5"),
    "extra-field-first-row": (lambda t: _replace_cell(t, 2, 3, "1.0,2.0"),
                              r"some rows have more fields than the header"),
}


@pytest.mark.parametrize("corrupt, match", MALFORMED.values(), ids=MALFORMED.keys())
def test_malformed_files_are_refused_with_a_named_problem(rng, corrupt, match):
    text, _ = _csv(rng)
    with pytest.raises(DataError, match=match):
        read_data_csv(corrupt(text).encode("utf-8"))


@pytest.mark.parametrize("raw, match", [
    (b"r1,r2,u,y\n\xff\xfe,1,2,3\n", r"not UTF-8 text \(undecodable byte at offset 10\)"),
    ("r1,r2,u,y\n1,2,3,4\n".encode("utf-16"), r"not UTF-8 text"),
    (b"r1,r2,u,y\n1,2,3,4\x00\n", r"contains NUL bytes"),
], ids=["latin-bytes", "utf-16", "nul"])
def test_undecodable_bytes_are_refused(raw, match):
    with pytest.raises(DataError, match=match):
        read_data_csv(raw)


def test_missing_r_column_with_reference_r(rng):
    text, _ = _csv(rng)
    with pytest.raises(DataError, match=r"missing column\(s\) r; found r1, r2, u, y"):
        read_data_csv(text.encode(), reference="r")


def test_unknown_reference_is_refused(rng):
    text, _ = _csv(rng)
    with pytest.raises(DataError, match=r"`reference` must be 'r1r2' or 'r', got 'r2'"):
        read_data_csv(text.encode(), reference="r2")


@pytest.mark.parametrize("kind", ["missing", "directory"])
def test_unreadable_path_is_refused(tmp_path, kind):
    path = tmp_path / "nope.csv" if kind == "missing" else tmp_path
    with pytest.raises(DataError, match=r"cannot read data file .*(No such file|Is a directory)"):
        read_data_csv(path)


def test_file_name_is_named_in_the_message(tmp_path):
    path = tmp_path / "measurements.csv"
    path.write_text("")
    with pytest.raises(DataError, match=r"measurements\.csv: the file is empty"):
        read_data_csv(path)


def test_line_number_counts_blank_lines(rng):
    text, _ = _csv(rng)
    lines = text.split("\n")
    lines.insert(3, "")                      # a blank line 4; the data row on line 9 becomes 10
    text = _replace_cell("\n".join(lines), 10, 1, "abc")
    with pytest.raises(DataError, match=r"line 10 "):
        read_data_csv(text.encode())


def test_duplicate_required_column_is_refused(rng):
    text, _ = _csv(rng, header="r1,r2,u,y,u")
    with pytest.raises(DataError, match=r"column\(s\) u appear more than once"):
        read_data_csv(text.encode())


def test_history_csv_header_and_values(paper_data):
    result = identify(paper_data, theta0=[0.1, 0.4, 0.0])
    text = write_history_csv(result)
    assert text.splitlines()[0] == "iteration,a,b,w,cost"
    frame = pd.read_csv(io.StringIO(text))
    np.testing.assert_array_equal(frame["iteration"], np.arange(len(result.history)))
    np.testing.assert_array_equal(frame[["a", "b", "w"]].to_numpy(), [r.theta for r in result.history])
    np.testing.assert_array_equal(frame["cost"], [r.cost for r in result.history])


# ---------------------------------------------------------------- files of any size (issue 15)

from hansen_core import io as hio  # noqa: E402


@pytest.mark.parametrize("variant", [
    lambda t: t,
    lambda t: t.replace("\n", "\r\n"),
    lambda t: t.replace(",", " , "),
    lambda t: "\n\n" + t.replace("\n", "\n\n"),
], ids=["plain", "crlf", "spaces-around-fields", "blank-lines"])
def test_the_one_pass_reader_agrees_with_the_cell_by_cell_reader(rng, variant):
    # The fast path (one pass of pandas' C parser) against its careful twin as the oracle.
    text, values = _csv(rng, n=50, header="t,r1,r2,u,y,comment")
    text = variant(text)
    fast = hio._clean_columns(text, hio.DATA_COLUMNS)
    careful = hio._checked_columns(text, "data", hio.DATA_COLUMNS)
    assert fast is not None and fast.keys() == careful.keys()
    for name in hio.DATA_COLUMNS:
        np.testing.assert_array_equal(fast[name], careful[name])
    np.testing.assert_array_equal(fast["u"], values[:, 3])


@pytest.mark.parametrize("key", ["nan", "non-numeric", "empty-cell", "extra-field-mid-file",
                                 "too-few-rows"])
def test_the_one_pass_reader_leaves_every_unusual_table_to_the_careful_one(rng, key):
    corrupt, _ = MALFORMED[key]
    text, _ = _csv(rng)
    assert hio._clean_columns(corrupt(text), hio.DATA_COLUMNS) is None


def test_a_file_of_more_than_50_mb_is_read_from_disk(tmp_path, rng):
    # The command line reads what it wrote at any N: no size limit on files read from a path
    # (the dashboard limits its uploads itself). 60 MB in 20 000 rows, padded by a text column.
    n, pad = 20_000, "x" * 3000
    values = rng.standard_normal((n, 4))
    path = tmp_path / "big.csv"
    with open(path, "w") as fh:
        fh.write("r1,r2,u,y,note\n")
        fh.writelines(f"{a!r},{b!r},{c!r},{d!r},{pad}\n" for a, b, c, d in values.tolist())
    assert path.stat().st_size > 60e6
    data = read_data_csv(path)
    assert data.n == n
    np.testing.assert_array_equal(data.y, values[:, 3])


def test_a_file_name_with_a_nul_byte_is_refused_as_such():
    with pytest.raises(DataError, match=r"cannot read data file 'bad\\x00name.csv': not a valid file name"):
        read_data_csv("bad\x00name.csv")


@pytest.mark.parametrize("extra", [b",x" * 20_000, b"".join(b",c%d" % i for i in range(300_000))],
                         ids=["20000-duplicates", "300000-unique"])
def test_a_header_of_thousands_of_columns_is_refused_before_it_is_parsed(extra):
    """pandas renames duplicate names in quadratic time: 20,000 of them held a core for 82 s
    and 300,000 unique ones for 255 s (issue 27). The header is counted first."""
    import time
    body = b"r1,r2,u,y" + extra + b"\n" + b"1,2,3,4\n" * 20
    start = time.perf_counter()
    with pytest.raises(DataError, match=r"the header has \d+ columns; .* at most 64"):
        read_data_csv(body)
    assert time.perf_counter() - start < 1.0  # a thousandth of that on this machine


def test_a_file_with_a_few_extra_columns_is_still_read():
    rows = "\n".join(f"{i},0.1,0.2,0.3,0.4" + ",9" * 59 for i in range(20))
    header = "t,r1,r2,u,y" + "".join(f",x{i}" for i in range(59))  # 64 columns: the limit
    data = read_data_csv((header + "\n" + rows + "\n").encode())
    assert data.n == 20


# ---------------------------------------------------------------- text cells (issue 26)

@pytest.mark.parametrize("text, cell", [
    ("=HYPERLINK(\"http://host\")", "'=HYPERLINK(\"http://host\")"), ("@SUM(A1)", "'@SUM(A1)"),
    ("+1, 0", "'+1, 0"), ("-1, 0.5", "'-1, 0.5"), ("\t=1", "'\t=1"), ("\r=1", "'\r=1"),
    ("-0.5", "-0.5"), ("+1e-3", "+1e-3"), ("converged", "converged"), ("error: =x", "error: =x"), ("", ""),
], ids=["equals", "at", "plus-list", "minus-list", "tab", "return", "negative", "plus-number", "word",
        "later", "empty"])
def test_a_text_cell_never_starts_a_formula(text, cell):
    assert safe_cell(text) == cell


def test_safe_cells_reaches_every_text_of_a_table_and_a_json():
    frame = pd.DataFrame({"method": ["hansen-exact", "=cmd"], "status": ["converged", "@x"],
                          "cost": [-1.0, 2.0], "success": [True, False], "=col": [1, 2]})
    out = safe_cells(frame)
    assert out["method"].tolist() == ["hansen-exact", "'=cmd"]
    assert out["status"].tolist() == ["converged", "'@x"]
    assert out["cost"].tolist() == [-1.0, 2.0] and out["success"].tolist() == [True, False]
    assert list(out.columns) == ["method", "status", "cost", "success", "'=col"]
    assert frame["method"].tolist() == ["hansen-exact", "=cmd"]  # the input is not changed
    assert safe_cells({"c_num": "-1, 0", "theta0": (0.1, -0.4), "notes": {"-w": ["=x", None, 2]}}) == {
        "c_num": "'-1, 0", "theta0": [0.1, -0.4], "notes": {"'-w": ["'=x", None, 2]}}


def test_the_data_and_history_csvs_have_no_text_cells(noisy_data):
    """Nothing to neutralise there: every column is a number (the header is ours)."""
    result = identify(noisy_data, iterations=3)
    for frame in (data_frame(noisy_data), history_frame(result)):
        assert all(pd.api.types.is_numeric_dtype(frame[c]) for c in frame.columns), frame.dtypes
