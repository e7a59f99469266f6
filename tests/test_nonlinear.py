"""Tests of hansen_core.nonlinear: backlash (6.2)-(6.3), dead-zone, saturation."""

from __future__ import annotations

import numpy as np
import pytest

from hansen_core.errors import DataError, HansenError
from hansen_core.nonlinear import backlash, deadzone, saturation


def _backlash_reference(q, w, s0):
    """A literal transcription of the paper's (6.2)-(6.3) with DESIGN.md's strict
    inequalities: up if q_t > s_{t−1}, down if q_t < s_{t−1} − w, else stuck;
    p_t = s_t − w/2. Independent of the library's kernel."""
    s, p, mode = s0, np.empty(len(q)), np.empty(len(q), int)
    for t, qt in enumerate(q):
        if qt > s:
            s, mode[t] = qt, 1
        elif qt < s - w:
            s, mode[t] = qt + w, -1
        else:
            mode[t] = 0
        p[t] = s - w / 2
    return p, s, mode


def test_monotone_increasing_input_closed_form():
    # Centred start s0 = w/2: stuck (p = 0) while q <= w/2, then moving up with
    # p = q − w/2 (6.2 first case). Values avoid the tie q = w/2.
    w = 0.1
    q = np.linspace(0.003, 0.5, 40)
    out = backlash(q, w)
    np.testing.assert_allclose(out.p, np.where(q > w / 2, q - w / 2, 0.0), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out.mode, np.where(q > w / 2, 1, 0))
    assert out.s_final == pytest.approx(q[-1], abs=1e-15)


def test_monotone_decreasing_input_closed_form():
    # Moving down (6.2 second case): p = q + w/2 once q < s0 − w = −w/2.
    w = 0.1
    q = -np.linspace(0.003, 0.5, 40)
    out = backlash(q, w)
    np.testing.assert_allclose(out.p, np.where(q < -w / 2, q + w / 2, 0.0), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out.mode, np.where(q < -w / 2, -1, 0))


def test_reversal_inside_the_dead_band_keeps_the_output():
    # w = 0.1, centred start s0 = 0.05 (stuck at q = 0). Up to 0.3: edge s = 0.3, p = 0.25.
    # Back to 0.27 and 0.21: inside [s − w, s] = [0.2, 0.3], stuck, p_t = p_{t−1} = 0.25
    # (6.2 third case). Down to 0.15 < 0.2: s = q + w = 0.25, p = 0.2. Then 0.18 and 0.24
    # are inside the new band [0.15, 0.25]: stuck at 0.2. Up to 0.3 > 0.25: p = 0.25.
    q = [0.0, 0.3, 0.27, 0.21, 0.15, 0.18, 0.24, 0.3]
    out = backlash(q, 0.1)
    np.testing.assert_allclose(out.p, [0.0, 0.25, 0.25, 0.25, 0.2, 0.2, 0.2, 0.25], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out.mode, [0, 1, 0, 0, -1, 0, 0, 1])
    assert out.s_final == pytest.approx(0.3, abs=1e-15)


def test_zero_width_is_the_identity(rng):
    q = rng.standard_normal(500)
    out = backlash(q, 0.0)
    np.testing.assert_array_equal(out.p, q)
    assert np.all(out.mode != 0)  # a continuous signal never ties with the edge


def test_docstring_example():
    np.testing.assert_allclose(backlash([0.0, 0.2, 0.1, -0.2], 0.1).p, [0.0, 0.15, 0.15, -0.15],
                               rtol=0, atol=1e-15)


@pytest.mark.parametrize("w, s0", [(0.1, None), (0.3, None), (0.05, 0.8), (1.0, -0.4)],
                         ids=["w0.1-centred", "w0.3-centred", "w0.05-s0.8", "w1-s-0.4"])
def test_matches_literal_transcription_of_6_2_and_6_3(rng, w, s0):
    # a random walk plus white noise, scaled with w so that all three cases occur
    q = w * (3.0 * np.cumsum(rng.standard_normal(800)) / np.sqrt(800) + rng.standard_normal(800))
    out = backlash(q, w, s0)
    p_ref, s_ref, mode_ref = _backlash_reference(q, w, w / 2 if s0 is None else s0)
    np.testing.assert_allclose(out.p, p_ref, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out.mode, mode_ref)
    assert out.s_final == pytest.approx(s_ref, abs=1e-15)
    assert np.any(out.mode == 0) and np.any(out.mode == 1) and np.any(out.mode == -1)


