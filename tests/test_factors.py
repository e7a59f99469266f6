"""Tests of hansen_core.factors: left coprime factors and the Bezout identity (6.5)-(6.7)."""

from __future__ import annotations

import numpy as np
import pytest

from hansen_core.errors import HansenError, StabilityError
from hansen_core.factors import characteristic_polynomial, coprime_factors, explicit_factors
from hansen_core.lti import TransferFunction as TF

PAPER_P0 = TF((0.6,), (1.0, 0.1), "P0")

# (C, P0) pairs; the comment gives χ = n·nc + d·dc and why the case is there.
PAIRS = {
    # χ = z + 0.4
    "static-gain": (TF((0.5,), (1.0,)), PAPER_P0),
    # χ = z² + 0.38z − 0.26, real roots 0.354, −0.734
    "first-order-C": (TF((0.8, -0.4), (1.0, -0.2)), PAPER_P0),
    # integrating C: χ = z² − 0.72z − 0.22, roots 0.951, −0.231
    "integrating-C": (TF((0.3, -0.2), (1.0, -1.0)), PAPER_P0),
    # second-order P0 with C = 1: χ = z² − 1.1z + 0.55, a complex pair (|z| = 0.742)
    "second-order-P0": (TF((1.0,), (1.0,)), TF((0.1, 0.05), (1.0, -1.2, 0.5))),
    # second-order P0 and first-order C: degree-3 χ split into f (deg 2) and g (deg 1)
    "second-order-P0-first-order-C": (TF((0.8, -0.4), (1.0, -0.2)), TF((0.1, 0.05), (1.0, -1.2, 0.5))),
    # χ = z² − 0.1z + 0.25: only a complex pair while deg P0 = 1 is odd, so f = z (padding)
    "complex-only-odd-degree": (TF((0.5, 0.5), (1.0, -0.5)), PAPER_P0),
    # χ = (z + 0.5)²: a double root, numerically a near-real "pair"
    "double-root": (TF((1.5, 0.25 / 0.6), (1.0, 0.0)), PAPER_P0),
    # an unstable nominal model stabilized by C = 1: χ = z − 0.6
    "unstable-P0": (TF((1.0,), (1.0,)), TF((0.6,), (1.0, -1.2))),
}

# Open-loop unstable nominal models that C stabilises (issue 13): the Hansen scheme needs
# C to stabilise P0, not P0 to be stable. The comment gives χ and its roots.
UNSTABLE_PAIRS = {
    # the servo lesson: an integrator under proportional control, χ = z − 0.68
    "integrator-P": (TF((0.8,), (1.0,)), TF((0.4,), (1.0, -1.0))),
    # integrator under PI control, χ = z² − 1.68z + 0.76: a complex pair (|z| = 0.872) for
    # deg P0 = 1, so f = z (the padding rule) and D_l = (z − 1)/z
    "integrator-PI-complex": (TF((0.8, -0.6), (1.0, -1.0)), TF((0.4,), (1.0, -1.0))),
    # integrator under PI control, χ = z² − 1.1z + 0.3 = (z − 0.5)(z − 0.6)
    "integrator-PI-real": (TF((2.25, -1.75), (1.0, -1.0)), TF((0.4,), (1.0, -1.0))),
    # a pole at z = 1.2 and a first-order C: χ = z² − 0.92z, roots 0.92 and 0
    "unstable-pole-first-order-C": (TF((0.8, -0.4), (1.0, -0.2)), TF((0.6,), (1.0, -1.2))),
    # a fast unstable pole, z = 3, under C = 1.3: χ = z − 0.4
    "fast-unstable-pole": (TF((1.3,), (1.0,)), TF((2.0,), (1.0, -3.0))),
    # a complex pair outside the unit circle (|z| = 1.14) under C = 1: χ = (z − 0.2)(z − 0.3)
    "unstable-complex-pair": (TF((1.0,), (1.0,)), TF((1.7, -1.24), (1.0, -2.2, 1.3))),
    # an integrator and a pole at z = 1.5 under C = 1: χ = (z − 0.4)(z − 0.5)
    "integrator-and-unstable-pole": (TF((1.0,), (1.0,)), TF((1.6, -1.3), (1.0, -2.5, 1.5))),
}


