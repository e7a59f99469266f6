"""The honesty benchmark: does the instrument say true things on loops nobody picked?

Three random or seeded scans, each a table:

1. **False successes** (``--part scan``). Random noise-free closed loops of several families
   (first-order backlash, dead-zone and saturation plants, a second-order backlash plant, and
   open-loop unstable backlash plants, and a backlash plant under a nonlinear controller
   C_lin ∘ φ_c with a random error saturation or dead-zone), each under a random controller
   (1, 0.5, a PI, a lead; one that stabilises the plant), a random reference level and a
   random backlash width, and
   each identified from random starts θ0 with ``gauss_newton(problem, θ0, iterations=100)``
   and the model of the plant's own family. On noise-free data a run that says *converged*
   must be at the truth: a success more than 1e-6 (relative to max(|θ_j|, 0.1)) from it is a
   **false success**, tagged by what the data show: ``uninformative`` (the plant's
   nonlinearity never changes mode, so the data cannot determine it), ``not_minimum`` (V_N is
   lower at a random point within relative radius 1e-6 … 1e-3), ``local_minimum`` (V_N is
   above the exact fit of the truth and nothing near is lower), ``other``.
2. **Validation power and false alarms** (``--part validation``). Right models (fitted from
   the truth) and wrong ones (the best of 8 starts), 40 seeds each at about 25 dB: how often
   the validation verdict rejects. ``Validation.adequate`` where the library has it, else
   ``Validation.independent``.
3. **Calibration** (``--part calibration``). Seeded runs of several loops at three SNRs,
   each identified from the truth: per parameter the spread of θ̂ over the converged runs
   divided by the median reported std.err (1 is calibrated; the last loop starts from the
   paper's θ0, since from its truth ψ explodes), and the coverage of the 95 %
   interval (``result.intervals(0.95)``); and how many converged runs said that their interval
   cannot be trusted (``result.intervals_trusted`` where the library has it). With
   ``--bootstrap B`` the loops whose intervals are not trusted are run again with the
   parametric bootstrap, and its intervals are scored the same way.

Everything is seeded (``--seed``); ``--jobs`` spreads the work over processes (default: all
cores). ``python benchmarks/honesty.py`` runs all three (about ten minutes on two cores);
``--quick`` is a smaller smoke run. ``--json FILE`` writes the raw tallies.

    python benchmarks/honesty.py
    python benchmarks/honesty.py --part scan --loops 100 --seed 3
    python benchmarks/honesty.py --only controller      # the nonlinear controllers' rows (issue 22)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hansen_core import (ExperimentSettings, HansenError, ModelStructure, Plant,  # noqa: E402
                         TransferFunction, coprime_factors, gauss_newton, identify, make_problem,
                         simulate, validate)
from hansen_core.study import sigma2_for_snr  # noqa: E402

#: A converged run farther than this from the truth of noise-free data (relative to
#: max(|θ_j|, 0.1)) is a false success.
FALSE_TOL = 1e-6
#: The controllers of the scan: name → (num, den).
CONTROLLERS = {
    "1": ((1.0,), (1.0,)),
    "0.5": ((0.5,), (1.0,)),
    "PI": ((0.4, -0.25), (1.0, -1.0)),
    "lead": ((0.8, -0.4), (1.0, -0.1)),
}
PAPER_NOMINAL = TransferFunction((0.6,), (1.0, 0.1), "P0")


# ------------------------------------------------------------------ 1. false successes

@dataclass(frozen=True)
class Family:
    """A family of random loops: the plant's orders and nonlinearity, and how a and θ0 are drawn."""

    name: str
    na: int
    nonlinearity: str
    unstable: bool = False
    #: a random static nonlinearity φ_c on the control error (C = C_lin ∘ φ_c, issue 22)
    nonlinear_controller: bool = False


FAMILIES = (
    Family("backlash", 1, "backlash"),
    Family("deadzone", 1, "deadzone"),
    Family("saturation", 1, "saturation"),
    Family("backlash-2nd-order", 2, "backlash"),
    Family("backlash-unstable", 1, "backlash", unstable=True),
    Family("backlash, nonlinear controller", 1, "backlash", nonlinear_controller=True),
)