@pytest.mark.parametrize("split", [0, 1, 137, 999, 1000], ids=["empty-first", "1", "137", "999",
                                                               "empty-second"])
def test_chunked_run_equals_whole_run(rng, split):
    q = 0.1 * rng.standard_normal(1000)
    whole = backlash(q, 0.1)
    first = backlash(q[:split], 0.1)
    second = backlash(q[split:], 0.1, s0=first.s_final)
    np.testing.assert_array_equal(np.concatenate([first.p, second.p]), whole.p)
    np.testing.assert_array_equal(np.concatenate([first.mode, second.mode]), whole.mode)
    assert second.s_final == whole.s_final


@pytest.mark.parametrize("s0", [1.0, -2.0, 0.05], ids=["far-above", "far-below", "centred"])
def test_output_within_half_width_of_input_once_moved(rng, s0):
    # When moving p = q ∓ w/2; when stuck s − w <= q <= s, so |p − q| <= w/2 (6.2)-(6.3).
    w = 0.1
    q = 0.1 * rng.standard_normal(1000)
    out = backlash(q, w, s0)
    first_move = int(np.flatnonzero(out.mode != 0)[0])
    gap = np.abs(out.p - q)[first_move:]
    assert np.all(gap <= w / 2 + 1e-15)
    moving = out.mode[first_move:] != 0
    np.testing.assert_allclose(gap[moving], w / 2, rtol=0, atol=1e-15)
    if s0 != 0.05:
        assert np.all(np.abs(out.p - q)[:first_move] > w / 2)  # the offset start is far away


def test_stuck_samples_repeat_the_previous_output(rng):
    out = backlash(0.1 * rng.standard_normal(1000), 0.1)
    stuck = np.flatnonzero(out.mode[1:] == 0) + 1
    assert stuck.size > 100
    np.testing.assert_array_equal(out.p[stuck], out.p[stuck - 1])


def test_output_arrays_are_independent_copies(rng):
    q = rng.standard_normal(50)
    a = backlash(q, 0.1)
    p_before = a.p.copy()
    backlash(-q, 0.1)
    np.testing.assert_array_equal(a.p, p_before)


def test_empty_input_returns_the_initial_edge():
    out = backlash([], 0.1)
    assert out.p.size == 0 and out.s_final == pytest.approx(0.05)


@pytest.mark.parametrize("q, w, s0, error, match", [
    ([0.0, 1.0], -0.1, None, HansenError, r"`w` must be >= 0, got -0.1"),
    ([0.0, 1.0], np.nan, None, HansenError, r"`w` must be finite"),
    ([0.0, np.nan], 0.1, None, DataError, r"`q` must be finite, got nan at sample 1"),
    ([[0.0, 1.0]], 0.1, None, DataError, r"`q` must be 1-D"),
    ([0.0, 1.0], 0.1, np.inf, HansenError, r"`s0` must be finite"),
], ids=["negative-w", "nan-w", "nan-q", "2-d-q", "inf-s0"])
def test_backlash_refuses_bad_input(q, w, s0, error, match):
    with pytest.raises(error, match=match):
        backlash(q, w, s0)


