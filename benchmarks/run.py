"""Benchmarks of the sample loop, Gauss–Newton and the peers a user would pick.

Run ``python benchmarks/run.py`` (``--quick`` for a short smoke run). Prints one table
of whole-run figures measured in one process, so rows compare as ratios.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hansen_core import ExperimentSettings, coprime_factors, kernels, simulate, warm_up  # noqa: E402
from hansen_core.identify import HansenProblem, gauss_newton  # noqa: E402
from hansen_core.study import StudySettings, run_study  # noqa: E402

THETA0 = (0.1, 0.4, 0.0)
TRUTH = np.array([0.2, 0.5, 0.1])


def problem(n: int, sigma2: float = 5e-6, seed: int = 0) -> HansenProblem:
    return HansenProblem(simulate(ExperimentSettings(n=n, sigma2=sigma2, seed=seed)), coprime_factors())


def gn_ms_per_iteration(n: int, iterations: int, repeats: int = 1) -> tuple[float, int]:
    """Whole Gauss–Newton run from θ0 with no early stop: ms per iteration (the median over
    ``repeats`` runs), predictor runs.

    The problem has run once before, so its work arrays exist (a Monte Carlo or a dashboard
    session reuses them too); the first run in a process pays their allocation as well.
    """
    prob = problem(n)
    gauss_newton(prob, THETA0, iterations=1)  # allocates the work arrays, as any earlier run would
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = gauss_newton(prob, THETA0, iterations=iterations, tol=0.0, ftol=0.0)
        times.append((time.perf_counter() - t) / max(res.n_iter, 1))
    return 1e3 * float(np.median(times)), res.nfev


def monte_carlo(runs: int, executor) -> float:
    """The paper's example at σ² = 5e-6, ``runs`` realizations, through the study engine."""
    settings = StudySettings(sigma2=(5e-6,), runs=runs)
    t = time.perf_counter()
    result = run_study(settings, executor)
    dt = time.perf_counter() - t
    # A few runs end unconverged since the end point is checked (issue 20: 2 of 100 at the
    # quick size, one at the iteration limit, one stalled); the timing counts them all.
    assert result.runs["success"].mean() >= 0.95, result.runs["status"].value_counts()
    assert np.all(np.abs(result.summary["bias"]) < 0.005)
    return dt


_MEMORY_PROBE = """
import sys
sys.path.insert(0, {root!r})
from hansen_core import ExperimentSettings, coprime_factors, simulate, warm_up
from hansen_core.identify import HansenProblem, gauss_newton

def peak_kb():  # VmHWM belongs to this program's memory map (ru_maxrss would include the parent's)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

warm_up()
base = peak_kb()
prob = HansenProblem(simulate(ExperimentSettings(n={n}, sigma2=5e-6)), coprime_factors())
gauss_newton(prob, (0.1, 0.4, 0.0), iterations=3, tol=0.0, ftol=0.0)
print(peak_kb() - base)
"""


def peak_memory_mb(n: int) -> float:
    """Peak resident memory an identification adds to a fresh process (MB)."""
    import subprocess
    root = str(Path(__file__).resolve().parent.parent)
    out = subprocess.run([sys.executable, "-c", _MEMORY_PROBE.format(root=root, n=n)],
                         capture_output=True, text=True, check=True)
    return int(out.stdout.strip()) / 1024


def _least_squares(prob: HansenProblem, calls: list[int]):
    """The peer a user would pick: LM with a 2-point finite-difference Jacobian, on ε(θ)."""
    def fun(theta):
        calls[0] += 1
        return prob.residual(theta, jacobian=False).eps

    return lambda: least_squares(fun, np.array(THETA0), method="lm", jac="2-point", xtol=1e-12,
                                 ftol=1e-12, gtol=1e-12)


def head_to_head(prob: HansenProblem, pairs: int, peer_prob: HansenProblem | None = None) -> dict:
    """Our Gauss–Newton and ``least_squares``, run alternately ``pairs`` times.

    Alternating pairs see the same load of a shared machine, so the median of the
    per-pair time ratios is the robust figure; the 10 % and 90 % quantiles show the spread.
    ``peer_prob`` gives the peer another residual (the plain-Python one).
    """
    calls = [0]
    peer = _least_squares(peer_prob or prob, calls)
    ours, peer_times, our_times = None, [], []
    for i in range(pairs + 1):
        t = time.perf_counter()
        ours = gauss_newton(prob, THETA0, tol=1e-12)
        dt_ours = time.perf_counter() - t
        calls[0] = 0
        t = time.perf_counter()
        sol = peer()
        dt_peer = time.perf_counter() - t
        if i:  # the first pair warms caches and work arrays up
            our_times.append(dt_ours)
            peer_times.append(dt_peer)
    ratios = np.array(peer_times) / np.array(our_times)
    return dict(ours=float(np.median(our_times)), peer=float(np.median(peer_times)),
                ratio=float(np.median(ratios)), q10=float(np.quantile(ratios, 0.1)),
                q90=float(np.quantile(ratios, 0.9)), result=ours, sol=sol, calls=calls[0])


