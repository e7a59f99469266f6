"""Discrete-time SISO transfer functions in descending powers of z.

``b/(z+a)`` is ``TransferFunction([b], [1, a])``. A transfer function applied to a
signal is :func:`scipy.signal.lfilter` after aligning numerator and denominator to
the same length (left-padding the numerator with zeros), starting at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate
from .errors import HansenError, StabilityError

__all__ = ["TransferFunction", "as_tf", "poly_trim", "poly_radius", "characteristic_polynomial",
           "require_stabilizing", "ONE", "STABILITY_RADIUS"]

#: Poles with magnitude at or above this bound count as unstable.
STABILITY_RADIUS = 1.0 - 1e-9


def poly_radius(poly: np.ndarray) -> float:
    """Largest root magnitude of a polynomial (descending powers; leading coefficient != 0)."""
    if poly.size <= 1:
        return 0.0
    if poly.size == 2:  # the paper's first-order case, on the hot path of the line search
        return abs(float(poly[1]) / float(poly[0]))
    return float(np.max(np.abs(np.roots(poly))))


def poly_trim(c: Any) -> np.ndarray:
    """Strip leading zeros of a coefficient array (keeping at least one entry)."""
    c = np.atleast_1d(np.asarray(c, dtype=float))
    nz = np.flatnonzero(c != 0.0)
    return c[nz[0]:] if nz.size else np.zeros(1)


@dataclass(frozen=True)
class TransferFunction:
    """A proper rational transfer function ``num(z)/den(z)``.

    Parameters
    ----------
    num, den : sequence of float
        Coefficients in descending powers of z. Leading zeros are removed; the
        denominator must not be zero and ``deg num <= deg den`` (proper).
    name : str
        Name used in error messages (``"C"``, ``"P0"``, ``"H"``, ...).
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    name: str = "G"

    def __post_init__(self) -> None:
        num = poly_trim(_validate.coefficients(f"{self.name} numerator", self.num))
        den = poly_trim(_validate.coefficients(f"{self.name} denominator", self.den))
        if den[0] == 0.0:
            raise HansenError(f"`{self.name}` denominator must not be zero")
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            scaled = np.concatenate([num, den]) / den[0]
        if not np.all(np.isfinite(scaled)):
            raise HansenError(f"`{self.name}` has a leading denominator coefficient {den[0]:g} too small "
                              "for its other coefficients (they overflow when normalized)")
        if num.size > den.size:
            raise HansenError(
                f"`{self.name}` must be proper (degree of numerator {num.size - 1} <= "
                f"degree of denominator {den.size - 1}), got num={_fmt_list(num)}, den={_fmt_list(den)}"
            )
        object.__setattr__(self, "num", tuple(float(x) for x in num))
        object.__setattr__(self, "den", tuple(float(x) for x in den))

    # --- structure -------------------------------------------------------------------
    @property
    def order(self) -> int:
        """Degree of the denominator."""
        return len(self.den) - 1

    @property
    def relative_degree(self) -> int:
        """``deg den - deg num`` (0: biproper, >= 1: strictly proper); a zero TF counts as inf."""
        if self.is_zero:
            return 10**9
        return len(self.den) - len(self.num)

    @property
    def is_zero(self) -> bool:
        return all(c == 0.0 for c in self.num)

    @property
    def is_strictly_proper(self) -> bool:
        return self.relative_degree >= 1

    def poles(self) -> np.ndarray:
        return np.roots(self.den) if self.order else np.zeros(0, complex)

    def zeros(self) -> np.ndarray:
        return np.roots(self.num) if len(self.num) > 1 else np.zeros(0, complex)

    def spectral_radius(self) -> float:
        """Largest pole magnitude (0 for a static gain)."""
        p = self.poles()
        return float(np.max(np.abs(p))) if p.size else 0.0

    @property
    def is_stable(self) -> bool:
        return self.spectral_radius() < STABILITY_RADIUS

    def require_stable(self, what: str = "") -> "TransferFunction":
        """Return self, or raise :class:`StabilityError` naming the worst pole."""
        if not self.is_stable:
            p = self.poles()
            worst = p[np.argmax(np.abs(p))]
            raise StabilityError(
                f"`{self.name}` must be stable{(' ' + what) if what else ''}: it has a pole at "
                f"z = {_fmt_complex(worst)} (|z| = {abs(worst):.4g} >= 1)"
            )
        return self

    def aligned(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of equal length, for :func:`scipy.signal.lfilter`."""
        den = np.asarray(self.den)
        num = np.concatenate([np.zeros(len(den) - len(self.num)), self.num])
        return num, den

    # --- algebra ---------------------------------------------------------------------
    def __mul__(self, other: "TransferFunction") -> "TransferFunction":
        other = as_tf(other)
        return TransferFunction(tuple(np.polymul(self.num, other.num)),
                                tuple(np.polymul(self.den, other.den)), self.name)

    def __add__(self, other: "TransferFunction") -> "TransferFunction":
        other = as_tf(other)
        num = np.polyadd(np.polymul(self.num, other.den), np.polymul(other.num, self.den))
        return TransferFunction(tuple(num), tuple(np.polymul(self.den, other.den)), self.name)

    def __neg__(self) -> "TransferFunction":
        return TransferFunction(tuple(-np.asarray(self.num)), self.den, self.name)

    def __sub__(self, other: "TransferFunction") -> "TransferFunction":
        return self + (-as_tf(other))

    def inverse(self, name: str | None = None) -> "TransferFunction":
        """``den/num``; requires a biproper transfer function."""
        if self.relative_degree != 0:
            raise HansenError(f"`{self.name}` must be biproper to be inverted (relative degree 0)")
        return TransferFunction(self.den, self.num, name or f"{self.name}^-1")

    def renamed(self, name: str) -> "TransferFunction":
        return TransferFunction(self.num, self.den, name)

    # --- evaluation ------------------------------------------------------------------
    def __call__(self, z: Any) -> np.ndarray:
        """Evaluate at complex points ``z``."""
        z = np.asarray(z, dtype=complex)
        return np.polyval(self.num, z) / np.polyval(self.den, z)

    def filter(self, x: Any, axis: int = 0) -> np.ndarray:
        """Apply to a signal (or columns of an array along ``axis``), starting at rest."""
        num, den = self.aligned()
        if len(den) == 1:
            return np.asarray(x, dtype=float) * (num[0] / den[0])
        from scipy.signal import lfilter  # imported on use (hansen_core._jit)

        return lfilter(num, den, x, axis=axis)

    def impulse(self, n: int) -> np.ndarray:
        x = np.zeros(n)
        x[0] = 1.0
        return self.filter(x)

    def same_response(self, other: "TransferFunction", rtol: float = 1e-9) -> bool:
        """Whether both have the same frequency response (e.g. ``V_l⁻¹U_l`` against C),
        compared at seven points of the unit circle; common factors do not matter."""
        zz = np.exp(1j * np.linspace(0.1, 3.0, 7))
        return bool(np.allclose(self(zz), as_tf(other)(zz), rtol=rtol, atol=1e-12))

    def dc_gain(self) -> float:
        return float(np.real(self(1.0)))

    def __str__(self) -> str:
        if not self.order:
            return _poly_str(np.asarray(self.num) / self.den[0])
        num = _poly_str(self.num)
        if len(self.num) > 1:
            num = f"({num})"
        return f"{num} / ({_poly_str(self.den)})"

    def to_dict(self) -> dict[str, list[float]]:
        return {"num": list(self.num), "den": list(self.den)}


def as_tf(value: Any, name: str = "G") -> TransferFunction:
    """Accept a :class:`TransferFunction`, a number (static gain) or a ``(num, den)`` pair."""
    if isinstance(value, TransferFunction):
        return value
    if isinstance(value, tuple) and len(value) == 2 and not np.isscalar(value[0]):
        return TransferFunction(_validate.coefficients(f"{name} numerator", value[0]),
                                _validate.coefficients(f"{name} denominator", value[1]), name)
    if np.isscalar(value) and not isinstance(value, (str, bytes, bool)):
        return TransferFunction((_validate.real(name, value),), (1.0,), name)
    raise HansenError(f"`{name}` must be a transfer function, a number or a (num, den) pair, got {value!r}")


def _fmt_list(c) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in c) + "]"


def _fmt_complex(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12:
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{z.imag:+.4g}j"


def _poly_str(c: Any, var: str = "z") -> str:
    c = list(np.atleast_1d(c))
    n = len(c) - 1
    terms = []
    for i, coef in enumerate(c):
        power = n - i
        if coef == 0 and len(c) > 1:
            continue
        mag = f"{abs(coef):g}"
        if power and abs(coef) == 1:
            mag = ""
        mono = "" if power == 0 else (var if power == 1 else f"{var}^{power}")
        sep = "*" if mag and mono else ""
        sign = "-" if coef < 0 else "+"
        terms.append((sign, f"{mag}{sep}{mono}"))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, t in terms[1:]:
        out += f" {sign} {t}"
    return out


ONE = TransferFunction((1.0,), (1.0,), "1")


def characteristic_polynomial(controller: TransferFunction, plant: TransferFunction) -> np.ndarray:
    """``χ = n·nc + d·dc``, the closed-loop characteristic polynomial of C = nc/dc and P = n/d.

    Raises :class:`HansenError` when it is not finite (coefficients so large that their
    products overflow, e.g. 1e308): the same message wherever a loop is formed.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        chi = poly_trim(np.polyadd(np.polymul(plant.num, controller.num),
                                   np.polymul(plant.den, controller.den)))
    if not np.all(np.isfinite(chi)):
        raise HansenError(f"the characteristic polynomial of {controller.name} and {plant.name} "
                          "is not finite: their coefficients are too large (their products "
                          "overflow); rescale them")
    return chi


def require_stabilizing(controller: TransferFunction, plant: TransferFunction,
                        plant_name: str) -> np.ndarray:
    """The closed-loop poles of (C, P) — the roots of χ — or raise if C does not stabilise P.

    Raises :class:`HansenError` when the loop is not well posed (χ loses degree: C·P = −1 at
    z = ∞) or χ is not finite, and :class:`StabilityError` naming the worst closed-loop pole.
    """
    chi = characteristic_polynomial(controller, plant)
    expected = plant.order + controller.order
    if chi.size - 1 != expected:
        raise HansenError(
            f"the loop of C and {plant_name} is not well posed: the characteristic polynomial "
            f"has degree {chi.size - 1} instead of {expected} (C·{plant_name} is -1 at z = ∞)")
    roots = np.roots(chi) if chi.size > 1 else np.zeros(0, complex)
    if roots.size and np.max(np.abs(roots)) >= STABILITY_RADIUS:
        worst = roots[np.argmax(np.abs(roots))]
        raise StabilityError(
            f"C = {controller} does not stabilize {plant_name} = {plant}: closed-loop pole at "
            f"z = {_fmt_complex(worst)} (|z| = {abs(worst):.4g} >= 1)")
    return roots
