"""The sample-by-sample recursion: the only loop over samples in the project.

Everything the method simulates is one linear loop closed through one
nonlinearity (a Lur'e system), sample by sample:

.. math::

    y_t &= -\\sum_{k=1}^{n_a} a_k y_{t-k} + \\sum_{k=1}^{n_b} b_k p_{t-k}
          \\qquad (\\text{the linear part } B/A \\text{ of } P(\\theta),\\ (6.1), (6.10)) \\\\
    \\sum_{k=0}^{m} d_k z_{t-k} &= x_t - \\sum_{k=0}^{m} c_k h_{t-k}, \\quad
          h_t = -\\phi_c(e_t - y_t)
          \\qquad (\\text{the loop } V_l z = \\alpha + U_l(-P(\\theta) z),\\ (5.4)) \\\\
    p_t &= \\phi(z_t; s_{t-1}) \\qquad (\\text{the nonlinearity and its state } s,
          \\text{ e.g. backlash (6.2)-(6.3)})

``x`` is the exogenous input, filtered outside the loop: for the predictor it is
``V_l``'s denominator applied to α, for the closed-loop experiment it is
``dc r2 + nc (r1 - v)``, with ``c/d`` the controller in the loop. With ``c = 0``
and ``d = 1`` the loop is open (``z = x``), which gives the direct method.

A nonlinear controller ``C = C_lin ∘ φ_c`` (a static φ_c on the control error, so that
``U_l = U_lin ∘ φ_c`` is nonlinear and ``V_l`` linear) enters through ``h``: φ_c acts on
``e_t − y_t`` with ``e = r1 − v`` in the experiment (then ``x = dc r2``) and ``e = 0`` in
the predictor, whose loop is (5.4) ``z = V_l⁻¹(α + U_l(−P(θ) z))``. For a linear controller
φ_c is the identity and ``e = 0``, so ``h = y`` exactly and the loop is the linear one.

For the predictor the same pass also runs the output recursion
``ff β = fy y − fz φ0(z)``, i.e. β(θ) = D_l P(θ) z − N_l z (5.3) with ``D_l = fy/ff`` and
``N_l = fz/ff`` (φ0 the nominal nonlinearity, the identity for a linear P0), and the
forward sensitivities (5.5)-(5.6) with respect to θ = [a_1..a_na, b_1..b_nb, nonlinearity
parameters]. The output recursion runs inside the loop rather than as ``lfilter``
afterwards because ψ has one row per parameter: filtered separately, the rows cost as
much as the loop itself.

Each of the three recursions is one named function below — :func:`model_sample` (5.4),
:func:`output_sample` (5.3), :func:`sensitivity_sample` (5.5)-(5.6) — and the
nonlinearity is :func:`hansen_core.nonlinear.step` / :func:`~hansen_core.nonlinear.derivative`
(dispatchers generated from the registry :data:`hansen_core.nonlinear.NONLINEARITY`, the nominal
φ0 through :func:`~hansen_core.nonlinear.static_step` / :func:`~hansen_core.nonlinear.slope`);
numba inlines them all into :func:`lure_loop`. The nonlinearity's parameters are a small tuple
of floats and its state a small float array (a backlash has one parameter and one float of
state, its edge), so a kind with several parameters or more state runs through the same loop.
The arguments come in named groups (:class:`Linear`, :class:`Loop`, :class:`Nonlinearity`,
:class:`OutputRecursion`, :class:`Signals`, :class:`Sensitivities`).

The kernel is compiled with numba, on first use (:mod:`hansen_core._jit`: importing numba
is left to the first run); ``lure_loop.py_func`` is the very same code,
uncompiled (:func:`uncompiled` swaps it and its helpers in), which the tests run to
check that compiled and plain results agree.
"""

from __future__ import annotations

import contextlib
from collections import namedtuple
from collections.abc import Iterator

from . import nonlinear
from ._jit import materialize, njit
from .nonlinear import derivative, slope, static_step, step

__all__ = ["lure_loop", "model_sample", "output_sample", "sensitivity_sample", "Linear", "Loop",
           "Nonlinearity", "OutputRecursion", "Signals", "Sensitivities", "OK", "uncompiled",
           "NO_OUTPUT"]

#: Return value of :func:`lure_loop` when every sample stayed finite and bounded.
OK = -1

