"""Tests of hansen_core.kernels (the one sample loop) and its wrapper hansen_core.loop."""

from __future__ import annotations

import numpy as np
import pytest

from hansen_core import _jit, kernels
from hansen_core.loop import LureLoop, OutputFilter
from hansen_core.model import ModelStructure
from hansen_core.nonlinear import NL_BACKLASH, NL_CODE

def _by_sample(sens: np.ndarray, n: int) -> np.ndarray:
    """Sensitivities as (N, n_theta), whichever of the two layouts the loop uses
    (the kernel's work-array layout is an implementation detail)."""
    return sens if sens.shape[0] == n else sens.T


def _run_plain(fun, x, a, b, c, d, kind, par, s0, limit=1e12):
    """Call the kernel ``fun`` without sensitivities: (0, 0) sensitivity arrays mean
    n_theta = 0 in either layout. ``s0``: the backlash edge, the state of one float; the
    kernel writes the final state into the array it is given."""
    n = x.size
    z, p, y, mode = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, np.int8)
    none = np.zeros((0, 0))
    state = np.array([s0], dtype=float)
    a, b, c, d = [tuple(float(v) for v in poly) for poly in (a, b, c, d)]
    status = fun(x, kernels.Linear(a, b), kernels.Loop(c, d, 0, (0.0,), np.zeros(n)),
                 kernels.Nonlinearity(kind, (float(par),), state, np.zeros((0, 1)), False),
                 kernels.NO_OUTPUT, kernels.Signals(z, p, y, mode, np.zeros(0), np.zeros(n), np.zeros(n)),
                 kernels.Sensitivities(none, none.copy(), none.copy(), none.copy()), limit)
    return status, float(state[0]), dict(z=z, p=p, y=y, mode=mode)


def _loop_outputs(loop: LureLoop, theta) -> dict:
    out = loop(np.asarray(theta, float), jacobian=True)
    n = out.z.size
    res = dict(z=out.z.copy(), p=out.p.copy(), y=out.y.copy(), mode=out.mode.copy(),
               dz=_by_sample(out.dz, n).copy(), dy=_by_sample(out.dy, n).copy(),
               s_final=out.s_final, diverged_at=out.diverged_at)
    if out.beta is not None:
        res.update(beta=out.beta.copy(), dbeta=_by_sample(out.dbeta, n).copy())
    return res


# A small closed loop with sensitivities: second-order linear part (na = nb = 2), a
# biproper loop controller c/d = (0.8z − 0.4)/(z − 0.2), a second-order output filter
# (the predictor's β = D_l y − N_l φ0(z)) with each nominal nonlinearity φ0, every model
# nonlinearity and both gradient modes. ``kernels.uncompiled()`` swaps in the plain
# ``py_func`` inside the same LureLoop, so both run on identical arguments.
_OUTPUT = (np.array([1.0, 0.1, -0.06]), np.array([0.0, 0.6, 0.3]), np.array([1.0, 1.2, 0.35]))


@pytest.mark.parametrize("nl, gradient, theta, phi0", [
    ("backlash", "exact", [-0.5, 0.2, 0.4, 0.1, 0.1], "none"),
    ("backlash", "paper", [-0.5, 0.2, 0.4, 0.1, 0.1], "none"),
    ("backlash", "exact", [-0.5, 0.2, 0.4, 0.1, 0.1], "deadzone"),
    ("deadzone", "exact", [-0.5, 0.2, 0.4, 0.1, 0.1], "saturation"),
    ("saturation", "exact", [-0.5, 0.2, 0.4, 0.1, 0.15], "none"),
    ("none", "exact", [-0.5, 0.2, 0.4, 0.1], "none"),
], ids=["backlash-exact", "backlash-paper", "backlash-phi0-deadzone", "deadzone-phi0-saturation",
        "saturation", "none"])
