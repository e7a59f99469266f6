"""Measured closed-loop data: the signals r1, r2, u, y, with no simulator needed to hold them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _validate
from .errors import DataError

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

__all__ = ["DataSet", "as_dataset", "MIN_SAMPLES", "MAX_SAMPLES"]

#: Fewest samples accepted for identification data.
MIN_SAMPLES = 10
#: Most samples N of a simulated experiment, for every entry point (the library's
#: ExperimentSettings, the command line, the dashboard's widgets and URLs): 500 times the
#: paper's N = 2000. The bound is set by memory on a shared (classroom) server: an
#: experiment with α and β holds about 81 bytes per sample (81 MB at this N) and an
#: identification run peaks at about 0.8 kB per sample (0.8 GB at this N), so a few
#: students at the limit fit in a few GB; 5·10⁶ samples peaked at 3.8 GB for one run.
#: Measured data read from a file is not limited here (a DataSet may be longer).
MAX_SAMPLES = 1_000_000


@dataclass(frozen=True, eq=False)
class DataSet:
    """Measured closed-loop signals, one value per sample.

    Attributes
    ----------
    r1, r2 : references entering before and after the controller (Figure 1.1).
    u : plant input.  y : measured plant output.
    """

    r1: np.ndarray
    r2: np.ndarray
    u: np.ndarray
    y: np.ndarray

    def __post_init__(self) -> None:
        r1 = _validate.signal("r1", self.r1, min_length=MIN_SAMPLES)
        for name in ("r1", "r2", "u", "y"):
            arr = _validate.signal(name, getattr(self, name), length=r1.size)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        return self.r1.size

    @classmethod
    def _trusted(cls, r1: np.ndarray, r2: np.ndarray, u: np.ndarray, y: np.ndarray) -> "DataSet":
        """A data set of signals the library made itself (finite float arrays of one length,
        e.g. a re-simulated loop), without the checks of the public constructor."""
        data = object.__new__(cls)
        for name, arr in (("r1", r1), ("r2", r2), ("u", u), ("y", y)):
            arr = np.asarray(arr, dtype=float)
            arr.setflags(write=False)
            object.__setattr__(data, name, arr)
        return data

    def to_frame(self, alpha: np.ndarray | None = None, beta: np.ndarray | None = None) -> pd.DataFrame:
        """Columns ``t, r1, r2, u, y`` (and ``alpha, beta`` when given), the CSV format of :mod:`io`."""
        import pandas as pd  # imported on use (hansen_core._jit)
        cols = {"t": np.arange(self.n), "r1": self.r1, "r2": self.r2, "u": self.u, "y": self.y}
        if alpha is not None:
            cols["alpha"] = alpha
        if beta is not None:
            cols["beta"] = beta
        return pd.DataFrame(cols)


def as_dataset(data: Any) -> DataSet:
    """Accept a :class:`DataSet` or a mapping/DataFrame with columns r1, r2, u, y."""
    if isinstance(data, DataSet):
        return data
    try:
        return DataSet(*(np.asarray(data[k]) for k in ("r1", "r2", "u", "y")))
    except KeyError as exc:
        raise DataError(f"data must have columns r1, r2, u, y; missing {exc}") from None