#: The strictly proper linear part B/A: ``a = (a_1..a_na)``, ``b = (b_1..b_nb)`` (tuples of
#: floats), ``(b_1 z^{na-1} + ... + b_nb z^{na-nb}) / (z^na + a_1 z^{na-1} + ... + a_na)``.
Linear = namedtuple("Linear", ["a", "b"])
#: The loop ``d z = x − c h`` with ``h = −φ_c(e − y)``: the controller's linear part
#: ``c(z)/d(z)`` aligned to one length m+1 in descending powers of z, ``d[0] != 0`` (tuples of
#: floats), the static nonlinearity φ_c on the control error (its code ``kind`` and parameter
#: tuple ``par``, as :class:`Nonlinearity`'s; the identity for a linear controller, when ``h = y``
#: exactly) and the control error's exogenous part ``e`` ((N,) floats: ``r1 − v`` for the experiment, 0
#: for the predictor, whose loop (5.4) is ``V_l z = α + U_l(−y)`` with ``U_l = U_lin ∘ φ_c``).
Loop = namedtuple("Loop", ["c", "d", "kind", "par", "e"])
#: The nonlinearity φ: its code (:data:`hansen_core.nonlinear.NL_CODE`), its parameters
#: ``par`` (a tuple of :data:`~hansen_core.nonlinear.MAX_PARAMETERS` floats,
#: :func:`~hansen_core.nonlinear.parameter_tuple`), its ``state`` ((n_state,) floats, e.g.
#: the backlash edge: read as the state before the first sample, *written* with the state
#: after the last, so a signal run in chunks equals the whole run), the state's derivative
#: ``dstate`` with respect to θ
#: ((n_theta, n_state) floats, read and written likewise; ``(0, n_state)`` without
#: sensitivities), and ``paper``: the paper's memoryless gradient (6.11) instead of the exact one.
Nonlinearity = namedtuple("Nonlinearity", ["kind", "par", "state", "dstate", "paper"])
#: ``ff β = fy y − fz φ0(z)`` in powers of z^-1 (tuples of one length q+1, ``ff[0] != 0``),
#: φ0 static of code ``kind`` and parameters ``par`` (as φ's); ``active`` False skips it
#: (experiment, direct).
OutputRecursion = namedtuple("OutputRecursion", ["active", "fy", "fz", "ff", "kind", "par"])
#: The work arrays, written: loop signal ``z`` (the plant or model input), φ's output ``p``,
#: linear output ``y`` ((N,) floats), ``mode`` ((N,) int8: +1 moving up / above, −1
#: moving down / below, 0 stuck / inside), the output ``beta`` ((N,) or empty), the
#: controller's view of the output ``h = −φ_c(e − y)`` and its slope ``g = φ_c'(e − y)``
#: (= ∂h/∂y, the linearization ΔU_l of (5.6) up to U_lin), both (N,) floats.
Signals = namedtuple("Signals", ["z", "p", "y", "mode", "beta", "h", "g"])
#: The sensitivities, written, one row per parameter ((n_theta, N) floats; ``n_theta = 0``
#: skips them): of z, p, y, and of β — that is ψ (5.5) — (``(0, N)`` without the output).
Sensitivities = namedtuple("Sensitivities", ["dz", "dp", "dy", "dbeta"])

#: The output recursion switched off.
NO_OUTPUT = OutputRecursion(False, (0.0,), (0.0,), (1.0,), 0, nonlinear.parameter_tuple(()))


@njit(cache=True, nogil=True, inline="always")
def model_sample(t, x, lin, loop, y, z, p, h):  # pragma: no cover - compiled; py_func is tested
    """``(y_t, z_t, h_t, g_t)``: the linear part (6.10), which uses p up to t−1 (strictly
    proper), the controller's nonlinearity ``h_t = −φ_c(e_t − y_t)`` with its slope ``g_t``,
    then the loop ``d z = x − c h`` (5.4), i.e. ``V_l z = α + U_l(−y)`` with ``U_l = U_lin ∘ φ_c``.
    Sums over past samples stop at t = 0 (at rest). For a linear controller (φ_c the identity,
    ``e = 0``) ``h_t = y_t`` exactly, the loop ``d z = x − c y`` of a linear C."""
    (a, b), (c, d, ck, cp, e) = lin, loop
    acc = 0.0
    for k in range(1, len(a) + 1):
        if k <= t:
            acc -= a[k - 1] * y[t - k]
    for k in range(1, len(b) + 1):
        if k <= t:
            acc += b[k - 1] * p[t - k]
    yt = acc
    q = e[t] - yt
    et, me = static_step(ck, cp, q)
    ht = -et
    acc = x[t] - c[0] * ht
    for k in range(1, len(d)):
        if k <= t:
            acc -= c[k] * h[t - k] + d[k] * z[t - k]
    return yt, acc * (1.0 / d[0]), ht, slope(ck, cp, q, me)


