"""Property-based tests of hansen_core (issue 7, "Property-based tests").

Five properties, each checked on random inputs drawn by hypothesis:

1. **Valid settings never raise and give finite results** — random experiments
   (first-order backlash plants stabilized by C = 1) simulate to finite signals;
   random stabilizing (C, P0) pairs give coprime factors with a Bezout residual
   below 1e-9; Gauss–Newton from a random θ0 inside the model set returns a finite
   θ and V_N, a status of :data:`STATUS_MESSAGES` and a history whose cost never rises.
2. **Invalid inputs raise** :class:`~hansen_core.errors.HansenError` (a
   ``ValueError``) and nothing else, with a message naming the parameter.
3. **Random CSV contents are read or refused cleanly** by
   :func:`~hansen_core.io.read_data_csv`: the result is a valid DataSet or a
   :class:`~hansen_core.errors.DataError`, never another exception or a NaN.
4. **Backlash invariants** (6.2)-(6.3): the output stays within w/2 of the input once
   moved, holds while stuck, follows the input's direction, equals the input for
   w = 0, and a run in two chunks equals the whole run.
5. **The exact gradient ψ equals central finite differences of β(θ)** (5.3)-(5.6)
   at random θ, wherever the perturbations switch no nonlinearity mode.

Budget
------
Every test uses one of the module-level :class:`hypothesis.settings` below (nothing is
registered globally, so other test files keep hypothesis' defaults):

* ``CHEAP`` — ``max_examples=100`` for the CSV reader and the backlash, and 40 per
  family (11 families, 440 cases) for the invalid-input property;
* ``MODERATE`` — ``max_examples=80`` for simulation and coprime factors;
* ``EXPENSIVE`` — ``max_examples=60`` for identification and finite differences;
* ``EXPLICIT_ONLY`` — only the ``@example`` of a regression test (a bug these
  properties found, since fixed).

All use ``derandomize=True`` (the same examples on every run, so CI is deterministic),
``database=None`` (no example database is kept) and ``deadline=None`` (the first
example of a session may include numba loading its cached kernel; the file's time is
bounded by the example counts instead). The file takes about 15 s on two cores, half
of it importing numba and pandas (``python -m pytest -q tests/test_properties.py
-p no:cacheprovider``); searches with 10-20× these budgets found nothing beyond the
regression examples at the end.

The failing examples these properties found are kept as regression tests that run
only that example (section "Regression tests" at the end).
"""

from __future__ import annotations

import io
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, event, example, given, settings
from hypothesis import strategies as st

from hansen_core.errors import DataError, HansenError, StabilityError
from hansen_core.experiment import DataSet, ExperimentSettings, simulate
from hansen_core.factors import (PAPER_CONTROLLER, PAPER_NOMINAL, characteristic_polynomial,
                                 coprime_factors)
from hansen_core.identify import (STATUS_MESSAGES, DirectProblem, HansenProblem, gauss_newton,
                                  identify)
from hansen_core.io import read_data_csv
from hansen_core.lti import STABILITY_RADIUS, TransferFunction as TF
from hansen_core.model import ModelStructure, Plant
from hansen_core.nonlinear import backlash
from hansen_core.youla import HansenPredictor, alpha_beta

# --- budgets -----------------------------------------------------------------------------

_COMMON = dict(derandomize=True, database=None, deadline=None, print_blob=False,
               suppress_health_check=[HealthCheck.too_slow])
CHEAP = settings(max_examples=100, **_COMMON)
MODERATE = settings(max_examples=80, **_COMMON)
EXPENSIVE = settings(max_examples=60, **_COMMON)
EXPLICIT_ONLY = settings(max_examples=1, phases=[Phase.explicit], **_COMMON)

SUCCESS_STATUSES = {"converged"}


# --- shared helpers ------------------------------------------------------------------------

def _spectral_radius(poly) -> float:
    """Largest root magnitude of a polynomial in descending powers (0 for a constant)."""
    poly = np.trim_zeros(np.asarray(poly, dtype=float), "f")
    return float(np.max(np.abs(np.roots(poly)))) if poly.size > 1 else 0.0


def _stabilizes(controller: TF, plant: TF, radius: float = STABILITY_RADIUS) -> bool:
    """C stabilizes P: the characteristic polynomial n·nc + d·dc keeps the full degree
    (well posed) and its roots are inside ``radius``."""
    chi = characteristic_polynomial(controller, plant)
    if chi.size - 1 != controller.order + plant.order:
        return False
    return _spectral_radius(chi) < radius


def _first_order(a: float, b: float) -> TF:
    return TF((b,), (1.0, a), "P")


@lru_cache(maxsize=None)
def _paper_problem(n: int = 200) -> HansenProblem:
    """A small noisy experiment with the paper's plant and factors (6.7), built once."""
    return HansenProblem(simulate(ExperimentSettings(n=n, sigma2=1e-5, seed=11)), coprime_factors())


finite = st.floats(allow_nan=False, allow_infinity=False)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
negative = st.floats(max_value=-5e-324, allow_infinity=False)  # excludes -0.0, which is >= 0
signs = st.sampled_from([1.0, -1.0])
_SIGNALS = ("r1", "r2", "u", "y")


def _not_a_float(text: str | bytes) -> bool:
    """True unless float() parses it (numpy accepts numeric str and bytes as numbers)."""
    try:
        float(text)
    except ValueError:
        return True
    return False


non_numeric_text = st.text(max_size=8).filter(_not_a_float)


# --- 1. valid settings never raise and give finite results --------------------------------

@st.composite
def plant_gain(draw) -> float:
    """b in [0.1, 2] or [-2, -0.1]."""
    return draw(signs) * draw(st.floats(0.1, 2.0))


@st.composite
def stable_first_order(draw) -> tuple[float, float]:
    """``(a, b)`` with a in (-0.9, 0.9), b in ±[0.1, 2] and b/(z + a) stabilized by C = 1.

    b is drawn from the part of its range where the closed-loop pole −(a + b) is inside
    the unit circle (rejecting the rest would waste most draws); the roots of the
    factors' characteristic polynomial are the check that is assumed.
    """
    a = draw(st.floats(-0.9, 0.9, exclude_min=True, exclude_max=True))
    if draw(signs) > 0:
        b = draw(st.floats(0.1, min(2.0, 1.0 - a), exclude_max=True))
    else:
        b = -draw(st.floats(0.1, min(2.0, 1.0 + a), exclude_max=True))
    assume(_stabilizes(PAPER_CONTROLLER, _first_order(a, b)))
    return a, b


