"""The command line: ``python -m hansen_core {simulate,identify,report,study} ...``.

Bad input exits with code 2 and one line on stderr beginning ``error:``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .data import DataSet
from .errors import HansenError
from .experiment import ExperimentSettings, simulate
from .controller import controller_nonlinearity
from .coprimeness import differential_coprimeness
from .factors import CoprimeFactors, coprime_factors
from .io import read_data_csv, safe_cells, write_data_csv, write_history_csv
from .lti import TransferFunction
from .model import NONLINEARITIES, ModelStructure, Plant
from .bootstrap import bootstrap
from .estimators import ESTIMATORS, method_names
from .identify import fit
from .optimizer import IdentificationResult
from .report import SURFACE_POINTS, plotly_js, report_html
from .study import StudySettings, run_study, sigma2_for_snr
from .summary import parameter_table, shows_bias
from .surface import MAX_GRID, MIN_GRID
from .validation import validate

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``error: ...``, and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def _number(option: str):
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} expects a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{option} expects a finite number, got {text!r}")
        return value
    convert.__name__ = "number"
    return convert


def _count(option: str):
    def convert(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} expects an integer, got {text!r}") from None
    convert.__name__ = "integer"
    return convert


def _experiment_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("experiment (Figure 1.1, (6.1)-(6.4); defaults: the paper's section 6)")
    g.add_argument("--a", type=_number("--a"), default=0.2, help="plant pole parameter a of b/(z+a) (6.1); default 0.2")
    g.add_argument("--b", type=_number("--b"), default=0.5, help="plant gain b of b/(z+a) (6.1); default 0.5")
    g.add_argument("--w", type=_number("--w"), default=0.1, help="backlash width w >= 0 (6.2)-(6.3); default 0.1")
    g.add_argument("--sigma2", type=_number("--sigma2"), default=0.0,
                   help="variance σ² >= 0 of the white noise e, v = H e; default 0 (noise free)")
    g.add_argument("--n", type=_count("--n"), default=2000, help="number of samples N; default 2000")
    g.add_argument("--seed", type=_count("--seed"), default=0, help="random seed (>= 0); default 0")
    g.add_argument("--r-std", type=_number("--r-std"), default=0.1,
                   help="standard deviation of the white reference r, r1 = r2 = r/2 (6.4); default 0.1")
    g.add_argument("--r-pole", type=_number("--r-pole"), default=0.0,
                   help="pole in [0, 1) of an optional first-order low-pass on r (variance kept); default 0")
    g.add_argument("--controller-num", type=_number("--controller-num"), nargs="+", default=[1.0],
                   metavar="C", help="controller C numerator, descending powers of z; default 1 (6.4)")
    g.add_argument("--controller-den", type=_number("--controller-den"), nargs="+", default=[1.0],
                   metavar="C", help="controller C denominator; default 1")
    g.add_argument("--controller-nonlinearity", nargs=2, metavar=("KIND", "PARAM"),
                   help="a static nonlinearity on the control error, C = C_lin ∘ φ_c: saturation LEVEL "
                        "(an error limiter) or deadzone WIDTH (ignores small errors); U_l = U_lin ∘ φ_c "
                        "is then nonlinear (section 4.2, (4.3), (5.4), (5.6)); default none (linear C)")
    g.add_argument("--noise-num", type=_number("--noise-num"), nargs="+", default=[1.0], metavar="H",
                   help="noise filter H numerator (v = H e); default 1")
    g.add_argument("--noise-den", type=_number("--noise-den"), nargs="+", default=[1.0], metavar="H",
                   help="noise filter H denominator (stable); default 1")
    g.add_argument("--plant-nonlinearity", choices=NONLINEARITIES, default="backlash",
                   help="true plant's nonlinearity; --w is its width (backlash, deadzone) or level "
                        "(saturation); default backlash")
    g.add_argument("--plant-a", type=_number("--plant-a"), nargs="+", metavar="A",
                   help="true plant's denominator coefficients a1 .. a_na of z^na + a1 z^(na-1) + ... "
                        "(replaces --a for higher orders)")
    g.add_argument("--plant-b", type=_number("--plant-b"), nargs="+", metavar="B",
                   help="true plant's numerator coefficients b1 .. b_nb, nb <= na (replaces --b)")


def _nominal_options(g) -> None:
    g.add_argument("--nominal-num", type=_number("--nominal-num"), nargs="+", default=[0.6], metavar="P0",
                   help="nominal model P0 numerator; default 0.6 (P0 = 0.6/(z+0.1), (6.6)-(6.7))")
    g.add_argument("--nominal-den", type=_number("--nominal-den"), nargs="+", default=[1.0, 0.1],
                   metavar="P0", help="nominal model P0 denominator; default 1 0.1")


def _nominal(args: argparse.Namespace) -> TransferFunction:
    return TransferFunction(tuple(args.nominal_num), tuple(args.nominal_den), "P0")


def _plant(args: argparse.Namespace) -> Plant:
    a = list(args.plant_a) if args.plant_a else [args.a]
    b = list(args.plant_b) if args.plant_b else [args.b]
    if len(b) > len(a):
        raise HansenError(f"the plant must be strictly proper: --plant-b has {len(b)} coefficients, "
                          f"more than the {len(a)} of --plant-a")
    structure = ModelStructure(len(a), len(b), args.plant_nonlinearity)
    theta = a + b + ([args.w] if structure.nl_index is not None else [])
    return Plant(structure, tuple(theta))


def _kind_parameter(option: str, pair: Sequence[str] | None) -> tuple[str, float] | None:
    """``KIND PARAM`` of ``option`` as (kind, number); None when not given."""
    if not pair:
        return None
    kind, par = pair
    try:
        value = float(par)
    except ValueError:
        raise HansenError(f"{option} expects KIND NUMBER, got {par!r}") from None
    return kind, value


def _controller_nonlinearity(args: argparse.Namespace) -> tuple[str, Any] | None:
    pair = _kind_parameter("--controller-nonlinearity", args.controller_nonlinearity)
    return None if pair is None else controller_nonlinearity(*pair)


def _settings(args: argparse.Namespace) -> ExperimentSettings:
    return ExperimentSettings(
        plant=_plant(args), sigma2=args.sigma2, n=args.n,
        seed=args.seed, r_std=args.r_std, r_pole=args.r_pole,
        controller=TransferFunction(tuple(args.controller_num), tuple(args.controller_den), "C"),
        noise=TransferFunction(tuple(args.noise_num), tuple(args.noise_den), "H"),
        controller_nonlinearity=_controller_nonlinearity(args))


def _identify_options(p: argparse.ArgumentParser):
    """The options of ``identify`` (and of ``report``, which takes the same): the experiment,
    the factors and data, the identification. Returns the identification group."""
    _experiment_options(p)
    g = p.add_argument_group("factors (6.5)-(6.7) and data")
    _nominal_options(g)
    g.add_argument("--data", metavar="FILE.csv",
                   help="read r1, r2, u, y from this CSV instead of simulating")
    g.add_argument("--reference", choices=("r1r2", "r"), default="r1r2",
                   help="columns of --data: r1 and r2, or one r split as r1 = r2 = r/2; default r1r2")
    g = p.add_argument_group("identification (5.7)-(5.10)")
    g.add_argument("--theta0", type=_number("--theta0"), nargs="+", default=None, metavar="THETA",
                   help="initial θ[0] in the order of the model's parameters; default 0.1 0.4 0 "
                        "(6.12) for the paper's model, else 0.1 (a's), 0.4 (b's), 0 (w) or 1 (c)")
    g.add_argument("--model-na", type=_count("--model-na"), default=1,
                   help="poles of the model's linear part (6.10); default 1")
    g.add_argument("--model-nb", type=_count("--model-nb"), default=1,
                   help="numerator coefficients of the model's linear part, <= na; default 1")
    g.add_argument("--model-nonlinearity", choices=NONLINEARITIES, default="backlash",
                   help="the model's nonlinearity; default backlash (6.10)")
    g.add_argument("--nominal-nonlinearity", nargs=2, metavar=("KIND", "PARAM"),
                   help="a known static nonlinearity of the nominal model, P0 = (n/d) ∘ φ0: "
                        "deadzone WIDTH or saturation LEVEL (N_l nonlinear, ΔN_l in (5.5))")
    g.add_argument("--filter-num", type=_number("--filter-num"), nargs="+", default=[1.0], metavar="L",
                   help="numerator of the stable data filter L of (5.7); default 1")
    g.add_argument("--filter-den", type=_number("--filter-den"), nargs="+", default=[1.0], metavar="L",
                   help="denominator of the data filter L; default 1")
    g.add_argument("--method", choices=method_names(), default="hansen",
                   help="the estimator: " + "; ".join(f"{e.name}: {e.summary}" for e in ESTIMATORS.values())
                        + "; hansen (default) takes --gradient")
    g.add_argument("--iterations", type=_count("--iterations"), default=50,
                   help="most Gauss–Newton steps (5.9); default 50")
    g.add_argument("--step", type=_number("--step"), default=1.0, help="step size γ in (0, 1] of (5.9); default 1")
    g.add_argument("--tol", type=_number("--tol"), default=1e-9,
                   help="xtol: converged when the Gauss–Newton step is below this relative to θ; "
                        "default 1e-9")
    g.add_argument("--ftol", type=_number("--ftol"), default=1e-8,
                   help="converged when the achieved and the predicted decrease of V_N are both "
                        "below this fraction of V_N; default 1e-8")
    g.add_argument("--gtol", type=_number("--gtol"), default=1e-8,
                   help="converged when the largest cosine between ε and a column of ψ is below "
                        "this; default 1e-8")
    g.add_argument("--starts", type=_count("--starts"), default=1,
                   help="Gauss–Newton runs from θ0 and K − 1 space-filling starts around it; the "
                        "lowest V_N is kept and the distinct minima listed; default 1")
    g.add_argument("--validate", action="store_true",
                   help="validate the estimate: fit %% of β and of y, autocorrelation of ε, and the "
                        "correlations of ε with the past of α, α² and α³, with 99 %% bands")
    g.add_argument("--bootstrap", type=_count("--bootstrap"), default=0, metavar="B",
                   help="also run a parametric bootstrap of the identified loop with B resamples "
                        "(a few hundred): intervals that hold at low SNR; default 0 (off)")
    g.add_argument("--gradient", choices=("exact", "paper"), default="exact",
                   help="ψ by exact sensitivities (5.5)-(5.6), or the paper's memoryless (6.11); default exact")
    g.add_argument("--fix", nargs="+", default=[], metavar="NAME",
                   help="hold these parameters at their initial value (e.g. --fix w)")
    return g


def _sections(p: argparse.ArgumentParser) -> dict[str, list[tuple[str, str]]]:
    """The option groups of ``p`` as the report's settings sections: the first word of the
    group's title → (option, dest) of each option in it."""
    return {group.title.split(" ")[0]: [(a.option_strings[-1], a.dest) for a in group._group_actions]
            for group in p._action_groups if group.title.split(" ")[0] in ("experiment", "factors",
                                                                           "identification")}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m hansen_core",
                     description="Nonlinear closed-loop identification with the Hansen scheme.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser("simulate", help="simulate the closed loop and write a data CSV",
                         description="Simulate u = r2 + C(r1 − y), y = b/(z+a) backlash(u) + H e "
                                     "and write columns t, r1, r2, u, y.")
    _experiment_options(sim)
    sim.add_argument("--out", metavar="FILE", help="data CSV to write (default: standard output)")

    ide = sub.add_parser("identify", help="identify θ = [a, b, w] by the Hansen scheme",
                         description="Simulate (or read --data) and identify θ = [â, b̂, ŵ] of "
                                     "P(θ) = b̂/(z+â) ∘ backlash(ŵ) (6.10) by Gauss–Newton (5.7)-(5.10).")
    g = _identify_options(ide)
    g.add_argument("--json", action="store_true", help="print one JSON object with theta, history, status")
    g.add_argument("--out", metavar="FILE", help="write the iteration history CSV (iteration, a, b, w, cost)")

    rep = sub.add_parser("report", help="identify as `identify` does and write one self-contained HTML report",
                         description="Identify as `identify` does (the same options) and write one HTML "
                                     "file that opens offline: settings, estimates with standard errors "
                                     "and 95 % intervals, convergence (Figure 6.1), α and β, the "
                                     "validation and the cost surface; each figure downloads as PNG and SVG.")
    _identify_options(rep)
    g = rep.add_argument_group("report")
    g.add_argument("--out", metavar="FILE.html", required=True, help="the HTML file to write")
    g.add_argument("--surface", nargs=2, metavar=("NAME", "NAME"),
                   help="the two parameters of the cost surface; default the first two free ones")
    g.add_argument("--grid", type=_count("--grid"), default=SURFACE_POINTS,
                   help=f"grid points per axis of the cost surface; default {SURFACE_POINTS}")
    for action in rep._actions:
        if action.dest == "validate":
            action.help = "accepted as in identify; the report always holds the validation"
    rep.set_defaults(sections=_sections(rep))

    stu = sub.add_parser("study", help="Monte Carlo: accuracy against σ², gradient variants, direct method",
                         description="Run K realizations per noise level and identify each with the "
                                     "chosen methods; print bias, std and RMSE per parameter.")
    _experiment_options(stu)
    g = stu.add_argument_group("study")
    _nominal_options(g)
    g.add_argument("--snr-db", type=_number("--snr-db"), nargs="+", metavar="DB",
                   help="noise levels as SNRs in dB (of the noise-free output); replaces --sigma2")
    g.add_argument("--runs", type=_count("--runs"), default=20, help="realizations K per level; default 20")
    g.add_argument("--methods", nargs="+", choices=tuple(ESTIMATORS), default=["hansen-exact"],
                   metavar="METHOD", help="any of " + ", ".join(ESTIMATORS) + "; default hansen-exact")
    g.add_argument("--theta0", type=_number("--theta0"), nargs="+", default=None, metavar="THETA",
                   help="initial θ[0] of every run, in the order of the model's parameters; default "
                        "the model's, 0.1 0.4 0 (6.12) for the paper's")
    g.add_argument("--model-na", type=_count("--model-na"), default=None,
                   help="poles of the model's linear part; default the plant's")
    g.add_argument("--model-nb", type=_count("--model-nb"), default=None,
                   help="numerator coefficients of the model's linear part; default the plant's")
    g.add_argument("--model-nonlinearity", choices=NONLINEARITIES, default=None,
                   help="the model's nonlinearity; default the plant's")
    g.add_argument("--iterations", type=_count("--iterations"), default=50, help="most Gauss–Newton steps")
    _run_options(g)
    # In a study --sigma2 takes a list, and --seed is the root of the realizations' SeedSequence.
    for action in stu._actions:
        if action.dest == "seed":
            action.help = "root seed of the SeedSequence the K realizations are spawned from; default 0"
        if action.dest == "sigma2":
            action.nargs = "+"
            action.default = [5e-6]
            action.help = "noise variances σ² to sweep, e.g. 5e-6 5e-5 5e-4; default 5e-6"
    return parser