def _poly_identity_residual(f) -> float:
    """max |coefficients of num(N_l U_l + D_l V_l) − den(...)| / max |den|, from the raw
    polynomials (independent of the library's transfer-function algebra)."""
    N, D, U, V = (np.asarray(getattr(f, k).num) for k in ("N_l", "D_l", "U_l", "V_l"))
    dN, dD, dU, dV = (np.asarray(getattr(f, k).den) for k in ("N_l", "D_l", "U_l", "V_l"))
    mul = lambda *ps: np.convolve(np.convolve(ps[0], ps[1]), np.convolve(ps[2], ps[3]))  # noqa: E731
    num = np.polyadd(mul(N, U, dD, dV), mul(D, V, dN, dU))
    den = mul(dN, dU, dD, dV)
    return float(np.max(np.abs(np.polysub(num, den))) / np.max(np.abs(den)))


def _same_rational(tf1: TF, tf2: TF) -> float:
    """Coefficient residual of num1·den2 − num2·den1 (zero iff the two are equal)."""
    return float(np.max(np.abs(np.polysub(np.polymul(tf1.num, tf2.den), np.polymul(tf2.num, tf1.den)))))


def test_paper_defaults_give_6_7_exactly():
    # (6.7): D_l = (z + 0.1)/(z + 0.7), N_l = 0.6/(z + 0.7); (6.5): U_l = V_l = 1.
    f = coprime_factors()
    assert (f.N_l.num, f.N_l.den) == ((0.6,), (1.0, 0.7))
    assert (f.D_l.num, f.D_l.den) == ((1.0, 0.1), (1.0, 0.7))
    assert (f.U_l.num, f.U_l.den) == ((1.0,), (1.0,))
    assert (f.V_l.num, f.V_l.den) == ((1.0,), (1.0,))
    assert f.bezout_residual <= 1e-15


def test_characteristic_polynomial_of_the_paper_loop():
    # χ = 0.6·1 + (z + 0.1)·1 = z + 0.7
    np.testing.assert_allclose(characteristic_polynomial(TF((1.0,), (1.0,)), PAPER_P0), [1.0, 0.7],
                               rtol=0, atol=1e-15)


@pytest.mark.parametrize("C, P0", [*PAIRS.values(), *UNSTABLE_PAIRS.values()],
                         ids=[*PAIRS, *UNSTABLE_PAIRS])
def test_bezout_identity_and_factorization(C, P0):
    f = coprime_factors(C, P0)
    assert f.bezout_residual <= 1e-12                    # sup over the unit circle
    assert _poly_identity_residual(f) <= 1e-12           # N_l U_l + D_l V_l = 1 as polynomials
    zz = np.exp(1j * np.linspace(0.01, np.pi, 257))  # avoids the integrator's pole at z = 1
    np.testing.assert_allclose(f.N_l(zz) * f.U_l(zz) + f.D_l(zz) * f.V_l(zz), 1.0, rtol=0, atol=1e-12)
    # C = V_l^{-1} U_l and P0 = D_l^{-1} N_l, as rational functions and pointwise
    assert _same_rational(f.controller, C) <= 1e-12
    assert _same_rational(f.nominal, P0) <= 1e-12
    np.testing.assert_allclose(f.U_l(zz) / f.V_l(zz), C(zz), rtol=1e-12)
    np.testing.assert_allclose(f.N_l(zz) / f.D_l(zz), P0(zz), rtol=1e-12)
    # the factors are stable and proper; D_l, V_l biproper (invertible), N_l strictly proper
    for name in ("N_l", "D_l", "U_l", "V_l"):
        assert getattr(f, name).is_stable, name
    assert f.D_l.relative_degree == 0 and f.V_l.relative_degree == 0
    assert f.N_l.is_strictly_proper
    # the rule of DESIGN.md: N_l, D_l share a monic f of degree deg P0; U_l, V_l share g
    assert f.N_l.den == f.D_l.den and f.U_l.den == f.V_l.den
    assert len(f.N_l.den) - 1 == P0.order and f.N_l.den[0] == 1.0


