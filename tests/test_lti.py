"""Tests of hansen_core.lti: the transfer-function conventions of DESIGN.md."""

from __future__ import annotations

import numpy as np
import pytest

from hansen_core.errors import HansenError, StabilityError
from hansen_core.lti import ONE, TransferFunction, as_tf, poly_trim

G1 = TransferFunction((0.5,), (1.0, 0.2), "G1")          # 0.5/(z + 0.2), the paper's plant
G2 = TransferFunction((1.0, 0.1), (1.0, 0.7), "G2")      # (z + 0.1)/(z + 0.7), D_l of (6.7)
G3 = TransferFunction((0.1, 0.05), (1.0, -1.2, 0.5), "G3")  # a second-order, complex poles


def _recursion(x, a, b0, b1):
    """``y_t = −a y_{t−1} + b0 x_t + b1 x_{t−1}`` from rest: the difference equation of
    ``(b0 z + b1)/(z + a)`` in DESIGN.md's convention (descending powers of z)."""
    y = np.zeros_like(x)
    for t in range(x.size):
        y[t] = b0 * x[t] + (b1 * x[t - 1] - a * y[t - 1] if t else 0.0)
    return y


@pytest.mark.parametrize("tf, a, b0, b1", [
    (G1, 0.2, 0.0, 0.5),          # b/(z+a): y_t = −a y_{t−1} + b x_{t−1} (DESIGN.md)
    (G2, 0.7, 1.0, 0.1),          # biproper: y_t = −0.7 y_{t−1} + x_t + 0.1 x_{t−1}
], ids=["strictly-proper", "biproper"])
def test_filter_is_the_difference_equation_at_rest(rng, tf, a, b0, b1):
    x = rng.standard_normal(200)
    np.testing.assert_allclose(tf.filter(x), _recursion(x, a, b0, b1), rtol=1e-13, atol=1e-15)


def test_impulse_response_of_first_order_closed_form():
    # b/(z+a) = b z^-1 / (1 + a z^-1): h_0 = 0, h_k = b (−a)^(k−1) for k >= 1.
    k = np.arange(1, 30)
    expected = np.concatenate([[0.0], 0.5 * (-0.2) ** (k - 1)])
    np.testing.assert_allclose(G1.impulse(30), expected, rtol=1e-13, atol=1e-300)


def test_static_gain_filters_by_multiplication():
    np.testing.assert_allclose(TransferFunction((2.0,), (4.0,)).filter([1.0, -2.0, 3.0]),
                               [0.5, -1.0, 1.5], rtol=0, atol=0)


def test_filter_along_axis_equals_column_by_column(rng):
    x = rng.standard_normal((100, 3))
    out = G3.filter(x, axis=0)
    for j in range(3):
        np.testing.assert_allclose(out[:, j], G3.filter(x[:, j]), rtol=1e-14, atol=1e-15)


def test_leading_zeros_are_trimmed_and_structure_is_reported():
    tf = TransferFunction((0.0, 0.0, 0.6), (1.0, 0.7))
    assert tf.num == (0.6,) and tf.den == (1.0, 0.7)
    assert (tf.order, tf.relative_degree, tf.is_strictly_proper) == (1, 1, True)
    assert (G2.relative_degree, G2.is_strictly_proper) == (0, False)
    np.testing.assert_array_equal(poly_trim([0.0, 0.0]), [0.0])


@pytest.mark.parametrize("tf, expected", [
    (G1, 0.5 / 1.2),                  # b/(1 + a)
    (G2, 1.1 / 1.7),
    (G3, 0.15 / 0.3),
], ids=["G1", "G2", "G3"])
def test_dc_gain(tf, expected):
    assert tf.dc_gain() == pytest.approx(expected, rel=1e-14)


def _poly(roots) -> tuple[float, ...]:
    """Descending coefficients of ∏ (z − p) over ``roots``, multiplied out one factor at a
    time (c ← z·c − p·c); real because complex roots come in conjugate pairs."""
    c = np.array([1.0 + 0j])
    for p in roots:
        c = np.append(c, 0.0) - p * np.append(0.0, c)
    assert np.allclose(c.imag, 0.0, atol=1e-15)
    return tuple(float(x) for x in c.real)