def _draw_controller_nonlinearity(rng: np.random.Generator, r_std: float) -> tuple[str, float]:
    """A saturation at 0.2–1.5 times the reference's std, or a dead-zone of 0.05–0.5 times it."""
    if rng.random() < 0.5:
        return "saturation", float(rng.uniform(0.2, 1.5) * r_std)
    return "deadzone", float(rng.uniform(0.05, 0.5) * r_std)


def _factors(controller, nominal, settings: ExperimentSettings):
    """The factors of the loop's controller, its nonlinearity φ_c included."""
    f = coprime_factors(controller, nominal)
    nl = settings.controller_nonlinearity
    return f if nl is None else f.with_controller_nonlinearity(*nl)


def _stable_poly(rng: np.random.Generator, order: int, radius: float) -> np.ndarray:
    """Monic polynomial coefficients [a1..a_n] with random roots inside ``radius``."""
    if order == 1:
        return np.array([rng.uniform(-radius, radius)])
    if rng.random() < 0.5:  # a complex pair
        r, phi = radius * math.sqrt(rng.random()), rng.uniform(0, math.pi)
        return np.array([-2 * r * math.cos(phi), r * r])
    p, q = rng.uniform(-radius, radius, 2)
    return np.array([-(p + q), p * q])


def _draw_linear(rng: np.random.Generator, fam: Family) -> tuple[list[float], list[float]]:
    if fam.unstable:
        return [float(-rng.uniform(1.0, 1.3))], [float(rng.uniform(0.15, 0.8))]
    a = _stable_poly(rng, fam.na, 0.8)
    b = rng.uniform(0.15, 1.1, fam.na) * (1 if fam.na == 1 else rng.choice([-0.5, 1.0], fam.na))
    if fam.na > 1:
        b[0] = abs(b[0])
    return a.tolist(), b.tolist()


def draw_loop(rng: np.random.Generator, fam: Family, n: int = 2000) -> dict[str, Any]:
    """A random stabilised noise-free loop of ``fam``: its settings and the nominal model."""
    for _ in range(200):
        a, b = _draw_linear(rng, fam)
        par = float(rng.uniform(0.02, 0.3))
        plant = Plant(ModelStructure(fam.na, fam.na, fam.nonlinearity), tuple(a + b + [par]))
        name = str(rng.choice(list(CONTROLLERS)))
        num, den = CONTROLLERS[name]
        r_std = float(rng.choice([0.03, 0.05, 0.1, 0.2]))
        control = _draw_controller_nonlinearity(rng, r_std) if fam.nonlinear_controller else None
        try:
            settings = ExperimentSettings(plant=plant, n=n, seed=int(rng.integers(1000)), r_std=r_std,
                                          controller=TransferFunction(num, den, "C"),
                                          controller_nonlinearity=control)
            nominal = PAPER_NOMINAL
            try:
                coprime_factors(settings.controller, nominal)
            except HansenError:  # C does not stabilise the paper's P0: use the plant's linear part
                nominal = plant.structure.linear_part(plant.theta)
                coprime_factors(settings.controller, nominal)
        except HansenError:
            continue
        if control is not None:
            simulate(settings)  # a saturating controller may not hold an unstable loop: draw again
        return {"settings": settings, "nominal": nominal, "controller": name}
    raise RuntimeError(f"no stabilised loop drawn for {fam.name}")


def _draw_theta0(rng: np.random.Generator, fam: Family, problem) -> np.ndarray | None:
    for _ in range(100):
        a = _stable_poly(rng, fam.na, 0.9) if fam.na > 1 else rng.uniform(-0.9, 0.9, 1)
        b = rng.uniform(-0.5, 1.5, fam.na)
        nl = rng.uniform(0.01, 0.4) if fam.nonlinearity == "saturation" else rng.uniform(0.0, 0.35)
        theta0 = np.concatenate([a, b, [nl]])
        if problem.infeasibility(theta0) is None:
            return theta0
    return None


