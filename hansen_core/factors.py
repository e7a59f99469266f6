"""Left coprime factors of the controller C and the nominal model P0.

``P0 = D_l^{-1} N_l`` and ``C = V_l^{-1} U_l`` with the Bezout identity
``N_l U_l + D_l V_l = 1`` (Assumption 3.2, (6.5)-(6.7)).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import _validate
from .errors import HansenError
from .lti import TransferFunction, as_tf, characteristic_polynomial, require_stabilizing
from .controller import Controller, controller_nonlinearity
from .nonlinear import NONLINEARITY, STATIC_NONLINEARITIES, static_nonlinearity

__all__ = ["CoprimeFactors", "coprime_factors", "explicit_factors", "characteristic_polynomial",
           "bezout_residual", "PAPER_CONTROLLER", "PAPER_NOMINAL", "BEZOUT_TOLERANCE"]

PAPER_CONTROLLER = TransferFunction((1.0,), (1.0,), "C")
PAPER_NOMINAL = TransferFunction((0.6,), (1.0, 0.1), "P0")

#: Bezout residuals above this (sup over the unit circle) are refused for explicit factors.
BEZOUT_TOLERANCE = 1e-8


@dataclass(frozen=True)
class CoprimeFactors:
    """Four stable, proper factors with ``N_l U_l + D_l V_l = 1``.

    Attributes
    ----------
    N_l, D_l : TransferFunction
        Left factors of the nominal model, ``P0 = D_l^{-1} N_l``.
    U_l, V_l : TransferFunction
        Left factors of the controller, ``C = V_l^{-1} U_l``.
    bezout_residual : float
        ``max |N_l U_l + D_l V_l - 1|`` over 1024 points of the unit circle.
    nominal_nonlinearity : (kind, parameter) or None
        A known static nonlinearity φ0 of a nonlinear nominal model
        ``P0 = (n/d) ∘ φ0``; then ``N_l = (n/f) ∘ φ0`` is nonlinear and its
        linearization ``ΔN_l = (n/f) φ0'(z)`` enters (5.5). The Bezout identity is that of
        the linear parts (the differential coprimeness of section 2 at the origin).
    controller_nonlinearity : (kind, parameter) or None
        The static nonlinearity φ_c of a nonlinear controller ``C = C_lin ∘ φ_c`` on the
        control error (:mod:`hansen_core.controller`); then ``U_l = (nc/g) ∘ φ_c`` is
        nonlinear (``V_l`` stays linear), α is computed from the data (section 4.2) and its
        linearization ``ΔU_l = (nc/g) φ_c'`` enters (5.6). ``U_l`` above is its linear part.
    """

    N_l: TransferFunction
    D_l: TransferFunction
    U_l: TransferFunction
    V_l: TransferFunction
    bezout_residual: float
    nominal_nonlinearity: tuple[str, Any] | None = None
    controller_nonlinearity: tuple[str, Any] | None = None

    @property
    def satisfies_bezout(self) -> bool:
        """Whether ``N_l U_l + D_l V_l = 1`` holds within :data:`BEZOUT_TOLERANCE`."""
        return self.bezout_residual <= BEZOUT_TOLERANCE

    def apply_N_l(self, u: np.ndarray) -> np.ndarray:
        """``N_l u``: the linear factor after φ0 when the nominal model is nonlinear."""
        if self.nominal_nonlinearity is None:
            return self.N_l.filter(u)
        return self.N_l.filter(static_nonlinearity(*self.nominal_nonlinearity, u)[0])

    def with_nominal_nonlinearity(self, kind: str, parameter: Any) -> "CoprimeFactors":
        """The same factors for ``P0 = (n/d) ∘ φ0`` with φ0 a static nonlinearity of
        :data:`~hansen_core.nonlinear.STATIC_NONLINEARITIES` (a dead-zone, a saturation) and
        its parameter (a number; a sequence for a kind with several)."""
        _validate.choice("nominal nonlinearity", kind, STATIC_NONLINEARITIES)
        par = NONLINEARITY[kind].check(parameter, "nominal nonlinearity parameter ")
        return replace(self, nominal_nonlinearity=(kind, float(par[0]) if par.size == 1 else tuple(par)))

    def with_controller_nonlinearity(self, kind: str, parameter: Any = ()) -> "CoprimeFactors":
        """The same factors for the controller ``C = C_lin ∘ φ_c``, with ``C_lin = V_l⁻¹ U_l``
        of these factors and φ_c a static nonlinearity on the control error (one of
        :data:`hansen_core.controller.CONTROLLER_NONLINEARITIES`; "none" for a linear
        controller): ``U_l = U_lin ∘ φ_c``."""
        return replace(self, controller_nonlinearity=controller_nonlinearity(kind, parameter))

    @property
    def control_law(self) -> Controller:
        """The whole controller ``C = V_l⁻¹ U_l``: its linear part and φ_c."""
        return Controller(self.controller, self.controller_nonlinearity)

    def apply_U_l(self, e: np.ndarray) -> np.ndarray:
        """``U_l e = U_lin φ_c(e)`` (``U_l e`` for a linear controller)."""
        if self.controller_nonlinearity is None:
            return self.U_l.filter(e)
        return self.U_l.filter(static_nonlinearity(*self.controller_nonlinearity, e)[0])

    @property
    def controller(self) -> TransferFunction:
        """``C = V_l^{-1} U_l``: the linear part ``C_lin`` when the controller is nonlinear
        (:attr:`control_law` is the whole controller)."""
        return TransferFunction(tuple(np.polymul(self.U_l.num, self.V_l.den)),
                                tuple(np.polymul(self.U_l.den, self.V_l.num)), "C")

    @property
    def nominal(self) -> TransferFunction:
        """``P0 = D_l^{-1} N_l``."""
        return TransferFunction(tuple(np.polymul(self.N_l.num, self.D_l.den)),
                                tuple(np.polymul(self.N_l.den, self.D_l.num)), "P0")

    def loop_polynomials(self) -> tuple[np.ndarray, np.ndarray, TransferFunction]:
        """``(c, d, X)`` for the loop ``V_l z = α − U_l y`` written as ``d z = X α − c y``.

        ``c/d = C`` (aligned, descending powers of z) and ``X`` is the FIR filter
        (in powers of z^-1) that multiplies α. When U_l and V_l share their
        denominator (the computed factors do) the common factor cancels.
        Kept in this form, with the controller's own poles inside the loop, the
        predictor stays well conditioned also for an integrating controller.
        """
        un, ud = np.asarray(self.U_l.num), np.asarray(self.U_l.den)
        vn, vd = np.asarray(self.V_l.num), np.asarray(self.V_l.den)
        if ud.size == vd.size and np.allclose(ud / ud[0], vd / vd[0], rtol=1e-13, atol=0):
            c, d, x = un / ud[0], vn / vd[0], vd / vd[0]
        else:
            c, d, x = np.polymul(un, vd), np.polymul(vn, ud), np.polymul(vd, ud)
        m = max(d.size, c.size, x.size)
        pad = lambda v: np.concatenate([np.zeros(m - v.size), v])  # noqa: E731
        d = pad(d)
        if d[0] == 0.0:
            raise HansenError("`V_l` must be biproper (its inverse appears in (5.4))")
        return pad(c), d, TransferFunction(tuple(pad(x)), tuple(np.eye(1, m)[0]), "X")

    def beta_polynomials(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(fy, fz, ff)`` with ``D_l = fy/ff`` and ``N_l = fz/ff``: one denominator, equal
        lengths, in powers of z^-1, so that ``β = D_l y − N_l z`` (4.2), (5.3) is the single
        recursion ``ff β = fy y − fz z``. The computed factors share ``f`` already;
        otherwise the denominator is the product of the two.
        """
        (dn, dd), (nn, nd) = self.D_l.aligned(), self.N_l.aligned()
        if dd.size == nd.size and np.allclose(dd / dd[0], nd / nd[0], rtol=1e-14, atol=0):
            # proportional denominators: each numerator over its own leading coefficient
            return dn / dd[0], nn / nd[0], dd / dd[0]
        dn, nn, dd = np.convolve(dn, nd), np.convolve(nn, dd), np.convolve(dd, nd)  # untrimmed
        return dn / dd[0], nn / dd[0], dd / dd[0]

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {k: getattr(self, k).to_dict() for k in ("N_l", "D_l", "U_l", "V_l")}
        if self.controller_nonlinearity is not None:
            kind, par = self.controller_nonlinearity
            out["controller_nonlinearity"] = {"kind": kind, "parameter": list(np.atleast_1d(par).tolist())}
        return out

    def describe(self) -> str:
        lines = [f"{k} = {getattr(self, k)}" for k in ("N_l", "D_l", "U_l", "V_l")]
        if self.controller_nonlinearity is not None:
            lines[2] += f" ∘ {self.control_law.describe_nonlinearity()}"
        return "\n".join(lines)


