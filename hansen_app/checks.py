"""The Experiment page's checks: what passes, what fails, and why.

Pure functions of core results, so the decision is made (and tested) here and the page
only draws it. The Bezout threshold is the library's
(:data:`hansen_core.factors.BEZOUT_TOLERANCE`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hansen_core import CoprimeFactors, ExperimentData, StabilityError
from hansen_core.factors import BEZOUT_TOLERANCE

__all__ = ["Check", "experiment_checks"]


@dataclass(frozen=True)
class Check:
    """One check as the page shows it.

    Attributes
    ----------
    label : str
        What is checked.
    value : str
        The measured value, formatted.
    passed : bool or None
        Pass or fail; None for a figure that is information, not a test.
    reason : str
        Why it passed or failed (the page's help text).
    """

    label: str
    value: str
    passed: bool | None
    reason: str = ""


def experiment_checks(factors: CoprimeFactors, data: ExperimentData,
                      error: Exception | None = None) -> tuple[Check, ...]:
    """The Bezout identity of ``factors``, whether C stabilizes P0 and the plant, and how
    often the plant's nonlinearity is stuck in ``data``.

    ``error`` is why the current settings could not be prepared (``factors`` and
    ``data`` are then the last good ones): a :class:`~hansen_core.StabilityError` fails
    the stability check; another error leaves it undecided.
    """
    residual = factors.bezout_residual
    bezout = Check("Bezout residual  max|N_l U_l + D_l V_l − 1|", f"{residual:.1e}",
                   factors.satisfies_bezout,
                   f"must be below {BEZOUT_TOLERANCE:g} (the library's tolerance)")
    if error is None:
        stable = Check("C stabilizes P0 and the plant", "yes", True,
                       "all roots of χ = n·nc + d·dc and of the loop with the plant inside the unit circle")
    elif isinstance(error, StabilityError):
        stable = Check("C stabilizes P0 and the plant", "no", False, str(error))
    else:
        stable = Check("C stabilizes P0 and the plant", "not checked", None,
                       f"the current settings are invalid: {error}")
    stuck = Check("nonlinearity stuck / in its dead band", f"{np.mean(data.mode == 0):.0%} of samples",
                  None, "fraction of samples where the backlash (or dead-zone) output does not follow u")
    return bezout, stable, stuck