def _informative(data, fam: Family) -> bool:
    """Whether the plant's nonlinearity shows more than one mode in the data (else the data
    cannot determine its parameter, and perhaps nothing else)."""
    modes = set(np.unique(data.mode).tolist())
    return len(modes) > 1


def _rel_error(theta: np.ndarray, truth: np.ndarray) -> float:
    return float(np.max(np.abs(theta - truth) / np.maximum(np.abs(truth), 0.1)))


def _random_probe(problem, theta: np.ndarray, cost: float, rng: np.random.Generator) -> bool:
    """Whether V_N is lower than ``cost`` at a random point within relative radius 1e-6 … 1e-3."""
    scale = np.maximum(np.abs(theta), 0.1)
    lower = problem.structure.lower_bounds()
    for radius in (1e-6, 1e-5, 1e-4, 1e-3):
        for _ in range(16):
            d = rng.standard_normal(theta.size)
            cand = np.maximum(theta + radius * scale * d / np.linalg.norm(d), lower)
            if problem.infeasibility(cand) is not None:
                continue
            res = problem.residual(cand, jacobian=False)
            if res.diverged_at is None and 0.5 * float(res.eps @ res.eps) / res.eps.size < cost * (1 - 1e-12):
                return True
    return False


def scan_loop(task: tuple[int, int, int, int]) -> list[dict[str, Any]]:
    """One random loop of family ``task[0]`` and its ``task[3]`` random starts."""
    fam_index, loop_index, seed, starts = task
    fam = FAMILIES[fam_index]
    rng = np.random.default_rng([seed, fam_index, loop_index])
    loop = draw_loop(rng, fam)
    settings = loop["settings"]
    data = simulate(settings)
    structure = settings.plant.structure
    truth = np.array(settings.plant.theta)
    problem = make_problem(data, "hansen-exact",
                           factors=_factors(settings.controller, loop["nominal"], settings),
                           structure=structure)
    informative = _informative(data, fam)
    rows = []
    for k in range(starts):
        theta0 = _draw_theta0(rng, fam, problem)
        row = {"family": fam.name, "loop": loop_index, "start": k, "controller": loop["controller"],
               "informative": informative}
        if theta0 is None:
            rows.append({**row, "outcome": "no_start"})
            continue
        try:
            result = gauss_newton(problem, theta0, iterations=100)
        except HansenError:
            rows.append({**row, "outcome": "refused"})
            continue
        except Exception as exc:  # what the issue forbids: anything but a HansenError
            rows.append({**row, "outcome": "exception", "error": f"{type(exc).__name__}: {exc}"})
            continue
        error = _rel_error(result.theta, truth)
        row.update(status=result.status, termination=result.termination, error=error,
                   cost=result.cost)
        if not result.success:
            row["outcome"] = "not_success"
        elif error <= FALSE_TOL:
            row["outcome"] = "correct"
        else:
            row["outcome"] = "false"
            exact = result.cost <= 1e-20 * float(np.mean(problem.beta ** 2))
            if not informative:
                row["mechanism"] = "uninformative"
            elif _random_probe(problem, result.theta, result.cost,
                               np.random.default_rng([seed, fam_index, loop_index, k, 1])):
                row["mechanism"] = "not_minimum"
            elif not exact:
                row["mechanism"] = "local_minimum"
            else:
                row["mechanism"] = "other"
            row["example"] = _example(settings, loop["nominal"], theta0)
        rows.append(row)
    return rows