@st.composite
def valid_settings(draw, n=st.integers(10, 600)) -> ExperimentSettings:
    """Settings of issue 7: plant a in (-0.9, 0.9), b in ±[0.1, 2], w in [0, 0.3];
    σ² in [0, 1e-3], N in [10, 600], r_std in (0.01, 1], r_pole in [0, 0.95), any seed;
    C = 1 must stabilize the plant's linear part (checked on χ's roots, then assumed)."""
    a, b = draw(stable_first_order())
    return ExperimentSettings(
        plant=Plant.first_order(a, b, draw(st.floats(0.0, 0.3))),
        sigma2=draw(st.floats(0.0, 1e-3)),
        n=draw(n),
        seed=draw(st.integers(min_value=0)),
        r_std=draw(st.floats(0.01, 1.0, exclude_min=True)),
        r_pole=draw(st.floats(0.0, 0.95, exclude_max=True)),
    )


@MODERATE
@given(s=valid_settings())
def test_valid_settings_simulate_to_finite_signals(s):
    d = simulate(s)
    for name in ("r1", "r2", "u", "y", "r", "e", "v", "p"):
        arr = getattr(d, name)
        assert arr.shape == (s.n,), name
        assert np.all(np.isfinite(arr)), name
    assert set(np.unique(d.mode)) <= {-1, 0, 1}
    if s.sigma2 == 0.0:
        assert not np.any(d.v)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        snr = d.snr_db
    assert not math.isnan(snr)


@st.composite
def controllers(draw) -> TF:
    """C of order 0 or 1, biproper or strictly proper, any pole (integrators included)."""
    order = draw(st.integers(0, 1))
    den = (1.0,) + tuple(draw(st.floats(-1.5, 1.5)) for _ in range(order))
    n_num = draw(st.integers(1, order + 1)) if order else 1
    num = tuple(draw(st.floats(-3.0, 3.0)) for _ in range(n_num))
    return TF(num, den, "C")


@st.composite
def nominal_models(draw) -> TF:
    """P0 of order 1 or 2, proper, any (also unstable) poles."""
    order = draw(st.integers(1, 2))
    den = (1.0,) + tuple(draw(st.floats(-1.5, 1.5)) for _ in range(order))
    n_num = draw(st.integers(1, order + 1))
    num = tuple(draw(st.floats(-3.0, 3.0)) for _ in range(n_num))
    return TF(num, den, "P0")


def _same_ratio(num1, den1, num2, den2, rtol=1e-9) -> bool:
    """num1/den1 == num2/den2 as rational functions (cross-multiplied polynomials)."""
    left, right = np.polymul(num1, den2), np.polymul(num2, den1)
    m = max(left.size, right.size)
    left = np.concatenate([np.zeros(m - left.size), left])
    right = np.concatenate([np.zeros(m - right.size), right])
    scale = max(np.max(np.abs(left)), np.max(np.abs(right)), 1e-300)
    return bool(np.max(np.abs(left - right)) <= rtol * scale)


@MODERATE
@given(C=controllers(), P0=nominal_models())
def test_coprime_factors_of_stabilizing_pairs_satisfy_bezout(C, P0):
    # Every stabilizing pair, up to the library's own radius 1 − 1e-9: a 3000-example
    # search saw residuals of at most 1.1e-11 (at a closed-loop pole of radius 0.99999).
    assume(_stabilizes(C, P0))
    f = coprime_factors(C, P0)
    assert f.bezout_residual < 1e-9
    for factor in (f.N_l, f.D_l, f.U_l, f.V_l):
        assert factor.is_stable, factor
    assert f.D_l.relative_degree == 0 and f.V_l.relative_degree == 0
    assert _same_ratio(f.controller.num, f.controller.den, C.num, C.den)
    assert _same_ratio(f.nominal.num, f.nominal.den, P0.num, P0.den)


@st.composite
def identification_cases(draw):
    """Data from random valid settings (N <= 300), factors from C = 1 and a random first-order
    P0 it stabilizes, a random θ0 in the model set (|â| < 1, ŵ >= 0, C = 1 stabilizing
    b̂/(z + â)) and random options: method, gradient, iterations, step, a stable data
    filter L, parameters held fixed."""
    s = draw(valid_settings(n=st.integers(10, 300)))
    p0 = _first_order(*draw(stable_first_order())).renamed("P0")
    theta0 = draw(stable_first_order()) + (draw(st.floats(0.0, 0.3)),)
    options = dict(
        method=draw(st.sampled_from(["hansen", "direct"])),
        gradient=draw(st.sampled_from(["exact", "paper"])),
        iterations=draw(st.integers(1, 30)),
        step=draw(st.floats(0.0, 1.0, exclude_min=True)),
        data_filter=draw(st.one_of(st.none(), st.floats(-0.9, 0.9).map(
            lambda pole: ((1.0 - abs(pole),), (1.0, -pole))))),
        fixed=tuple(draw(st.lists(st.sampled_from(["a", "b", "w"]), unique=True, max_size=2))),
    )
    return s, p0, theta0, options


def _identify_and_check(case) -> None:
    """The property of identify(): finite θ and V_N, a documented status, a history whose
    cost never rises, fixed parameters held, and V_N equal to (5.7) at the returned θ."""
    s, p0, theta0, options = case
    data = simulate(s)
    factors = coprime_factors(PAPER_CONTROLLER, p0)
    result = identify(data, factors, theta0=theta0, **options)
    event(f"status: {result.status}")
    assert np.all(np.isfinite(result.theta)) and result.theta.shape == (3,)
    assert math.isfinite(result.cost) and result.cost >= 0.0
    assert result.status in STATUS_MESSAGES
    assert result.message.startswith(STATUS_MESSAGES[result.status])
    assert result.success == (result.status in SUCCESS_STATUSES)
    assert result.n_iter == len(result.history) - 1 <= options["iterations"]
    costs = [r.cost for r in result.history]
    assert all(math.isfinite(c) for c in costs)
    assert all(later <= earlier for earlier, later in zip(costs, costs[1:]))  # never rises
    assert result.history[-1].cost == result.cost
    np.testing.assert_array_equal(result.history[-1].theta, result.theta)
    assert ModelStructure().infeasibility(result.theta) is None  # still in the model set
    held = [i for i, name in enumerate(result.param_names) if name in options["fixed"]]
    np.testing.assert_array_equal(result.theta[held], np.asarray(theta0)[held])
    # V_N of the returned θ, recomputed; in particular "zero_cost" means ε = 0.
    kw = dict(gradient=options["gradient"], data_filter=options["data_filter"])
    problem = (HansenProblem(data, factors, **kw) if options["method"] == "hansen"
               else DirectProblem(data, **kw))
    eps = problem.residual(result.theta, jacobian=False).eps
    assert (result.cost == 0.0) == (not np.any(eps))
    assert math.isclose(result.cost, 0.5 * float(np.mean(eps ** 2)), rel_tol=1e-9)
    json.dumps(result.to_json_dict(), allow_nan=False)  # the CLI's output is strict JSON


