"""The cost surface: V_N (5.7) on a 41 × 41 grid of (b̂, ŵ) at N = 2000.

Run ``python benchmarks/surface.py`` (``--repeats`` and ``--size`` to change the defaults).
Prints one line: the median time of the grid over the repeats, after one warm-up grid that
compiles the kernel (or loads it from the disk cache) and allocates the work arrays.
The target of issue 14 is about a second.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hansen_core import ExperimentSettings, cost_surface, make_problem, simulate  # noqa: E402

TRUTH = (0.2, 0.5, 0.1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=41, help="grid points per axis")
    ap.add_argument("--n", type=int, default=2000, help="samples N")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    problem = make_problem(simulate(ExperimentSettings(n=args.n, sigma2=5e-6)))
    cost_surface(problem, TRUTH, ("b", "w"), size=3)  # compile / load, allocate
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        surface = cost_surface(problem, TRUTH, ("b", "w"), size=args.size)
        times.append(time.perf_counter() - t)
    points = args.size ** 2
    median = float(np.median(times))
    print(f"cost surface {args.size}×{args.size} (b̂, ŵ), N = {args.n:,}: {median:.3f} s "
          f"(median of {args.repeats}; {1e6 * median / points:.1f} µs per grid point, "
          f"{surface.feasible.sum()} of {points} feasible)")


if __name__ == "__main__":
    main()