def _example(settings: ExperimentSettings, nominal: TransferFunction, theta0: np.ndarray) -> str:
    """The command line that reproduces a run (first-order plants; others are described)."""
    st = settings.plant.structure
    th = settings.plant.theta
    parts = ["python -m hansen_core identify"]
    if st.na == 1:
        parts += [f"--a {th[0]!r} --b {th[1]!r} --w {th[2]!r}"]
    else:
        parts += [f"--plant-a {' '.join(map(repr, th[:st.na]))} --plant-b {' '.join(map(repr, th[st.na:2 * st.na]))}",
                  f"--w {th[-1]!r} --model-na {st.na} --model-nb {st.nb}"]
    if st.nonlinearity != "backlash":
        parts += [f"--plant-nonlinearity {st.nonlinearity} --model-nonlinearity {st.nonlinearity}"]
    parts += [f"--r-std {settings.r_std!r} --seed {settings.seed}"]
    c = settings.controller
    if c.num != (1.0,) or c.den != (1.0,):
        parts += [f"--controller-num {' '.join(map(repr, c.num))} --controller-den {' '.join(map(repr, c.den))}"]
    if settings.controller_nonlinearity is not None:
        parts += ["--controller-nonlinearity {} {!r}".format(*settings.controller_nonlinearity)]
    if nominal.num != PAPER_NOMINAL.num or nominal.den != PAPER_NOMINAL.den:
        parts += [f"--nominal-num {' '.join(map(repr, nominal.num))} --nominal-den {' '.join(map(repr, nominal.den))}"]
    parts += [f"--theta0 {' '.join(repr(float(v)) for v in theta0)} --iterations 100"]
    return " ".join(parts)


def summarize_scan(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for fam in FAMILIES:
        mine = [r for r in rows if r["family"] == fam.name]
        if not mine:
            continue
        outcomes = Counter(r["outcome"] for r in mine)
        succ = outcomes["correct"] + outcomes["false"]
        mech = Counter(r.get("mechanism") for r in mine if r["outcome"] == "false")
        statuses = Counter(r["status"] for r in mine if "status" in r)
        out.append({"family": fam.name, "loops": len({r["loop"] for r in mine}), "runs": len(mine),
                    "refused": outcomes["refused"] + outcomes["no_start"],
                    "exceptions": outcomes["exception"], "successes": succ,
                    "correct": outcomes["correct"], "false": outcomes["false"],
                    "false_pct": 100.0 * outcomes["false"] / succ if succ else 0.0,
                    "mechanisms": dict(mech), "statuses": dict(statuses),
                    "examples": [r["example"] for r in mine if r["outcome"] == "false"][:3],
                    "errors": [r["error"] for r in mine if r["outcome"] == "exception"][:3]})
    return out


def print_scan(summary: list[dict[str, Any]]) -> None:
    print("\n## 1. False successes on random noise-free loops "
          f"(a success farther than {FALSE_TOL:g} from the truth)\n")
    print("| family | loops | runs | successes | correct | **false** | false % | why false | "
          "statuses of the others | exceptions |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        why = ", ".join(f"{k} {v}" for k, v in sorted(s["mechanisms"].items())) or "—"
        others = ", ".join(f"{k} {v}" for k, v in sorted(s["statuses"].items()) if k != "converged")
        print(f"| {s['family']} | {s['loops']} | {s['runs']} | {s['successes']} | {s['correct']} | "
              f"**{s['false']}** | {s['false_pct']:.1f} % | {why} | {others or '—'} | {s['exceptions']} |")
    for s in summary:
        for ex in s["examples"][:1]:
            print(f"\n{s['family']}, a false success: `{ex}`")
        for err in s["errors"][:1]:
            print(f"\n{s['family']}, an exception: {err}")


# ------------------------------------------------------------------ 2. validation

@dataclass(frozen=True)
class Case:
    """A validation case: the true plant, the loop, the model fitted, and whether it is right."""

    name: str
    plant: Plant
    model: ModelStructure
    right: bool
    controller: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0,), (1.0,))
    noise: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0,), (1.0,))
    snr_db: float = 25.0
    r_std: float = 0.1
    controller_nonlinearity: tuple[str, float] | None = None