def test_compiled_kernel_equals_uncompiled_py_func(rng, nl, gradient, theta, phi0):
    x = 0.2 * rng.standard_normal(300)
    output = OutputFilter(*_OUTPUT, NL_CODE[phi0], 0.1)
    loop = LureLoop(x, np.array([0.8, -0.4]), np.array([1.0, -0.2]), ModelStructure(2, 2, nl),
                    gradient, output)
    compiled = _loop_outputs(loop, theta)
    with kernels.uncompiled():
        assert not hasattr(kernels.lure_loop, "py_func")
        plain = _loop_outputs(loop, theta)
    assert hasattr(kernels.lure_loop, "py_func")  # restored
    assert compiled["diverged_at"] is None and plain["diverged_at"] is None
    assert compiled["s_final"] == pytest.approx(plain["s_final"], rel=1e-13, abs=1e-15)
    for key in ("z", "p", "y", "dz", "dy", "beta", "dbeta"):
        np.testing.assert_allclose(compiled[key], plain[key], rtol=1e-12, atol=1e-14, err_msg=key)
    np.testing.assert_array_equal(compiled["mode"], plain["mode"])
    if nl != "none":
        assert set(np.unique(compiled["mode"])) == {-1, 0, 1}  # every branch was run
    assert np.all(np.any(compiled["dy"] != 0.0, axis=0))   # every sensitivity was exercised
    assert np.all(np.any(compiled["dbeta"] != 0.0, axis=0))


