"""Every closed-loop method beside the Hansen scheme: which are consistent, on which plants.

Three tables, seeded (``--seed``), printed as Markdown (benchmarks/README.md quotes them):

1. **A linear plant under coloured noise** (b/(z + a) with a = 0.2, b = 0.5, C = 1, v = e/(1 − 0.9 q⁻¹),
   at 20 and 10 dB): per method the bias of â and b̂ in standard errors of the mean
   (std/√K), and the verdict against the textbook (Forssell & Ljung 1999): direct OE biased
   (more than 5 s.e.), direct PEM with the right noise order, indirect, two-stage, projection
   and the Hansen scheme consistent (within 3 s.e.).
2. **The paper's backlash plant** (section 6) under white and under coloured noise at 34, 24 and
   14 dB: the bias of each parameter per method and SNR — which methods stay consistent when the
   plant is nonlinear, and how the bias grows as the SNR falls.
3. **Cost per identification**: the median time of one ``fit(..., check=False)`` per method on
   the paper's N = 2000 (one process, after a warm-up), and as a ratio to the Hansen scheme's.
4. **Intervals** (``--part calibration``): each method's 95 % intervals on the linear plant at
   20 dB under the coloured noise, from the truth with every check: the spread of θ̂ over the
   median std.err (1 is calibrated) and the coverage.

    python benchmarks/methods.py              # K = 100 per level (about ten minutes on two cores)
    python benchmarks/methods.py --runs 50 --part linear
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hansen_core import (ExperimentSettings, ModelStructure, Plant, StudySettings, TransferFunction,  # noqa: E402
                         fit, run_study, simulate)
from hansen_core.study import sigma2_for_snr  # noqa: E402

METHODS = ("hansen-exact", "direct", "direct-pem", "indirect", "two-stage", "projection")
#: The textbook's verdict on a linear plant under coloured noise (Forssell & Ljung 1999).
TEXTBOOK = {"hansen-exact": True, "direct": False, "direct-pem": True, "indirect": True, "two-stage": True,
            "projection": True}
COLOURED = TransferFunction((1.0, 0.0), (1.0, -0.9), "H")
LINEAR = ModelStructure(1, 1, "none")


def _study(base: ExperimentSettings, snrs, runs: int, structure: ModelStructure, theta0, seed: int, pool):
    sigma2 = sigma2_for_snr(base, snrs)
    settings = StudySettings(base=base, sigma2=sigma2, runs=runs, methods=METHODS, structure=structure,
                             theta0=theta0, seed=seed)
    return run_study(settings, pool)


def _z(row) -> float:
    # the summary counts every finite estimate (converged or not) in bias and std: so does the s.e.
    se = row["std"] / math.sqrt(max(row["n"], 1)) if row["std"] > 0 else math.nan
    return row["bias"] / se if se and se == se else math.nan


def linear_table(runs: int, seed: int, pool) -> list[dict]:
    base = ExperimentSettings(plant=Plant(LINEAR, (0.2, 0.5)), noise=COLOURED)
    res = _study(base, (20.0, 10.0), runs, LINEAR, (0.1, 0.4), seed, pool)
    out = []
    for _, r in res.summary.iterrows():
        out.append({"method": r["method"], "snr": r["snr_db"], "param": r["param"], "bias": r["bias"],
                    "std": r["std"], "z": _z(r), "converged": int(r["n_converged"]), "n": int(r["n"])})
    return out


def print_linear(rows: list[dict]) -> None:
    print("\n## 1. A linear plant under coloured noise v = e/(1 − 0.9 q⁻¹): bias in standard errors of the mean\n")
    print("| method | SNR (dB) | bias â (s.e.) | bias b̂ (s.e.) | std â | std b̂ | converged | textbook | the numbers |")
    print("|---|---|---|---|---|---|---|---|---|")
    for method in METHODS:
        for snr in sorted({r["snr"] for r in rows}, reverse=True):
            a, b = (next(r for r in rows if r["method"] == method and r["snr"] == snr and r["param"] == p)
                    for p in ("a", "b"))
            zmax = max(abs(a["z"]), abs(b["z"]))
            said = "consistent" if TEXTBOOK[method] else "biased"
            shown = ("within 3 s.e." if zmax <= 3 else "biased by more than 5 s.e." if zmax > 5 else
                     "3–5 s.e.: undecided")
            agree = (zmax <= 3) if TEXTBOOK[method] else (zmax > 5)
            print(f"| {method} | {snr:.1f} | {a['bias']:.2e} ({a['z']:+.1f}) | {b['bias']:.2e} ({b['z']:+.1f}) | "
                  f"{a['std']:.1e} | {b['std']:.1e} | {a['converged']}/{a['n']} | {said} | {shown}"
                  f"{'' if agree else ' — **disagrees**'} |")


def backlash_table(runs: int, seed: int, pool) -> list[dict]:
    out = []
    for noise_name, noise in (("white", TransferFunction((1.0,), (1.0,), "H")), ("coloured", COLOURED)):
        base = ExperimentSettings(noise=noise)
        res = _study(base, (34.0, 24.0, 14.0), runs, ModelStructure(), (0.1, 0.4, 0.0), seed, pool)
        for _, r in res.summary.iterrows():
            out.append({"noise": noise_name, "method": r["method"], "snr": r["snr_db"], "param": r["param"],
                        "bias": r["bias"], "std": r["std"], "z": _z(r), "converged": int(r["n_converged"]),
                        "n": int(r["n"])})
    return out


def print_backlash(rows: list[dict]) -> None:
    print("\n## 2. The paper's backlash plant: bias (and in s.e. of the mean) per method, noise and SNR\n")
    print("| noise | method | SNR (dB) | bias â | bias b̂ | bias ŵ | std ŵ | converged |")
    print("|---|---|---|---|---|---|---|---|")
    for noise in ("white", "coloured"):
        for method in METHODS:
            for snr in sorted({r["snr"] for r in rows if r["noise"] == noise}, reverse=True):
                got = {r["param"]: r for r in rows if r["noise"] == noise and r["method"] == method
                       and r["snr"] == snr}
                if not got:
                    continue
                cells = " | ".join(f"{got[p]['bias']:.1e} ({got[p]['z']:+.0f})" for p in ("a", "b", "w"))
                print(f"| {noise} | {method} | {snr:.0f} | {cells} | {got['w']['std']:.1e} | "
                      f"{got['w']['converged']}/{got['w']['n']} |")


def cost_table(repeats: int) -> list[dict]:
    datasets = [simulate(ExperimentSettings(sigma2=5e-6, seed=s)) for s in range(repeats)]
    out = []
    for method in METHODS:
        fit(datasets[0], method, check=False)  # compile and warm up
        times = []
        for d in datasets:
            t0 = time.perf_counter()
            fit(d, method, check=False)
            times.append(time.perf_counter() - t0)
        out.append({"method": method, "median_s": float(np.median(times))})
    return out


def print_cost(rows: list[dict]) -> None:
    ref = next(r["median_s"] for r in rows if r["method"] == "hansen-exact")
    print("\n## 3. Cost of one identification (the paper's example at 25 dB, N = 2000, check=False, one process)\n")
    print("| method | median time | ratio to hansen-exact |")
    print("|---|---|---|")
    for r in rows:
        print(f"| {r['method']} | {1000 * r['median_s']:.0f} ms | {r['median_s'] / ref:.2f} |")


def _calibration_run(task: tuple[str, int]) -> dict:
    method, seed = task
    plant = Plant(LINEAR, (0.2, 0.5))
    base = ExperimentSettings(plant=plant, noise=COLOURED)
    data = simulate(ExperimentSettings(plant=plant, noise=COLOURED, sigma2=sigma2_for_snr(base, 20.0)[0],
                                       seed=1000 + seed))
    result = fit(data, method, structure=LINEAR, theta0=plant.theta).result  # every check
    iv = result.intervals(0.95)
    return {"method": method, "success": bool(result.success), "theta": list(result.theta),
            "se": list(result.std_errors), "trusted": bool(result.intervals_trusted),
            "covered": [bool(n in iv and iv[n][0] <= t <= iv[n][1]) for n, t in zip(result.param_names, plant.theta)]}


def calibration_table(runs: int, pool) -> list[dict]:
    """4. The intervals of each method: the linear plant at 20 dB under the coloured noise,
    from the truth, with every check of ``fit``: spread of θ̂ over the median std.err, and the
    95 % coverage, over the converged runs."""
    tasks = [(m, s) for m in METHODS for s in range(runs)]  # noqa: E501
    rows = list(pool.map(_calibration_run, tasks, chunksize=4))
    out = []
    for m in METHODS:
        ok = [r for r in rows if r["method"] == m and r["success"]]
        th, se = np.array([r["theta"] for r in ok]), np.array([r["se"] for r in ok])
        out.append({"method": m, "runs": runs, "converged": len(ok), "trusted": sum(r["trusted"] for r in ok),
                    "ratio": (th.std(axis=0, ddof=1) / np.median(se, axis=0)).tolist() if len(ok) > 2 else None,
                    "coverage": np.mean([r["covered"] for r in ok], axis=0).tolist() if ok else None})
    return out


def print_calibration(rows: list[dict]) -> None:
    print("\n## 4. Intervals: spread of θ̂ / median std.err and 95 % coverage (â, b̂), linear plant, coloured noise, "
          "20 dB\n")
    print("| method | converged | interval trusted | ratio | coverage |")
    print("|---|---|---|---|---|")
    fmt = lambda v: " / ".join(f"{x:.2f}" for x in v) if v is not None else "—"  # noqa: E731
    for r in rows:
        print(f"| {r['method']} | {r['converged']}/{r['runs']} | {r['trusted']}/{r['converged']} | {fmt(r['ratio'])} | "
              f"{fmt(r['coverage'])} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=("linear", "backlash", "cost", "calibration", "all"), default="all")
    p.add_argument("--calibration-runs", type=int, default=60, help="data sets per method for part 4; default 60")
    p.add_argument("--runs", type=int, default=100, help="realizations per level; default 100")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        if args.part in ("linear", "all"):
            print_linear(linear_table(args.runs, args.seed, pool))
        if args.part in ("backlash", "all"):
            print_backlash(backlash_table(args.runs, args.seed, pool))
        if args.part in ("calibration", "all"):
            print_calibration(calibration_table(args.calibration_runs, pool))
    if args.part in ("cost", "all"):
        print_cost(cost_table(10))
    print(f"\n({time.perf_counter() - t0:.0f} s, K = {args.runs}, seed {args.seed}, {args.jobs} process(es))")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