M1 = ModelStructure()
SATURATING = ("saturation", 0.05)
CASES = (
    Case("paper, backlash model", Plant(), M1, True),
    Case("paper, coloured noise, backlash model", Plant(), M1, True, noise=((1.0, 0.0), (1.0, -0.9))),
    Case("PI loop, backlash model", Plant(), M1, True, controller=CONTROLLERS["PI"]),
    Case("dead-zone plant, dead-zone model", Plant.first_order(0.2, 0.5, 0.1, "deadzone"),
         ModelStructure(1, 1, "deadzone"), True),
    Case("saturation plant, saturation model", Plant.first_order(0.2, 0.5, 0.04, "saturation"),
         ModelStructure(1, 1, "saturation"), True),
    Case("saturating controller, backlash model", Plant(), M1, True, controller_nonlinearity=SATURATING),
    Case("2nd-order plant, 2nd-order model", Plant(ModelStructure(2, 2), (-0.5, 0.3, 0.5, 0.2, 0.1)),
         ModelStructure(2, 2), True),
    Case("dead-zone plant, backlash model", Plant.first_order(0.2, 0.5, 0.1, "deadzone"), M1, False),
    Case("2nd-order plant, 1st-order model", Plant(ModelStructure(2, 2), (-0.5, 0.3, 0.5, 0.2, 0.1)),
         M1, False),
    Case("backlash plant, linear model", Plant(), ModelStructure(1, 1, "none"), False),
    Case("saturation plant, backlash model", Plant.first_order(0.2, 0.5, 0.04, "saturation"), M1, False),
    Case("saturating controller, linear model", Plant(), ModelStructure(1, 1, "none"), False,
         controller_nonlinearity=SATURATING),
)


def _verdict(v) -> bool:
    """True when the validation accepts the model."""
    return bool(getattr(v, "adequate", v.independent))


def validation_case(task: tuple[int, int, int]) -> dict[str, Any]:
    case_index, seed, root = task
    case = CASES[case_index]
    base = ExperimentSettings(plant=case.plant, controller=TransferFunction(*case.controller, "C"),
                              noise=TransferFunction(*case.noise, "H"), r_std=case.r_std,
                              controller_nonlinearity=case.controller_nonlinearity)
    sigma2 = sigma2_for_snr(base, case.snr_db)[0]
    data = simulate(replace(base, sigma2=sigma2, seed=root * 1000 + seed))
    factors = _factors(base.controller, PAPER_NOMINAL, base)
    problem = make_problem(data, "hansen-exact", factors=factors, structure=case.model)
    row: dict[str, Any] = {"case": case.name, "right": case.right, "seed": seed}
    try:
        if case.right:
            result = gauss_newton(problem, case.plant.theta)
        else:
            result = identify(data, factors, structure=case.model, starts=8)
            problem = make_problem(data, "hansen-exact", factors=factors, structure=case.model)
        v = validate(problem, result)
    except HansenError as exc:
        return {**row, "outcome": "refused", "error": str(exc)}
    except Exception as exc:
        return {**row, "outcome": "exception", "error": f"{type(exc).__name__}: {exc}"}
    return {**row, "outcome": "ok", "accepted": _verdict(v), "independent": bool(v.independent),
            "status": result.status, "fit_y": v.fit_y}


