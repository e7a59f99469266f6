"""Model structures P(θ) = B(z)/A(z) ∘ φ and true plants of the same family.

The paper's model (6.10) is ``P(θ) = b̂/(z + â) ∘ backlash(ŵ)`` with
θ = [â, b̂, ŵ]. The family here has a strictly proper linear part with ``na``
poles and ``nb`` numerator coefficients,

    B(z)/A(z) = (b1 z^(na-1) + ... + b_nb z^(na-nb)) / (z^na + a1 z^(na-1) + ... + a_na),

after a nonlinearity φ of the registry :data:`hansen_core.nonlinear.NONLINEARITY`: a
backlash (width ``w``), a dead-zone (width ``w``), a saturation (level ``c``) or none. θ is
ordered ``[a1..a_na, b1..b_nb, nonlinearity parameters]``; the first-order model keeps the
paper's names ``a, b, w``. What depends on the nonlinearity (its parameters, their bounds
and defaults, its state) comes from its record, :attr:`ModelStructure.kind`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from . import _validate
from .errors import HansenError
from .lti import TransferFunction, poly_radius
from .nonlinear import NL_CODE, NONLINEARITIES, NONLINEARITY, NonlinearityKind, _apply

__all__ = ["NONLINEARITIES", "NL_CODE", "ModelStructure", "Plant", "PAPER_MODEL", "PAPER_PLANT", "hat",
           "PAPER_THETA0"]

#: The paper's initial estimate θ[0] = [â, b̂, ŵ] (6.12).
PAPER_THETA0 = (0.1, 0.4, 0.0)


def hat(name: str) -> str:
    """The label of an estimate: ``a1`` → ``â1`` (a combining circumflex on the first letter)."""
    return name[:1] + "\u0302" + name[1:]


@dataclass(frozen=True)
class ModelStructure:
    """The shape of P(θ): orders of the linear part and the kind of nonlinearity.

    Parameters
    ----------
    na : int
        Number of poles (``>= 1``).
    nb : int
        Number of numerator coefficients, ``1 <= nb <= na`` (strictly proper).
    nonlinearity : str
        One of :data:`NONLINEARITIES` (the registry's names): backlash (6.2)-(6.3) and
        dead-zone have a width ``w >= 0``, saturation a level ``c > 0``, none no parameter.
    """

    na: int = 1
    nb: int = 1
    nonlinearity: str = "backlash"

    def __post_init__(self) -> None:
        object.__setattr__(self, "na", _validate.integer("na", self.na, lo=1, hi=10))
        object.__setattr__(self, "nb", _validate.integer("nb", self.nb, lo=1, hi=self.na))
        _validate.choice("nonlinearity", self.nonlinearity, NONLINEARITIES)

    @property
    def kind(self) -> NonlinearityKind:
        """The nonlinearity's record (:data:`hansen_core.nonlinear.NONLINEARITY`)."""
        return NONLINEARITY[self.nonlinearity]

    @cached_property
    def param_names(self) -> tuple[str, ...]:
        if self.na == 1 and self.nb == 1:
            lin = ("a", "b")
        else:
            lin = tuple(f"a{k}" for k in range(1, self.na + 1)) + tuple(
                f"b{k}" for k in range(1, self.nb + 1))
        return lin + self.kind.parameters

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def nl_code(self) -> int:
        return self.kind.code

    @property
    def nl_index(self) -> int | None:
        """Index of the (first) nonlinearity parameter in θ (None for a linear model)."""
        return self.na + self.nb if self.kind.parameters else None

    @property
    def nl_slice(self) -> slice:
        """Where the nonlinearity's parameters are in θ (empty for a linear model)."""
        return slice(self.na + self.nb, self.na + self.nb + len(self.kind.parameters))

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(a, b, nonlinearity parameters)`` from θ (the last empty for "none")."""
        theta = np.asarray(theta, dtype=float)
        a = np.ascontiguousarray(theta[: self.na])
        b = np.ascontiguousarray(theta[self.na: self.na + self.nb])
        return a, b, np.ascontiguousarray(theta[self.nl_slice])

    def linear_polynomials(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of B/A in descending powers of z (unvalidated, fast)."""
        a, b, _ = self.split(theta)
        return np.concatenate([b, np.zeros(self.na - self.nb)]), np.concatenate([[1.0], a])

    def linear_part(self, theta: Any) -> TransferFunction:
        """B(z)/A(z) as a :class:`TransferFunction`."""
        num, den = self.linear_polynomials(np.asarray(theta, dtype=float))
        return TransferFunction(tuple(num), tuple(den), "P(θ) linear part")

    def initial_state(self, theta: np.ndarray, par: np.ndarray | None = None,
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The nonlinearity's state before the first sample and its derivative with respect
        to θ, ``(state_0, ∂state_0/∂θ)`` of shapes ``(n_state,)`` and ``(n_theta, n_state)``,
        by the kind's rule (the backlash: centred, ``s_0 = w/2``, so ``p_0 = 0``). ``par``:
        the nonlinearity's parameters when already taken from θ."""
        kind = self.kind
        if par is None:
            par = np.asarray(theta, dtype=float)[self.nl_slice]
        state, dpar = kind.initial_state(par)
        dstate = np.zeros((self.n_params, kind.state_size))
        if kind.state_size:
            dstate[self.nl_slice] = dpar
        return state, dstate

    def nonlinearity_output(self, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
        """φ(q) of the model at θ over a whole signal, from its initial state (the identity
        for a linear model)."""
        q = np.ascontiguousarray(q, dtype=float)
        if not self.kind.parameters:
            return q.copy()
        par = np.asarray(theta, dtype=float)[self.nl_slice]
        return _apply(self.nl_code, par, self.initial_state(theta, par)[0], q)[0]

    def theta(self, values: Any, name: str = "theta") -> np.ndarray:
        """Validate a parameter vector (length, finite, nonlinearity parameter in range).

        A mapping ``{name: value}`` is accepted as well as a sequence in θ order.
        """
        if isinstance(values, dict):
            missing = [k for k in self.param_names if k not in values]
            if missing:
                raise HansenError(f"`{name}` lacks parameter(s) {', '.join(missing)} "
                                  f"(expected {', '.join(self.param_names)})")
            values = [values[k] for k in self.param_names]
        if isinstance(values, (str, bytes)):
            raise HansenError(f"`{name}` must be a list of {self.n_params} numbers")
        try:
            seq = list(values)
        except TypeError:
            raise HansenError(f"`{name}` must be a list of {self.n_params} numbers "
                              f"({', '.join(self.param_names)}), got {values!r}") from None
        if len(seq) != self.n_params:
            raise HansenError(f"`{name}` must have {self.n_params} values "
                              f"({', '.join(self.param_names)}), got {len(seq)}")
        out = np.array([_validate.real(f"{name}.{k}", v) for k, v in zip(self.param_names, seq)])
        self.kind.check(out[self.nl_slice], f"{name}.")
        return out

    def infeasibility(self, theta: np.ndarray) -> str | None:
        """Why θ is outside the parameter box (None if inside): the nonlinearity's bound.

        Stability is not a property of the structure alone: the Hansen scheme needs C to
        stabilise the linear part (:meth:`hansen_core.problems.HansenProblem.infeasibility`),
        and only the direct method, whose predictor runs open loop, needs it stable
        (:meth:`open_loop_radius`).
        """
        return self.kind.infeasibility(np.asarray(theta, dtype=float)[self.nl_slice])

    def open_loop_radius(self, theta: np.ndarray) -> float:
        """The largest pole magnitude of the linear part B/A (>= 1: open-loop unstable)."""
        return poly_radius(np.concatenate([[1.0], np.asarray(theta[: self.na], dtype=float)]))

    def lower_bounds(self) -> np.ndarray:
        """Box bounds of θ used to project a step (−inf except the nonlinearity's parameters)."""
        lo = np.full(self.n_params, -np.inf)
        lo[self.nl_slice] = self.kind.projection_lower
        return lo

    def describe(self, theta: Any) -> str:
        lin = self.linear_part(theta)
        if not self.kind.parameters:
            return str(lin)
        values = np.asarray(theta, dtype=float)[self.nl_slice]
        pars = ", ".join(f"{n}={v:g}" for n, v in zip(self.kind.parameters, values))
        return f"{lin} ∘ {self.nonlinearity}({pars})"

    def to_dict(self) -> dict[str, Any]:
        return {"na": self.na, "nb": self.nb, "nonlinearity": self.nonlinearity}

    def default_theta0(self) -> tuple[float, ...]:
        """The initial θ[0] used when none is given: the paper's (6.12) for its model; for
        others 0.1 per a, 0.4 per b, then the nonlinearity's defaults (its record's
        ``default``: 0 for a width, 1 for a saturation level)."""
        if self == ModelStructure():
            return PAPER_THETA0
        return (0.1,) * self.na + (0.4,) * self.nb + self.kind.default

    @property
    def hat_names(self) -> tuple[str, ...]:
        """Labels of the estimates, ``â, b̂, ŵ`` (see :func:`hat`)."""
        return tuple(hat(n) for n in self.param_names)


@dataclass(frozen=True)
class Plant:
    """A true plant of the model family, for simulation: structure and parameters.

    ``Plant()`` is the paper's plant (6.1): a = 0.2, b = 0.5, w = 0.1. The plant may be
    open-loop unstable (an integrator, a pole outside the unit circle): what the Hansen
    scheme needs is a controller that stabilises it, which :class:`ExperimentSettings`
    checks.
    """

    structure: ModelStructure = field(default_factory=ModelStructure)
    theta: tuple[float, ...] = (0.2, 0.5, 0.1)

    def __post_init__(self) -> None:
        th = self.structure.theta(self.theta, "plant")
        reason = self.structure.infeasibility(th)
        if reason:
            raise HansenError(f"`plant`: {reason}")
        object.__setattr__(self, "theta", tuple(float(v) for v in th))

    @classmethod
    def first_order(cls, a: float, b: float, w: float,
                    nonlinearity: str = "backlash") -> "Plant":
        """``b/(z+a) ∘ φ(w)``, the family of the paper's example (``w`` a sequence for a
        nonlinearity with several parameters; ignored for none)."""
        s = ModelStructure(1, 1, nonlinearity)
        nl = tuple(w) if np.ndim(w) else (w,)
        return cls(s, (a, b) + (nl if s.kind.parameters else ()))

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.structure.param_names, self.theta))

    def true_theta(self, structure: "ModelStructure") -> dict[str, float]:
        """The true values of the parameters a model of ``structure`` shares with this plant.

        The one rule for "the truth" of a simulated experiment: the linear part counts when
        the model has the plant's orders (na, nb), the nonlinearity parameter when the model
        has the plant's kind of nonlinearity. A model of another family has no true θ
        (an empty dict): there is nothing to compare its estimate with.
        """
        mine, theirs = self.structure, structure
        if (mine.na, mine.nb) != (theirs.na, theirs.nb):
            return {}
        out = dict(zip(mine.param_names[: mine.na + mine.nb], self.theta[: mine.na + mine.nb]))
        if mine.nonlinearity == theirs.nonlinearity:
            out.update(zip(mine.kind.parameters, self.theta[mine.nl_slice]))
        return out


PAPER_MODEL = ModelStructure()
PAPER_PLANT = Plant()