@pytest.mark.parametrize("C, P0", UNSTABLE_PAIRS.values(), ids=UNSTABLE_PAIRS.keys())
def test_an_unstable_nominal_model_puts_its_unstable_poles_into_the_zeros_of_D_l(C, P0):
    # P0 = D_l⁻¹ N_l with D_l = d/f: the zeros of D_l are the poles of P0, on or outside the
    # unit circle here, while D_l itself (its poles, the roots of f) stays stable.
    f = coprime_factors(C, P0)
    assert np.max(np.abs(P0.poles())) >= 1.0                 # the case is open-loop unstable
    zeros, poles = np.sort_complex(f.D_l.zeros()), np.sort_complex(P0.poles())
    np.testing.assert_allclose(zeros, poles, rtol=1e-12, atol=1e-12)
    assert f.D_l.is_stable and f.D_l.spectral_radius() < 1.0
    # f·g = χ (times z^k when f had to be padded with roots at z = 0): the denominators of
    # the factors are the closed-loop poles, all inside the unit circle
    chi, fg = characteristic_polynomial(C, P0), np.polymul(f.D_l.den, f.V_l.den)
    np.testing.assert_allclose(fg, np.concatenate([chi, np.zeros(fg.size - chi.size)]),
                               rtol=0, atol=1e-12)