def summarize_validation(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for case in CASES:
        mine = [r for r in rows if r["case"] == case.name]
        if not mine:  # left out by --only
            continue
        ok = [r for r in mine if r["outcome"] == "ok"]
        rejected = sum(not r["accepted"] for r in ok)
        rej_old = sum(not r["independent"] for r in ok)
        out.append({"case": case.name, "right": case.right, "runs": len(mine), "scored": len(ok),
                    "rejected": rejected, "rate": rejected / len(ok) if ok else math.nan,
                    "rejected_independent": rej_old,
                    "converged": sum(r["status"] == "converged" for r in ok),
                    "exceptions": sum(r["outcome"] == "exception" for r in mine),
                    "fit_y": float(np.median([r["fit_y"] for r in ok])) if ok else math.nan})
    return out


def print_validation(summary: list[dict[str, Any]]) -> None:
    print("\n## 2. Validation: rejections of right models (false alarms, target ≤ 5 %) and of wrong "
          "ones (power, target ≥ 90 %)\n")
    print("| case | model | runs | rejected by the verdict | rate | target | by the cross-correlation alone | "
          "median fit of y | exceptions |")
    print("|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        ok = (s["rate"] <= 0.05) if s["right"] else (s["rate"] >= 0.9)
        print(f"| {s['case']} | {'right' if s['right'] else 'wrong'} | {s['scored']} | {s['rejected']} | "
              f"{100 * s['rate']:.0f} % | {'≤ 5 %' if s['right'] else '≥ 90 %'} {'met' if ok else '**missed**'} | "
              f"{s['rejected_independent']} | {s['fit_y']:.1f} % | {s['exceptions']} |")


# ------------------------------------------------------------------ 3. calibration

@dataclass(frozen=True)
class Loop:
    """A calibration loop: plant, controller, nominal model, noise filter, reference level."""

    name: str
    plant: Plant
    controller: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0,), (1.0,))
    nominal: tuple[tuple[float, ...], tuple[float, ...]] = ((0.6,), (1.0, 0.1))
    noise: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0,), (1.0,))
    r_std: float = 0.1
    levels: tuple[float, ...] = (34.0, 24.0, 14.0)  # SNR, dB
    start: str = "truth"  # or "default": the model's default θ0 (the paper's (6.12))
    controller_nonlinearity: tuple[str, float] | None = None

    def base(self) -> ExperimentSettings:
        return ExperimentSettings(plant=self.plant, controller=TransferFunction(*self.controller, "C"),
                                  noise=TransferFunction(*self.noise, "H"), r_std=self.r_std,
                                  controller_nonlinearity=self.controller_nonlinearity)


LOOPS = (
    Loop("paper", Plant()),
    Loop("a=-0.3, b=0.5, w=0.15", Plant.first_order(-0.3, 0.5, 0.15)),
    Loop("PI controller", Plant(), controller=CONTROLLERS["PI"]),
    Loop("integrator servo", Plant.first_order(-1.0, 0.5, 0.1), controller=((0.8,), (1.0,)),
         nominal=((0.4,), (1.0, -1.0))),
    Loop("coloured noise 1/(1-0.9q^-1)", Plant(), noise=((1.0, 0.0), (1.0, -0.9))),
    Loop("2nd-order plant", Plant(ModelStructure(2, 2), (-0.5, 0.3, 0.5, 0.2, 0.1))),
    Loop("dead-zone plant", Plant.first_order(0.2, 0.5, 0.1, "deadzone")),
    Loop("saturating controller 0.05", Plant(), controller_nonlinearity=SATURATING),
    Loop("dead-zone controller 0.02", Plant(), controller_nonlinearity=("deadzone", 0.02)),
    # from the truth ψ explodes and every run ends "not identifiable": start where a user would
    Loop("stuck loop gain 2.4", Plant.first_order(-0.5, 1.2, 0.3), start="default"),
)


def _untrusted(result) -> bool:
    return not bool(getattr(result, "intervals_trusted", True))