def test_deadzone_closed_form():
    # Dead-zone of total width w = 0.2: q − 0.1 above 0.1, q + 0.1 below −0.1, else 0.
    q = np.array([-0.3, -0.1, -0.05, 0.0, 0.07, 0.1, 0.25])
    np.testing.assert_allclose(deadzone(q, 0.2), [-0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.15],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(deadzone(q, 0.0), q)


def test_saturation_closed_form():
    q = np.array([-0.3, -0.1, 0.05, 0.1, 0.25])
    np.testing.assert_array_equal(saturation(q, 0.1), [-0.1, -0.1, 0.05, 0.1, 0.1])


@pytest.mark.parametrize("fun, par, match", [
    (deadzone, -0.1, r"`w` must be >= 0, got -0.1"),
    (saturation, 0.0, r"`c` must be > 0, got 0"),
    (saturation, -1.0, r"`c` must be > 0, got -1"),
], ids=["deadzone-negative", "saturation-zero", "saturation-negative"])
def test_memoryless_refuse_bad_parameter(fun, par, match):
    with pytest.raises(HansenError, match=match):
        fun([0.0, 1.0], par)


# --- one definition, every path: the values, modes and slopes of each nonlinearity agree
# at and around every breakpoint between the sample loop (model input and nominal φ0 of
# the output recursion), its sensitivities and the numpy functions.

def _breakpoints(kind: str, par: float) -> np.ndarray:
    """Inputs exactly on, just inside and just outside every breakpoint, plus far points."""
    if kind == "saturation":
        corners = [par, -par]
    else:  # dead-zone (for the backlash the edges move; see the backlash test below)
        corners = [0.5 * par, -0.5 * par]
    eps = 1e-12
    pts = [0.0, 3 * par, -3 * par]
    for c in corners:
        pts += [c, np.nextafter(c, np.inf), np.nextafter(c, -np.inf), c + eps, c - eps]
    return np.array(pts)


@pytest.mark.parametrize("kind, par", [("deadzone", 0.2), ("saturation", 0.15)],
                         ids=["deadzone", "saturation"])
def test_static_nonlinearity_agrees_on_every_path_at_its_breakpoints(kind, par):
    from hansen_core.loop import LureLoop, OutputFilter
    from hansen_core.model import ModelStructure
    from hansen_core.nonlinear import NL_CODE, static_nonlinearity

    q = _breakpoints(kind, par)
    # A loop whose model output is identically zero (b = 0): then z = x exactly, so the
    # loop sees the breakpoints exactly, while ∂z/∂b = −p_{t−1} ≠ 0 carries a slope.
    x = np.repeat(q, 2)  # each point twice: z_{t-1} = z_t makes ∂z_t/∂b = −p_{t-1} = −φ(q)
    loop = LureLoop(x, np.array([1.0]), np.array([1.0]), ModelStructure(1, 1, kind), "exact",
                    OutputFilter(np.array([0.0]), np.array([1.0]), np.array([1.0]), NL_CODE[kind], par))
    out = loop(np.array([0.3, 0.0, par]), jacobian=True)
    np.testing.assert_array_equal(out.z, x)
    value, slope = static_nonlinearity(kind, par, x)
    numpy_value = deadzone(x, par) if kind == "deadzone" else saturation(x, par)
    # values: the loop's model nonlinearity, the output recursion's φ0 (β = −φ0(z)), numpy
    np.testing.assert_array_equal(out.p, numpy_value)
    np.testing.assert_array_equal(-out.beta, numpy_value)
    np.testing.assert_array_equal(value, numpy_value)
    # slopes: ∂p/∂b = φ'(z) ∂z/∂b in the loop's sensitivities, and ψ = −φ0'(z) ∂z in the
    # output recursion, against the numpy slope
    jb = 1
    dz = out.dz[jb]
    moving = np.abs(dz) > 0
    assert moving.sum() >= q.size  # the check is not vacuous
    np.testing.assert_array_equal(out.dp[jb][moving] / dz[moving], slope[moving])
    np.testing.assert_array_equal(-out.dbeta[jb][moving] / dz[moving], slope[moving])
    # and at each breakpoint the slope is the one-sided derivative from the side the
    # breakpoint belongs to (towards zero: the band of a dead-zone, the linear part of a
    # saturation)
    h = 1e-7
    corners = np.array([0.5 * par, -0.5 * par] if kind == "deadzone" else [par, -par])
    for qi, si in zip(x, slope):
        if qi not in corners:
            continue
        inside_side = qi - np.sign(qi) * h
        fd = (static_nonlinearity(kind, par, [qi])[0][0]
              - static_nonlinearity(kind, par, [inside_side])[0][0]) / (qi - inside_side)
        assert fd == pytest.approx(si, abs=1e-6), (qi, si, fd)


def test_saturation_slope_at_its_level_is_that_of_the_linear_part():
    # The drift issue 11 found: at |q| = c the loop said slope 1, the static path 0.
    from hansen_core.nonlinear import static_nonlinearity
    _, slope = static_nonlinearity("saturation", 0.5, [0.5, -0.5])
    np.testing.assert_array_equal(slope, [1.0, 1.0])


def test_backlash_agrees_between_the_loop_and_numpy_on_its_moving_edges():
    # Inputs that land exactly on the edges s and s − w (stuck by definition), and just
    # beyond them (moving): the open sample loop and backlash() give the same p and mode.
    # Dyadic values, so that the edges q and q + w are exact and the ties are ties.
    from hansen_core.loop import LureLoop
    from hansen_core.model import ModelStructure
    w = 0.25
    q = [0.0, 0.125, 0.375, 0.375, 0.125, np.nextafter(0.125, -1), 0.125, -0.25, 0.0,
         np.nextafter(0.0, 1), -0.5]
    ref = backlash(q, w)
    loop = LureLoop(np.array(q), np.zeros(1), np.ones(1), ModelStructure(1, 1, "backlash"), "exact")
    out = loop(np.array([0.0, 1.0, w]), jacobian=True)
    np.testing.assert_array_equal(out.p, ref.p)
    np.testing.assert_array_equal(out.mode, ref.mode)
    assert set(ref.mode.tolist()) == {-1, 0, 1}
    assert ref.mode[3] == 0 and ref.mode[4] == 0  # q = s and q = s − w exactly: stuck
    # ∂p/∂w = ∂s/∂w − 1/2 (6.2)-(6.3), by hand. The loop is open (z = x), so ∂q = 0, and the
    # edge's derivative starts at ∂s_0/∂w = 1/2 (s_0 = w/2), is 0 after a move up (s = q),
    # 1 after a move down (s = q + w), and is held while stuck, whichever edge it touched:
    # (q + w for q = 0.125⁻ rounds to 0.375, so the edge s − w at t = 6 is 0.125 again):
    #   t   0    1      2      3      4      5       6      7      8    9    10
    #   q   0    0.125  0.375  0.375  0.125  0.125⁻  0.125  −0.25  0    0⁺   −0.5
    #  mode 0    0=s    up     0=s    0=s−w  down    0=s−w  down   0=s  up   down
    #  ∂s   ½    ½      0      0      0      1       1      1      1    0    1
    np.testing.assert_array_equal(ref.mode, [0, 0, 1, 0, 0, -1, 0, -1, 0, 1, -1])
    np.testing.assert_array_equal(out.dp[2], [0.0, 0.0, -0.5, -0.5, -0.5, 0.5, 0.5, 0.5, 0.5, -0.5, 0.5])


# --- ∂p/∂(w or c), the nonlinearity's own parameter, against finite differences of
# closed-form references, at and around every breakpoint, with the exact gradient and the
# paper's (6.11).

def _deadzone_reference(q, w):
    return np.where(q > w / 2, q - w / 2, np.where(q < -w / 2, q + w / 2, 0.0))


def _saturation_reference(q, c):
    return np.clip(q, -c, c)


def _backlash_p(q, w):
    return _backlash_reference(q, w, w / 2)[0]  # the loop's centred start s_0 = w/2


def _parameter_sensitivity(kind: str, q, par: float, gradient: str) -> tuple[np.ndarray, np.ndarray]:
    """``(∂p/∂par, mode)`` of the open sample loop over the input ``q`` (z = q exactly)."""
    from hansen_core.loop import LureLoop
    from hansen_core.model import ModelStructure
    loop = LureLoop(np.asarray(q, float), np.zeros(1), np.ones(1), ModelStructure(1, 1, kind), gradient)
    out = loop(np.array([0.3, 0.5, par]), jacobian=True)
    np.testing.assert_array_equal(out.z, q)
    return out.dp[2].copy(), out.mode.copy()


#: Each memoryless nonlinearity: its closed-form reference, a parameter, its breakpoints
#: (the backlash, whose edges move, has a test of its own below).
_PARAMETER_CASES = {
    "deadzone": (_deadzone_reference, 0.2, [0.1, -0.1]),
    "saturation": (_saturation_reference, 0.15, [0.15, -0.15]),
}


@pytest.mark.parametrize("gradient", ["exact", "paper"])
@pytest.mark.parametrize("kind", list(_PARAMETER_CASES))
def test_static_parameter_derivative_matches_finite_differences_at_its_breakpoints(kind, gradient):
    # Exactly on a breakpoint the sample belongs to the band (dead-zone) or the linear part
    # (saturation), which a larger parameter keeps it in: the derivative is the forward
    # difference in the parameter (0 in both cases). Around it (±1e-3 of the parameter, far
    # more than the step 1e-7) and far away, central differences. The paper's gradient
    # changes only the backlash: here it must equal the exact one.
    reference, par, corners = _PARAMETER_CASES[kind]
    delta, h = 1e-3 * par, 1e-7
    around = np.array([c + sign * delta for c in corners for sign in (1, -1)] + [0.0, 3 * par, -3 * par])
    on = np.array(corners)
    dp, _ = _parameter_sensitivity(kind, np.concatenate([on, around]), par, gradient)
    forward = (reference(on, par + h) - reference(on, par)) / h
    central = (reference(around, par + h) - reference(around, par - h)) / (2 * h)
    np.testing.assert_allclose(dp, np.concatenate([forward, central]), rtol=0, atol=1e-8)
    assert np.any(np.abs(central) > 0.4)  # outside the band the parameter moves p


@pytest.mark.parametrize("gradient", ["exact", "paper"])
def test_backlash_width_derivative_matches_finite_differences_on_and_near_its_edges(rng, gradient):
    # On the edges (dyadic inputs, so ties are exact: t = 1, 3, 6 on the edge s, t = 4, 7 on
    # s − w) a larger w keeps every tie stuck: an edge reached moving up stays and s − w
    # moves away from it; an edge reached moving down moves up by h, and s − w stays. So the
    # exact ∂p/∂w is the forward difference in w of the literal (6.2)-(6.3). Near the edges
    # (a random signal that crosses them, no sample within the step of an edge), the
    # central difference. The paper's (6.11) agrees with the differences where the backlash
    # moves and is 0 where it is stuck.
    w, h = 0.25, 1e-7
    on = np.array([0.0, 0.125, 0.375, 0.375, 0.125, 0.0, 0.25, 0.0, -0.25, 0.125, -0.5])
    near = w * (3.0 * np.cumsum(rng.standard_normal(400)) / 20.0 + rng.standard_normal(400))
    for ww in (w - h, w + h):  # the step switches no mode of `near`: its difference is a derivative
        np.testing.assert_array_equal(_backlash_reference(near, ww, ww / 2)[2],
                                      _backlash_reference(near, w, w / 2)[2])
    for q, fd in [(on, (_backlash_p(on, w + h) - _backlash_p(on, w)) / h),
                  (near, (_backlash_p(near, w + h) - _backlash_p(near, w - h)) / (2 * h))]:
        mode = _backlash_reference(q, w, w / 2)[2]
        dp, loop_mode = _parameter_sensitivity("backlash", q, w, gradient)
        np.testing.assert_array_equal(loop_mode, mode)
        expected = fd if gradient == "exact" else np.where(mode == 0, 0.0, fd)
        np.testing.assert_allclose(dp, expected, rtol=0, atol=1e-7)
        # not vacuous: stuck samples where the exact derivative is not 0, and every mode
        assert np.any((mode == 0) & (np.abs(fd) > 0.4)) and set(mode.tolist()) == {-1, 0, 1}


# --- the registry: one record per nonlinearity, every entry checked the same way ---------

from hansen_core.nonlinear import (DISPATCH_SOURCE, KINDS, NL_CODE, NL_PARAMETER,  # noqa: E402
                                   NONLINEARITIES, NONLINEARITY, STATIC_NONLINEARITIES, _apply)

#: A parameter value per kind for the checks below (inside every bound, breakpoints apart).
_CHECK_VALUE = 0.2


def _check_par(kind) -> np.ndarray:
    return np.array([_CHECK_VALUE * (1 + i) for i in range(len(kind.parameters))])


def _open_loop(kind, q, par, gradient="exact"):
    """The sample loop run open (z = q exactly) on a first-order model of ``kind`` with
    b = 0 (y = 0): its p, mode, final state and ∂p/∂(φ's parameters) rows."""
    from hansen_core.loop import LureLoop
    from hansen_core.model import ModelStructure
    structure = ModelStructure(1, 1, kind.name)
    loop = LureLoop(np.asarray(q, float), np.zeros(1), np.ones(1), structure, gradient)
    out = loop(np.concatenate([[0.3, 0.0], par]), jacobian=True)
    np.testing.assert_array_equal(out.z, q)
    return out.p.copy(), out.mode.copy(), out.state.copy(), out.dp[2:].copy()


def test_the_old_tables_are_the_registry():
    assert NONLINEARITIES == tuple(NONLINEARITY) == tuple(k.name for k in KINDS)
    assert NL_CODE == {k.name: k.code for k in KINDS} and len(set(NL_CODE.values())) == len(KINDS)
    assert NL_PARAMETER == {k.name: (k.parameters[0] if k.parameters else None) for k in KINDS}
    assert {n: NL_PARAMETER[n] for n in ("backlash", "deadzone", "saturation", "none")} == {
        "backlash": "w", "deadzone": "w", "saturation": "c", "none": None}
    assert STATIC_NONLINEARITIES == tuple(k.name for k in KINDS if k.static and k.parameters)
    assert {"deadzone", "saturation"} <= set(STATIC_NONLINEARITIES)
    assert "backlash" not in STATIC_NONLINEARITIES
    for k in KINDS:  # every kind has its branch in the generated dispatchers
        assert f"kind == {k.code}:  # {k.name}" in DISPATCH_SOURCE


@pytest.mark.parametrize("kind", KINDS, ids=[k.name for k in KINDS])
def test_every_entry_is_reachable_from_the_model_structure_and_the_cli(kind):
    from hansen_core import cli
    from hansen_core.model import ModelStructure
    st = ModelStructure(2, 2, kind.name)
    assert st.kind is kind and st.nl_code == kind.code
    assert st.param_names == ("a1", "a2", "b1", "b2") + kind.parameters
    assert st.default_theta0()[4:] == kind.default
    np.testing.assert_array_equal(st.lower_bounds()[4:], kind.projection_lower)
    assert st.infeasibility(np.array(st.default_theta0())) is None or kind.lower_open
    state, dstate = st.initial_state(np.array([0.1, 0.0, 0.4, 0.0, *_check_par(kind)]))
    assert state.shape == (kind.state_size,) and dstate.shape == (st.n_params, kind.state_size)
    parser = cli.build_parser()
    choices = {a.dest: a.choices for sub in parser._subparsers._group_actions[0].choices.values()
               for a in sub._actions if a.dest.endswith("nonlinearity") and a.choices}
    assert choices and all(kind.name in c for c in choices.values()), choices


@pytest.mark.parametrize("kind", [k for k in KINDS if k.breakpoints is not None],
                         ids=[k.name for k in KINDS if k.breakpoints is not None])
@pytest.mark.parametrize("gradient", ["exact", "paper"])
def test_every_static_entry_matches_finite_differences_at_and_around_its_breakpoints(kind, gradient):
    # For every static kind, at each breakpoint exactly, ±1e-3 around it and far away: the
    # sample loop's value equals the numpy path's; its slope ∂p/∂q and each parameter's
    # ∂p/∂par equal the difference quotient of the piece the sample belongs to — the side
    # whose mode is the sample's (central where both are).
    par = _check_par(kind)
    corners = np.array(kind.breakpoints(par), float)
    q = np.concatenate([corners, corners + 1e-3, corners - 1e-3, [0.0, 3.0, -3.0]])
    p, mode, _, dpar = _open_loop(kind, q, par, gradient)
    value, slope, numpy_mode, _ = _apply(kind.code, par, (), q)
    np.testing.assert_array_equal(p, value)
    np.testing.assert_array_equal(mode, numpy_mode)
    h = 1e-7

    def one_sided(f, x, m):
        """The difference quotient of f at x on the side(s) where the mode stays m."""
        (vp, mp), (vm, mm), (v0, _) = f(x + h), f(x - h), f(x)
        sides = [(vp - v0) / h] * int(mp == m) + [(v0 - vm) / h] * int(mm == m)
        assert sides, "a sample belongs to one of its neighbouring pieces"
        return sides[0] if len(sides) == 1 else (vp - vm) / (2 * h)

    def at(qq, pp):
        v, _, m, _ = _apply(kind.code, pp, (), [qq])
        return v[0], m[0]

    for t, qt in enumerate(q):
        assert slope[t] == pytest.approx(one_sided(lambda x: at(x, par), qt, mode[t]), abs=1e-6)
        for i in range(par.size):
            e = np.eye(par.size)[i]
            fd = one_sided(lambda x: at(qt, par + (x - par[i]) * e), par[i], mode[t])
            assert dpar[i, t] == pytest.approx(fd, abs=1e-6), (kind.name, qt, i)
    assert set(mode.tolist()) == ({1} if not kind.parameters else {-1, 0, 1})  # every piece visited


@pytest.mark.parametrize("kind", [k for k in KINDS if not k.static],
                         ids=[k.name for k in KINDS if not k.static])
def test_every_entry_with_state_matches_central_differences_and_runs_in_chunks(rng, kind):
    # A signal that visits every mode; no sample within the step of a mode change, so the
    # exact parameter derivative of the open loop is the central difference of p.
    par, h = _check_par(kind), 1e-7
    q = 2.0 * np.cumsum(rng.standard_normal(600)) / 25.0 * par[0] + par[0] * rng.standard_normal(600)
    p, mode, state, dpar = _open_loop(kind, q, par)
    assert set(mode.tolist()) == {-1, 0, 1}
    for i in range(par.size):
        e = h * np.eye(par.size)[i]
        (pp, mp, _, _), (pm, mm, _, _) = _open_loop(kind, q, par + e), _open_loop(kind, q, par - e)
        np.testing.assert_array_equal(mp, mode)
        np.testing.assert_array_equal(mm, mode)
        np.testing.assert_allclose(dpar[i], (pp - pm) / (2 * h), rtol=0, atol=1e-6)
    # the state vector: a run in two chunks, the second from the first's final state, is the
    # whole run — in the sample loop and on the numpy path
    from hansen_core.loop import LureLoop
    from hansen_core.model import ModelStructure
    structure = ModelStructure(1, 1, kind.name)
    theta = np.concatenate([[0.3, 0.0], par])
    for split in (0, 1, 257, q.size):
        first = LureLoop(q[:split], np.zeros(1), np.ones(1), structure)(theta)
        p1, s1 = first.p.copy(), first.state.copy()
        second = LureLoop(q[split:], np.zeros(1), np.ones(1), structure)(theta, state0=s1)
        np.testing.assert_array_equal(np.concatenate([p1, second.p]), p)
        np.testing.assert_array_equal(second.state, state)
        v1, _, _, n1 = _apply(kind.code, par, structure.initial_state(theta)[0], q[:split])
        v2, _, _, n2 = _apply(kind.code, par, n1, q[split:])
        np.testing.assert_array_equal(np.concatenate([v1, v2]), p)
        np.testing.assert_array_equal(n2, state)


def test_a_state_of_the_wrong_size_is_refused():
    from hansen_core.loop import LureLoop
    from hansen_core.model import ModelStructure
    loop = LureLoop(np.zeros(5), np.zeros(1), np.ones(1), ModelStructure())
    with pytest.raises(ValueError, match=r"`state0` must have 1 values for a backlash, got 2"):
        loop(np.array([0.2, 0.5, 0.1]), state0=[0.0, 1.0])


@pytest.mark.parametrize("kind, values, match", [
    ("saturation", [0.0], r"`theta0.c` must be > 0, got 0"),
    ("deadzone", [-0.1], r"`theta0.w` must be >= 0, got -0.1"),
    ("backlash", [0.1, 0.2], r"`theta0` must have 1 value\(s\) \(w\) for a backlash, got 2"),
], ids=["saturation-level", "deadzone-width", "too-many"])
def test_a_record_checks_its_parameters(kind, values, match):
    with pytest.raises(HansenError, match=match):
        NONLINEARITY[kind].check(values, "theta0.")
