"""CSV in and out: one tidy format, documented columns.

Data file
    A header row and one row per sample with columns ``r1, r2, u, y`` (any order).
    A column ``t`` may be present and is ignored, as are other extra columns.
    With ``reference="r"`` a single column ``r`` replaces ``r1, r2`` and the
    references are split as ``r1 = r2 = r/2`` (the paper's (6.4)).
Data export
    ``t, r1, r2, u, y, alpha, beta`` (α (6.8), β (6.9)).
Iteration history
    ``iteration, <parameters>, cost`` — for the paper's model ``iteration, a, b, w, cost``.
Text cells of an export (a study's ``status``, the settings of a JSON)
    never start a formula: :func:`safe_cells` puts a ``'`` before a text that a spreadsheet
    would run (``=``, ``+``, ``-``, ``@``, a tab or a carriage return first) unless it is a
    number.

Everything read is checked: missing columns, more than :data:`MAX_COLUMNS` columns (checked
on the header line before anything else is parsed), non-numeric cells, empty cells,
NaN/inf, too few rows and undecodable bytes are refused with a
:class:`~hansen_core.errors.DataError` that names the row and column. A clean table is
parsed in one pass (a million rows in about a second); only a table with a problem is
read again cell by cell to name it. Files are read at any size.
"""

from __future__ import annotations

import csv
import io as _io
import os
import re
import sys
import warnings
from typing import TYPE_CHECKING, Any, IO, Mapping

import numpy as np

from .errors import DataError
from ._validate import MAX_MAGNITUDE
from .data import MIN_SAMPLES, DataSet
from .optimizer import IdentificationResult

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

__all__ = ["read_data_csv", "write_data_csv", "data_frame", "history_frame", "write_history_csv",
           "safe_cell", "safe_cells", "DATA_COLUMNS", "FORMULA_STARTS"]

DATA_COLUMNS = ("r1", "r2", "u", "y")
#: The most columns a data file may have: r1, r2, u, y, t and a few others are a data file;
#: thousands of columns are not, and pandas' renaming of duplicate names is quadratic in
#: their number (20,000 duplicate names in an 80 kB file held a core for 82 s). The header
#: is checked before pandas reads anything.
MAX_COLUMNS = 64


def _read_bytes(source: Any) -> tuple[bytes, str]:
    """The whole content of ``source`` and a name for the messages.

    There is no size limit here: the command line reads what it wrote, at any N. A limit
    belongs to a caller that takes files from others (the dashboard limits its uploads).
    """
    if isinstance(source, (bytes, bytearray)):
        return bytes(source), "data"
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        try:
            with open(path, "rb") as fh:
                return fh.read(), path
        except OSError as exc:
            raise DataError(f"cannot read data file {path}: {exc.strerror or exc}") from None
        except (ValueError, UnicodeError):  # NUL bytes or lone surrogates in the path
            raise DataError(f"cannot read data file {path!r}: not a valid file name") from None
    if hasattr(source, "read"):
        raw = source.read()
        if isinstance(raw, str):
            raw = raw.encode("utf-8")
        return raw, getattr(source, "name", "data")
    raise DataError(f"cannot read CSV data from {type(source).__name__}")


def read_data_csv(source: str | os.PathLike | IO | bytes, *, reference: str = "r1r2") -> DataSet:
    """Read a data CSV (see the module docstring) into a :class:`DataSet`.

    Parameters
    ----------
    source : path, file object or bytes
    reference : {"r1r2", "r"}
        ``"r1r2"``: columns r1 and r2 are required. ``"r"``: a column r is required and
        ``r1 = r2 = r/2`` (the user declares this split).
    """
    if reference not in ("r1r2", "r"):
        raise DataError(f"`reference` must be 'r1r2' or 'r', got {reference!r}")
    raw, name = _read_bytes(source)
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{name}: not UTF-8 text (undecodable byte at offset {exc.start}); "
                        "save the file as UTF-8 CSV") from None
    if "\x00" in text:
        raise DataError(f"{name}: contains NUL bytes; this is not a CSV text file")
    if not text.strip():
        raise DataError(f"{name}: the file is empty")
    needed = DATA_COLUMNS if reference == "r1r2" else ("r", "u", "y")
    _check_header(text, name)
    cols = _clean_columns(text, needed)
    if cols is None:
        cols = _checked_columns(text, name, needed)
    if reference == "r":
        r1 = r2 = 0.5 * cols["r"]
    else:
        r1, r2 = cols["r1"], cols["r2"]
    return DataSet(r1=r1, r2=r2, u=cols["u"], y=cols["y"])