@EXPENSIVE
@given(case=identification_cases())
def test_identification_from_valid_start_is_finite_with_a_status(case):
    _identify_and_check(case)


# --- 2. invalid inputs raise HansenError ----------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One invalid call: ``call(**kwargs)`` must raise HansenError matching ``match``."""

    call: Callable[..., Any]
    kwargs: dict = field(default_factory=dict)
    match: str = ""

    def __repr__(self) -> str:  # what hypothesis prints for a falsifying example
        args = ", ".join(f"{k}={v!r}" for k, v in self.kwargs.items())
        return f"{self.call.__name__}({args})  # expects /{self.match}/"


def _assert_refused(case: Case) -> None:
    """The property: HansenError (any other exception propagates and fails the test)."""
    with pytest.raises(HansenError, match=case.match):
        case.call(**case.kwargs)


def _gauss_newton(**kwargs):
    """Gauss–Newton on the small paper problem; the default θ0 is the paper's (6.12)."""
    kwargs.setdefault("theta0", (0.1, 0.4, 0.0))
    return gauss_newton(_paper_problem(), **kwargs)


def _plant(**kwargs):
    """A first-order backlash plant from keyword parameters a, b, w."""
    p = dict(a=0.2, b=0.5, w=0.1) | kwargs
    return Plant.first_order(p["a"], p["b"], p["w"])


def _settings_with_plant(**kwargs):
    return ExperimentSettings(plant=_plant(**kwargs))


def _dataset(n=12, **signals):
    """DataSet whose unnamed signals are n zeros."""
    base = {k: np.zeros(n) for k in _SIGNALS}
    return DataSet(**(base | signals))


def _with_bad_sample(name, value, at, n=12):
    arr = np.zeros(n)
    arr[at % n] = value
    return _dataset(n, **{name: arr})


def _coefficient_pair(role, part, value):
    """ExperimentSettings with controller or noise ``(num, den)`` where ``part`` is ``value``."""
    num, den = ((0.5,), (1.0, 0.2)) if role == "noise" else ((1.0,), (1.0,))
    pair = (value, den) if part == "num" else (num, value)
    return ExperimentSettings(**{"controller" if role == "controller" else "noise": pair})


_ROLE_NAME = {"controller": "C", "noise": "H"}
_SETTINGS_REALS = ("sigma2", "r_std", "r_pole", "r1_share")


@st.composite
def non_finite_cases(draw) -> Case:
    """NaN or ±inf in any real parameter, coefficient, θ entry or signal sample."""
    bad = draw(non_finite)
    target = draw(st.sampled_from(
        ["settings", "plant", "coefficient", "theta0", "dataset", "backlash", "gauss_newton"]))
    if target == "settings":
        name = draw(st.sampled_from(_SETTINGS_REALS))
        return Case(ExperimentSettings, {name: bad}, f"`{name}` must be finite")
    if target == "plant":
        name = draw(st.sampled_from(["a", "b", "w"]))
        return Case(_settings_with_plant, {name: bad}, rf"`plant\.{name}` must be finite")
    if target == "coefficient":
        role, part = draw(st.sampled_from(sorted(_ROLE_NAME))), draw(st.sampled_from(["num", "den"]))
        value = draw(st.lists(finite, min_size=1, max_size=3))
        value.insert(draw(st.integers(0, len(value))), bad)
        part_name = "numerator" if part == "num" else "denominator"
        return Case(_coefficient_pair, dict(role=role, part=part, value=tuple(value)),
                    f"`{_ROLE_NAME[role]} {part_name}` must contain finite numbers")
    if target == "theta0":
        i = draw(st.integers(0, 2))
        theta0 = [0.1, 0.4, 0.0]
        theta0[i] = bad
        return Case(_gauss_newton, dict(theta0=theta0), rf"`theta0\.{'abw'[i]}` must be finite")
    if target == "dataset":
        name = draw(st.sampled_from(_SIGNALS))
        return Case(_with_bad_sample, dict(name=name, value=bad, at=draw(st.integers(0, 11))),
                    f"`{name}` must be finite")
    if target == "backlash":
        name = draw(st.sampled_from(["q", "w", "s0"]))
        kwargs = dict(q=[0.0, 1.0, -1.0], w=0.1, s0=None) | (
            {"q": [0.0, bad, 1.0]} if name == "q" else {name: bad})
        return Case(backlash, kwargs, f"`{name}` must be finite")
    name = draw(st.sampled_from(["step", "tol", "ftol"]))
    return Case(_gauss_newton, {name: bad}, f"`{name}` must be")


@st.composite
def negative_cases(draw) -> Case:
    """σ² < 0 or w < 0 (plant, θ0, backlash)."""
    value = draw(negative)
    target = draw(st.sampled_from(["sigma2", "plant", "theta0", "backlash"]))
    if target == "sigma2":
        return Case(ExperimentSettings, dict(sigma2=value), "`sigma2` must be >= 0")
    if target == "plant":
        return Case(_settings_with_plant, dict(w=value), r"`plant\.w` must be >= 0")
    if target == "theta0":
        return Case(_gauss_newton, dict(theta0=(0.1, 0.4, value)), r"`theta0\.w` must be >= 0")
    return Case(backlash, dict(q=[0.0, 1.0], w=value), "`w` must be >= 0")


_not_integral = st.one_of(
    st.floats().filter(lambda x: not (math.isfinite(x) and x.is_integer())),
    st.booleans(), st.none(), non_numeric_text, st.complex_numbers(allow_nan=False),
    st.just(np.bool_(True)), st.lists(st.integers(10, 20), min_size=1, max_size=2))


@st.composite
def count_cases(draw) -> Case:
    """Counts: N < 10 (or > 5e7), seed < 0, iterations < 1 (or > 1e5), and non-integers or
    bools for any of them."""
    name = draw(st.sampled_from(["n", "seed", "iterations", "max_halvings"]))
    out_of_range = {"n": st.one_of(st.integers(-10**6, 9), st.integers(50_000_001, 10**12)),
                    "seed": st.integers(-10**12, -1),
                    "iterations": st.one_of(st.integers(-10**6, 0), st.integers(100_001, 10**9)),
                    "max_halvings": st.one_of(st.integers(-10**6, -1), st.integers(201, 10**6))}
    value = draw(st.one_of(out_of_range[name], _not_integral))
    call = ExperimentSettings if name in ("n", "seed") else _gauss_newton
    return Case(call, {name: value}, f"`{name}` must be")