@njit(cache=True, nogil=True, inline="always")
def output_sample(t, out, yt, zt, y, z, beta):  # pragma: no cover - compiled; py_func is tested
    """``(β_t, φ0'(z_t))``: the output recursion ``ff β = fy y − fz φ0(z)``, i.e. (5.3)
    ``β(θ) = D_l P(θ) z − N_l z``, and the slope of φ0 at this sample (for (5.5))."""
    _, fy, fz, ff, kind, par = out
    v0, m0 = static_step(kind, par, zt)
    acc = fy[0] * yt - fz[0] * v0
    for k in range(1, len(ff)):
        if k <= t:
            v, _ = static_step(kind, par, z[t - k])
            acc += fy[k] * y[t - k] - fz[k] * v - ff[k] * beta[t - k]
    return acc * (1.0 / ff[0]), slope(kind, par, zt, m0)


@njit(cache=True, nogil=True, inline="always")
def sensitivity_sample(t, lin, loop, kind, par, state, ds, paper, zt, mt, sig, sens):  # pragma: no cover
    """Sample t of the sensitivity equations (5.5)-(5.6), for every parameter j of θ:

    * ``∂y_t = −Σ a_k ∂y_{t−k} + Σ b_k ∂p_{t−k} − y_{t−k}[j = a_k] + p_{t−k}[j = b_k]``
    * ``d_0 ∂z_t = −Σ_{k≥0} c_k g_{t−k} ∂y_{t−k} − Σ_{k≥1} d_k ∂z_{t−k}``  (5.6), where
      ``g = φ_c'`` is the slope of the controller's nonlinearity along the trajectory, so
      that ``c g / d`` is ``ΔV_l⁻¹ ΔU_l`` (1 for a linear controller)
    * ``∂p_t`` and the state's ``∂s_t`` (row j of ``ds``) from
      :func:`hansen_core.nonlinear.derivative` (exact, or the paper's (6.11)).

    ``lin``, ``loop``, ``sig`` and ``sens`` are the groups :func:`lure_loop` takes
    (:class:`Linear`, :class:`Loop`, :class:`Signals`, :class:`Sensitivities`; of ``sig`` the
    past ``y`` and ``p`` are read, of ``sens`` the rows of ``dz``, ``dp``, ``dy`` up to t are
    read and sample t written); ``kind, par, state, ds, paper`` are the fields of
    :class:`Nonlinearity` (unpacked once by the caller: an array taken from a tuple costs a
    reference count per sample), ``ds`` the state's running derivative, updated in place;
    ``zt`` and ``mt`` are φ's input and mode at t.

    One call per sample, the parameters looped inside: arrays handed to an inlined function
    are reference-counted per call, which once per parameter cost a factor of four.
    """
    (a, b), (c, d, _, _, _) = lin, loop
    _, p, y, _, _, _, g = sig
    dz, dp, dy, _ = sens
    na, jn = len(a), len(a) + len(b)  # jn: index of the first nonlinearity parameter in θ
    for j in range(dy.shape[0]):
        acc = 0.0
        for k in range(1, na + 1):
            if k <= t:
                acc -= a[k - 1] * dy[j, t - k]
        for k in range(1, len(b) + 1):
            if k <= t:
                acc += b[k - 1] * dp[j, t - k]
        if j < na:  # the explicit term of a_(j+1): -y_(t-j-1)
            if j < t:
                acc -= y[t - j - 1]
        elif j < jn:  # of b_(j-na+1): +p_(t-j+na-1)
            if j - na < t:
                acc += p[t - j + na - 1]
        dyt = acc
        acc = -c[0] * (g[t] * dyt)  # (5.6) with ΔU_l = U_lin φ_c'
        for k in range(1, len(d)):
            if k <= t:
                acc -= c[k] * (g[t - k] * dy[j, t - k]) + d[k] * dz[j, t - k]
        dzt = acc * (1.0 / d[0])
        dpt = derivative(kind, par, state, zt, mt, dzt, ds, j, j - jn, paper)
        dy[j, t] = dyt
        dz[j, t] = dzt
        dp[j, t] = dpt


