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

The same function carries the forward sensitivities (5.5)-(5.6) with respect to
θ = [a_1..a_na, b_1..b_nb, nonlinearity parameter], see :func:`lure_loop`.

The kernel is compiled with numba; ``lure_loop.py_func`` is the very same code,
uncompiled, which the tests run to check that compiled and plain results agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["lure_loop", "NL_NONE", "NL_BACKLASH", "NL_DEADZONE", "NL_SATURATION",
           "GRAD_EXACT", "GRAD_PAPER", "OK", "warm_up"]

NL_NONE, NL_BACKLASH, NL_DEADZONE, NL_SATURATION = 0, 1, 2, 3
GRAD_EXACT, GRAD_PAPER = 0, 1
#: Return value of :func:`lure_loop` when every sample stayed finite and bounded.
OK = -1


@njit(cache=True, nogil=True)
def lure_loop(x, a, b, c, d, nl_kind, nl_par, s0, ds0, grad_mode, limit,
              z, p, y, dz, dp, dy, mode):  # pragma: no cover - compiled; py_func is tested
    """Run the Lur'e loop and, when ``dz.shape[0] > 0``, its sensitivities.

    Parameters
    ----------
    x : (N,) float array
        Exogenous input of the loop.
    a, b : float arrays
        Coefficients of the strictly proper linear part
        ``(b_1 z^{n_a-1} + ... + b_{n_b} z^{n_a-n_b}) / (z^{n_a} + a_1 z^{n_a-1} + ... + a_{n_a})``.
    c, d : float arrays of equal length m+1, d[0] != 0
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
        Their derivatives with respect to θ, one row per parameter (so that the
        filters applied afterwards run over contiguous rows); ``n_theta = 0`` skips
        the sensitivities.
    mode : (N,) int8 array, written
        +1 moving up / upper region, -1 moving down / lower region, 0 stuck / inside.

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
    """
    n = x.shape[0]
    na = a.shape[0]
    nb = b.shape[0]
    m = d.shape[0] - 1
    nth = dz.shape[0]
    jn = na + nb  # index of the nonlinearity parameter in theta
    half = 0.5 * nl_par
    s = s0
    ds = np.empty(nth)
    for j in range(nth):
        ds[j] = ds0[j]
    d0 = d[0]
    for t in range(n):
        # linear part (strictly proper: uses p up to t-1)
        acc = 0.0
        for k in range(1, na + 1):
            if t - k >= 0:
                acc -= a[k - 1] * y[t - k]
        for k in range(1, nb + 1):
            if t - k >= 0:
                acc += b[k - 1] * p[t - k]
        y[t] = acc
        # loop: d * z = x - c * y
        acc = x[t]
        for k in range(m + 1):
            if t - k >= 0:
                acc -= c[k] * y[t - k]
        for k in range(1, m + 1):
            if t - k >= 0:
                acc -= d[k] * z[t - k]
        zt = acc / d0
        z[t] = zt
        if not (abs(zt) <= limit):
            return t, s
        # sensitivities of y and z
        for j in range(nth):
            acc = 0.0
            for k in range(1, na + 1):
                if t - k >= 0:
                    acc -= a[k - 1] * dy[j, t - k]
                    if j == k - 1:
                        acc -= y[t - k]
            for k in range(1, nb + 1):
                if t - k >= 0:
                    acc += b[k - 1] * dp[j, t - k]
                    if j == na + k - 1:
                        acc += p[t - k]
            dy[j, t] = acc
            acc = 0.0
            for k in range(m + 1):
                if t - k >= 0:
                    acc -= c[k] * dy[j, t - k]
            for k in range(1, m + 1):
                if t - k >= 0:
                    acc -= d[k] * dz[j, t - k]
            dz[j, t] = acc / d0
        # the nonlinearity and its sensitivities
        if nl_kind == NL_BACKLASH:
            if zt > s:
                s = zt
                mode[t] = 1
                for j in range(nth):
                    ds[j] = dz[j, t]
            elif zt < s - nl_par:
                s = zt + nl_par
                mode[t] = -1
                for j in range(nth):
                    ds[j] = dz[j, t] + (1.0 if j == jn else 0.0)
            else:
                mode[t] = 0
            p[t] = s - half
            for j in range(nth):
                ew = 0.5 if j == jn else 0.0
                if mode[t] == 0 and grad_mode == GRAD_PAPER:
                    dp[j, t] = 0.0
                else:
                    dp[j, t] = ds[j] - ew
        elif nl_kind == NL_DEADZONE:
            if zt > half:
                p[t] = zt - half
                mode[t] = 1
                for j in range(nth):
                    dp[j, t] = dz[j, t] - (0.5 if j == jn else 0.0)
            elif zt < -half:
                p[t] = zt + half
                mode[t] = -1
                for j in range(nth):
                    dp[j, t] = dz[j, t] + (0.5 if j == jn else 0.0)
            else:
                p[t] = 0.0
                mode[t] = 0
                for j in range(nth):
                    dp[j, t] = 0.0
        elif nl_kind == NL_SATURATION:
            if zt > nl_par:
                p[t] = nl_par
                mode[t] = 1
                for j in range(nth):
                    dp[j, t] = 1.0 if j == jn else 0.0
            elif zt < -nl_par:
                p[t] = -nl_par
                mode[t] = -1
                for j in range(nth):
                    dp[j, t] = -1.0 if j == jn else 0.0
            else:
                p[t] = zt
                mode[t] = 0
                for j in range(nth):
                    dp[j, t] = dz[j, t]
        else:
            p[t] = zt
            mode[t] = 1
            for j in range(nth):
                dp[j, t] = dz[j, t]
    return OK, s


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the kernel for the types used."""
    n = 4
    x = np.zeros(n)
    one = np.ones(1)
    lure_loop(x, one * 0.1, one, one, one, NL_BACKLASH, 0.1, 0.05, np.zeros(3), GRAD_EXACT, 1e12,
              np.empty(n), np.empty(n), np.empty(n), np.empty((3, n)), np.empty((3, n)),
              np.empty((3, n)), np.empty(n, np.int8))