@pytest.mark.parametrize("phi0", ["none", "deadzone", "saturation"])
def test_output_filter_is_the_recursion_of_beta_and_its_sensitivities(rng, phi0):
    # ff β = fy y − fz φ0(z) run in the loop equals lfilter applied afterwards, and its
    # sensitivities are fy/ff ∂y − fz/ff φ0'(z) ∂z: (5.3) and (5.5) with D_l = fy/ff, N_l = fz/ff.
    from scipy.signal import lfilter

    from hansen_core.nonlinear import static_nonlinearity
    x = 0.2 * rng.standard_normal(400)
    loop = LureLoop(x, np.array([0.8, -0.4]), np.array([1.0, -0.2]), ModelStructure(1, 1, "backlash"),
                    "exact", OutputFilter(*_OUTPUT, NL_CODE[phi0], 0.1))
    out = loop(np.array([0.3, 0.6, 0.08]), jacobian=True)
    fy, fz, ff = _OUTPUT
    if phi0 == "none":
        v, slope = out.z, np.ones_like(out.z)
    else:
        v, slope = static_nonlinearity(phi0, 0.1, out.z)
    if phi0 != "none":
        assert 0 < slope.sum() < slope.size  # both pieces of φ0 are visited
    np.testing.assert_allclose(out.beta, lfilter(fy, ff, out.y) - lfilter(fz, ff, v),
                               rtol=1e-12, atol=1e-14)
    ref = lfilter(fy, ff, out.dy, axis=-1) - lfilter(fz, ff, slope * out.dz, axis=-1)
    np.testing.assert_allclose(out.dbeta, ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("fun", [kernels.lure_loop, kernels.lure_loop.py_func],
                         ids=["compiled", "py_func"])
@pytest.mark.parametrize("bad", [1e6, np.nan, np.inf], ids=["too-large", "nan", "inf"])
def test_divergence_is_reported_at_the_first_bad_sample(fun, bad):
    x = np.full(10, 0.1)
    x[5] = bad
    status, _, out = _run_plain(fun, x, [0.2], [0.5], [1.0], [1.0], NL_BACKLASH, 0.1, 0.05,
                                limit=1e3)
    assert status == 5
    assert np.all(np.isfinite(out["z"][:5]))


@pytest.mark.parametrize("fun", [kernels.lure_loop, kernels.lure_loop.py_func],
                         ids=["compiled", "py_func"])
def test_open_loop_kernel_is_the_backlash_followed_by_the_linear_part(rng, fun):
    # c = 0, d = 1: z = x, p = backlash(x), y_t = −a y_{t−1} + b p_{t−1}.
    x = 0.1 * rng.standard_normal(200)
    status, s_final, out = _run_plain(fun, x, [0.2], [0.5], [0.0], [1.0], NL_BACKLASH,
                                      0.1, 0.05)
    assert status == kernels.OK
    np.testing.assert_array_equal(out["z"], x)
    y_ref = np.zeros_like(x)
    for t in range(1, x.size):
        y_ref[t] = -0.2 * y_ref[t - 1] + 0.5 * out["p"][t - 1]
    np.testing.assert_allclose(out["y"], y_ref, rtol=1e-13, atol=1e-16)
    assert s_final == pytest.approx(out["p"][-1] + 0.05, abs=1e-15)


def test_open_loop_backlash_width_sensitivity_closed_form():
    # Open loop (c = 0, d = 1) with a = 0, b = 1, so y_t = p_{t−1} and ∂y_t/∂w = ∂p_{t−1}/∂w.
    # From (6.2)-(6.3): moving up ∂p/∂w = −1/2, moving down +1/2 (the values of (6.11)).
    # Stuck, the edge is unchanged, so exactly ∂p_t/∂w = ∂s_{t−1}/∂w − 1/2: −1/2 after an
    # up move, +1/2 after a down move, 0 from the centred start (∂s_0/∂w = 1/2).
    # (6.11) instead sets 0 on every stuck sample: exactly where the two variants differ.
    q = np.array([0.0, 0.3, 0.27, 0.21, 0.15, 0.18, 0.3, 0.25, 0.0])
    modes = [0, 1, 0, 0, -1, 0, 1, 0]
    dp_w = {"exact": [0.0, -0.5, -0.5, -0.5, 0.5, 0.5, -0.5, -0.5],
            "paper": [0.0, -0.5, 0.0, 0.0, 0.5, 0.0, -0.5, 0.0]}
    for gradient, expected in dp_w.items():
        loop = LureLoop(q, np.zeros(1), np.ones(1), ModelStructure(), gradient)
        out = _loop_outputs(loop, [0.0, 1.0, 0.1])
        np.testing.assert_array_equal(out["mode"][:-1], modes)
        np.testing.assert_array_equal(out["dy"][1:, 2], expected, err_msg=gradient)
        np.testing.assert_array_equal(out["dz"], 0.0)


@pytest.mark.parametrize("nl, theta", [
    ("backlash", [0.3, 0.6, 0.08]), ("deadzone", [0.3, 0.6, 0.08]),
    ("saturation", [0.3, 0.6, 0.12]), ("none", [0.3, 0.6]),
], ids=["backlash", "deadzone", "saturation", "none"])
def test_exact_sensitivities_match_central_differences(rng, central_difference, nl, theta):
    # Closed loop with the first-order controller (0.8z − 0.4)/(z − 0.2); the signals are
    # piecewise smooth in θ, and the mode sequence is checked to be the same at every
    # perturbed θ, so the difference quotients stay on one smooth piece. Measure: the
    # relative error per parameter, ‖dy_j − fd_j‖₂ / ‖fd_j‖₂ (per-sample relative errors
    # are meaningless where a sensitivity crosses zero).
    x = 0.2 * rng.standard_normal(400)
    loop = LureLoop(x, np.array([0.8, -0.4]), np.array([1.0, -0.2]), ModelStructure(1, 1, nl))
    base = _loop_outputs(loop, theta)
    modes = []

    def y_of(th):
        out = loop(th)
        modes.append(out.mode.copy())
        return out.y.copy()

    fd = central_difference(y_of, np.array(theta))
    assert all(np.array_equal(m, base["mode"]) for m in modes)
    err = np.linalg.norm(base["dy"] - fd, axis=0) / np.linalg.norm(fd, axis=0)
    assert np.all(err < 1e-6), err


def test_lure_loop_is_deterministic_across_reuse_of_its_work_arrays(rng):
    x = 0.2 * rng.standard_normal(100)
    loop = LureLoop(x, np.array([1.0]), np.array([1.0]), ModelStructure())
    first = _loop_outputs(loop, [0.2, 0.5, 0.1])
    _loop_outputs(loop, [0.1, 0.4, 0.0])
    again = _loop_outputs(loop, [0.2, 0.5, 0.1])
    for key in ("z", "p", "y", "dz", "dy", "mode"):
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)


