"""The estimate table, once: what the command line, the HTML report and the dashboard show
for each parameter of a result, as data that each of them formats its own way."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .model import hat
from .optimizer import IdentificationResult

__all__ = ["ParameterRow", "parameter_table", "shows_bias"]


@dataclass(frozen=True)
class ParameterRow:
    """One parameter of a result.

    Attributes
    ----------
    name, label : ``"w"`` and ``"ŵ"``.  estimate : θ̂_j.
    std_error, bias, interval : the standard error, the estimated bias (section 4.2 b) and the
        interval at the table's level; None where there is none, and ``note`` says why
        ("held fixed", "not identifiable", …).
    true, error : the true value of a simulated experiment and θ̂_j minus it, or None.
    """

    name: str
    label: str
    estimate: float
    std_error: float | None
    bias: float | None
    interval: tuple[float, float] | None
    true: float | None
    error: float | None
    note: str = ""


def parameter_table(result: IdentificationResult, truth: Mapping[str, float] | None = None,
                    level: float = 0.95) -> list[ParameterRow]:
    """The rows of ``result``'s estimate table (see :class:`ParameterRow`)."""
    intervals = result.intervals(level)
    notes = result.std_error_notes
    p = len(result.param_names)
    bias = np.asarray(result.bias, dtype=float) if np.size(result.bias) == p else np.full(p, np.nan)
    rows = []
    for j, name in enumerate(result.param_names):
        has = name in intervals
        true = float(truth[name]) if truth and name in truth else None
        value = float(result.theta[j])
        rows.append(ParameterRow(
            name=name, label=hat(name), estimate=value,
            std_error=float(result.std_errors[j]) if has else None,
            bias=float(bias[j]) if has and math.isfinite(float(bias[j])) else None,
            interval=intervals.get(name), true=true, error=None if true is None else value - true,
            note="" if has else notes.get(name, "none")))
    return rows


def shows_bias(rows: Sequence[ParameterRow]) -> bool:
    """Whether any row has an estimated bias (then the table has a bias column)."""
    return any(r.bias is not None for r in rows)
