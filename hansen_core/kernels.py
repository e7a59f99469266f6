"""The sample-by-sample recursion: the only loop over samples in the project.

Everything the method simulates is one linear loop closed through one
nonlinearity (a Lur'e system), sample by sample:

.. math::

    y_t &= -\\sum_{k=1}^{n_a} a_k y_{t-k} + \\sum_{k=1}^{n_b} b_k p_{t-k}
          \\qquad (\\text{the linear part } B/A \\text{ of } P(\\theta),\\ (6.1), (6.10)) \\\\
    \\sum_{k=0}^{m} d_k z_{t-k} &= x_t - \\sum_{k=0}^{m} c_k y_{t-k}
          \\qquad (\\text{the loop } V_l z = \\alpha - U_l P(\\theta) z,\\ (5.4)) \\\\
    p_t &= \\phi(z_t) \\qquad (\\text{the nonlinearity, e.g. backlash (6.2)-(6.3)})

``x`` is the exogenous input, filtered outside the loop: for the predictor it is
``V_l``'s denominator applied to α, for the closed-loop experiment it is
``dc r2 + nc (r1 - v)``, with ``c/d`` the controller in the loop. With ``c = 0``
and ``d = 1`` the loop is open (``z = x``), which gives the direct method and the
plain backlash.

For the predictor the same pass also runs the output filter
``ff β = fy y − fz φ0(z)``, i.e. β(θ) = D_l P(θ) z − N_l z (5.3) with ``D_l = fy/ff`` and
``N_l = fz/ff`` (φ0 the nominal nonlinearity, the identity for a linear P0).

The same function carries the forward sensitivities (5.5)-(5.6) with respect to
θ = [a_1..a_na, b_1..b_nb, nonlinearity parameter], and the gradient ψ of β(θ), see
:func:`lure_loop`. The output filter runs inside the loop rather than as ``lfilter``
afterwards because ψ has one row per parameter: filtered separately, the rows cost as
much as the loop itself.

The kernel is compiled with numba; ``lure_loop.py_func`` is the very same code,
uncompiled (:func:`uncompiled` swaps it in), which the tests run to check that compiled
and plain results agree.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
from numba import njit

__all__ = ["lure_loop", "NL_NONE", "NL_BACKLASH", "NL_DEADZONE", "NL_SATURATION",
           "GRAD_EXACT", "GRAD_PAPER", "OK", "warm_up", "uncompiled"]

NL_NONE, NL_BACKLASH, NL_DEADZONE, NL_SATURATION = 0, 1, 2, 3
GRAD_EXACT, GRAD_PAPER = 0, 1
#: Return value of :func:`lure_loop` when every sample stayed finite and bounded.
OK = -1


@njit(cache=True, nogil=True, inline="always")
def _static(kind, par, q):  # pragma: no cover - compiled; py_func is tested
    """``(φ0(q), φ0'(q))`` of a memoryless nominal nonlinearity (``NL_NONE``: the identity).

    The slope follows :func:`hansen_core.nonlinear.static_nonlinearity`: 1 where the
    output follows the input, 0 in the dead band or in saturation and on their corners.
    """
    if kind == NL_DEADZONE:
        half = 0.5 * par
        if q > half:
            return q - half, 1.0
        if q < -half:
            return q + half, 1.0
        return 0.0, 0.0
    if kind == NL_SATURATION:
        if q >= par:
            return par, 0.0
        if q <= -par:
            return -par, 0.0
        return q, 1.0
    return q, 1.0


@njit(cache=True, nogil=True)
def lure_loop(x, a, b, c, d, nl_kind, nl_par, s0, ds0, grad_mode, limit,  # pragma: no cover
              z, p, y, dz, dp, dy, mode,  # (compiled; its py_func is what the tests cover)
              has_out, fy, fz, ff, out_kind, out_par, beta, dbeta):
    """Run the Lur'e loop and, when ``dz.shape[0] > 0``, its sensitivities.

    Parameters
    ----------
    x : (N,) float array
        Exogenous input of the loop.
    a, b : tuples of floats
        Coefficients of the strictly proper linear part
        ``(b_1 z^{n_a-1} + ... + b_{n_b} z^{n_a-n_b}) / (z^{n_a} + a_1 z^{n_a-1} + ... + a_{n_a})``.
    c, d : tuples of floats of equal length m+1, d[0] != 0
        Loop controller ``c(z)/d(z)`` in descending powers of z (aligned).
    nl_kind : int
        ``NL_NONE`` (p = z), ``NL_BACKLASH`` (6.2)-(6.3), ``NL_DEADZONE``, ``NL_SATURATION``.
    nl_par : float
        Backlash or dead-zone width, or saturation level.
    s0 : float
        Backlash edge before the first sample (centred: ``nl_par / 2``).
    ds0 : (n_theta,) float array
        Derivative of ``s0`` with respect to θ.
    grad_mode : int
        ``GRAD_EXACT`` carries the edge derivative through stuck samples
        (``ds_t = ds_{t-1}``); ``GRAD_PAPER`` uses (6.11): zero while stuck.
    limit : float
        ``|z_t|`` above this (or a non-finite value) stops the loop as diverged.
    z, p, y : (N,) float arrays, written
        Loop signal (the plant or model input), nonlinearity output, linear output.
    dz, dp, dy : (n_theta, N) float arrays, written
        Their derivatives with respect to θ, one row per parameter; ``n_theta = 0``
        skips the sensitivities.
    mode : (N,) int8 array, written
        +1 moving up / upper region, -1 moving down / lower region, 0 stuck / inside.
    has_out : bool
        Whether to run the output filter in the same pass.
    fy, fz, ff : tuples of floats of equal length q+1, ff[0] != 0
        The output filter ``ff β = fy y − fz φ0(z)`` in powers of z^-1: for the
        predictor, β(θ) = D_l y − N_l z (5.3) with ``D_l = fy/ff`` and ``N_l = fz/ff``.
        Ignored (any one-element tuples will do) without ``has_out``: the experiment
        and the direct method.
    out_kind, out_par : int, float
        The nominal nonlinearity φ0 before ``fz`` (``NL_NONE``, ``NL_DEADZONE`` or
        ``NL_SATURATION``) and its parameter.
    beta : (N,) float array, written
        The output β (5.3), with ``has_out``.
    dbeta : (n_theta, N) float array, written
        Its derivatives ψ = D_l ∂y − N_l ∂z (5.5), with ``ΔN_l = (fz/ff) φ0'(z)``.

    Returns
    -------
    diverged_at : int
        ``OK`` (-1) or the first sample index at which the loop left ``limit``.
    s_final : float
        Backlash edge after the last sample (for chunked runs).

    Notes
    -----
    Sensitivities, for parameter j with unit vector e_j:

    * ``dy_t = -sum a_k dy_{t-k} + sum b_k dp_{t-k} - y_{t-k}[j = a_k] + p_{t-k}[j = b_k]``
    * ``d_0 dz_t = -sum_{k>=0} c_k dy_{t-k} - sum_{k>=1} d_k dz_{t-k}``        (5.6)
    * backlash, moving up: ``ds_t = dz_t``; moving down: ``ds_t = dz_t + e_w``;
      stuck: ``ds_t = ds_{t-1}`` (exact) — and ``dp_t = ds_t - e_w / 2``; the
      paper's (6.11) sets ``dp_t = 0`` while stuck instead.
    * dead-zone of width w: ``dp = dz -/+ e_w / 2`` outside, 0 inside; saturation
      at level c: ``dp = dz`` inside, ``±e_c`` outside.

    The coefficients are tuples, not arrays, for speed: a tuple's length is part of the
    compiled signature, so every short sum over past samples below has a constant trip
    count and is unrolled, and the coefficients stay in registers. That halves the time
    of a run with sensitivities (benchmarks/README.md). Each new combination of orders
    compiles once, in one to two seconds, and is cached on disk. Sums over past samples stop
    at t = 0: the loop starts at rest.
    """
    n = x.shape[0]
    na = len(a)
    nb = len(b)
    m = len(d) - 1
    q = len(ff) - 1 if has_out else -1
    nth = dz.shape[0]
    jn = na + nb  # index of the nonlinearity parameter in theta
    half = 0.5 * nl_par
    paper = grad_mode == GRAD_PAPER
    s = s0
    ds = np.empty(nth)
    for j in range(nth):
        ds[j] = ds0[j]
    inv_d0 = 1.0 / d[0]
    inv_f0 = 1.0 / ff[0]
    for t in range(n):
        # the linear part (strictly proper: uses p up to t-1)
        acc = 0.0
        for k in range(1, na + 1):
            if k <= t:
                acc -= a[k - 1] * y[t - k]
        for k in range(1, nb + 1):
            if k <= t:
                acc += b[k - 1] * p[t - k]
        yt = acc
        y[t] = yt
        # the loop: d * z = x - c * y
        acc = x[t] - c[0] * yt
        for k in range(1, m + 1):
            if k <= t:
                acc -= c[k] * y[t - k] + d[k] * z[t - k]
        zt = acc * inv_d0
        z[t] = zt
        if not (abs(zt) <= limit):
            return t, s
        # the nonlinearity
        if nl_kind == NL_BACKLASH:
            if zt > s:
                s = zt
                mt = 1
            elif zt < s - nl_par:
                s = zt + nl_par
                mt = -1
            else:
                mt = 0
            p[t] = s - half
        elif nl_kind == NL_DEADZONE:
            mt = 1 if zt > half else (-1 if zt < -half else 0)
            p[t] = zt - half if mt == 1 else (zt + half if mt == -1 else 0.0)
        elif nl_kind == NL_SATURATION:
            mt = 1 if zt > nl_par else (-1 if zt < -nl_par else 0)
            p[t] = nl_par if mt == 1 else (-nl_par if mt == -1 else zt)
        else:
            mt = 1
            p[t] = zt
        mode[t] = mt
        # the output filter: ff β = fy y − fz φ0(z) (5.3)
        sl0 = 1.0
        if has_out:
            v0, sl0 = _static(out_kind, out_par, zt)
            acc = fy[0] * yt - fz[0] * v0
            for k in range(1, q + 1):
                if k <= t:
                    v, _ = _static(out_kind, out_par, z[t - k])
                    acc += fy[k] * y[t - k] - fz[k] * v - ff[k] * beta[t - k]
            beta[t] = acc * inv_f0
        # the sensitivities, one parameter at a time, this sample's values kept in registers
        for j in range(nth):
            ej = 1.0 if j == jn else 0.0  # the unit vector of the nonlinearity parameter
            acc = 0.0
            for k in range(1, na + 1):
                if k <= t:
                    acc -= a[k - 1] * dy[j, t - k]
            for k in range(1, nb + 1):
                if k <= t:
                    acc += b[k - 1] * dp[j, t - k]
            if j < na:  # the explicit term of a_(j+1): -y_(t-j-1)
                if j < t:
                    acc -= y[t - j - 1]
            elif j < jn:  # of b_(j-na+1): +p_(t-j+na-1)
                if j - na < t:
                    acc += p[t - j + na - 1]
            dyt = acc
            dy[j, t] = dyt
            acc = -c[0] * dyt  # (5.6)
            for k in range(1, m + 1):
                if k <= t:
                    acc -= c[k] * dy[j, t - k] + d[k] * dz[j, t - k]
            dzt = acc * inv_d0
            dz[j, t] = dzt
            if nl_kind == NL_BACKLASH:
                dsj = ds[j]
                dsj = dzt if mt == 1 else dsj
                dsj = dzt + ej if mt == -1 else dsj
                ds[j] = dsj
                dpt = dsj - 0.5 * ej
                dpt = 0.0 if (paper and mt == 0) else dpt
            elif nl_kind == NL_DEADZONE:
                dpt = 0.0 if mt == 0 else dzt - 0.5 * mt * ej
            elif nl_kind == NL_SATURATION:
                dpt = dzt if mt == 0 else mt * ej
            else:
                dpt = dzt
            dp[j, t] = dpt
            if has_out:  # ψ = D_l ∂y − N_l ∂z (5.5), with ΔN_l = N_l φ0'(z)
                acc = fy[0] * dyt - fz[0] * sl0 * dzt
                for k in range(1, q + 1):
                    if k <= t:
                        _, slope = _static(out_kind, out_par, z[t - k])
                        acc += fy[k] * dy[j, t - k] - fz[k] * slope * dz[j, t - k] - ff[k] * dbeta[j, t - k]
                dbeta[j, t] = acc * inv_f0
    return OK, s


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the kernel for the paper's example.

    Runs the experiment, the Hansen predictor with its gradient and the direct method
    on a few samples, through the same code as a real run, so that exactly the
    signatures they use are compiled. Other model orders compile on first use.
    """
    from .experiment import ExperimentSettings, simulate  # here: they import this module
    from .factors import coprime_factors
    from .identify import DirectProblem, HansenProblem

    data = simulate(ExperimentSettings(n=16))
    theta = np.array([0.2, 0.5, 0.1])
    for problem in (HansenProblem(data, coprime_factors()), DirectProblem(data)):
        problem.residual(theta)  # a run without the gradient has the same signature


@contextlib.contextmanager
def uncompiled() -> Iterator[None]:
    """Run the very same kernel source as plain Python (``py_func``) inside this block.

    For checking that compiled and plain results agree, and for measuring what the
    compilation buys; everything that calls the kernel through this module follows.
    """
    global lure_loop, _static
    compiled = lure_loop, _static
    lure_loop, _static = (getattr(f, "py_func", f) for f in compiled)  # nesting is harmless
    try:
        yield
    finally:
        lure_loop, _static = compiled