def test_lure_loop_without_jacobian_gives_the_same_signals(rng):
    x = 0.2 * rng.standard_normal(100)
    loop = LureLoop(x, np.array([1.0]), np.array([1.0]), ModelStructure())
    y = _loop_outputs(loop, [0.2, 0.5, 0.1])["y"]
    without = loop(np.array([0.2, 0.5, 0.1]))
    assert without.dz is None and without.dy is None
    np.testing.assert_array_equal(without.y, y)


def test_lure_loop_reports_divergence_of_an_unstable_loop(rng):
    # θ = [1.5, 0.5, 0] with C = 1: closed-loop pole at z = −(a + b) = −2, so |z_t| grows
    # like 2^t and leaves the loop's limit 1e10·(max|x| + 1) within about 40 samples.
    x = 0.1 * rng.standard_normal(200)
    out = LureLoop(x, np.array([1.0]), np.array([1.0]), ModelStructure())(np.array([1.5, 0.5, 0.0]))
    assert out.diverged_at is not None and 20 < out.diverged_at < 60


_WARM_UP_CHECK = """
import json
from hansen_core import identify, kernels, simulate, warm_up
fresh = list(kernels.lure_loop.signatures)
warm_up()
warmed = sorted(map(str, kernels.lure_loop.signatures))
data = simulate()
for method in ("hansen", "direct"):
    identify(data, method=method, iterations=2)
after = sorted(map(str, kernels.lure_loop.signatures))
print(json.dumps({"fresh": fresh, "warmed": warmed, "after": after}))
"""


def test_warm_up_compiles_what_a_run_of_the_paper_example_uses(tmp_path):
    # In a fresh interpreter with an empty numba cache (NUMBA_CACHE_DIR), so that nothing is
    # compiled or loaded before: warm_up compiles the kernel, and a Hansen and a direct
    # identification of the paper's example afterwards add no new compiled signature —
    # warm-up compiled exactly what they run. (In this process earlier tests have compiled
    # the signatures already, which would make the check vacuous.)
    import json
    import os
    import subprocess
    import sys
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "NUMBA_DISABLE_JIT": "0"}
    proc = subprocess.run([sys.executable, "-c", _WARM_UP_CHECK], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["fresh"] == []
    # the predictor (with its output recursion) and the open loop (experiment, direct method)
    assert len(got["warmed"]) >= 2
    assert got["after"] == got["warmed"]
    # the signatures were compiled in this run and written to the empty cache
    assert any(path.name.startswith("kernels.lure_loop") for path in cache.rglob("*.nbi")), \
        sorted(p.name for p in cache.rglob("*"))


def test_uncompiled_nests_and_restores_the_compiled_kernel():
    _jit.materialize()
    compiled = kernels.lure_loop
    with kernels.uncompiled():
        with kernels.uncompiled():
            assert kernels.lure_loop is compiled.py_func
        assert kernels.lure_loop is compiled.py_func
    assert kernels.lure_loop is compiled


def test_output_filter_refuses_unequal_lengths_and_a_zero_leading_coefficient():
    with pytest.raises(ValueError, match="equal, nonzero length"):
        OutputFilter(np.ones(2), np.ones(3), np.ones(2))
    with pytest.raises(ValueError, match=r"ff\[0\] != 0"):
        OutputFilter(np.ones(2), np.ones(2), np.array([0.0, 1.0]))


def test_a_diverged_run_returns_no_output_gradient(rng):
    x = 0.1 * rng.standard_normal(200)
    loop = LureLoop(x, np.array([1.0]), np.array([1.0]), ModelStructure(), "exact",
                    OutputFilter(*_OUTPUT))
    out = loop(np.array([1.5, 0.5, 0.0]), jacobian=True)  # closed-loop pole at z = -2
    assert out.diverged_at is not None and out.dbeta is None