def calibration_run(task: tuple[int, int, int, int, int]) -> dict[str, Any]:
    loop_index, level_index, seed, root, boot = task
    loop = LOOPS[loop_index]
    base = loop.base()
    snr = loop.levels[level_index]
    sigma2 = sigma2_for_snr(base, snr)[0]
    data = simulate(replace(base, sigma2=sigma2, seed=root * 100_000 + seed))
    factors = _factors(base.controller, TransferFunction(*loop.nominal, "P0"), base)
    problem = make_problem(data, "hansen-exact", factors=factors, structure=loop.plant.structure)
    truth = np.array(loop.plant.theta)
    row: dict[str, Any] = {"loop": loop.name, "snr_db": snr, "seed": seed}
    theta0 = truth if loop.start == "truth" else loop.plant.structure.default_theta0()
    try:
        result = gauss_newton(problem, theta0)
    except HansenError as exc:
        return {**row, "outcome": "refused", "error": str(exc)}
    except Exception as exc:
        return {**row, "outcome": "exception", "error": f"{type(exc).__name__}: {exc}"}
    names = result.param_names
    intervals = result.intervals(0.95)
    row.update(outcome="ok", success=bool(result.success), status=result.status,
               theta=result.theta.tolist(), se=result.std_errors.tolist(),
               covered=[bool(n in intervals and intervals[n][0] <= t <= intervals[n][1])
                        for n, t in zip(names, truth)],
               untrusted=_untrusted(result))
    if boot and result.success:
        from hansen_core import bootstrap  # the remedy, where the library has it
        try:
            b = bootstrap(problem, result, boot, seed=seed)
        except HansenError as exc:
            row["boot_error"] = str(exc)
        else:
            bi = b.intervals(0.95)
            row["boot_covered"] = [bool(n in bi and bi[n][0] <= t <= bi[n][1]) for n, t in zip(names, truth)]
            row["boot_se"] = b.std_errors.tolist()
            row["boot_theta"] = b.theta.tolist()
            row["boot_trusted"] = bool(getattr(b, "trusted", True))
    return row


