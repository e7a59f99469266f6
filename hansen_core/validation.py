"""Model validation of an identified θ̂, as users of identification tools expect it
(MATLAB's ``resid`` and ``compare`` are the anchors).

* **Residual whiteness:** the autocorrelation of ε = L[β − β(θ̂)] with its 99 % band.
  In the Hansen scheme ε is the noise filtered by D_l, so it is *not* white even for a
  perfect model: the test that matters is the next one.
* **Independence of the input:** the cross-correlation of ε with the input of the
  identified map (α for the Hansen scheme, u for the direct method) at lags −M … M, with
  the 99 % band ``2.58 √(Σ_k r̂_ε(k) r̂_x(k)) / √N`` that holds for a coloured ε and a
  coloured input. A model that explains the data leaves ε independent of α; a value
  outside the band at a lag τ ≥ 0 says the model misses how α acts on β.
* **Fit:** ``100 (1 − ‖β − β(θ̂)‖ / ‖β − mean β‖)`` of the predictor, and of the output y by
  re-simulating the identified loop, P(θ̂) under C driven by r1, r2 without noise (for the
  direct method: P(θ̂) driven by the measured u).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate
from .errors import HansenError
from .loop import LureLoop
from .optimizer import IdentificationResult
from .problems import DirectProblem, HansenProblem

__all__ = ["Validation", "validate", "fit_percent", "BAND_Z"]

#: The 99 % two-sided normal quantile of the bands (MATLAB's ``resid`` default).
BAND_Z = 2.5758293035489004


def fit_percent(measured: np.ndarray, predicted: np.ndarray) -> float:
    """``100 (1 − ‖x − x̂‖ / ‖x − mean x‖)`` (MATLAB's NRMSE fit): 100 is perfect, 0 is no
    better than the mean, negative is worse."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    if spread == 0.0:
        return 100.0 if np.array_equal(measured, predicted) else -math.inf
    return 100.0 * (1.0 - float(np.linalg.norm(measured - predicted)) / spread)


def _xcorr(a: np.ndarray, b: np.ndarray, lags: int) -> np.ndarray:
    """``Σ_t a_t b_{t+τ} / N`` for τ = −lags … lags (FFT)."""
    n = a.size
    size = 1 << (2 * n - 1).bit_length()
    full = np.fft.irfft(np.conj(np.fft.rfft(a, size)) * np.fft.rfft(b, size), size) / n
    return np.concatenate([full[size - lags:], full[:lags + 1]])


@dataclass(frozen=True)
class Validation:
    """The validation of one estimate (see the module docstring).

    Attributes
    ----------
    lags : 0 … M.  autocorr : r̂_ε(τ)/r̂_ε(0) at those lags.  autocorr_band : 2.58/√N.
    cross_lags : −M … M.  crosscorr : normalized r̂_εx(τ).  crosscorr_band : its 99 % band.
    input_name : "α" or "u".  fit_beta : fit % of β.  fit_y : fit % of y by re-simulation.
    """

    lags: np.ndarray
    autocorr: np.ndarray
    autocorr_band: float
    cross_lags: np.ndarray
    crosscorr: np.ndarray
    crosscorr_band: float
    input_name: str
    fit_beta: float
    fit_y: float
    y_sim: np.ndarray

    @property
    def white(self) -> bool:
        """Every autocorrelation at lags ≥ 1 inside its band."""
        return bool(np.all(np.abs(self.autocorr[1:]) <= self.autocorr_band))

    @property
    def joint_band(self) -> float:
        """The band of the verdict :attr:`independent`: the per-lag 99 % band widened
        (Bonferroni) so that all M + 1 lags τ ≥ 0 together stay inside it with 99 %
        probability for a right model. The per-lag band alone would flag a right model at
        some lag in about a fifth of the data sets (26 lags)."""
        m = int((self.cross_lags >= 0).sum())
        from scipy.special import ndtri  # the normal quantile; imported on use, see lti.filter

        return self.crosscorr_band * float(ndtri(1 - 0.005 / m)) / BAND_Z

    @property
    def independent(self) -> bool:
        """Every cross-correlation at lags τ ≥ 0 (the input's past and present) inside
        :attr:`joint_band`."""
        return not self.outside()

    def outside(self) -> list[int]:
        """The lags τ ≥ 0 where the cross-correlation leaves :attr:`joint_band`."""
        keep = (self.cross_lags >= 0) & (np.abs(self.crosscorr) > self.joint_band)
        return [int(t) for t in self.cross_lags[keep]]

    def summary(self) -> str:
        """Three lines for people."""
        out = self.outside()
        ind = (f"ε is independent of {self.input_name}: every cross-correlation at lags 0…"
               f"{int(self.cross_lags[-1])} is inside the joint 99 % band (a linear test: it does not "
               "see a missing nonlinearity — compare the fit)" if not out else
               f"ε depends on {self.input_name}: the cross-correlation leaves the joint 99 % band at lag(s) "
               f"{', '.join(map(str, out[:8]))}{' …' if len(out) > 8 else ''} — the model misses part "
               "of the dynamics or the nonlinearity")
        white = ("ε is white at the 99 % level" if self.white else
                 "ε is coloured (expected in the Hansen scheme: the noise is filtered by D_l)"
                 if self.input_name == "α" else "ε is coloured")
        return (f"fit: β {self.fit_beta:.1f} %, y (re-simulated) {self.fit_y:.1f} %\n"
                f"{ind}\n{white}")

    def to_json_dict(self) -> dict[str, Any]:
        return {"fit_beta": self.fit_beta, "fit_y": self.fit_y, "white": self.white,
                "independent": self.independent, "input": self.input_name,
                "joint_band": self.joint_band,
                "outside_lags": self.outside(),
                "autocorr": {"lags": self.lags.tolist(), "values": self.autocorr.tolist(),
                             "band": self.autocorr_band},
                "crosscorr": {"lags": self.cross_lags.tolist(), "values": self.crosscorr.tolist(),
                              "band": self.crosscorr_band}}


def validate(problem: HansenProblem | DirectProblem, result: IdentificationResult | Any,
             lags: int = 25) -> Validation:
    """Validate ``result`` (or a θ) on the data of ``problem``.

    Parameters
    ----------
    problem : the problem the estimate was fitted on (or one on fresh data, to
        cross-validate).
    result : IdentificationResult, or θ as a sequence.
    lags : M, the largest lag of the correlations, 1 … N/4.
    """
    theta = problem.structure.theta(result.theta if isinstance(result, IdentificationResult)
                                    else result, "theta")
    data = problem.data
    lags = _validate.integer("lags", lags, lo=1, hi=max(1, data.n // 4))
    res = problem.residual(theta, jacobian=False)
    if res.diverged_at is not None:
        raise HansenError(f"the model loop diverges at sample {res.diverged_at} at this θ")
    eps = res.eps
    if isinstance(problem, HansenProblem):
        x, name = problem.alpha, "α"
        target = problem.beta
        predicted = problem.prediction(theta)[0]
        nc, dc = problem.factors.controller.aligned()
        drive = np.convolve(dc, data.r2)[: data.n] + np.convolve(nc, data.r1)[: data.n]
        out = LureLoop(drive, nc, dc, problem.structure)(theta)
        y_sim = out.y.copy() if out.diverged_at is None else np.full(data.n, np.nan)
    else:
        x, name = data.u, "u"
        target = data.y
        out = LureLoop(data.u, np.zeros(1), np.ones(1), problem.structure)(theta)
        predicted = out.y.copy() if out.diverged_at is None else np.full(data.n, np.nan)
        y_sim = predicted
    fit_beta = fit_percent(target, predicted) if np.all(np.isfinite(predicted)) else -math.inf
    fit_y = fit_percent(data.y, y_sim) if np.all(np.isfinite(y_sim)) else -math.inf
    e0 = eps - eps.mean()
    x0 = x - x.mean()
    ree = _xcorr(e0, e0, lags)
    rxx = _xcorr(x0, x0, lags)
    rex = _xcorr(e0, x0, lags)
    n = eps.size
    scale = math.sqrt(ree[lags] * rxx[lags]) or 1.0
    band_cross = BAND_Z * math.sqrt(max(float(np.dot(ree, rxx)), 0.0) / n) / scale
    auto = ree[lags:] / (ree[lags] or 1.0)
    return Validation(lags=np.arange(lags + 1), autocorr=auto, autocorr_band=BAND_Z / math.sqrt(n),
                      cross_lags=np.arange(-lags, lags + 1), crosscorr=rex / scale,
                      crosscorr_band=band_cross, input_name=name, fit_beta=fit_beta, fit_y=fit_y,
                      y_sim=y_sim)