def _cmd_study(args: argparse.Namespace) -> int:
    args_one = argparse.Namespace(**{**vars(args), "sigma2": 0.0})
    base = _settings(args_one)
    levels = sigma2_for_snr(base, args.snr_db) if args.snr_db else tuple(args.sigma2)
    plant = base.plant.structure
    structure = ModelStructure(args.model_na if args.model_na is not None else plant.na,
                               args.model_nb if args.model_nb is not None else plant.nb,
                               args.model_nonlinearity or plant.nonlinearity)
    settings = StudySettings(base=base, sigma2=levels, runs=args.runs, methods=tuple(args.methods),
                             nominal=_nominal(args), seed=args.seed, structure=structure,
                             theta0=None if args.theta0 is None else tuple(args.theta0),
                             iterations=args.iterations)
    if not settings.base.true_theta(structure):
        raise HansenError(f"the model ({structure.na} pole(s), {structure.nb} numerator coefficient(s)) "
                          f"shares no parameter with the plant ({plant.na}, {plant.nb}): a study compares "
                          "estimates with the truth; give --model-na/--model-nb of the plant's orders")
    _study_out(settings, args, args.out)
    return 0


def _study_out(settings: StudySettings, args: argparse.Namespace, out: str | None) -> None:
    """Run the study where ``args`` say (``--jobs``, ``--scheduler``) and write what they ask for
    (``--json``, ``out``; the summary table otherwise)."""
    jobs = args.jobs
    if jobs < 0:
        raise HansenError(f"`--jobs` must be >= 0, got {jobs}")
    if args.scheduler is not None:
        result = _on_cluster(settings, args.scheduler)
    else:
        executor = ThreadPoolExecutor(1) if jobs == 1 else ProcessPoolExecutor(jobs or None)
        with executor:
            result = run_study(settings, executor)
    if out:
        _write(safe_cells(result.runs).to_csv(index=False, float_format="%.17g"), out)
    if args.json:
        cols = ["method", "sigma2", "snr_db", "param", "true", "mean", "std", "bias", "rmse", "n",
                "n_converged"]
        records = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in row.items()} for row in result.summary[cols].to_dict("records")]
        sys.stdout.write(json.dumps(safe_cells({"controller": settings.base.control_law.to_dict(),
                                                "summary": records}), default=_json_default) + "\n")
    elif not out:
        sys.stdout.write(result.summary.to_string(index=False, float_format=lambda v: f"{v:.4g}") + "\n")