def summarize_calibration(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for loop in LOOPS:
        names = loop.plant.structure.param_names
        for snr in loop.levels:
            mine = [r for r in rows if r["loop"] == loop.name and r["snr_db"] == snr]
            if not mine:
                continue
            conv = [r for r in mine if r["outcome"] == "ok" and r["success"]]
            s: dict[str, Any] = {"loop": loop.name, "snr_db": snr, "runs": len(mine),
                                 "converged": len(conv), "untrusted": sum(r["untrusted"] for r in conv),
                                 "exceptions": sum(r["outcome"] == "exception" for r in mine),
                                 "params": list(names)}
            if len(conv) >= 5:
                th = np.array([r["theta"] for r in conv])
                se = np.array([r["se"] for r in conv])
                s["ratio"] = (th.std(axis=0, ddof=1) / np.median(se, axis=0)).tolist()
                s["coverage"] = np.mean([r["covered"] for r in conv], axis=0).tolist()
                s["calibrated"] = bool(all(0.8 <= x <= 1.25 for x in s["ratio"])
                                       and all(c >= 0.9 for c in s["coverage"]))
            else:
                s["ratio"] = s["coverage"] = None
                s["calibrated"] = False
            trusted = [r for r in conv if not r["untrusted"]]
            s["trusted"] = len(trusted)
            s["coverage_trusted"] = (np.mean([r["covered"] for r in trusted], axis=0).tolist()
                                     if len(trusted) >= 5 else None)
            s["says_so"] = bool(conv) and s["untrusted"] == len(conv)
            s["no_success"] = not conv
            s["pass"] = s["calibrated"] or s["says_so"] or s["no_success"]
            booted = [r for r in conv if "boot_covered" in r]
            if booted:
                bth = np.array([r["theta"] for r in booted])
                bse = np.array([r["boot_se"] for r in booted])
                s["boot_runs"] = len(booted)
                s["boot_ratio"] = (bth.std(axis=0, ddof=1) / np.median(bse, axis=0)).tolist()
                s["boot_coverage"] = np.mean([r["boot_covered"] for r in booted], axis=0).tolist()
            out.append(s)
    return out


def _fmt(values, digits=2) -> str:
    return " / ".join(f"{v:.{digits}f}" for v in values) if values is not None else "—"


def print_calibration(summary: list[dict[str, Any]]) -> None:
    print("\n## 3. Calibration: spread of θ̂ / median std.err (target 0.8–1.25) and 95 % coverage "
          "(target ≥ 0.9), over the converged runs\n")
    print("| loop | SNR | converged | ratio (per parameter) | coverage | interval said untrusted | "
          "coverage where trusted | verdict | bootstrap: ratio | bootstrap: coverage |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        verdict = ("calibrated" if s["calibrated"] else "says untrusted in every run" if s["says_so"]
                   else "no run converged: no interval claimed" if s["no_success"] else "**missed**")
        names = ", ".join(s["params"])
        print(f"| {s['loop']} ({names}) | {s['snr_db']:g} dB | {s['converged']}/{s['runs']} | {_fmt(s['ratio'])} | "
              f"{_fmt(s['coverage'])} | {s['untrusted']}/{s['converged']} | {_fmt(s.get('coverage_trusted'))} | "
              f"{verdict} | {_fmt(s.get('boot_ratio'))} | {_fmt(s.get('boot_coverage'))} |")


# ------------------------------------------------------------------ driver

def _map(fn: Callable, tasks: list, jobs: int) -> list:
    if jobs == 1:
        return [fn(t) for t in tasks]
    with ProcessPoolExecutor(jobs) as pool:
        return list(pool.map(fn, tasks, chunksize=max(1, len(tasks) // (8 * jobs))))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=("scan", "validation", "calibration", "all"), default="all")
    p.add_argument("--seed", type=int, default=0, help="root seed of every random draw; default 0")
    p.add_argument("--loops", type=int, default=60, help="random loops per family (scan); default 60")
    p.add_argument("--starts", type=int, default=12, help="random starts per loop (scan); default 12")
    p.add_argument("--seeds", type=int, default=40, help="data sets per validation case; default 40")
    p.add_argument("--runs", type=int, default=200, help="data sets per calibration loop and level; default 200")
    p.add_argument("--bootstrap", type=int, default=0, metavar="B",
                   help="also score the parametric bootstrap with B resamples on the loops whose "
                        "intervals the tool does not trust (default 0: off)")
    p.add_argument("--boot-runs", type=int, default=100, help="data sets per loop for the bootstrap; default 100")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--quick", action="store_true", help="a smoke run: 8 loops, 10 seeds, 30 runs")
    p.add_argument("--json", metavar="FILE", help="write the summaries as JSON")
    p.add_argument("--only", metavar="TEXT", default="",
                   help="only the families, cases and loops whose name contains TEXT (e.g. 'controller')")
    args = p.parse_args(argv)
    chosen = lambda name: args.only.lower() in name.lower()  # noqa: E731
    if args.quick:
        args.loops, args.seeds, args.runs, args.boot_runs = 8, 10, 30, 20
    report: dict[str, Any] = {"seed": args.seed}
    t0 = time.perf_counter()
    if args.part in ("scan", "all"):
        tasks = [(f, k, args.seed, args.starts) for f in range(len(FAMILIES)) for k in range(args.loops)
                 if chosen(FAMILIES[f].name)]
        rows = [r for part in _map(scan_loop, tasks, args.jobs) for r in part]
        report["scan"] = summarize_scan(rows)
        print_scan(report["scan"])
    if args.part in ("validation", "all"):
        tasks = [(c, s, args.seed) for c in range(len(CASES)) for s in range(args.seeds) if chosen(CASES[c].name)]
        report["validation"] = summarize_validation(_map(validation_case, tasks, args.jobs))
        print_validation(report["validation"])
    if args.part in ("calibration", "all"):
        tasks = [(i, j, s, args.seed, 0) for i, loop in enumerate(LOOPS) for j in range(len(loop.levels))
                 for s in range(args.runs) if chosen(loop.name)]
        rows = _map(calibration_run, tasks, args.jobs)
        if args.bootstrap:
            flagged = {(r["loop"], r["snr_db"]) for r in rows if r.get("untrusted")}
            btasks = [(i, j, s, args.seed, args.bootstrap) for i, loop in enumerate(LOOPS)
                      for j, snr in enumerate(loop.levels) if (loop.name, snr) in flagged
                      for s in range(args.boot_runs)]
            boot_rows = {(r["loop"], r["snr_db"], r["seed"]): r for r in _map(calibration_run, btasks, args.jobs)}
            rows = [boot_rows.get((r["loop"], r["snr_db"], r["seed"]), r) for r in rows]
        report["calibration"] = summarize_calibration(rows)
        print_calibration(report["calibration"])
    print(f"\n({time.perf_counter() - t0:.0f} s, seed {args.seed}, {args.jobs} process(es))")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
