"""Closed-loop data generation (Figure 1.1, (6.1)-(6.4)).

``u = r2 + C (r1 − y)``, ``y = P u + v``, ``v = H e``, with ``P = B/A ∘ φ`` a plant
of the model family (the paper's ``b/(z+a) ∘ backlash(w)`` by default), a
proper controller C (default 1: linear, or ``C_lin ∘ φ_c`` with a static nonlinearity on
the control error, :mod:`hansen_core.controller`), a stable noise filter H (default 1) and
``e`` white Gaussian of variance σ².
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _validate
from .data import MAX_SAMPLES, MIN_SAMPLES, DataSet, as_dataset
from .errors import HansenError, StabilityError
from .controller import Controller, as_controller
from .factors import PAPER_CONTROLLER
from .lti import ONE, TransferFunction, as_tf, require_stabilizing
from .loop import LureLoop
from .model import PAPER_PLANT, ModelStructure, Plant

if TYPE_CHECKING:  # pandas is imported on use (hansen_core._jit says why)
    import pandas as pd

# DataSet, as_dataset, MIN_SAMPLES and MAX_SAMPLES live in :mod:`hansen_core.data`; re-exported here,
# where earlier versions defined them.
__all__ = ["DataSet", "ExperimentSettings", "ExperimentData", "simulate", "closed_loop", "MIN_SAMPLES", "MAX_SAMPLES",
           "as_dataset"]

@dataclass(frozen=True)
class ExperimentSettings:
    """Everything that defines a simulated closed-loop experiment (defaults: section 6).

    Parameters
    ----------
    plant : Plant
        True plant, default ``0.5/(z+0.2) ∘ backlash(0.1)`` (6.1).
    sigma2 : float
        Variance σ² of the white noise e, ``>= 0``.
    n : int
        Number of samples N (paper: 2000), from :data:`MIN_SAMPLES` to :data:`MAX_SAMPLES`.
    seed : int
        Seed of :func:`numpy.random.default_rng`; the reference and the noise use two
        independent streams spawned from it, so σ² changes only the noise amplitude.
    r_std : float
        Standard deviation of the reference r (0.1 gives rms(y) ≈ 0.04, the paper's level).
    r_pole : float
        Pole ρ in [0, 1) of an optional low-pass ``sqrt(1−ρ²)/(1 − ρ z⁻¹)`` on r,
        scaled so that r keeps its standard deviation; 0 is white.
    r1_share : float
        ``r1 = r1_share · r``, ``r2 = (1 − r1_share) · r``; 0.5 is the paper's r/2 each.
    controller : TransferFunction or Controller
        C, proper; default 1 (6.4). A :class:`~hansen_core.controller.Controller` with a
        nonlinearity sets ``controller_nonlinearity`` from it.
    noise : TransferFunction
        H, stable and proper; default 1 (white measurement noise).
    controller_nonlinearity : (kind, parameter) or None
        A static nonlinearity φ_c on the control error, ``C = C_lin ∘ φ_c``:
        ``("saturation", LEVEL)`` or ``("deadzone", WIDTH)``; None (default) for a linear C.
    """

    plant: Plant = field(default_factory=lambda: PAPER_PLANT)
    sigma2: float = 0.0
    n: int = 2000
    seed: int = 0
    r_std: float = 0.1
    r_pole: float = 0.0
    r1_share: float = 0.5
    controller: TransferFunction = PAPER_CONTROLLER
    noise: TransferFunction = ONE
    controller_nonlinearity: tuple[str, Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.plant, Plant):
            raise HansenError(f"`plant` must be a Plant, got {type(self.plant).__name__}")
        object.__setattr__(self, "sigma2", _validate.real("sigma2", self.sigma2, lo=0.0))
        object.__setattr__(self, "n", _validate.integer("n", self.n, lo=MIN_SAMPLES, hi=MAX_SAMPLES))
        object.__setattr__(self, "seed", _validate.integer("seed", self.seed, lo=0))
        object.__setattr__(self, "r_std", _validate.real("r_std", self.r_std, lo=1e-9, hi=1e6))
        object.__setattr__(self, "r_pole", _validate.real("r_pole", self.r_pole, lo=0.0, hi=1.0,
                                                          hi_open=True))
        object.__setattr__(self, "r1_share", _validate.real("r1_share", self.r1_share, lo=0.0, hi=1.0))
        law = as_controller(self.controller, self.controller_nonlinearity)
        object.__setattr__(self, "controller", law.linear)
        object.__setattr__(self, "controller_nonlinearity", law.nonlinearity)
        noise = as_tf(self.noise, "H").renamed("H").require_stable("(it filters the noise)")
        object.__setattr__(self, "noise", noise)
        lin = self.plant.structure.linear_part(self.plant.theta).renamed("P")
        require_stabilizing(self.controller, lin, "the plant's linear part")

    @property
    def control_law(self) -> Controller:
        """The whole controller ``C = C_lin ∘ φ_c`` (:attr:`controller` is ``C_lin``)."""
        return Controller(self.controller, self.controller_nonlinearity)

    def true_theta(self, structure: ModelStructure) -> dict[str, float]:
        """The true θ of this experiment for a model of ``structure`` (:meth:`Plant.true_theta`)."""
        return self.plant.true_theta(structure)

    def to_dict(self) -> dict[str, Any]:
        return {"plant": {"structure": self.plant.structure.to_dict(), "theta": self.plant.as_dict()},
                "sigma2": self.sigma2, "n": self.n, "seed": self.seed, "r_std": self.r_std,
                "r_pole": self.r_pole, "r1_share": self.r1_share,
                "controller": self.control_law.to_dict(), "noise": self.noise.to_dict()}


@dataclass(frozen=True, eq=False)
class ExperimentData(DataSet):
    """A simulated data set with the signals that are not measurable in practice.

    Attributes
    ----------
    settings : the :class:`ExperimentSettings` that produced it.
    r : reference before splitting.  e : white noise.  v : output noise ``H e``.
    p : backlash output (the plant's internal signal).  mode : backlash mode per sample.
    """

    settings: ExperimentSettings = field(default_factory=ExperimentSettings)
    r: np.ndarray = field(default_factory=lambda: np.zeros(0))
    e: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mode: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))

    @property
    def snr_db(self) -> float:
        """SNR in dB: ``10 log10(mean((y − v)²) / var(v))`` with the stationary variance
        ``var(v) = σ² Σ h_k²`` of ``v = H e``; inf without noise."""
        s = self.settings
        if s.sigma2 == 0.0:
            return float("inf")
        var_v = s.sigma2 * float(np.sum(s.noise.impulse(4096) ** 2))
        power = float(np.mean((self.y - self.v) ** 2))
        if power == 0.0:  # e.g. a backlash that never moved
            return float("-inf")
        return 10.0 * (np.log10(power) - np.log10(var_v))  # a difference: no overflow

    def truth_frame(self) -> pd.DataFrame:
        """All signals, measurable and not: ``t, r, r1, r2, u, y, v, p``."""
        df = self.to_frame()
        df.insert(1, "r", self.r)
        df["v"] = self.v
        df["p"] = self.p
        return df


def simulate(settings: ExperimentSettings | None = None) -> ExperimentData:
    """Run the closed-loop experiment of Figure 1.1 (paper defaults: section 6).

    The loop is solved sample by sample: with ``C = nc/dc`` aligned,
    ``dc u = dc r2 + nc (r1 − v) − nc ŷ`` and ``ŷ = B/A φ(u)`` (strictly proper), then
    ``y = ŷ + v``. All filters start at rest; the backlash starts centred.

    Raises
    ------
    StabilityError
        If C does not stabilize the plant's linear part (checked in the settings) or the
        loop diverges during the run.

    Examples
    --------
    >>> d = simulate(ExperimentSettings(n=2000, seed=1))
    >>> round(float(np.sqrt(np.mean(d.y ** 2))), 2)
    0.04
    """
    s = settings if settings is not None else ExperimentSettings()
    ref_seq, noise_seq = np.random.SeedSequence(s.seed).spawn(2)
    r = np.random.default_rng(ref_seq).standard_normal(s.n) * s.r_std
    if s.r_pole > 0.0:
        rho = s.r_pole
        r = TransferFunction((np.sqrt(1 - rho ** 2), 0.0), (1.0, -rho)).filter(r)
    e = np.random.default_rng(noise_seq).standard_normal(s.n) * np.sqrt(s.sigma2)
    v = s.noise.filter(e)
    r1 = s.r1_share * r
    r2 = (1.0 - s.r1_share) * r
    structure, theta = s.plant.structure, np.asarray(s.plant.theta)
    u, y, out = closed_loop(r1, r2, v, s.control_law, structure, theta)
    if out.diverged_at is not None:
        raise StabilityError(f"the closed loop diverged at sample {out.diverged_at}: "
                             "C does not stabilize this plant")
    return ExperimentData(r1=r1, r2=r2, u=u, y=y, settings=s, r=r, e=e, v=v,
                          p=out.p.copy(), mode=out.mode.copy())


def closed_loop(r1: np.ndarray, r2: np.ndarray, v: np.ndarray,
                controller: TransferFunction | Controller | tuple,
                structure: ModelStructure, theta: np.ndarray):
    """``u = r2 + C (r1 − y)``, ``y = P(θ) u + v`` (Figure 1.1) for a plant of ``structure``
    at ``θ``, sample by sample: ``(u, y, loop output)``; the loop output's ``diverged_at``
    says whether (and where) the loop left its bounds, when u and y are not to be used.

    With ``C = nc/dc`` aligned, ``dc u = dc r2 + nc (r1 − v) − nc ŷ`` and ``ŷ = B/A φ(u)``
    (strictly proper), then ``y = ŷ + v``. With a nonlinear ``C = C_lin ∘ φ_c``
    (a :class:`~hansen_core.controller.Controller`) ``dc u = dc r2 + nc φ_c(r1 − v − ŷ)``,
    in the same compiled loop. All filters start at rest; a backlash starts centred.
    ``controller`` may also be its aligned ``(nc, dc)`` — or ``(nc, dc, controller)`` for a
    nonlinear one — as :meth:`TransferFunction.aligned` gives them (for callers that run the
    loop many times).
    """
    n = r1.size
    law = None
    if isinstance(controller, tuple):
        nc, dc = controller[:2]
        law = controller[2] if len(controller) > 2 else None
    elif isinstance(controller, Controller):
        law = controller
        nc, dc = controller.linear.aligned()
    else:
        nc, dc = controller.aligned()
    if law is None or law.is_linear:
        x = np.convolve(dc, r2)[:n] + np.convolve(nc, r1 - v)[:n]
        out = LureLoop(x, nc, dc, structure)(theta)
    else:
        x = np.convolve(dc, r2)[:n]
        out = LureLoop(x, nc, dc, structure, control=law.kernel_arguments(), error=r1 - v)(theta)
    return out.z.copy(), out.y + v, out