def _run_options(g) -> None:
    """Where a study runs and what it writes: ``study``'s options, and a study script's."""
    g.add_argument("--jobs", type=_count("--jobs"), default=0,
                   help="worker processes; 0 = all cores (default), 1 = serial in this process")
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the realizations on a Dask cluster, e.g. tcp://10.0.0.5:8786 (needs the "
                        "package distributed here and hansen_core on its workers); replaces --jobs. "
                        "The same seeds give the same table as the local pool")
    g.add_argument("--json", action="store_true",
                   help='print {"summary": [{"method", "sigma2", "param", "mean", "std", "bias", "rmse"}, ...]}')
    g.add_argument("--out", metavar="FILE.csv", help="write one row per run (settings, seed, estimates, status)")


def run_studies_main(studies: Mapping[str, StudySettings], argv: Sequence[str] | None = None) -> int:
    """The command line of a study script (:func:`hansen_core.study.study_script`): run each of
    ``studies`` (label → settings) with ``study``'s options for where and what to write; with
    several studies and ``--out FILE.csv``, each writes ``FILE_<label>.csv``. Exit code 0, or 2
    with one line on stderr for bad input, as ``python -m hansen_core``."""
    parser = _Parser(prog="python study.py", description="Run the Monte Carlo studies of this script: "
                     + ", ".join(studies) + ".")
    _run_options(parser.add_argument_group("running"))
    args = parser.parse_args(argv)

    def run() -> int:
        for label, settings in studies.items():
            out = args.out
            if out and len(studies) > 1:
                path = Path(out)
                out = str(path.with_name(f"{path.stem}_{_slug(label)}{path.suffix or '.csv'}"))
            if len(studies) > 1 and not args.json:
                sys.stdout.write(f"== {label} ==\n")
            _study_out(settings, args, out)
        return 0
    return _guarded(run)