@njit(cache=True, nogil=True, inline="always")
def output_sensitivity(t, out, sl0, z, dy, dz, dbeta):  # pragma: no cover - compiled
    """Sample t of ψ = D_l ∂y − N_l ∂z (5.5), with ``ΔN_l = N_l φ0'(z)``, every parameter."""
    _, fy, fz, ff, kind, par = out
    for j in range(dy.shape[0]):
        acc = fy[0] * dy[j, t] - fz[0] * sl0 * dz[j, t]
        for k in range(1, len(ff)):
            if k <= t:
                _, m = static_step(kind, par, z[t - k])
                acc += (fy[k] * dy[j, t - k] - fz[k] * slope(kind, par, z[t - k], m) * dz[j, t - k]
                        - ff[k] * dbeta[j, t - k])
        dbeta[j, t] = acc * (1.0 / ff[0])


@njit(cache=True, nogil=True)
def lure_loop(x, lin, loop, nl, out, sig, sens, limit):  # pragma: no cover - compiled; py_func tested
    """Run the Lur'e loop over the input ``x`` and, when ``sens.dz.shape[0] > 0``, its
    sensitivities (see the module docstring for the equations).

    Parameters
    ----------
    x : (N,) float array
        Exogenous input of the loop.
    lin : Linear
    loop : Loop
    nl : Nonlinearity
    out : OutputRecursion
    sig : Signals (written)
    sens : Sensitivities (written)
    limit : float
        ``|z_t|`` above this (or a non-finite value) stops the loop as diverged.

    Returns
    -------
    diverged_at : int
        ``OK`` (-1) or the first sample index at which the loop left ``limit``. The state
        after the last sample (for chunked runs) is in ``nl.state``, its derivative in
        ``nl.dstate``.

    Notes
    -----
    The coefficients are tuples, not arrays, for speed: a tuple's length is part of the
    compiled signature, so every short sum over past samples has a constant trip count and
    is unrolled, and the coefficients stay in registers. That halves the time of a run
    with sensitivities (benchmarks/README.md). Each new combination of orders compiles
    once, in one to two seconds, and is cached on disk.
    """
    # The groups are unpacked by position, so plain tuples do as well as the named ones:
    # LureLoop passes plain tuples, which numba's dispatcher types in C (named tuples go
    # through Python: measured 5 µs more per call). The arrays are unpacked once here and
    # passed on plainly: taken from a tuple inside the loop, each access would cost a
    # reference count (measured: 14x slower).
    z, p, y, mode, beta, h, g = sig
    dz, dp, dy, dbeta = sens
    kind, par, state, ds, paper = nl
    active = out[0]
    nth = dz.shape[0]
    for t in range(x.shape[0]):
        yt, zt, ht, gt = model_sample(t, x, lin, loop, y, z, p, h)  # (5.4)
        y[t] = yt
        z[t] = zt
        h[t] = ht
        g[t] = gt
        if not (abs(zt) <= limit):
            return t
        pt, mt = step(kind, par, state, zt)  # φ, e.g. (6.2)-(6.3); updates its state
        p[t] = pt
        mode[t] = mt
        sl0 = 1.0
        if active:
            bt, sl0 = output_sample(t, out, yt, zt, y, z, beta)  # (5.3)
            beta[t] = bt
        if nth:
            sensitivity_sample(t, lin, loop, kind, par, state, ds, paper, zt, mt, sig, sens)  # (5.5)-(5.6)
            if active:
                output_sensitivity(t, out, sl0, z, dy, dz, dbeta)  # ψ (5.5)
    return OK


_COMPILED = ("lure_loop", "model_sample", "output_sample", "sensitivity_sample",
             "output_sensitivity", "step", "static_step", "slope", "derivative")


@contextlib.contextmanager
def uncompiled() -> Iterator[None]:
    """Run the very same kernel source as plain Python (``py_func``) inside this block.

    For checking that compiled and plain results agree, and for measuring what the
    compilation buys; everything that calls the kernel through this module follows. The
    kernel's helpers and the nonlinearity's dispatchers and step functions (in
    :mod:`hansen_core.nonlinear`) are swapped too, so the whole sample loop is plain Python.
    """
    materialize()  # the dispatchers in place first, so that the block restores them
    spaces = ((globals(), _COMPILED), (vars(nonlinear), nonlinear.COMPILED))
    saved = [(space, {name: space[name] for name in names}) for space, names in spaces]
    for space, functions in saved:
        for name, f in functions.items():
            space[name] = getattr(f, "py_func", f)  # nesting is harmless
    try:
        yield
    finally:
        for space, functions in saved:
            space.update(functions)