def _schur_cohn_stable(den) -> bool:
    """The Schur–Cohn (Levinson step-down) test, which finds no roots: with ``a`` scaled to
    a_0 = 1, the reflection coefficient k = a_n must satisfy |k| < 1, and the next
    polynomial is ``(a − k·reversed(a)) / (1 − k²)`` without its last (zero) coefficient.
    All roots lie strictly inside the unit circle iff every step passes."""
    a = np.asarray(den, float) / den[0]
    while a.size > 1:
        k = a[-1]
        if abs(k) >= 1.0:
            return False
        a = ((a - k * a[::-1]) / (1.0 - k * k))[:-1]
    return True


def _radius_by_bisection(den) -> float:
    """The spectral radius without roots: ``q_k = den_k / c^k`` has the poles of ``den``
    divided by c, so the radius is the least c for which q passes the Schur–Cohn test;
    bisection from Cauchy's bound 1 + max|den_k / den_0|, down to adjacent floats."""
    den = np.asarray(den, float)
    powers = np.arange(den.size)
    lo, hi = 0.0, 1.0 + float(np.max(np.abs(den[1:] / den[0])))
    while lo < (mid := 0.5 * (lo + hi)) < hi:
        lo, hi = (lo, mid) if _schur_cohn_stable(den / mid ** powers) else (mid, hi)
    return hi


#: den = scale · ∏(z − p): the poles are known by construction, so the spectral radius is
#: max |p| and stability is max |p| < 1 (with a margin far from the 1e-9 of STABILITY_RADIUS).
POLE_CASES = {
    "real-inside": ([-0.2], 1.0),
    "real-0.999": ([0.999], 1.0),
    "real-on-circle": ([1.0], 1.0),
    "real-just-outside": ([-1.001], 1.0),
    "complex-inside": ([0.8 * np.exp(2.0j), 0.8 * np.exp(-2.0j)], 1.0),
    "complex-on-circle": ([1j, -1j], 1.0),
    "complex-just-outside": ([1.002 * np.exp(0.3j), 1.002 * np.exp(-0.3j)], 1.0),
    "third-order-inside": ([0.5, 0.9 * np.exp(2.5j), 0.9 * np.exp(-2.5j)], 1.0),
    "fourth-order-one-outside": ([-0.3, 0.4 * np.exp(1j), 0.4 * np.exp(-1j), 1.05], 1.0),
    "double-root": ([0.95, 0.95], 1.0),
    "non-monic": ([0.5, -0.6], 3.0),
}


@pytest.mark.parametrize("roots, scale", POLE_CASES.values(), ids=POLE_CASES.keys())
def test_stability_and_spectral_radius_of_poles_known_by_construction(roots, scale):
    den = tuple(scale * c for c in _poly(roots))
    radius = float(max(abs(p) for p in roots))
    tf = TransferFunction((1.0,), den)
    # A double root moves by ~sqrt(eps) under rounding of the coefficients (a root of
    # multiplicity m is perturbed by eps^(1/m)); simple roots by ~eps.
    rtol = 1e-7 if len(set(roots)) < len(roots) else 1e-12
    assert tf.spectral_radius() == pytest.approx(radius, rel=rtol)
    assert tf.is_stable is (radius < 1.0)
    assert _schur_cohn_stable(den) is (radius < 1.0)     # the construction and the test agree


def test_stability_and_spectral_radius_agree_with_the_schur_cohn_test(rng):
    # Random denominators of orders 1–5 with coefficients in ±1.5 (about half of them
    # unstable): is_stable is the root-free Schur–Cohn verdict, and the spectral radius is
    # the bisection radius of the same test (well-conditioned simple roots: rtol 1e-9).
    verdicts = []
    for _ in range(200):
        den = (1.0, *rng.uniform(-1.5, 1.5, rng.integers(1, 6)))
        tf = TransferFunction((1.0,), den)
        verdicts.append(_schur_cohn_stable(den))
        assert tf.is_stable is verdicts[-1], den
        assert tf.spectral_radius() == pytest.approx(_radius_by_bisection(den), rel=1e-9), den
    assert 0.2 < np.mean(verdicts) < 0.8                 # both verdicts were exercised