@st.composite
def step_cases(draw) -> Case:
    """γ outside (0, 1] (zero, negative, above one, non-finite) or not a real number."""
    value = draw(st.one_of(st.floats(max_value=0.0), st.floats(min_value=1.0, exclude_min=True),
                           st.just(math.nan), st.booleans(), st.none(), non_numeric_text))
    return Case(_gauss_newton, dict(step=value), "`step` must be")


@st.composite
def theta0_cases(draw) -> Case:
    """θ0 of the wrong length, with NaN or junk entries, not a sequence, or outside the model
    set (C = 1 not stabilizing b̂/(z + â); an open-loop unstable â with a stabilising C is in the
    Hansen scheme's model set)."""
    kind = draw(st.sampled_from(["length", "junk-entry", "not-a-sequence", "outside"]))
    if kind == "length":
        theta0 = draw(st.lists(st.floats(0.0, 0.5), max_size=6).filter(lambda t: len(t) != 3))
        return Case(_gauss_newton, dict(theta0=theta0), "`theta0` must have 3 values")
    if kind == "junk-entry":
        theta0 = [0.1, 0.4, 0.0]
        i = draw(st.integers(0, 2))
        theta0[i] = draw(st.one_of(st.just(math.nan), st.none(), non_numeric_text, st.booleans()))
        return Case(_gauss_newton, dict(theta0=theta0), rf"`theta0\.{'abw'[i]}` must be")
    if kind == "not-a-sequence":
        value = draw(st.one_of(st.floats(), st.none(), st.text(max_size=5), st.integers()))
        return Case(_gauss_newton, dict(theta0=value), "`theta0` must be")
    a = draw(st.floats(-3.0, 3.0))
    b = draw(st.floats(-3.0, 3.0))
    assume(not _stabilizes(PAPER_CONTROLLER, _first_order(a, b)))
    return Case(_gauss_newton, dict(theta0=(a, b, 0.05)), "`theta0` is outside the model set")


@st.composite
def unstable_noise_cases(draw) -> Case:
    """H = num/den with a pole on or outside the unit circle (den from its roots)."""
    roots = [draw(signs) * draw(st.floats(0.0, 0.95)) for _ in range(draw(st.integers(0, 2)))]
    radius, angle = draw(st.floats(1.0, 20.0)), draw(st.floats(0.0, math.pi))
    if draw(st.booleans()):
        roots += [radius * np.exp(1j * angle), radius * np.exp(-1j * angle)]
    else:
        roots.append(draw(signs) * radius)
    den = tuple(np.real(np.poly(roots)))
    num = tuple(draw(st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=len(den))))
    assume(any(num))
    return Case(ExperimentSettings, dict(noise=(num, den)), "`H` must be stable")


@st.composite
def improper_cases(draw) -> Case:
    """deg num > deg den, as a controller, a noise filter or a bare TransferFunction."""
    den = (1.0,) + tuple(draw(st.lists(st.floats(-0.5, 0.5), max_size=2)))
    lead = draw(signs) * draw(st.floats(1e-3, 5.0))
    num = (lead,) + tuple(draw(st.lists(st.floats(-2.0, 2.0), min_size=len(den), max_size=len(den) + 2)))
    target = draw(st.sampled_from(["controller", "noise", "TransferFunction"]))
    if target == "TransferFunction":
        return Case(TF, dict(num=num, den=den, name="G"), "`G` must be proper")
    return Case(ExperimentSettings, {target: (num, den)}, f"`{_ROLE_NAME[target]}` must be proper")


junk_coefficients = st.one_of(
    non_numeric_text, st.none(), st.binary(max_size=4).filter(_not_a_float),
    st.dictionaries(st.text(max_size=2), st.floats(), max_size=2),
    st.just([]),
    st.lists(st.one_of(st.none(), non_numeric_text, st.lists(st.floats(), min_size=1, max_size=2)),
             min_size=1, max_size=3),
    st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2), min_size=1, max_size=2),
)


@st.composite
def junk_coefficient_cases(draw) -> Case:
    """Strings, None, bytes, dicts, empty or nested lists in place of coefficients, or in
    place of the whole transfer function."""
    value = draw(junk_coefficients)
    role = draw(st.sampled_from(sorted(_ROLE_NAME)))
    name = _ROLE_NAME[role]
    kind = draw(st.sampled_from(["num", "den", "whole"]))
    if kind == "whole":
        return Case(ExperimentSettings, {role: value}, f"`{name}` must be")
    return Case(_coefficient_pair, dict(role=role, part=kind, value=value),
                f"`{name}( numerator| denominator)?` must")


def _ragged(value) -> bool:
    """A nested sequence numpy cannot make an array of (e.g. ``[None, [0.0]]``)."""
    try:
        np.atleast_1d(value)
    except ValueError:
        return True
    return False


@st.composite
def not_stabilizing_cases(draw) -> Case:
    """C that does not stabilize P0 (coprime factors) or the plant (experiment), including
    loops that are not well posed (C·P = −1 at z = ∞)."""
    C = draw(controllers())
    if draw(st.booleans()):
        P0 = draw(nominal_models())
        assume(not _stabilizes(C, P0))
        return Case(coprime_factors, dict(controller=C, nominal=P0),
                    "does not stabilize P0|not well posed")
    a = draw(st.floats(-0.9, 0.9, exclude_min=True, exclude_max=True))
    b = draw(plant_gain())
    assume(not _stabilizes(C, _first_order(a, b)))
    return Case(ExperimentSettings, dict(plant=Plant.first_order(a, b, 0.1), controller=C),
                "does not stabilize the plant's linear part|not well posed")


@st.composite
def dataset_cases(draw) -> Case:
    """Signals of unequal length, too short, 2-D, or not numbers."""
    kind = draw(st.sampled_from(["unequal", "short", "2-d", "junk"]))
    if kind == "unequal":
        lengths = draw(st.lists(st.integers(10, 40), min_size=4, max_size=4))
        assume(len(set(lengths)) > 1)
        first_bad = next(k for k, n in zip(_SIGNALS[1:], lengths[1:]) if n != lengths[0])
        signals = {k: np.zeros(n) for k, n in zip(_SIGNALS, lengths)}
        return Case(DataSet, signals, f"`{first_bad}` must have {lengths[0]} samples")
    if kind == "short":
        n = draw(st.integers(0, 9))
        return Case(_dataset, dict(n=n), "`r1` must have at least 10 samples")
    name = draw(st.sampled_from(_SIGNALS))
    if kind == "2-d":
        value = np.zeros((12, draw(st.integers(2, 3))))
    else:
        value = draw(st.one_of(st.none(), non_numeric_text,
                               st.lists(non_numeric_text, min_size=12, max_size=12)))
    return Case(_dataset, {name: value}, f"`{name}` must be")


