"""Model validation of an identified θ̂, as users of identification tools expect it
(MATLAB's ``resid`` and ``compare`` are the anchors), with the higher-order correlation
tests of Billings & Voon that also see a wrong *nonlinearity*.

* **Residual whiteness:** the autocorrelation of ε = L[β − β(θ̂)] with its 99 % band.
  In the Hansen scheme ε is the noise filtered by D_l, so it is *not* white even for a
  perfect model: the tests that matter are the next ones.
* **Independence of the input's past:** the cross-correlation of ε_t with x_{t−τ}, τ = 0 … M,
  x the input of the identified map (α for the Hansen scheme, which depends on the references
  only and so is independent of the noise; u for the direct method), and with x² − 1 and
  x³ − 3x of the standardised x (:func:`hansen_core.diagnostics.input_dependence`). Each
  band holds for a coloured ε and a coloured input and accounts for the fit (ε ⟂ ψ at θ̂).
  A model that explains the data leaves ε independent of the input's past; a correlation
  outside the band at a lag τ says that the model misses how the input acts — the linear
  test a missing dynamic, the quadratic one an even, the cubic one an odd nonlinearity
  (e.g. a saturation fitted by a backlash). The verdict :attr:`Validation.adequate` is taken
  on the joint 99 % band of all of them.
* **Fit:** ``100 (1 − ‖β − β(θ̂)‖ / ‖β − mean β‖)`` of the predictor, and of the output y by
  re-simulating the identified loop, P(θ̂) under C driven by r1, r2 without noise (for the
  direct method: P(θ̂) driven by the measured u).

Measured over 40 seeds each at 25 dB (``python benchmarks/honesty.py --part validation``):
right models are rejected in 0–3 % of data sets; a dead-zone plant fitted with a backlash
model, a second-order plant with a first-order model, a backlash plant with a linear model
and a saturation plant with a backlash model in 100 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate, diagnostics
from .diagnostics import InputDependence, input_dependence
from .errors import HansenError
from .experiment import closed_loop
from .optimizer import IdentificationResult
from .problems import is_exact_fit

__all__ = ["Validation", "validate", "fit_percent", "BAND_Z"]

#: The 99 % two-sided normal quantile of the per-lag bands (MATLAB's ``resid`` default).
BAND_Z = 2.5758293035489004


def fit_percent(measured: np.ndarray, predicted: np.ndarray) -> float:
    """``100 (1 − ‖x − x̂‖ / ‖x − mean x‖)`` (MATLAB's NRMSE fit): 100 is perfect, 0 is no
    better than the mean, negative is worse."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    if spread == 0.0:
        return 100.0 if np.array_equal(measured, predicted) else -math.inf
    return 100.0 * (1.0 - float(np.linalg.norm(measured - predicted)) / spread)


def _autocorr(a: np.ndarray, lags: int) -> np.ndarray:
    """``Σ_t a_t a_{t+τ} / N`` for τ = 0 … lags (FFT)."""
    n = a.size
    size = 1 << (n + lags).bit_length()
    spec = np.fft.rfft(a, size)
    return np.fft.irfft(spec * np.conj(spec), size)[:lags + 1] / n


@dataclass(frozen=True)
class Validation:
    """The validation of one estimate (see the module docstring).

    Attributes
    ----------
    lags : 0 … M.  autocorr : r̂_ε(τ)/r̂_ε(0) at those lags.  autocorr_band : 2.58/√N.
    cross_lags : 0 … M, the lags of the input's past.  crosscorr : the normalized
        cross-correlation of ε_t with x_{t−τ}.  crosscorr_band : its 99 % band per lag.
    dependence : all the input tests (linear, quadratic, cubic) with their bands.
    input_name : "α" or "u".  fit_beta : fit % of β.  fit_y : fit % of y by re-simulation.
    exact_fit : ε is zero to rounding (noise-free data and the model reproduces them): the
        correlations are of rounding errors, and the model is adequate.
    """

    lags: np.ndarray
    autocorr: np.ndarray
    autocorr_band: float
    cross_lags: np.ndarray
    crosscorr: np.ndarray
    crosscorr_band: np.ndarray
    input_name: str
    fit_beta: float
    fit_y: float
    y_sim: np.ndarray
    dependence: InputDependence
    exact_fit: bool = False
    #: The fitted signal's name (β for the Hansen scheme, y for the others): ``fit_beta`` is its fit.
    target_name: str = "β"

    @property
    def white(self) -> bool:
        """Every autocorrelation at lags ≥ 1 inside its band."""
        return bool(np.all(np.abs(self.autocorr[1:]) <= self.autocorr_band))

    @property
    def joint_band(self) -> np.ndarray:
        """The band of :attr:`independent` per lag: the 99 % band widened (Bonferroni) so that
        all M + 1 lags of the linear test together stay inside it with 99 % probability for a
        right model. The per-lag band alone would flag a right model at some lag in about a
        fifth of the data sets (26 lags)."""
        dep = self.dependence
        return dep.joint_z(1) * dep.sigma[dep.tests.index("linear")]

    @property
    def independent(self) -> bool:
        """The linear test: every cross-correlation of ε with the input's past and present
        (lags τ ≥ 0) inside :attr:`joint_band`."""
        return self.exact_fit or not self.dependence.outside("linear")

    @property
    def adequate(self) -> bool:
        """The verdict: ε depends on no function of the input's past that the tests look at
        (linear, quadratic, cubic; the joint 99 % band over all of them), or ε is zero."""
        return self.exact_fit or self.dependence.independent

    def outside(self) -> list[int]:
        """The lags τ ≥ 0 where the linear cross-correlation leaves :attr:`joint_band`."""
        return [] if self.exact_fit else [lag for _, lag in self.dependence.outside("linear")]

    def outside_tests(self) -> list[tuple[str, int]]:
        """``(test, lag)`` of every correlation outside the verdict's joint band."""
        return [] if self.exact_fit else self.dependence.outside()

    def summary(self) -> str:
        """Three lines for people: the fits, the verdict, the whiteness."""
        x = self.input_name
        if self.exact_fit:
            verdict = "ε is zero to rounding: the model reproduces the data exactly (adequate)"
        elif self.adequate:
            verdict = (f"adequate: ε is independent of the past of {x}, {x}² and {x}³ — every "
                       f"correlation at lags 0…{int(self.cross_lags[-1])} is inside the joint 99 % band")
        else:
            bad = self.outside_tests()
            kinds = sorted({t for t, _ in bad}, key=diagnostics.DEPENDENCE_TESTS.index)
            what = {"linear": "the dynamics", "quadratic": "an even nonlinearity",
                    "cubic": "an odd nonlinearity (e.g. saturation instead of backlash)"}
            lags = sorted({lag for _, lag in bad})
            verdict = (f"not adequate: ε depends on the past of {x} ({', '.join(kinds)} test"
                       f"{'s' if len(kinds) > 1 else ''} outside the joint 99 % band at lag(s) "
                       f"{', '.join(map(str, lags[:8]))}{' …' if len(lags) > 8 else ''}) — the model "
                       f"misses {' and '.join(what[k] for k in kinds)}, or this is a local minimum of V_N")
        white = ("ε is white at the 99 % level" if self.white else
                 "ε is coloured (expected in the Hansen scheme: the noise is filtered by D_l)"
                 if x == "α" else "ε is coloured")
        fitted = (f"{self.target_name} {self.fit_beta:.1f} %, " if self.target_name != "y" else
                  f"y (predicted) {self.fit_beta:.1f} %, ")
        return (f"fit: {fitted}y (re-simulated) {self.fit_y:.1f} %\n"
                f"{verdict}\n{white}")

    def to_json_dict(self) -> dict[str, Any]:
        dep = self.dependence
        return {"fit_beta": self.fit_beta, "fit_y": self.fit_y, "white": self.white,
                "independent": self.independent, "adequate": self.adequate,
                "exact_fit": self.exact_fit, "input": self.input_name,
                "outside_lags": self.outside(),
                "outside": [{"test": t, "lag": lag} for t, lag in self.outside_tests()],
                "autocorr": {"lags": self.lags.tolist(), "values": self.autocorr.tolist(),
                             "band": self.autocorr_band},
                "crosscorr": {"lags": self.cross_lags.tolist(), "values": self.crosscorr.tolist(),
                              "band": self.crosscorr_band.tolist(), "joint_band": self.joint_band.tolist()},
                "tests": {t: {"values": dep.correlation[i].tolist(), "sigma": dep.sigma[i].tolist()}
                          for i, t in enumerate(dep.tests)},
                "joint_z": dep.joint_z()}


def validate(problem, result: IdentificationResult | Any, lags: int = 25) -> Validation:
    """Validate ``result`` (or a θ) on the data of ``problem``.

    Parameters
    ----------
    problem : the problem the estimate was fitted on (or one on fresh data, to
        cross-validate): anything with the :class:`~hansen_core.problems.Problem` protocol.
    result : IdentificationResult, or θ as a sequence.
    lags : M, the largest lag of the correlations, 1 … N/4.
    """
    theta = problem.structure.theta(result.theta if isinstance(result, IdentificationResult)
                                    else result, "theta")
    data = problem.data
    lags = _validate.integer("lags", lags, lo=1, hi=max(1, data.n // 4))
    res = problem.residual(theta, jacobian=True)
    if res.diverged_at is not None:
        raise HansenError(f"the model loop diverges at sample {res.diverged_at} at this θ")
    eps = res.eps
    x, name = problem.input_signal, problem.input_name
    predicted, y_sim = problem.prediction(theta)[0], _resimulated(problem, theta)
    target = problem.target
    fit_beta = fit_percent(target, predicted) if np.all(np.isfinite(predicted)) else -math.inf
    fit_y = fit_percent(data.y, y_sim) if np.all(np.isfinite(y_sim)) else -math.inf
    dep = input_dependence(eps, res.jac, x, lags)
    e0 = eps - eps.mean()
    ree = _autocorr(e0, lags)
    n = eps.size
    auto = ree / (ree[0] or 1.0)
    linear = dep.tests.index("linear")
    exact = is_exact_fit(problem, 0.5 * float(eps @ eps) / n)
    return Validation(lags=np.arange(lags + 1), autocorr=auto, autocorr_band=BAND_Z / math.sqrt(n),
                      cross_lags=dep.lags, crosscorr=dep.correlation[linear],
                      crosscorr_band=BAND_Z * dep.sigma[linear], input_name=name, fit_beta=fit_beta,
                      fit_y=fit_y, y_sim=y_sim, dependence=dep, exact_fit=bool(exact),
                      target_name=getattr(problem, "target_name", "β"))


def _resimulated(problem, theta: np.ndarray) -> np.ndarray:
    """y of the identified model without noise: the loop [P(θ̂), C] driven by r1, r2 for the
    Hansen scheme (a problem whose predictor closes the loop); P(θ̂) driven by the measured u
    for a problem that runs the model open loop (the direct method). NaN where the loop
    diverges."""
    data = problem.data
    controller = getattr(problem, "control_law", None) or problem.controller
    if not problem.closes_loop or controller is None:
        predicted = problem.prediction(theta)[0]
        return predicted.copy()
    u, y, out = closed_loop(data.r1, data.r2, np.zeros(data.n), controller, problem.structure, theta)
    return y if out.diverged_at is None else np.full(data.n, np.nan)
