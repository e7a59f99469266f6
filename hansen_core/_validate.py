"""The one validation layer at the public boundary of :mod:`hansen_core`.

Messages follow the form "`w` must be >= 0, got -0.1".
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from .errors import DataError, HansenError

__all__ = ["real", "integer", "coefficients", "signal", "choice", "MAX_MAGNITUDE"]

#: Largest magnitude of a sample: squares and sums of squares stay far from overflow.
MAX_MAGNITUDE = 1e100


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def real(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``value`` as a finite float inside the given bounds, or raise.

    ``lo``/``hi`` are inclusive unless ``lo_open``/``hi_open``.
    """
    if isinstance(value, (bool, str, bytes)):
        raise HansenError(f"`{name}` must be a real number, got {_fmt(value)}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise HansenError(f"`{name}` must be a real number, got {_fmt(value)}") from None
    except OverflowError:
        raise HansenError(f"`{name}` must be finite, got a number too large for a float") from None
    if not np.isfinite(value):
        raise HansenError(f"`{name}` must be finite, got {_fmt(value)}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        op = ">" if lo_open else ">="
        raise HansenError(f"`{name}` must be {op} {_fmt(float(lo))}, got {_fmt(value)}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        op = "<" if hi_open else "<="
        raise HansenError(f"`{name}` must be {op} {_fmt(float(hi))}, got {_fmt(value)}")
    return value


def integer(name: str, value: Any, *, lo: int | None = None, hi: int | None = None) -> int:
    """Return ``value`` as an int inside ``[lo, hi]``, or raise (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and not isinstance(value, bool) and float(value).is_integer():
            value = int(value)
        else:
            raise HansenError(f"`{name}` must be an integer, got {_fmt(value)}")
    value = int(value)
    if lo is not None and value < lo:
        raise HansenError(f"`{name}` must be >= {lo}, got {value}")
    if hi is not None and value > hi:
        raise HansenError(f"`{name}` must be <= {hi}, got {value}")
    return value


def coefficients(name: str, value: Any) -> tuple[float, ...]:
    """Return a non-empty tuple of finite floats (polynomial coefficients)."""
    if isinstance(value, (str, bytes)):
        raise HansenError(f"`{name}` must be a list of numbers, got {_fmt(value)}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise HansenError(f"`{name}` must be a list of numbers, got {_fmt(value)}") from None
    except OverflowError:
        raise HansenError(f"`{name}` must contain finite numbers, got one too large for a float") from None
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise HansenError(f"`{name}` must be a 1-D list of coefficients, got shape {arr.shape}")
    if arr.size == 0:
        raise HansenError(f"`{name}` must have at least one coefficient")
    if not np.all(np.isfinite(arr)):
        raise HansenError(f"`{name}` must contain finite numbers, got "
                          f"[{', '.join(f'{x:g}' for x in arr.tolist())}]")
    return tuple(float(c) for c in arr)


def signal(name: str, value: Any, *, length: int | None = None, min_length: int = 1) -> np.ndarray:
    """Return a finite 1-D float array (a copy), checking its length."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"`{name}` must be a 1-D array of numbers") from None
    except OverflowError:
        raise DataError(f"`{name}` must be finite, got a number too large for a float") from None
    if arr.ndim != 1:
        raise DataError(f"`{name}` must be 1-D, got shape {arr.shape}")
    if length is not None and arr.size != length:
        raise DataError(f"`{name}` must have {length} samples like the other signals, got {arr.size}")
    if arr.size < min_length:
        raise DataError(f"`{name}` must have at least {min_length} samples, got {arr.size}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise DataError(f"`{name}` must be finite, got {arr[bad[0]]} at sample {bad[0]}")
    big = np.flatnonzero(np.abs(arr) > MAX_MAGNITUDE)
    if big.size:
        raise DataError(f"`{name}` must stay within ±{MAX_MAGNITUDE:g} (rescale the data), got "
                        f"{arr[big[0]]:g} at sample {big[0]}")
    return arr


def choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``options``, or raise."""
    if value not in options:
        raise HansenError(f"`{name}` must be one of {', '.join(options)}; got {_fmt(value)}")
    return value