@st.composite
def option_cases(draw) -> Case:
    """Unknown choices (method, gradient, reference), unknown or all-fixed parameters, an
    unstable data filter L, junk backlash input."""
    kind = draw(st.sampled_from(["method", "gradient", "reference", "fixed", "data_filter",
                                 "backlash-q"]))
    if kind in ("method", "gradient"):
        value = draw(st.text(max_size=8).filter(lambda t: t not in ("hansen", "direct", "exact",
                                                                    "paper")))
        return Case(_identify_paper, {kind: value}, f"`{kind}` must be one of")
    if kind == "reference":
        value = draw(st.one_of(st.text(max_size=6).filter(lambda t: t not in ("r1r2", "r")),
                               st.none()))
        return Case(read_data_csv, dict(source=_valid_csv_bytes(), reference=value),
                    "`reference` must be")
    if kind == "fixed":
        names = draw(st.one_of(
            st.lists(st.text(max_size=3), min_size=1, max_size=3).filter(
                lambda f: any(x not in ("a", "b", "w") for x in f)),
            st.permutations(["a", "b", "w"])))
        return Case(_gauss_newton, dict(fixed=names), "`fixed`")
    if kind == "data_filter":
        pole = draw(signs) * draw(st.floats(1.0, 10.0))
        return Case(_hansen_problem_with_filter, dict(data_filter=((1.0,), (1.0, -pole))),
                    "`L` must be stable")
    value = draw(st.one_of(st.none(), non_numeric_text,
                           st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2),
                                    min_size=1, max_size=3)))
    return Case(backlash, dict(q=value, w=0.1), "`q` must be")


def _identify_paper(**kwargs):
    return identify(_paper_problem().data, **kwargs)


def _hansen_problem_with_filter(data_filter):
    p = _paper_problem()
    return HansenProblem(p.data, p.factors, data_filter=data_filter)


@lru_cache(maxsize=None)
def _valid_csv_bytes(n: int = 12) -> bytes:
    rows = "\n".join(f"{0.1 * k},{0.2 * k},{-0.1 * k},{0.05 * k}" for k in range(n))
    return f"r1,r2,u,y\n{rows}\n".encode()


INVALID_FAMILIES = {
    "non-finite": non_finite_cases(),
    "negative-sigma2-or-w": negative_cases(),
    "bad-count": count_cases(),
    "step-outside-(0,1]": step_cases(),
    "bad-theta0": theta0_cases(),
    "unstable-noise-filter": unstable_noise_cases(),
    "improper-transfer-function": improper_cases(),
    "non-numeric-coefficients": junk_coefficient_cases(),
    "not-stabilizing": not_stabilizing_cases(),
    "bad-dataset": dataset_cases(),
    "bad-options": option_cases(),
}


#: Any invalid call (the strategy of the known-bug tests, which run only their example).
ANY_INVALID_CASE = st.one_of(*INVALID_FAMILIES.values())


@pytest.mark.parametrize("family", INVALID_FAMILIES, ids=INVALID_FAMILIES.keys())
@settings(CHEAP, max_examples=40)
@given(data=st.data())
def test_invalid_inputs_raise_hansen_error_naming_the_parameter(family, data):
    _assert_refused(data.draw(INVALID_FAMILIES[family], label="case"))


def test_hansen_error_is_a_value_error():
    assert issubclass(HansenError, ValueError)
    assert issubclass(DataError, HansenError) and issubclass(StabilityError, HansenError)


# --- 3. random CSV contents are read or refused cleanly ------------------------------------

_LONE_CR = re.compile(rb"\r(?!\n)")


def _without_lone_cr(raw: bytes) -> bytes:
    """Lone CRs (old Mac line ends) once crashed the header reader; the regression test
    test_csv_with_lone_cr_line_ends_is_refused_cleanly keeps them. The random tables keep
    LF line ends so that their cells stay comparable."""
    return _LONE_CR.sub(b"\n", raw)


def _read_or_refuse(source) -> DataSet | None:
    """The property: a valid DataSet (finite, equal lengths >= 10) or a DataError with the
    reader's own message (it starts with the source's name); anything else propagates."""
    try:
        d = read_data_csv(source)
    except DataError as exc:
        assert str(exc).startswith("data: ") or str(exc).startswith("cannot read data file"), exc
        return None
    assert isinstance(d, DataSet)
    n = d.r1.size
    assert n >= 10
    for name in _SIGNALS:
        arr = getattr(d, name)
        assert arr.shape == (n,) and arr.dtype == float, name
        assert np.all(np.isfinite(arr)), name
    return d


def _as_source(raw: bytes, kind: str):
    return raw if kind == "bytes" else io.BytesIO(raw)


source_kinds = st.sampled_from(["bytes", "file"])


@CHEAP
@given(raw=st.binary(max_size=3000), kind=source_kinds)
def test_arbitrary_bytes_are_read_or_refused(raw, kind):
    _read_or_refuse(_as_source(_without_lone_cr(raw), kind))


@CHEAP
@given(text=st.text(max_size=2000), kind=st.sampled_from(["bytes", "file", "text-file"]))
def test_arbitrary_text_is_read_or_refused(text, kind):
    raw = _without_lone_cr(text.encode("utf-8"))
    _read_or_refuse(io.StringIO(raw.decode("utf-8")) if kind == "text-file" else _as_source(raw, kind))


# The columns a table may have: the required ones, t, and a few extras.
_OPTIONAL_COLUMNS = ("t", "extra", "r", "note")
#: Cells of a well-formed table: finite and within the documented ±1e100 bound.
csv_cell = st.floats(-1e100, 1e100, allow_nan=False, allow_infinity=False, width=64)
#: Cells that are not finite numbers: non-finite, overflowing (1e308·10 is inf), malformed,
#: empty.
_NOT_FINITE_CELLS = ("nan", "NaN", "inf", "-inf", "Infinity", "1e309", "-1e400", repr(1e308 * 10),
                     "1" + "0" * 400, "0x10", "1.2.3", "--1", "1e", "", " ")