def test_the_servo_lessons_factors_in_closed_form():
    # C = 0.8, P0 = 0.4/(z − 1): χ = z − 0.68, so D_l = (z − 1)/(z − 0.68), N_l = 0.4/(z − 0.68),
    # U_l = 0.8, V_l = 1; Bezout: (0.32 + z − 1)/(z − 0.68) = 1.
    f = coprime_factors(*UNSTABLE_PAIRS["integrator-P"])
    np.testing.assert_allclose(f.D_l.num, [1.0, -1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f.D_l.den, [1.0, -0.68], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f.N_l.num, [0.4], rtol=0, atol=1e-15)
    assert (f.U_l.num, f.U_l.den, f.V_l.num, f.V_l.den) == ((0.8,), (1.0,), (1.0,), (1.0,))
    assert f.bezout_residual <= 1e-15


def test_complex_roots_with_odd_degree_put_the_missing_root_of_f_at_zero():
    f = coprime_factors(*PAIRS["complex-only-odd-degree"])
    assert f.N_l.den == (1.0, 0.0)                       # f = z
    np.testing.assert_allclose(f.V_l.den, [1.0, -0.1, 0.25], rtol=0, atol=1e-15)  # g = χ


@pytest.mark.parametrize("C, P0, match", [
    (TF((2.0,), (1.0,)), PAPER_P0, r"does not stabilize P0.*\|z\| = 1\.3 >= 1"),
    (TF((-3.0,), (1.0,)), TF((0.5,), (1.0, 0.2)), r"does not stabilize P0.*z = 1\.3 \(\|z\| = 1\.3 >= 1\)"),
    (TF((1.0,), (1.0,)), TF((0.6,), (1.0, -2.0)), r"does not stabilize P0.*\|z\| = 1\.4 >= 1"),
    # χ = z² + 0.9z − 1.6, roots 0.89 and −1.79
    (TF((3.0, -2.5), (1.0, -1.0)), PAPER_P0, r"does not stabilize P0.*\|z\| = 1\.79"),
], ids=["gain-2", "negative-gain", "unstable-P0", "aggressive-integrator"])
def test_unstabilizing_controller_is_refused(C, P0, match):
    chi = characteristic_polynomial(C, P0)
    if np.max(np.abs(np.roots(chi))) < 1:
        pytest.fail(f"test case is stabilizing: χ = {chi}")
    with pytest.raises(StabilityError, match=match):
        coprime_factors(C, P0)


def test_ill_posed_loop_is_refused():
    # C·P0 = −1 at z = ∞ (both biproper): χ drops a degree, the loop has no solution
    with pytest.raises(HansenError, match=r"not well posed"):
        coprime_factors(TF((-1.0, 0.0), (1.0, 0.5)), TF((1.0, 0.1), (1.0, 0.7)))


PAPER_FACTORS = dict(N_l=TF((0.6,), (1.0, 0.7)), D_l=TF((1.0, 0.1), (1.0, 0.7)), U_l=1.0, V_l=1.0)


def test_explicit_factors_accept_6_7():
    f = explicit_factors(**PAPER_FACTORS)
    assert f.bezout_residual <= 1e-15
    assert _same_rational(f.nominal, PAPER_P0) <= 1e-15
    assert _same_rational(f.controller, TF((1.0,), (1.0,))) <= 1e-15


def test_explicit_factors_accept_factors_scaled_by_a_unit():
    # (N_l Q, D_l Q, U_l Q⁻¹, V_l Q⁻¹) with the unit Q = (z + 0.5)/(z + 0.2) still satisfies
    # Bezout; U_l and V_l then have different denominators from N_l and D_l.
    Q = TF((1.0, 0.5), (1.0, 0.2))
    base = coprime_factors(*PAIRS["first-order-C"])
    f = explicit_factors(base.N_l * Q, base.D_l * Q, base.U_l * Q.inverse(), base.V_l * Q.inverse())
    assert f.bezout_residual <= 1e-12


@pytest.mark.parametrize("case", ["shared", "proportional", "own"],
                         ids=["shared-denominator", "proportional-denominators", "own-denominators"])
def test_beta_polynomials_are_D_l_and_N_l_over_one_denominator(case):
    f = coprime_factors(*PAIRS["first-order-C"])
    if case == "proportional":  # D_l = (0.5z + 0.05)/(0.5z + 0.35): the same f up to a scale
        f = explicit_factors(TF((0.6,), (1.0, 0.7)), TF((0.5, 0.05), (0.5, 0.35)), 1.0, 1.0)
    if case == "own":  # N_l over (z + 0.5) f: the product of both denominators is needed
        f = explicit_factors(f.N_l * TF((1.0, 0.5), (1.0, 0.5)), f.D_l, f.U_l, f.V_l)
    fy, fz, ff = f.beta_polynomials()
    assert fy.size == fz.size == ff.size == (4 if case == "own" else 2) and ff[0] == 1.0
    assert TF(tuple(fy), tuple(ff)).same_response(f.D_l, rtol=1e-13)
    assert TF(tuple(fz), tuple(ff)).same_response(f.N_l, rtol=1e-13)


@pytest.mark.parametrize("change, error, match", [
    (dict(N_l=TF((0.6,), (1.0, 1.5))), StabilityError, r"`N_l` must be stable.*z = -1\.5"),
    (dict(U_l=TF((1.0,), (1.0, -1.0))), StabilityError, r"`U_l` must be stable"),
    (dict(D_l=TF((1.0,), (1.0, 0.7))), HansenError, r"`D_l` must be biproper"),
    (dict(V_l=TF((1.0,), (1.0, 0.0))), HansenError, r"`V_l` must be biproper"),
    (dict(D_l=TF((1.0, 0.2), (1.0, 0.7))), HansenError,
     r"do not satisfy the Bezout identity N_l U_l \+ D_l V_l = 1: residual"),
    (dict(U_l=1.0001), HansenError, r"do not satisfy the Bezout identity"),
    (dict(N_l="x"), HansenError, r"`N_l` must be a transfer function"),
], ids=["unstable-N_l", "unstable-U_l", "D_l-not-biproper", "V_l-not-biproper", "bezout-D_l",
        "bezout-slightly-off", "not-a-tf"])
def test_explicit_factors_refuse(change, error, match):
    with pytest.raises(error, match=match):
        explicit_factors(**{**PAPER_FACTORS, **change})


def test_explicit_factors_tolerance_is_respected():
    # residual max|0.6·1e-6/(z + 0.7)| = 2e-6 on the unit circle (at z = −1)
    f = explicit_factors(**{**PAPER_FACTORS, "U_l": 1.000001}, tolerance=1e-5)
    assert f.bezout_residual == pytest.approx(0.6e-6 / 0.3, rel=1e-6)