def _split_roots(roots: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Pick ``degree`` roots (conjugate pairs kept together, slowest first) for f.

    Returns the roots of ``f`` and the number of roots at z = 0 that had to be
    added because only complex pairs were left for an odd degree.
    """
    real = sorted((r.real for r in roots if abs(r.imag) <= 1e-10 * max(1.0, abs(r))),
                  key=lambda r: -abs(r))
    upper = sorted((r for r in roots if r.imag > 1e-10 * max(1.0, abs(r))), key=lambda r: -abs(r))
    n_pairs = min(len(upper), degree // 2)
    n_real = degree - 2 * n_pairs
    if n_real > len(real):  # only possible with odd degree and no real roots at all
        n_real = len(real)
    chosen = list(real[:n_real]) + [r for u in upper[:n_pairs] for r in (u, np.conj(u))]
    return np.array(chosen, dtype=complex), degree - len(chosen)


def coprime_factors(controller=PAPER_CONTROLLER, nominal=PAPER_NOMINAL) -> CoprimeFactors:
    """Left coprime factors from ``C = nc/dc`` and ``P0 = n/d``, by the rule below.

    The roots of ``χ = n·nc + d·dc`` are split into a monic ``f`` of degree
    ``deg d`` (the slowest roots, conjugate pairs together) and ``g = χ/f``;
    then ``N_l = n/f``, ``D_l = d/f``, ``U_l = nc/g``, ``V_l = dc/g`` and
    ``N_l U_l + D_l V_l = χ/(f g) = 1``. If only complex pairs are left for an odd
    ``deg d``, the missing root of ``f`` is put at ``z = 0`` and ``U_l``, ``V_l``
    get the matching factor ``z`` in their numerators, which keeps the identity.

    For the paper's ``C = 1`` and ``P0 = 0.6/(z + 0.1)`` this gives (6.7):
    ``D_l = (z+0.1)/(z+0.7)``, ``N_l = 0.6/(z+0.7)``, ``U_l = V_l = 1``.

    Raises
    ------
    StabilityError
        If C does not stabilize P0 (a root of χ on or outside the unit circle).
    """
    C = as_tf(controller, "C").renamed("C")
    P0 = as_tf(nominal, "P0").renamed("P0")
    chi = characteristic_polynomial(C, P0)
    roots_f, n_zero = _split_roots(require_stabilizing(C, P0, "P0"), P0.order)
    f_roots = np.real(np.poly(roots_f)) if roots_f.size else np.ones(1)
    g, rem = np.polydiv(chi, f_roots)
    if rem.size and np.max(np.abs(rem)) > 1e-9 * np.max(np.abs(chi)):
        raise HansenError("internal: the chosen roots do not divide the characteristic polynomial")
    shift = np.eye(1, n_zero + 1)[0]  # z^n_zero
    f = np.polymul(f_roots, shift)
    factors = CoprimeFactors(
        N_l=TransferFunction(P0.num, tuple(f), "N_l"),
        D_l=TransferFunction(P0.den, tuple(f), "D_l"),
        U_l=TransferFunction(tuple(np.polymul(C.num, shift)), tuple(g), "U_l"),
        V_l=TransferFunction(tuple(np.polymul(C.den, shift)), tuple(g), "V_l"),
        bezout_residual=0.0,
    )
    try:  # C and P0 rebuilt from the factors, as every user of them does
        with np.errstate(over="ignore", invalid="ignore"):
            factors.controller, factors.nominal  # noqa: B018 - computed for the check
    except HansenError:
        raise HansenError(f"C = {C} and P0 = {P0}: their coefficients are too large for the "
                          "factorisation (products of them overflow); rescale them") from None
    return _with_residual(factors)


def bezout_residual(N_l, D_l, U_l, V_l, n_points: int = 1024) -> float:
    """``max |N_l U_l + D_l V_l − 1|`` on the unit circle."""
    zz = np.exp(1j * np.linspace(0.0, np.pi, n_points))
    return float(np.max(np.abs(N_l(zz) * U_l(zz) + D_l(zz) * V_l(zz) - 1.0)))


def _with_residual(f: CoprimeFactors) -> CoprimeFactors:
    return CoprimeFactors(f.N_l, f.D_l, f.U_l, f.V_l, bezout_residual(f.N_l, f.D_l, f.U_l, f.V_l))


def explicit_factors(N_l, D_l, U_l, V_l, *, tolerance: float = BEZOUT_TOLERANCE) -> CoprimeFactors:
    """Check four factors given by the user and return them with their Bezout residual.

    Each must be proper and stable; ``D_l`` and ``V_l`` biproper (invertible);
    ``N_l U_l + D_l V_l = 1`` within ``tolerance`` on the unit circle; and the
    controller ``C = V_l^{-1} U_l`` must stabilize ``P0 = D_l^{-1} N_l``.
    """
    tfs = {}
    for name, value in (("N_l", N_l), ("D_l", D_l), ("U_l", U_l), ("V_l", V_l)):
        tf = as_tf(value, name).renamed(name)
        tf.require_stable("(a coprime factor is a stable operator)")
        tfs[name] = tf
    for name in ("D_l", "V_l"):
        if tfs[name].relative_degree != 0:
            raise HansenError(f"`{name}` must be biproper (of the form aI + S, Assumption 3.2), "
                              f"got {tfs[name]}")
    res = bezout_residual(tfs["N_l"], tfs["D_l"], tfs["U_l"], tfs["V_l"])
    if not res <= tolerance:
        raise HansenError(f"the factors do not satisfy the Bezout identity N_l U_l + D_l V_l = 1: "
                          f"residual {res:.3g} > {tolerance:g}")
    factors = CoprimeFactors(tfs["N_l"], tfs["D_l"], tfs["U_l"], tfs["V_l"], res)
    C, P0 = factors.controller, factors.nominal
    require_stabilizing(C, P0, "P0")
    return factors