@st.composite
def csv_tables(draw, min_rows=0):
    """A well-formed table: the four columns (any order, with optional extras) and
    ``min_rows`` to 25 rows of finite floats."""
    extras = draw(st.lists(st.sampled_from(_OPTIONAL_COLUMNS), unique=True, max_size=2))
    columns = draw(st.permutations(list(_SIGNALS) + extras))
    n = draw(st.integers(min_rows, 25))
    rows = draw(st.lists(st.lists(csv_cell, min_size=len(columns), max_size=len(columns)),
                         min_size=n, max_size=n))
    return columns, rows


def _render(columns, rows) -> list[list[str]]:
    """Header and rows as cells, floats written with repr (which round-trips exactly)."""
    return [list(columns)] + [[repr(v) for v in row] for row in rows]


def _join(cells: list[list[str]], sep=",", newline="\n") -> bytes:
    return (newline.join(sep.join(r) for r in cells) + newline).encode("utf-8")


@CHEAP
@given(table=csv_tables(), crlf=st.booleans(), bom=st.booleans())
def test_well_formed_tables_are_read_exactly(table, crlf, bom):
    columns, rows = table
    raw = (b"\xef\xbb\xbf" if bom else b"") + _join(_render(columns, rows), newline="\r\n" if crlf else "\n")
    d = _read_or_refuse(raw)
    if len(rows) < 10:
        assert d is None  # refused: too few rows
        return
    assert d is not None
    values = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    for name in _SIGNALS:
        np.testing.assert_array_equal(getattr(d, name), values[:, columns.index(name)], err_msg=name)


@CHEAP
@given(table=csv_tables(min_rows=10), data=st.data())
def test_a_cell_that_is_not_a_finite_number_is_refused_by_line_and_column(table, data):
    columns, rows = table
    cells = _render(columns, rows)
    i = data.draw(st.integers(0, len(rows) - 1), label="data row index")
    column = data.draw(st.sampled_from(_SIGNALS), label="column")
    cell = data.draw(st.sampled_from(_NOT_FINITE_CELLS), label="cell")
    cells[i + 1][columns.index(column)] = cell
    # The first bad cell in file order is named: here the only one.
    with pytest.raises(DataError, match=rf"^data: line {i + 2} \(data row {i + 1}\), "
                                        rf"column {column}: .* is not a finite number$"):
        read_data_csv(_join(cells))


@st.composite
def corrupted_tables(draw) -> bytes:
    """A well-formed table with 1-3 corruptions: another delimiter, missing or extra
    fields, empty or non-finite cells (huge numbers), random header names, random text
    inserted, blank lines, stray quotes."""
    columns, rows = draw(csv_tables())
    cells = _render(columns, rows)
    sep = ","
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delimiter", "missing-field", "extra-field", "bad-cell",
                                     "header-name", "junk", "blank-line", "quote"]))
        row = draw(st.integers(0, len(cells) - 1))
        if kind == "delimiter":
            sep = draw(st.sampled_from([";", "\t", "|", " "]))
        elif kind == "missing-field" and cells[row]:
            cells[row].pop(draw(st.integers(0, len(cells[row]) - 1)))
        elif kind == "extra-field":
            cells[row].append(draw(st.sampled_from(["1.0", "", "x"])))
        elif kind == "bad-cell" and cells[row]:
            cells[row][draw(st.integers(0, len(cells[row]) - 1))] = draw(st.one_of(
                st.sampled_from(_NOT_FINITE_CELLS + ("1,5",)), st.text(max_size=6)))
        elif kind == "header-name":
            cells[0][draw(st.integers(0, len(cells[0]) - 1))] = draw(st.text(max_size=6))
        elif kind == "junk":
            cells.insert(row, [draw(st.text(max_size=20))])
        elif kind == "blank-line":
            cells.insert(row + 1, [""])
        elif kind == "quote" and cells[row]:
            cells[row][0] = '"' + cells[row][0] + draw(st.sampled_from(['"', "", '""']))
    return _join(cells, sep=sep)


@CHEAP
@given(raw=corrupted_tables(), kind=source_kinds)
def test_corrupted_tables_are_read_or_refused(raw, kind):
    _read_or_refuse(_as_source(_without_lone_cr(raw), kind))


@MODERATE
@given(path=st.text(alphabet=st.characters(exclude_characters="/"), max_size=30))
def test_a_random_path_is_refused_cleanly(path):
    # No "/" (so no device files); NUL bytes and lone surrogates are included.
    _read_or_refuse(path)


# --- 4. backlash invariants ---------------------------------------------------------------

signal_values = st.floats(-100.0, 100.0)
signals = st.lists(signal_values, max_size=200).map(np.array)
widths = st.one_of(st.just(0.0), st.floats(0.0, 10.0))


def _first_move(mode: np.ndarray) -> int:
    moved = np.flatnonzero(mode != 0)
    return int(moved[0]) if moved.size else mode.size


@CHEAP
@given(q=signals, w=widths, s0=st.one_of(st.none(), signal_values))
def test_backlash_output_within_half_width_of_input_once_moved(q, w, s0):
    out = backlash(q, w, s0)
    start = _first_move(out.mode)
    slack = 1e-12 * (1.0 + np.abs(q) + w)  # p = (q ± w) ∓ w/2 rounds once or twice
    assert np.all(np.abs(out.p - q)[start:] <= w / 2 + slack[start:])
    # Before the first move p is the initial edge minus w/2: exactly 0 when centred.
    edge = w / 2 if s0 is None else s0
    np.testing.assert_array_equal(out.p[:start], np.full(start, edge - 0.5 * w))
    if s0 is None:
        assert not np.any(out.p[:start])


@CHEAP
@given(q=signals, w=widths, s0=st.one_of(st.none(), signal_values))
def test_backlash_holds_while_stuck_and_follows_the_input_direction(q, w, s0):
    out = backlash(q, w, s0)
    p, mode = out.p, out.mode
    stuck = np.flatnonzero(mode[1:] == 0) + 1
    np.testing.assert_array_equal(p[stuck], p[stuck - 1])  # unchanged while mode == 0
    dp, dq = np.diff(p), np.diff(q)
    assert np.all(dp * dq >= 0.0)  # p never moves against q (a monotone operator)
    # q past the upper edge: moving up and p rises; past the lower edge: p falls.
    up = np.flatnonzero(mode[1:] == 1)
    down = np.flatnonzero(mode[1:] == -1)
    assert np.all(dp[up] >= 0.0) and np.all(dp[down] <= 0.0)
    np.testing.assert_array_equal(p[mode == 1], q[mode == 1] - 0.5 * w)
    np.testing.assert_array_equal(p[mode == -1], (q[mode == -1] + w) - 0.5 * w)


