"""The pages' checks: what passes, what fails, and why.

Pure functions of core results, so the decision is made (and tested) here and the page
only draws it. The Bezout threshold is the library's
(:data:`hansen_core.factors.BEZOUT_TOLERANCE`), the stability radius too
(:data:`hansen_core.lti.STABILITY_RADIUS`), and the direct method's refusal of an
open-loop unstable model is the library's own message
(:meth:`hansen_core.DirectProblem.infeasibility`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from hansen_core import (CoprimeFactors, Coprimeness, ExperimentData, Plant, StabilityError, StudySettings,
                         TransferFunction)
from hansen_core.factors import BEZOUT_TOLERANCE
from hansen_core.lti import STABILITY_RADIUS, characteristic_polynomial
from hansen_core.estimators import ESTIMATORS

__all__ = ["Check", "experiment_checks", "LoopPoles", "loop_poles", "refusals", "without_refused",
           "refusal_note",
           "study_settings_note"]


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
                      error: Exception | None = None, coprimeness: Coprimeness | None = None) -> tuple[Check, ...]:
    """The Bezout identity of ``factors``, whether C stabilizes P0 and the plant, and how
    often the plant's nonlinearity is stuck in ``data``; with a nonlinear controller also its
    differential coprimeness along the data (``coprimeness``, section 2).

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
    if coprimeness is None:
        return bezout, stable, stuck
    unit = Check("W_x a unit along the data (section 2)", "yes" if coprimeness.holds else "no",
                 coprimeness.holds, coprimeness.describe())
    return bezout, stable, unit, stuck


def _z(p: complex) -> str:
    p = complex(p)
    return f"{p.real:.3g}" if abs(p.imag) < 1e-12 else f"{p.real:.3g}{p.imag:+.3g}j"


def _where(poles: np.ndarray, kind: str = "") -> str:
    """``"a pole at z = 1, on the unit circle"`` for those of ``poles`` on or outside it."""
    out = poles[np.abs(poles) >= STABILITY_RADIUS]
    parts = [f"z = {_z(p)}" + (", on the unit circle" if abs(abs(p) - 1.0) < 1e-6
                                else f" (|z| = {abs(p):.3g})" if abs(complex(p).imag) >= 1e-12 else "")
             for p in out]
    return (f"a {kind}pole at " if len(parts) == 1 else f"{kind}poles at ") + "; ".join(parts)


@dataclass(frozen=True)
class LoopPoles:
    """The plant's open-loop poles and the closed-loop poles of its linear part with C.

    Attributes
    ----------
    open_loop : ndarray of complex
        Poles of the plant's linear part B/A (roots of A).
    closed_loop : ndarray of complex
        Roots of χ = n·nc + d·dc (:func:`hansen_core.lti.characteristic_polynomial`).
    """

    open_loop: np.ndarray
    closed_loop: np.ndarray

    @staticmethod
    def _stable(poles: np.ndarray) -> bool:
        return not poles.size or float(np.max(np.abs(poles))) < STABILITY_RADIUS

    @property
    def plant_stable(self) -> bool:
        return self._stable(self.open_loop)

    @property
    def loop_stable(self) -> bool:
        return self._stable(self.closed_loop)

    def caption(self) -> str:
        """One line: which poles are on or outside the unit circle, and what that means."""
        largest = (f"largest |z| = {np.max(np.abs(self.closed_loop)):.3g}" if self.closed_loop.size
                   else "no poles")
        if not self.loop_stable:
            return (f"The loop is unstable ({_where(self.closed_loop, 'closed-loop ')}): C does not "
                    "stabilise the plant.")
        if self.plant_stable:
            return f"No pole is outside the unit circle: the plant is stable and the loop is stable ({largest})."
        return (f"The plant is open-loop unstable ({_where(self.open_loop)}); the loop is stable "
                f"(all closed-loop poles inside the unit circle, {largest}).")


def loop_poles(plant: Plant, controller: TransferFunction) -> LoopPoles:
    """The poles of ``plant``'s linear part and of its loop with ``controller``, without
    refusing an unstable loop (the page shows it)."""
    linear = plant.structure.linear_part(plant.theta)
    chi = characteristic_polynomial(controller, linear)
    return LoopPoles(linear.poles(), np.roots(chi) if chi.size > 1 else np.zeros(0, complex))


def refusals(plant: Plant, methods) -> dict[str, str]:
    """The estimators of ``methods`` that cannot identify ``plant``, each with the library's
    reason (:meth:`hansen_core.estimators.Estimator.refusal`), quoted for the page."""
    out = {}
    for method in methods:
        reason = ESTIMATORS[method].refusal(plant)
        if reason is not None:
            out[method] = f"The {ESTIMATORS[method].label} is left out: {reason}."
    return out


def without_refused(study: StudySettings, refused: Mapping[str, str]) -> StudySettings | None:
    """``study`` without the estimators ``refused`` names; None when nothing would be left."""
    rest = tuple(m for m in study.methods if m not in refused)
    if rest == study.methods:
        return study
    return replace(study, methods=rest) if rest else None


def refusal_note(refused: Mapping[str, str], methods) -> str | None:
    """One sentence for the page: the reasons, and which estimators are run instead."""
    if not refused:
        return None
    rest = [ESTIMATORS[m].label for m in methods if m not in refused]
    run = (f" Only {' and '.join(rest)} {'is' if len(rest) == 1 else 'are'} run." if rest
           else " Nothing is left to run.")
    return " ".join(refused.values()) + run


def study_settings_note(ident) -> tuple[str, str | None]:
    """What a study takes from the Identification page, and a warning when a setting there
    is not used: ``(caption, warning or None)``.

    The studies (:class:`hansen_core.StudySettings`) use the model P(θ), θ[0] and every
    Gauss–Newton option (γ, the stopping tests, fixed parameters, the data filter L); the
    gradient is the estimator's, and each run has one start.
    """
    caption = ("The study uses the experiment and factors of the Experiment page and, from the "
               "Identification page, the model P(θ), θ[0], the step γ, the stopping tests, the "
               "fixed parameters and the data filter L; the gradient is chosen by the estimator.")
    if ident.starts > 1:
        return caption, (f"The Identification page asks for {ident.starts} starts: each run of the "
                         "study uses one, from θ[0].")
    return caption, None
