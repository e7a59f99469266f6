"""Benchmarks of the sample loop, Gauss–Newton and the peers a user would pick.

Run ``python benchmarks/run.py`` (``--quick`` for a short smoke run). Prints one table
of whole-run figures measured in one process, so rows compare as ratios.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hansen_core import ExperimentSettings, coprime_factors, kernels, simulate  # noqa: E402
from hansen_core.identify import HansenProblem, gauss_newton  # noqa: E402
from hansen_core.study import StudySettings, run_study  # noqa: E402

THETA0 = (0.1, 0.4, 0.0)
TRUTH = np.array([0.2, 0.5, 0.1])


@contextlib.contextmanager
def uncompiled():
    """Run the very same kernel source as plain Python (``lure_loop.py_func``)."""
    compiled = kernels.lure_loop
    kernels.lure_loop = compiled.py_func
    try:
        yield
    finally:
        kernels.lure_loop = compiled


def problem(n: int, sigma2: float = 5e-6, seed: int = 0) -> HansenProblem:
    return HansenProblem(simulate(ExperimentSettings(n=n, sigma2=sigma2, seed=seed)), coprime_factors())


def gn_ms_per_iteration(n: int, iterations: int) -> tuple[float, int]:
    """Whole Gauss–Newton run from θ0 with no early stop: ms per iteration, predictor runs.

    The problem has run once before, so its work arrays exist (a Monte Carlo or a dashboard
    session reuses them too); the first run in a process pays their allocation as well.
    """
    prob = problem(n)
    gauss_newton(prob, THETA0, iterations=1)  # allocates the work arrays, as any earlier run would
    t = time.perf_counter()
    res = gauss_newton(prob, THETA0, iterations=iterations, tol=0.0, ftol=0.0)
    dt = time.perf_counter() - t
    return 1e3 * dt / max(res.n_iter, 1), res.nfev


def monte_carlo(runs: int, executor) -> float:
    """The paper's example at σ² = 5e-6, ``runs`` realizations, through the study engine."""
    settings = StudySettings(sigma2=(5e-6,), runs=runs)
    t = time.perf_counter()
    result = run_study(settings, executor)
    dt = time.perf_counter() - t
    assert result.runs["success"].all()
    assert np.all(np.abs(result.summary["bias"]) < 0.005)
    return dt


_MEMORY_PROBE = """
import sys
sys.path.insert(0, {root!r})
from hansen_core import ExperimentSettings, coprime_factors, simulate, kernels
from hansen_core.identify import HansenProblem, gauss_newton

def peak_kb():  # VmHWM belongs to this program's memory map (ru_maxrss would include the parent's)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

kernels.warm_up()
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


def _median_time(run, repeats: int = 7):
    """Median wall time of ``run()`` over ``repeats`` calls, and its last result."""
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def peer_least_squares(prob: HansenProblem) -> tuple[float, int, int, np.ndarray]:
    calls = [0]

    def fun(theta):
        calls[0] += 1
        return prob.residual(theta, jacobian=False).eps

    def run():
        calls[0] = 0
        return least_squares(fun, np.array(THETA0), method="lm", jac="2-point", xtol=1e-12,
                             ftol=1e-12, gtol=1e-12)
    dt, sol = _median_time(run)
    return dt, calls[0], int(sol.nfev), sol.x


def ours(prob: HansenProblem) -> tuple[float, int, int, np.ndarray]:
    dt, res = _median_time(lambda: gauss_newton(prob, THETA0, tol=1e-12))
    return dt, res.n_iter, res.nfev, res.theta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = ap.parse_args()
    kernels.warm_up()
    rows: list[tuple[str, str, str]] = []
    sizes = (2_000, 20_000) if args.quick else (2_000, 100_000, 1_000_000)
    for n in sizes:
        ms, nfev = gn_ms_per_iteration(n, 4)
        rows.append((f"Gauss–Newton, compiled, N = {n:,}", f"{ms:.2f} ms/iter",
                     f"{ms * 1e3 / n:.3f} µs/sample/iter ({nfev} predictor runs)"))
    mem = peak_memory_mb(sizes[-1])
    rows.append((f"peak memory of that identification, N = {sizes[-1]:,}", f"{mem:.0f} MB",
                 f"{mem * 1e6 / sizes[-1] / 8:.0f} doubles per sample (3 parameters)"))
    compiled_ms = {n: gn_ms_per_iteration(n, 4)[0] for n in sizes[:2]}
    with uncompiled():
        for n in sizes[:2]:
            ms, nfev = gn_ms_per_iteration(n, 2)
            rows.append((f"Gauss–Newton, plain Python kernel, N = {n:,}", f"{ms:.1f} ms/iter",
                         f"{ms * 1e3 / n:.3f} µs/sample/iter; {ms / compiled_ms[n]:.0f}× the compiled"))
    runs = 100 if args.quick else 1000
    cores = os.cpu_count() or 1
    with ThreadPoolExecutor(1) as one:
        serial = monte_carlo(runs, one)
    with ProcessPoolExecutor(cores) as pool:
        pool.submit(kernels.warm_up).result()  # workers load the compiled kernel first
        parallel = monte_carlo(runs, pool)
    rows.append((f"Monte Carlo, {runs} identifications, N = 2000, serial", f"{serial:.2f} s",
                 f"{1e3 * serial / runs:.1f} ms per identification"))
    rows.append((f"Monte Carlo, {runs} identifications, {cores} processes", f"{parallel:.2f} s",
                 f"{serial / parallel:.2f}× faster than serial"))
    prob = problem(2000, 0.0)
    t_ours, it, nfev, th = ours(prob)
    rows.append(("ours: Gauss–Newton (5.9), analytic ψ, noise free (median of 7)", f"{1e3 * t_ours:.1f} ms",
                 f"{it} iterations, {nfev} predictor runs, error to the truth {np.max(np.abs(th - TRUTH)):.1e}"))
    t_ls, calls, nfev_ls, th_ls = peer_least_squares(prob)
    rows.append(("scipy least_squares lm, 2-point Jacobian, same compiled residual", f"{1e3 * t_ls:.1f} ms",
                 f"{nfev_ls} evaluations ({calls} residual runs), error to the truth "
                 f"{np.max(np.abs(th_ls - TRUTH)):.1e}; ours is {t_ls / t_ours:.1f}× faster"))
    with uncompiled():
        t_lsp, calls_p, _, th_lsp = peer_least_squares(problem(2000, 0.0))
    rows.append(("scipy least_squares lm, plain-Python residual", f"{1e3 * t_lsp:.0f} ms",
                 f"{calls_p} residual runs, error to the truth {np.max(np.abs(th_lsp - TRUTH)):.1e}; "
                 f"ours (compiled) is {t_lsp / t_ours:.0f}× faster"))
    print(f"machine: {platform.machine()}, {cores} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    w = max(len(r[0]) for r in rows)
    print(f"| {'what'.ljust(w)} | time | notes |")
    print(f"|{'-' * (w + 2)}|------|-------|")
    for name, value, note in rows:
        print(f"| {name.ljust(w)} | {value} | {note} |")


if __name__ == "__main__":
    main()