@CHEAP
@given(q=signals, w=widths, s0=st.one_of(st.none(), signal_values), data=st.data())
def test_backlash_in_two_chunks_equals_whole(q, w, s0, data):
    split = data.draw(st.integers(0, q.size), label="split")
    whole = backlash(q, w, s0)
    first = backlash(q[:split], w, s0)
    second = backlash(q[split:], w, first.s_final)
    np.testing.assert_array_equal(np.concatenate([first.p, second.p]), whole.p)
    np.testing.assert_array_equal(np.concatenate([first.mode, second.mode]), whole.mode)
    assert second.s_final == whole.s_final


@CHEAP
@given(q=signals, s0=st.one_of(st.none(), signal_values))
def test_backlash_of_zero_width_is_the_identity(q, s0):
    np.testing.assert_array_equal(backlash(q, 0.0, s0).p, q)


# --- 5. exact gradient against central finite differences ---------------------------------

#: Model structures P(θ) whose predictor gradient is checked.
GRADIENT_STRUCTURES = {
    "paper-backlash": ModelStructure(1, 1, "backlash"),
    "second-order-backlash": ModelStructure(2, 2, "backlash"),
    "deadzone": ModelStructure(1, 1, "deadzone"),
    "saturation": ModelStructure(1, 1, "saturation"),
    "linear": ModelStructure(1, 1, "none"),
}
#: Controllers of the experiment and the factors (each stabilizes the paper's plant and P0;
#: the same as in test_youla.py).
GRADIENT_CONTROLLERS = {
    "C=1": PAPER_CONTROLLER,
    "first-order": TF((0.8, -0.4), (1.0, -0.2), "C"),
    "integrating": TF((0.3, -0.2), (1.0, -1.0), "C"),
}
FD_REL_STEP = 1e-6
#: Allowed ‖ψ_j − fd_j‖ per column: ``FD_RTOL·‖fd_j‖ + 10·eps·‖β‖/h``. With the mode sequence
#: fixed β(θ) is smooth, so the truncation error is O(h²) ≈ 1e-12 relative, and rounding
#: adds about eps·‖β‖/h absolute (the second term, 10× that floor). Searches of 1500
#: examples saw relative errors up to 3e-8, all in columns much smaller than β where the
#: rounding floor dominates. The paper's memoryless gradient (6.11), which is not the
#: derivative where the backlash is stuck, misses by a median 50 % on the same cases.
FD_RTOL = 1e-6


@st.composite
def gradient_cases(draw):
    """A model structure and a θ whose linear part C stabilizes (closed-loop poles inside
    0.99, so that β(θ) is not dominated by a nearly marginal mode), an experiment with
    the paper's plant, and a linear or nonlinear (dead-zone, saturation) nominal model."""
    structure = GRADIENT_STRUCTURES[draw(st.sampled_from(sorted(GRADIENT_STRUCTURES)))]
    C = GRADIENT_CONTROLLERS[draw(st.sampled_from(sorted(GRADIENT_CONTROLLERS)))]
    if structure.na == 1:
        a = [draw(st.floats(-0.8, 0.8))]
    else:  # A from two poles inside 0.8: a real pair or a complex pair
        r, phi = draw(st.floats(0.0, 0.8)), draw(st.floats(0.0, math.pi))
        poles = ([r * np.exp(1j * phi), r * np.exp(-1j * phi)] if draw(st.booleans())
                 else [r * draw(signs), draw(st.floats(-0.8, 0.8))])
        a = list(np.real(np.poly(poles))[1:])
    b = [draw(signs) * draw(st.floats(0.1, 1.5)) for _ in range(structure.nb)]
    nl = {"backlash": [draw(st.floats(0.01, 0.3))], "deadzone": [draw(st.floats(0.01, 0.3))],
          "saturation": [draw(st.floats(0.02, 1.0))], "none": []}[structure.nonlinearity]
    theta = np.array(a + b + nl)
    assume(_stabilizes(C, structure.linear_part(theta).renamed("P"), 0.99))
    settings_ = ExperimentSettings(n=draw(st.integers(50, 400)), seed=draw(st.integers(0, 2**32)),
                                   sigma2=draw(st.sampled_from([0.0, 1e-5])),
                                   r_std=draw(st.floats(0.05, 0.5)), controller=C)
    nominal = draw(st.sampled_from([None, ("deadzone", 0.05), ("saturation", 0.3)]))
    return structure, theta, settings_, nominal


def _pattern(pred, factors) -> tuple[np.ndarray, ...]:
    """What must not change under the perturbation: the model's nonlinearity mode and,
    for a nonlinear nominal model, the region of φ0 that each z_t is in."""
    out = (pred.mode.copy(),)
    if factors.nominal_nonlinearity is not None:
        kind, par = factors.nominal_nonlinearity
        edge = 0.5 * par if kind == "deadzone" else par
        out += (np.sign(pred.z) * (np.abs(pred.z) > edge),)
    return out


@EXPENSIVE
@given(case=gradient_cases())
def test_exact_gradient_matches_central_differences(case):
    structure, theta, s, nominal = case
    data = simulate(s)
    factors = coprime_factors(s.controller, PAPER_NOMINAL)
    if nominal is not None:
        factors = factors.with_nominal_nonlinearity(*nominal)
    alpha, _ = alpha_beta(data, factors)
    predictor = HansenPredictor(alpha, factors, structure, "exact")
    base = predictor(theta)
    assume(base.diverged_at is None)
    psi, pattern = base.psi.copy(), _pattern(base, factors)
    fd = np.empty_like(psi)
    for j in range(theta.size):
        h = FD_REL_STEP * max(1.0, abs(theta[j]))
        plus, minus = theta.copy(), theta.copy()
        plus[j] += h
        minus[j] -= h
        hi, lo = predictor(plus, jacobian=False), predictor(minus, jacobian=False)
        assume(hi.diverged_at is None and lo.diverged_at is None)
        # β(θ) is smooth only while no mode switches: otherwise fd is not a reference.
        assume(all(np.array_equal(x, y) for x, y in zip(_pattern(hi, factors), pattern)))
        assume(all(np.array_equal(x, y) for x, y in zip(_pattern(lo, factors), pattern)))
        fd[:, j] = (hi.beta - lo.beta) / (2.0 * h)
    norms = np.linalg.norm(fd, axis=0)
    err = np.linalg.norm(psi - fd, axis=0)
    # The rounding floor also covers columns that are zero (a backlash that never moves).
    atol = 10.0 * np.finfo(float).eps * float(np.linalg.norm(base.beta)) / FD_REL_STEP
    assert np.all(err <= FD_RTOL * norms + atol), (err, norms)