def _slug(label: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in label.lower()).split()) or "study"


#: Seconds to wait for a Dask scheduler to answer before the study is refused.
SCHEDULER_TIMEOUT_S = 10


def _on_cluster(settings: StudySettings, address: str):
    """The study on the Dask cluster whose scheduler is at ``address``: its executor
    (``Client.get_executor()``, a :class:`concurrent.futures.Executor`) takes the chunks the
    local pool would take, so the rows and the table are the same."""
    try:
        from distributed import Client
    except ImportError:
        raise HansenError("`--scheduler` needs the package distributed (pip install distributed)") from None
    try:
        client = Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise HansenError(f"`--scheduler`: no Dask scheduler answers at {address!r} within "
                          f"{SCHEDULER_TIMEOUT_S} s ({type(exc).__name__})") from None
    with client:
        return run_study(settings, client.get_executor())


def _write(text: str, path: str | None) -> None:
    if path is None:
        sys.stdout.write(text)
        return
    try:
        with open(path, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
    except OSError as exc:
        raise HansenError(f"cannot write {path}: {exc.strerror or exc}") from None


def _cmd_simulate(args: argparse.Namespace) -> int:
    data = simulate(_settings(args))
    _write(write_data_csv(data), args.out)
    return 0


@dataclass(frozen=True)
class _Fit:
    """What ``identify`` and ``report`` compute from the same options."""

    factors: CoprimeFactors
    data: DataSet
    truth: dict[str, float] | None
    problem: Any
    result: IdentificationResult
    boot: Any = None


def _fit(args: argparse.Namespace) -> _Fit:
    """The data (simulated or read), the problem and the Gauss–Newton result of ``args``."""
    factors = coprime_factors(
        TransferFunction(tuple(args.controller_num), tuple(args.controller_den), "C"), _nominal(args))
    nominal = _kind_parameter("--nominal-nonlinearity", args.nominal_nonlinearity)
    if nominal is not None:
        factors = factors.with_nominal_nonlinearity(*nominal)
    control = _controller_nonlinearity(args)
    if control is not None:
        factors = factors.with_controller_nonlinearity(*control)
    structure = ModelStructure(args.model_na, args.model_nb, args.model_nonlinearity)
    if args.data:
        data = read_data_csv(args.data, reference=args.reference)
        truth = None
    else:
        settings = _settings(args)
        data = simulate(settings)
        truth = settings.true_theta(structure) or None
    data_filter = TransferFunction(tuple(args.filter_num), tuple(args.filter_den), "L")
    fitted = fit(data, args.method, factors=factors, structure=structure, theta0=args.theta0,
                 gradient=args.gradient, data_filter=data_filter, starts=args.starts,
                 jobs=min(2, os.cpu_count() or 1), iterations=args.iterations, step=args.step,
                 tol=args.tol, ftol=args.ftol, gtol=args.gtol, fixed=args.fix)
    problem, result = fitted.problem, fitted.result
    boot = None
    if args.bootstrap:
        boot = bootstrap(problem, result, args.bootstrap, seed=args.seed, jobs=min(2, os.cpu_count() or 1))
    return _Fit(factors, data, truth, problem, result, boot)


def _cmd_identify(args: argparse.Namespace) -> int:
    done = _fit(args)
    factors, data, truth, problem, result = done.factors, done.data, done.truth, done.problem, done.result
    checked = validate(problem, result) if args.validate else None
    if args.out:
        _write(write_history_csv(result), args.out)
    coprime = differential_coprimeness(factors, data)
    if args.json:
        out: dict[str, Any] = result.to_json_dict()
        out["bezout_residual"] = factors.bezout_residual
        out["controller"] = factors.control_law.to_dict()
        out["coprimeness"] = coprime.to_json_dict()
        out["n_samples"] = data.n
        if truth is not None:
            out["truth"] = truth
        if checked is not None:
            out["validation"] = checked.to_json_dict()
        if done.boot is not None:
            out["bootstrap"] = done.boot.to_json_dict()
        sys.stdout.write(json.dumps(safe_cells(out), allow_nan=False, default=_json_default) + "\n")
    else:
        sys.stdout.write(_report(result, truth, factors.bezout_residual))
        if factors.controller_nonlinearity is not None:
            sys.stdout.write(f"controller: C = {factors.control_law}\nfactors: {coprime.describe()}\n")
        if done.boot is not None:
            sys.stdout.write(_bootstrap_report(done.boot, truth))
        if checked is not None:
            sys.stdout.write("\nvalidation\n" + checked.summary() + "\n")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    plotly_js()  # without plotly, fail before the identification, not after it
    if not MIN_GRID <= args.grid <= MAX_GRID:
        raise HansenError(f"--grid must be in {MIN_GRID} … {MAX_GRID}, got {args.grid}")
    done = _fit(args)
    settings: dict[str, dict[str, Any]] = {
        section: {option: getattr(args, dest) for option, dest in options}
        for section, options in args.sections.items()}
    if args.data:  # the simulation's options do not apply to measured data
        settings["experiment"] = {"--data": args.data, "--reference": args.reference}
    settings["factors"] = {k: v for k, v in settings["factors"].items() if k not in ("--data", "--reference")}
    settings["identification"]["--theta0"] = list(done.result.history[0].theta)  # the default, resolved
    settings["identification"]["Bezout residual"] = done.factors.bezout_residual
    if done.factors.controller_nonlinearity is not None:
        settings["factors"]["controller"] = f"C = {done.factors.control_law}"
        settings["factors"]["differential coprimeness"] = differential_coprimeness(
            done.factors, done.data).describe()
    text = report_html(done.problem, done.result, settings, truth=done.truth,
                       surface_params=args.surface, surface_points=args.grid)
    _write(text, args.out)
    sys.stdout.write(f"{done.result.message}; report written to {args.out}\n")
    return 0


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot encode {type(value).__name__}")


def _report(result, truth: dict[str, float] | None, residual: float) -> str:
    lines = [f"{result.message} after {result.n_iter} iteration(s), {result.nfev} predictor runs",
             f"V_N = {result.cost:.6g}   (Bezout residual of the factors {residual:.2g})"]
    lines += [f"warning: {w}" for w in result.warnings]
    rows = parameter_table(result, truth)
    biased, truthful = shows_bias(rows), bool(truth)
    lines += ["", f"{'param':>6} {'estimate':>14} {'std.err':>10}" + (f" {'bias':>10}" if biased else "")
              + f" {'low95':>12} {'high95':>12}" + (f" {'true':>10} {'error':>11}" if truthful else "")]
    for r in rows:
        if r.interval is not None:
            lo, hi = r.interval
            line = (f"{r.name:>6} {r.estimate:>14.8f} {r.std_error:>10.2g}"
                    + (f" {r.bias:>10.2g}" if biased and r.bias is not None else f" {'—':>10}" if biased else "")
                    + f" {lo:>12.6g} {hi:>12.6g}")
        else:
            line = (f"{r.name:>6} {r.estimate:>14.8f} {'—':>10}" + (f" {'—':>10}" if biased else "")
                    + f" {'(' + r.note + ')':>25}")
        if truthful:
            line += f" {r.true:>10.6g} {r.error:>11.3e}" if r.true is not None else f" {'—':>10} {'—':>11}"
        lines.append(line)
    if biased:
        lines.append("bias: of the estimate at this noise level, from re-simulating the identified loop; "
                     "the interval is corrected for it")
    if result.interval_note:
        lines.append(f"intervals: {result.interval_note}")
    if result.minima:
        lines += ["", "end points of the starts (lowest V_N first)"]
    for m in result.minima:
        theta = "  ".join(f"{n}={x:.6g}" for n, x in zip(result.param_names, m.theta))
        lines.append(f"  V_N = {m.cost:.6g}  {theta}  {m.status}, reached by {m.count} start(s)")
    return "\n".join(lines) + "\n"


def _bootstrap_report(boot, truth: dict[str, float] | None) -> str:
    lines = ["", f"parametric bootstrap: {boot.converged} of {boot.resamples} refits converged "
             f"(noise: {boot.noise.describe()})",
             f"{'param':>6} {'std.err':>10} {'bias':>10} {'low95':>12} {'high95':>12}"]
    intervals = boot.intervals(0.95)
    for k, s, b in zip(boot.param_names, boot.std_errors, boot.bias):
        if k in intervals:
            lo, hi = intervals[k]
            lines.append(f"{k:>6} {s:>10.2g} {b:>10.2g} {lo:>12.6g} {hi:>12.6g}")
        else:
            lines.append(f"{k:>6} {'—':>10} {'—':>10} {'(held fixed)' if k in boot.fixed else '(none)':>25}")
    if boot.note:
        lines.append(f"bootstrap: {boot.note}")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    commands = {"simulate": _cmd_simulate, "identify": _cmd_identify, "report": _cmd_report,
                "study": _cmd_study}
    return _guarded(lambda: commands[args.command](args))


def _guarded(run: Callable[[], int]) -> int:
    """``run()``, with an error said in one line on stderr: exit code 2 for bad input
    (:class:`HansenError`), 130 for Ctrl-C, 1 for a bug of ours (``HANSEN_DEBUG=1`` shows its
    traceback); a closed pipe ends quietly."""
    try:
        return run()
    except HansenError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 130
    except BrokenPipeError:  # the reader left (`… | head`): nothing more to say, and no traceback
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except Exception as exc:  # a bug of ours: one line, not a traceback (HANSEN_DEBUG=1 shows it)
        if os.environ.get("HANSEN_DEBUG"):
            raise
        sys.stderr.write(f"error: internal error {type(exc).__name__}: {exc} "
                         "(please report it; set HANSEN_DEBUG=1 for the traceback)\n")
        return 1