def test_require_stable_names_the_worst_pole():
    tf = TransferFunction((1.0,), (1.0, -1.5), "H")
    with pytest.raises(StabilityError, match=r"`H` must be stable.*pole at z = 1\.5"):
        tf.require_stable()
    assert G1.require_stable() is G1


@pytest.mark.parametrize("op, pointwise", [
    (lambda f, g: f * g, lambda f, g: f * g),
    (lambda f, g: f + g, lambda f, g: f + g),
    (lambda f, g: f - g, lambda f, g: f - g),
    (lambda f, g: -f, lambda f, g: -f),
], ids=["product", "sum", "difference", "negation"])
def test_algebra_agrees_with_pointwise_evaluation(op, pointwise):
    zz = np.exp(1j * np.linspace(0.1, 3.0, 17)) * 1.3
    np.testing.assert_allclose(op(G1, G3)(zz), pointwise(G1(zz), G3(zz)), rtol=1e-12)


def test_inverse_of_biproper_and_refusal_for_strictly_proper():
    zz = np.exp(1j * np.linspace(0.0, 3.0, 7))
    np.testing.assert_allclose(G2.inverse()(zz), 1.0 / G2(zz), rtol=1e-13)
    with pytest.raises(HansenError, match=r"`G1` must be biproper to be inverted"):
        G1.inverse()


@pytest.mark.parametrize("value, expected", [
    (0.5, ((0.5,), (1.0,))),
    (((0.6,), (1.0, 0.1)), ((0.6,), (1.0, 0.1))),
    (G1, (G1.num, G1.den)),
], ids=["number", "pair", "transfer-function"])
def test_as_tf_accepts(value, expected):
    tf = as_tf(value, "C")
    assert (tf.num, tf.den) == expected


@pytest.mark.parametrize("value", ["x", None, True, [1.0, 2.0]], ids=["str", "None", "bool", "list"])
def test_as_tf_refuses(value):
    with pytest.raises(HansenError,
                       match=r"`C` must be a transfer function, a number or a \(num, den\) pair"):
        as_tf(value, "C")


@pytest.mark.parametrize("num, den, match", [
    ((1.0, 2.0), (1.0,), r"`G` must be proper \(degree of numerator 1 <= degree of denominator 0\)"),
    ((1.0,), (0.0, 0.0), r"`G` denominator must not be zero"),
    ((), (1.0,), r"`G numerator` must have at least one coefficient"),
    ((np.nan,), (1.0,), r"`G numerator` must contain finite numbers"),
    ((1.0,), (1.0, np.inf), r"`G denominator` must contain finite numbers"),
    ("ab", (1.0,), r"`G numerator` must be a list of numbers"),
    (((1.0, 2.0), (3.0, 4.0)), (1.0,), r"`G numerator` must be a 1-D list of coefficients"),
], ids=["improper", "zero-den", "empty", "nan", "inf", "string", "2-d"])
def test_invalid_coefficients_refused(num, den, match):
    with pytest.raises(HansenError, match=match):
        TransferFunction(num, den)


def test_improper_message_prints_plain_numbers():
    with pytest.raises(HansenError) as info:
        TransferFunction((1.0, 2.0), (1.0,))
    assert "np.float64" not in str(info.value)
    assert "num=[1, 2], den=[1]" in str(info.value)


@pytest.mark.parametrize("tf, text", [
    (TransferFunction((0.6,), (1.0, 0.7)), "0.6 / (z + 0.7)"),
    (G2, "(z + 0.1) / (z + 0.7)"),
    (TransferFunction((0.1, 0.05), (1.0, -1.2, 0.5)), "(0.1*z + 0.05) / (z^2 - 1.2*z + 0.5)"),
    (ONE, "1"),
], ids=["N_l", "D_l", "second-order", "one"])
def test_str(tf, text):
    assert str(tf) == text