def _theta(theta: np.ndarray) -> str:
    err = np.max(np.abs(theta - TRUTH))
    return f"θ = [{', '.join(f'{v:.6f}' for v in theta)}], error to the truth {err:.1e}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = ap.parse_args()
    warm_up()
    rows: list[tuple[str, str, str]] = []
    sizes = (2_000, 20_000) if args.quick else (2_000, 100_000, 1_000_000)
    compiled_ms = {}
    for n in sizes:
        ms, nfev = gn_ms_per_iteration(n, 4, repeats=7 if n <= 100_000 else 3)
        compiled_ms[n] = ms
        rows.append((f"Gauss–Newton, compiled, N = {n:,}", f"{ms:.2f} ms/iter",
                     f"{ms * 1e3 / n:.3f} µs/sample/iter ({nfev} predictor runs)"))
    mem = peak_memory_mb(sizes[-1])
    rows.append((f"peak memory of that identification, N = {sizes[-1]:,}", f"{mem:.0f} MB",
                 f"{mem * 1e6 / sizes[-1] / 8:.0f} doubles per sample (3 parameters)"))
    with kernels.uncompiled():
        for n in sizes[:2]:
            ms, nfev = gn_ms_per_iteration(n, 2)
            rows.append((f"Gauss–Newton, plain Python kernel, N = {n:,}", f"{ms:.1f} ms/iter",
                         f"{ms * 1e3 / n:.3f} µs/sample/iter; {ms / compiled_ms[n]:.0f}× the compiled"))
    runs = 100 if args.quick else 1000
    cores = os.cpu_count() or 1
    with ThreadPoolExecutor(1) as one:
        serial = monte_carlo(runs, one)
    with ProcessPoolExecutor(cores) as pool:
        pool.submit(warm_up).result()  # workers load the compiled kernel first
        parallel = monte_carlo(runs, pool)
    rows.append((f"Monte Carlo, {runs} identifications, N = 2000, serial", f"{serial:.2f} s",
                 f"{1e3 * serial / runs:.1f} ms per identification"))
    rows.append((f"Monte Carlo, {runs} identifications, {cores} processes", f"{parallel:.2f} s",
                 f"{serial / parallel:.2f}× faster than serial"))
    paper = problem(2000, 0.0)
    for n, pairs in ((2000, 41), (sizes[1], 15)):
        h = head_to_head(paper if n == 2000 else problem(n, 0.0), pairs)
        res, sol = h["result"], h["sol"]
        rows.append((f"ours: Gauss–Newton (5.9), analytic ψ, noise free, N = {n:,}",
                     f"{1e3 * h['ours']:.2f} ms", f"{res.n_iter} iterations, {res.nfev} predictor "
                     f"runs, {_theta(res.theta)}"))
        rows.append((f"scipy least_squares lm, 2-point Jacobian, same compiled residual, N = {n:,}",
                     f"{1e3 * h['peer']:.2f} ms",
                     f"nfev = {sol.nfev}, {h['calls']} residual runs in all (with its finite-difference "
                     f"Jacobians), {_theta(sol.x)}; "
                     f"**ours is {h['ratio']:.2f}× faster** (median of {pairs} alternating pairs, "
                     f"10–90 %: {h['q10']:.2f}–{h['q90']:.2f}×)"))
        if n == 2000:
            compiled_ours = h["ours"]
    calls = [0]
    with kernels.uncompiled():  # the very same residual, its sample loop run as plain Python
        t = time.perf_counter()
        sol = _least_squares(paper, calls)()
        t_plain = time.perf_counter() - t
    rows.append(("scipy least_squares lm, plain-Python residual, N = 2,000", f"{1e3 * t_plain:.0f} ms",
                 f"{calls[0]} residual runs, {_theta(sol.x)}; ours (compiled) is "
                 f"{t_plain / compiled_ours:.0f}× faster"))
    print(f"machine: {platform.machine()}, {cores} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    w = max(len(r[0]) for r in rows)
    print(f"| {'what'.ljust(w)} | time | notes |")
    print(f"|{'-' * (w + 2)}|------|-------|")
    for name, value, note in rows:
        print(f"| {name.ljust(w)} | {value} | {note} |")


if __name__ == "__main__":
    main()
