"""The two-stage and the projection methods: an input û explained by the references alone,
then the plant fitted from û to y by output error.

* **Two-stage** (Van den Hof & Schrama, "An indirect method for transfer function estimation
  from closed loop data", Automatica 29, 1993): a first stage estimates the map from the
  references to the input — the sensitivity, u = S r2 + S C r1 − S C v for a linear loop — as
  a causal FIR, ``û_t = Σ_{k=0}^{n} (s1_k r1_{t−k} + s2_k r2_{t−k})``; the second stage fits
  P(θ) û to y. û is a function of the references only, so the second stage is an open-loop
  problem: consistent for a linear loop when the first stage is (the FIR's truncation aside).
* **Projection** (Forssell & Ljung, "A projection method for closed-loop identification",
  IEEE TAC 45, 2000): the same with a non-causal FIR, ``k = −m … m``, so that u − û is
  uncorrelated with the references at every lag — also under a nonlinear controller, for which
  the method was made.

For a *nonlinear* plant neither stage can be exact: the noise-free u is a nonlinear function
of the references (the backlash is inside the loop), û is its best linear approximation, and
P(θ) û is not P(θ) u even without noise — the bias the lecture's comparison shows.

**The first stage's order** (:func:`first_stage`): n (or m) from :data:`ORDERS` that minimises
Schwarz's criterion ``BIC = N log σ̂² + p log N`` of the least-squares fit (p coefficients), at
most N/20. A reference that is zero, or proportional to the other (the paper's r1 = r2 = r/2),
contributes once. The normal equations are accumulated in blocks, so memory stays bounded for
any N.

The second stage is :class:`hansen_core.problems.DirectProblem` on (û, y): the same compiled
output-error predictor and sensitivities, so it runs the model open loop and needs a stable
model, like the direct method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .data import DataSet, as_dataset
from .model import ModelStructure
from .problems import DirectProblem

__all__ = ["FirstStage", "first_stage", "TwoStageProblem", "ProjectionProblem", "ORDERS"]

#: The FIR orders the first stage chooses from (lags 0…n, or −m…m).
ORDERS = (5, 10, 20, 40)
#: Rows of the regression matrix built at a time.
BLOCK = 20_000


@dataclass(frozen=True, eq=False)
class FirstStage:
    """The first stage's fit of u from the references.

    Attributes
    ----------
    u_hat : û, the part of u the FIR explains (a function of r1, r2 only).
    order : n (two-stage, lags 0…n) or m (projection, lags −m…m), chosen by BIC.
    noncausal : whether the lags ran from −m.
    coefficients : ``(reference, lag) → coefficient`` as arrays per used reference.
    fit_percent : ``100 (1 − ‖u − û‖/‖u − mean u‖)``.
    bic : the criterion per order tried.
    """

    u_hat: np.ndarray
    order: int
    noncausal: bool
    coefficients: tuple[np.ndarray, ...]
    fit_percent: float
    bic: dict[int, float]

    def describe(self) -> str:
        lags = f"−{self.order}…{self.order}" if self.noncausal else f"0…{self.order}"
        return (f"first stage: a {'non-causal ' if self.noncausal else ''}FIR of the references, lags {lags} "
                f"(order by BIC from {', '.join(map(str, self.bic))}), explains {self.fit_percent:.1f} % of u")


def _references(data: DataSet) -> list[np.ndarray]:
    """r1 and r2, each once: a zero one left out, one proportional to the other too."""
    out: list[np.ndarray] = []
    for r in (data.r1, data.r2):
        norm = float(np.linalg.norm(r))
        if norm == 0.0:
            continue
        if any(abs(float(r @ o)) >= (1.0 - 1e-12) * norm * float(np.linalg.norm(o)) for o in out):
            continue
        out.append(r)
    return out


def _lagged(refs: list[np.ndarray], lo: int, hi: int, start: int, stop: int) -> np.ndarray:
    """Rows ``start:stop`` of the regression matrix: each reference at lags lo…hi (zero
    outside the record)."""
    n = refs[0].size
    cols = []
    t = np.arange(start, stop)
    for r in refs:
        for k in range(lo, hi + 1):
            idx = t - k
            ok = (idx >= 0) & (idx < n)
            col = np.zeros(stop - start)
            col[ok] = r[idx[ok]]
            cols.append(col)
    return np.column_stack(cols)


def first_stage(data: DataSet, noncausal: bool = False, order: int | None = None) -> FirstStage:
    """û from the references by a (non-)causal FIR, its order by BIC (module docstring)."""
    data = as_dataset(data)
    n = data.n
    refs = _references(data)
    u = np.asarray(data.u, dtype=float)
    if not refs:  # no reference at all: nothing explains u
        return FirstStage(np.zeros(n), 0, noncausal, (), 0.0, {})
    candidates = (order,) if order is not None else tuple(o for o in ORDERS if o <= max(ORDERS[0], n // 20))
    top = max(candidates)
    lo_top = -top if noncausal else 0
    # one pass of normal equations for the largest order; a smaller order is a sub-block
    p_top = len(refs) * (top - lo_top + 1)
    gram, cross = np.zeros((p_top, p_top)), np.zeros(p_top)
    for start in range(0, n, BLOCK):
        block = _lagged(refs, lo_top, top, start, min(n, start + BLOCK))
        gram += block.T @ block
        cross += block.T @ u[start:start + block.shape[0]]
    uu = float(u @ u)
    width = top - lo_top + 1
    best: tuple[float, int, np.ndarray] | None = None
    bic: dict[int, float] = {}
    for o in candidates:
        lo = -o if noncausal else 0
        # the columns of lags lo…o of each reference within the top order's layout
        cols = np.concatenate([i * width + np.arange(lo - lo_top, o - lo_top + 1) for i in range(len(refs))])
        g, c = gram[np.ix_(cols, cols)], cross[cols]
        coef = np.linalg.lstsq(g, c, rcond=None)[0]
        sse = max(uu - 2 * float(coef @ c) + float(coef @ g @ coef), 1e-300)
        bic[o] = n * math.log(sse / n) + cols.size * math.log(n)
        if best is None or bic[o] < best[0]:
            best = (bic[o], o, coef)
    assert best is not None
    _, o, coef = best
    lo = -o if noncausal else 0
    per = o - lo + 1
    u_hat = np.zeros(n)
    for i, r in enumerate(refs):
        s = coef[i * per:(i + 1) * per]  # lags lo…o
        full = np.convolve(r, s)  # full[t + (−lo)] = Σ_k s[k − lo] r[t − k]
        u_hat += full[-lo: -lo + n]
    centred = u - u.mean()
    fit = 100.0 * (1.0 - float(np.linalg.norm(u - u_hat)) / max(float(np.linalg.norm(centred)), 1e-300))
    return FirstStage(u_hat, o, noncausal, tuple(coef[i * per:(i + 1) * per] for i in range(len(refs))),
                      fit, bic)


class TwoStageProblem(DirectProblem):
    """The two-stage method (module docstring): P(θ) û fitted to y by output error.

    ``data`` are the measured signals (``self.data``, what the checks of a result and its
    re-simulation use); the second stage runs on û = :attr:`first`'s ``u_hat``.
    """

    scheme = "two-stage"
    noncausal = False

    def __init__(self, data: DataSet, structure: ModelStructure | None = None, gradient: str = "exact",
                 data_filter: Any = None, controller: Any = None, order: int | None = None) -> None:
        measured = as_dataset(data)
        self.first = first_stage(measured, noncausal=self.noncausal, order=order)
        super().__init__(DataSet._trusted(measured.r1, measured.r2, self.first.u_hat, measured.y),
                         structure, gradient, data_filter, controller)
        self.order = order
        self.data = measured  # the loop above runs on û; everything else sees the measurements

    #: ε is checked against the references: û is a function of them, and of them only the
    #: method claims that ε is independent (u − û is orthogonal to their lags, not to û's
    #: first-stage error, which correlates with the noise at a finite N).
    input_name = "r"

    @property
    def input_signal(self) -> np.ndarray:
        """r = r1 + r2, the exogenous input (the validation's and the adequacy test's)."""
        return self.data.r1 + self.data.r2

    @property
    def map_input(self) -> np.ndarray:
        """û, the input of the fitted map (the second stage's input)."""
        return self.first.u_hat

    def _like(self, data: DataSet, gradient: str) -> "TwoStageProblem":
        """The same problem, its first-stage order included, on ``data`` with ``gradient``."""
        return type(self)(data, self.structure, gradient, self.data_filter, self.control_law, self.order)


class ProjectionProblem(TwoStageProblem):
    """The projection method (module docstring): the first stage's FIR is non-causal."""

    scheme = "projection"
    noncausal = True
