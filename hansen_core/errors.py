"""Errors raised by :mod:`hansen_core`.

Every error a user can cause is a subclass of :class:`HansenError`, which is a
:class:`ValueError`, so ``except ValueError`` catches all of them and the
command line and the dashboard turn them into one clear line.
"""

from __future__ import annotations

__all__ = ["HansenError", "StabilityError", "DataError"]


class HansenError(ValueError):
    """An invalid argument: the message names the parameter and what was expected."""


class StabilityError(HansenError):
    """A filter, factor or closed loop that must be stable is not."""


class DataError(HansenError):
    """A data set (array or CSV file) that cannot be used as given."""