# --- Regression tests: the failing examples these properties found (bugs since fixed) ------

@EXPLICIT_ONLY
@example(raw=b"r1,r2,u,y\r" + b"\r".join(b"0.1,0.2,0.3,0.4" for _ in range(12)) + b"\r")
@given(raw=st.binary())
def test_csv_with_lone_cr_line_ends_is_refused_cleanly(raw):
    _read_or_refuse(raw)


@EXPLICIT_ONLY
@example(raw=b"r1,r2,u,y," + b"x" * 140_000 + b"\n" + b"1,2,3,4,5\n" * 12)
@given(raw=st.binary())
def test_csv_with_a_huge_header_field_is_refused_cleanly(raw):
    _read_or_refuse(raw)


@EXPLICIT_ONLY
@example(path="data\x00.csv")
@given(path=st.text())
def test_path_with_nul_is_refused_cleanly(path):
    _read_or_refuse(path)


@EXPLICIT_ONLY
@example(path="\udd00.csv")
@given(path=st.text())
def test_path_with_lone_surrogate_is_refused_cleanly(path):
    _read_or_refuse(path)


@EXPLICIT_ONLY
@example(case=Case(ExperimentSettings, dict(sigma2=10**400), "`sigma2` must be"))
@given(case=ANY_INVALID_CASE)
def test_huge_integer_real_parameter_raises_hansen_error(case):
    _assert_refused(case)


@EXPLICIT_ONLY
@example(case=Case(TF, dict(num=(10**400,), den=(1.0,)), "`G numerator` must"))
@given(case=ANY_INVALID_CASE)
def test_huge_integer_coefficient_raises_hansen_error(case):
    _assert_refused(case)


@EXPLICIT_ONLY
@example(case=Case(_dataset, dict(r1=[10**400] + [0] * 11), "`r1` must be"))
@given(case=ANY_INVALID_CASE)
def test_huge_integer_sample_raises_hansen_error(case):
    _assert_refused(case)


@EXPLICIT_ONLY
@example(case=Case(_coefficient_pair, dict(role="controller", part="num", value=[None, [0.0]]),
                   "`C numerator` must"))
@given(case=ANY_INVALID_CASE)
def test_ragged_coefficient_pair_raises_hansen_error(case):
    _assert_refused(case)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # numpy's, part of the bug
@EXPLICIT_ONLY
@example(case=Case(ExperimentSettings, dict(noise=((1.0,), (1e-310, 1.0))), "`H`"))
@given(case=ANY_INVALID_CASE)
def test_degenerate_noise_denominator_raises_hansen_error(case):
    _assert_refused(case)


@EXPLICIT_ONLY
@example(case=Case(coprime_factors, dict(controller=1e308, nominal=TF((2.0,), (1.0, 0.1))),
                   "stabilize|not finite"))
@given(case=ANY_INVALID_CASE)
def test_overflowing_characteristic_polynomial_raises_hansen_error(case):
    _assert_refused(case)


def _snr_reference(d) -> float:
    """10·log10(P_signal / P_noise) computed as a difference of logs (no overflow);
    −inf for a silent plant output."""
    signal = float(np.mean((d.y - d.v) ** 2))
    noise = d.settings.sigma2 * float(np.sum(d.settings.noise.impulse(4096) ** 2))
    return -math.inf if signal == 0.0 else 10.0 * (math.log10(signal) - math.log10(noise))


@EXPLICIT_ONLY
@example(s=ExperimentSettings(plant=Plant.first_order(0.0, 0.5, 0.0), sigma2=2.2250738585072e-311,
                              n=10, r_std=1.0))
@example(s=ExperimentSettings(plant=Plant.first_order(0.0, 0.5, 0.3), sigma2=1e-3, n=10,
                              r_std=0.011))
@example(s=ExperimentSettings(plant=Plant.first_order(0.0, 0.5, 0.0), sigma2=1e12, n=10, r_std=1e6,
                              controller=0.0))
@given(s=valid_settings())
def test_snr_db_is_computed_without_overflow(s):
    """The SNR is a ratio of powers, so it is unchanged when every amplitude is scaled by one
    factor k: r_std → k r_std, w → k w, σ² → k² σ² give y → k y and v → k v (the loop and
    the backlash are positively homogeneous). With k a power of two every operation of the
    simulation scales exactly, so the scaled run is bit for bit k times this one; it is moved
    towards moderate σ² (k = 2^19 below σ² = 1, 2^-19 above), where a plain
    10 log10(P/σ²) cannot overflow. At σ² = 2.2e-311 (subnormal) P/σ² itself overflows
    (about 1e310), so a quotient formula would give inf here and a finite value there."""
    from dataclasses import replace

    d = simulate(s)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        snr = d.snr_db
    if s.sigma2 == 0.0:
        assert snr == math.inf                           # no noise power
        return
    if not np.any(d.y - d.v):
        assert snr == -math.inf                          # the backlash never moved: no signal power
        return
    assert math.isfinite(snr)
    k = 2.0 ** 19 if s.sigma2 < 1.0 else 2.0 ** -19
    a, b, w = s.plant.theta
    scaled = simulate(replace(s, plant=Plant.first_order(a, b, k * w), r_std=k * s.r_std,
                              sigma2=k * k * s.sigma2))
    np.testing.assert_array_equal(scaled.y, k * d.y)     # the premise: exact homogeneity
    np.testing.assert_array_equal(scaled.v, k * d.v)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert snr == pytest.approx(scaled.snr_db, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("r_std", [1e160, 1e-170], ids=["huge", "tiny"])
def test_extreme_reference_levels_are_refused(r_std):
    """V_N = ½ εᵀε / N overflowed above ~1e154 and underflowed to 0 (a false 'zero_cost')
    below ~1e-162: the reference level is bounded at the boundary."""
    with pytest.raises(HansenError, match="`r_std` must be"):
        ExperimentSettings(r_std=r_std)


@pytest.mark.parametrize("value", [1e160, -1e101], ids=["huge", "huge-negative"])
def test_data_beyond_the_magnitude_bound_are_refused(value):
    with pytest.raises(HansenError, match=r"`y` must stay within"):
        DataSet(np.zeros(12), np.zeros(12), np.zeros(12), np.r_[value, np.zeros(11)])


def test_zero_cost_needs_an_exactly_zero_prediction_error():
    """'zero_cost' is decided on ε itself, not on V_N, which can underflow."""
    result = identify(simulate(ExperimentSettings(r_std=1e-9, n=200)), iterations=3)
    assert result.termination != "zero_cost" or result.cost == 0.0
