"""Calibration of the standard errors: do the reported std.err match the spread of θ̂?

Runs R seeded realizations of the paper's example (section 6) per noise level, identifies
each with the Hansen scheme (exact ψ) and prints, per parameter, the spread of θ̂ over the
runs divided by the mean reported std.err (1 is perfect calibration), the same ratio for
the white-noise formula λ̂ (ΨᵀΨ)⁻¹ the project used before, the coverage of the 95 %
interval θ̂ ± 1.96 σ̂, and the bias in standard errors.

    python benchmarks/calibration.py            # 200 runs at σ² = 5e-6 and 5e-5
    python benchmarks/calibration.py --runs 50 --sigma2 5e-6
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hansen_core import ExperimentSettings, coprime_factors, gauss_newton, make_problem, simulate  # noqa: E402

TRUTH = np.array([0.2, 0.5, 0.1])


def calibrate(sigma2: float, runs: int) -> dict[str, np.ndarray]:
    est, sig, white, cover = [], [], [], []
    factors = coprime_factors()
    for seed in range(runs):
        problem = make_problem(simulate(ExperimentSettings(sigma2=sigma2, seed=seed)), "hansen-exact",
                               factors=factors)
        r = gauss_newton(problem, (0.1, 0.4, 0.0))
        est.append(r.theta)
        sig.append(r.std_errors)
        jac = problem.residual(r.theta, True).jac  # the white formula, for comparison
        n = jac.shape[0]
        white.append(np.sqrt(np.diag(2 * r.cost * n / (n - 3) * np.linalg.inv(jac.T @ jac))))
        cover.append(np.abs(r.theta - TRUTH) <= 1.96 * r.std_errors)
    est, sig, white, cover = map(np.array, (est, sig, white, cover))
    spread = est.std(axis=0, ddof=1)
    return {"spread/se": spread / sig.mean(axis=0), "spread/se_white": spread / white.mean(axis=0),
            "coverage95": cover.mean(axis=0),
            "bias/se": (est.mean(axis=0) - TRUTH) / sig.mean(axis=0)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--sigma2", type=float, nargs="+", default=[5e-6, 5e-5])
    args = p.parse_args()
    print(f"{'σ²':>8} {'param':>5} {'spread/se':>10} {'(white)':>8} {'cover95':>8} {'bias/se':>8}")
    for s2 in args.sigma2:
        out = calibrate(s2, args.runs)
        for j, name in enumerate(("a", "b", "w")):
            print(f"{s2:>8.0e} {name:>5} {out['spread/se'][j]:>10.3f} {out['spread/se_white'][j]:>8.3f} "
                  f"{out['coverage95'][j]:>8.3f} {out['bias/se'][j]:>8.3f}")


if __name__ == "__main__":
    main()