def _header(text: str) -> list[str]:
    """The names of the header row, stripped; raises csv.Error if it cannot be read."""
    return [h.strip() for h in next(csv.reader(_io.StringIO(text.lstrip("\r\n"), newline="")), [])]


def _check_header(text: str, name: str) -> None:
    """Refuse a header of more than :data:`MAX_COLUMNS` columns, reading its first line only
    (linear in its length), before pandas parses the table."""
    first = text.lstrip("\r\n").split("\n", 1)[0]
    try:
        count = len(next(csv.reader([first]), []))
    except csv.Error as exc:
        raise DataError(f"{name}: the header row cannot be read ({exc})") from None
    if count > MAX_COLUMNS:
        raise DataError(f"{name}: the header has {count} columns; a data file has the columns "
                        f"{', '.join(DATA_COLUMNS)} (and t or a few others), at most {MAX_COLUMNS}")


def _clean_columns(text: str, needed: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The ``needed`` columns of a clean table, parsed as floats by pandas' C parser in one
    pass (a million rows in well under a second), or None if anything is unusual: then
    :func:`_checked_columns` reads the table again, cell by cell, and names the problem.
    """
    import pandas as pd  # imported on use (hansen_core._jit)
    try:
        names = _header(text)
        if any(names.count(c) != 1 for c in needed):
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # e.g. rows with more fields than the header
            df = pd.read_csv(_io.StringIO(text), skipinitialspace=True, index_col=False)
    except (csv.Error, ValueError, TypeError, OverflowError, Warning):
        return None
    df.columns = [str(c).strip() for c in df.columns]
    if len(df) < MIN_SAMPLES or any(not pd.api.types.is_numeric_dtype(df[c])
                                    or pd.api.types.is_bool_dtype(df[c]) for c in needed):
        return None
    cols = {c: df[c].to_numpy(dtype=float) for c in needed}
    with np.errstate(invalid="ignore"):
        if not all(np.all(np.abs(v) <= MAX_MAGNITUDE) for v in cols.values()):  # NaN fails too
            return None
    return cols


def _checked_columns(text: str, name: str, needed: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The ``needed`` columns read as text and checked cell by cell; the first problem is
    raised as a :class:`DataError` naming the file line, the data row and the column."""
    import pandas as pd  # imported on use (hansen_core._jit)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)
            df = pd.read_csv(_io.StringIO(text), dtype=str, keep_default_na=False,
                             skipinitialspace=True, index_col=False)
    except pd.errors.ParserWarning:
        raise DataError(f"{name}: some rows have more fields than the header") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{name}: not a valid CSV file ({first})") from None
    try:
        raw_names = _header(text)
    except csv.Error as exc:
        raise DataError(f"{name}: the header row cannot be read ({exc})") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in needed if c not in df.columns]
    if missing:
        found = ", ".join(df.columns[:8]) + (", ..." if len(df.columns) > 8 else "")
        hint = ""
        if len(df.columns) == 1 and any(sep in df.columns[0] for sep in ";\t|"):
            hint = " (the file seems to use another delimiter; use commas)"
        raise DataError(f"{name}: missing column(s) {', '.join(missing)}; "
                        f"found {found or 'no columns'}{hint}")
    dupes = sorted({c for c in needed if raw_names.count(c) > 1})  # pandas renames them u.1
    if dupes:
        raise DataError(f"{name}: column(s) {', '.join(dupes)} appear more than once")
    # File line of each data row: pandas skips blank lines, the messages must not.
    body = text.splitlines()
    first = next((i for i, ln in enumerate(body) if ln.strip()), 0)
    lines = [i + 1 for i, ln in enumerate(body) if i > first and ln.strip()]
    cols = {c: _numeric_column(df[c], c, name, lines) for c in needed}
    if len(df) < MIN_SAMPLES:
        raise DataError(f"{name}: has {len(df)} data rows; at least {MIN_SAMPLES} are needed")
    return cols


def _numeric_column(col: pd.Series, label: str, name: str, lines: list[int]) -> np.ndarray:
    import pandas as pd  # imported on use (hansen_core._jit)
    values = pd.to_numeric(col.str.strip(), errors="coerce").to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~(np.abs(values) <= MAX_MAGNITUDE))
    if bad.size:
        i = int(bad[0])
        cell = col.iloc[i]
        what = "an empty cell" if cell.strip() == "" else f"{cell.strip()[:30]!r}"
        problem = (f"is beyond ±{MAX_MAGNITUDE:g} (rescale the data)" if np.isfinite(values[i])
                   else "is not a finite number")
        more = f" (and {bad.size - 1} more)" if bad.size > 1 else ""
        line = lines[i] if i < len(lines) else i + 2
        raise DataError(f"{name}: line {line} (data row {i + 1}), column {label}: {what} {problem}{more}")
    return values


def data_frame(data: DataSet, alpha: np.ndarray | None = None,
               beta: np.ndarray | None = None) -> pd.DataFrame:
    """The export table ``t, r1, r2, u, y[, alpha, beta]``."""
    return data.to_frame(alpha, beta)


def write_data_csv(data: DataSet, path_or_buf: Any = None, alpha: np.ndarray | None = None,
                   beta: np.ndarray | None = None) -> str | None:
    """Write a data CSV (returns the text when ``path_or_buf`` is None)."""
    return data_frame(data, alpha, beta).to_csv(path_or_buf, index=False, float_format="%.17g")


def history_frame(result: IdentificationResult) -> pd.DataFrame:
    """The iteration history table ``iteration, <parameters>, cost``."""
    return result.to_frame()


def write_history_csv(result: IdentificationResult, path_or_buf: Any = None) -> str | None:
    """Write the iteration history CSV (returns the text when ``path_or_buf`` is None)."""
    return history_frame(result).to_csv(path_or_buf, index=False, float_format="%.17g")


# ---------------------------------------------------------------- text cells of exports

#: A cell that starts with one of these is a formula to a spreadsheet (CSV injection: a
#: settings text "=HYPERLINK(…)" or "@SUM(…)" would run when the export is opened; OWASP).
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def safe_cell(value: Any) -> Any:
    """``value``, but a text a spreadsheet would run as a formula gets a ``'`` in front.

    A text that starts with one of :data:`FORMULA_STARTS` and is not a number (``-0.5``
    stays, ``-1, 0.5`` and ``=1+1`` do not) becomes ``'`` + text, which a spreadsheet shows
    as the text. Anything but a ``str`` is returned as it is.

    Examples
    --------
    >>> safe_cell("=1+1"), safe_cell("-0.5"), safe_cell("-1, 0.5"), safe_cell(-1.0)
    ("'=1+1", '-0.5', "'-1, 0.5", -1.0)
    """
    if isinstance(value, str) and value.startswith(FORMULA_STARTS) and not _NUMBER.match(value):
        return "'" + value
    return value


def safe_cells(obj: Any) -> Any:
    """``obj`` with every text cell through :func:`safe_cell`: a DataFrame's text columns and
    column names, a mapping's keys and values, a list's or tuple's items (as a list), at any
    depth; numbers, None and booleans stay. For a CSV or JSON someone opens in a spreadsheet."""
    pd = sys.modules.get("pandas")  # without pandas imported there is no DataFrame (hansen_core._jit)
    if pd is not None and isinstance(obj, pd.DataFrame):
        out = obj.rename(columns=safe_cell)
        for col in out.columns:
            if not pd.api.types.is_numeric_dtype(out[col]) and not pd.api.types.is_bool_dtype(out[col]):
                out[col] = out[col].map(safe_cells)
        return out
    if isinstance(obj, Mapping):
        return {safe_cell(k): safe_cells(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [safe_cells(v) for v in obj]
    return safe_cell(obj)
