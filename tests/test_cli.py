"""Tests of the command line, ``python -m hansen_core`` (issue item 7).

Most cases call :func:`hansen_core.cli.main` in-process (fast); a few run the real
module in a subprocess (``sys.executable -m hansen_core`` from the repository root) to
check the exit code, the streams and the absence of a traceback end to end.
"""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hansen_core.cli import main
from hansen_core.experiment import ExperimentSettings, simulate
from hansen_core.io import read_data_csv, write_data_csv
from hansen_core.lti import TransferFunction as TF
from hansen_core.model import Plant

REPO = Path(__file__).resolve().parent.parent
TRUTH = {"a": 0.2, "b": 0.5, "w": 0.1}


def _run(argv, capsys):
    """``main(argv)`` in-process -> (exit code, stdout, stderr); argparse errors exit."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


class _RealRuns:
    """``python -m hansen_core`` runs started together (each pays ~2 s of imports, so
    they run concurrently), then awaited on first use: argv -> (code, stdout, stderr)."""

    def __init__(self, argvs):
        self._procs = {tuple(map(str, a)): subprocess.Popen(
            [sys.executable, "-m", "hansen_core", *map(str, a)], cwd=REPO, text=True,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE) for a in argvs}
        self._done = {}

    def __call__(self, argv):
        key = tuple(map(str, argv))
        if key not in self._done:
            out, err = self._procs[key].communicate(timeout=300)
            self._done[key] = (self._procs[key].returncode, out, err)
        return self._done[key]

    def close(self):
        for proc in self._procs.values():
            if proc.poll() is None:
                proc.kill()
            proc.communicate()


def _assert_one_error_line(code, out, err, match):
    assert code == 2, (code, err)
    assert "Traceback" not in err and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(match, lines[0]), lines[0]


@pytest.fixture(scope="module")
def data_files(tmp_path_factory):
    """Data files: a valid simulated one and the broken ones of the issue's list."""
    root = tmp_path_factory.mktemp("cli")
    good = simulate(ExperimentSettings(sigma2=5e-6, seed=3))
    text = write_data_csv(good)
    files = {"good": text}
    files["missing-column"] = text.replace("t,r1,r2,u,y", "t,r1,r2,x,y", 1)
    lines = text.splitlines()
    fields = lines[4].split(",")
    fields[4] = "NaN"
    files["nan"] = "\n".join(lines[:4] + [",".join(fields)] + lines[5:]) + "\n"
    files["empty"] = ""
    paths = {}
    for name, content in files.items():
        paths[name] = root / f"{name}.csv"
        paths[name].write_text(content, encoding="utf-8")
    paths["non-utf8"] = root / "latin1.csv"
    paths["non-utf8"].write_bytes("r1,r2,u,y\n0,0,0,0\n".encode() + b"\xe9\n")
    paths["nonexistent"] = root / "does-not-exist.csv"
    return paths


ERRORS = {
    "non-numeric-a": (["identify", "--a", "x"], r"--a expects a number, got 'x'"),
    "non-numeric-sigma2": (["simulate", "--sigma2", "abc"], r"--sigma2 expects a number, got 'abc'"),
    "non-numeric-seed": (["simulate", "--seed", "1.5"], r"--seed expects an integer, got '1.5'"),
    "negative-sigma2": (["identify", "--sigma2", "-1"], r"`sigma2` must be >= 0, got -1"),
    "negative-w": (["simulate", "--w", "-0.1"], r"`plant.w` must be >= 0, got -0.1"),
    "unstable-noise-filter": (["identify", "--noise-den", "1", "-1.5"],
                              r"`H` must be stable.*pole at z = 1\.5"),
    "C-does-not-stabilize-P0": (["identify", "--controller-num", "2"],
                                r"C = 2 does not stabilize P0 = 0\.6 / \(z \+ 0\.1\)"),
    "C-does-not-stabilize-plant": (["simulate", "--controller-num", "2.5"],
                                   r"does not stabilize the plant's linear part"),
    "improper-controller": (["simulate", "--controller-num", "1", "2"], r"`C` must be proper"),
    "short-n": (["simulate", "--n", "5"], r"`n` must be >= 10, got 5"),
    "unstable-theta0": (["identify", "--theta0", "1.5", "0.4", "0"],
                        r"`theta0` is outside the model set: C does not stabilize the model's linear "
                        r"part \(closed-loop pole radius 1.9\)"),
    "unstable-plant-direct": (["identify", "--a", "-1.2", "--theta0", "-1.1", "0.4", "0.05",
                               "--method", "direct"], r"needs a stable model; the Hansen scheme does not"),
    "unstabilizing-C-for-the-plant": (["simulate", "--a", "-1.2", "--b", "0.1"],
                                      r"does not stabilize the plant's linear part.*closed-loop pole at "
                                      r"z = 1.1 "),
    "negative-theta0-w": (["identify", "--theta0", "0.1", "0.4", "-0.1"], r"`theta0.w` must be >= 0"),
    "fix-everything": (["identify", "--fix", "a", "b", "w"], r"`fixed` holds every parameter"),
    "fix-unknown": (["identify", "--fix", "x"], r"unknown parameter\(s\) x|invalid choice: 'x'"),
    "short-theta0": (["identify", "--theta0", "0.1", "0.4"],
                     r"`theta0` must have 3 values|expected 3 arguments"),
    "zero-step": (["identify", "--step", "0"], r"`step` must be > 0, got 0"),
    "bad-gradient": (["identify", "--gradient", "numeric"], r"--gradient: invalid choice: 'numeric'"),
    "no-command": ([], r"required: command"),
}


@pytest.mark.parametrize("argv, match", ERRORS.values(), ids=ERRORS.keys())
def test_bad_input_exits_2_with_one_error_line(capsys, argv, match):
    _assert_one_error_line(*_run(argv, capsys), match)


DATA_ERRORS = {
    "missing-column": r"missing column\(s\) u; found t, r1, r2, x, y",
    "nan": r"line 5 \(data row 4\), column y: 'NaN' is not a finite number",
    "empty": r"empty\.csv: the file is empty",
    "non-utf8": r"not UTF-8 text",
    "nonexistent": r"cannot read data file .*does-not-exist\.csv: No such file or directory",
}


@pytest.mark.parametrize("name, match", DATA_ERRORS.items(), ids=DATA_ERRORS.keys())
def test_bad_data_file_exits_2_with_one_error_line(capsys, data_files, name, match):
    _assert_one_error_line(*_run(["identify", "--data", data_files[name]], capsys), match)


REAL_ERRORS = ["non-numeric-a", "C-does-not-stabilize-P0"]
REAL_SIMULATE = ["simulate", "--n", "50", "--seed", "4", "--sigma2", "1e-6"]
REAL_IDENTIFY = ["identify", "--json"]


@pytest.fixture(scope="module")
def real_runs(data_files):
    runs = _RealRuns([ERRORS[c][0] for c in REAL_ERRORS]
                     + [["identify", "--data", data_files["nan"]], REAL_SIMULATE, REAL_IDENTIFY])
    yield runs
    runs.close()


@pytest.mark.parametrize("case", REAL_ERRORS)
def test_bad_input_in_a_real_process(real_runs, case):
    argv, match = ERRORS[case]
    _assert_one_error_line(*real_runs(argv), match)


def test_bad_data_file_in_a_real_process(real_runs, data_files):
    _assert_one_error_line(*real_runs(["identify", "--data", data_files["nan"]]), DATA_ERRORS["nan"])


def test_simulate_to_stdout_in_a_real_process(real_runs):
    code, out, err = real_runs(REAL_SIMULATE)
    assert code == 0 and err == ""
    assert out.splitlines()[0] == "t,r1,r2,u,y"
    got = read_data_csv(out.encode())
    ref = simulate(ExperimentSettings(n=50, seed=4, sigma2=1e-6))
    for name in ("r1", "r2", "u", "y"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


def test_simulate_out_file_equals_stdout(capsys, tmp_path):
    argv = ["simulate", "--n", "40", "--seed", "2"]
    code, stdout_text, _ = _run(argv, capsys)
    assert code == 0
    path = tmp_path / "sim.csv"
    code, out, err = _run([*argv, "--out", path], capsys)
    assert code == 0 and out == "" and err == ""
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "t,r1,r2,u,y" and text == stdout_text
    assert len(text.splitlines()) == 41


def test_simulate_options_reach_the_experiment(capsys):
    code, out, _ = _run(["simulate", "--n", "30", "--seed", "5", "--a", "-0.3", "--b", "0.7", "--w",
                         "0.05", "--r-std", "0.2", "--controller-num", "0.8", "-0.4",
                         "--controller-den", "1", "-0.2", "--noise-num", "1", "0", "--noise-den", "1",
                         "-0.5", "--sigma2", "1e-4"], capsys)
    assert code == 0
    ref = simulate(ExperimentSettings(plant=Plant.first_order(-0.3, 0.7, 0.05), n=30, seed=5, r_std=0.2,
                                      sigma2=1e-4, controller=TF((0.8, -0.4), (1.0, -0.2)),
                                      noise=TF((1.0, 0.0), (1.0, -0.5))))
    np.testing.assert_array_equal(read_data_csv(out.encode()).y, ref.y)


def test_identify_json_in_a_real_process(real_runs):
    code, out, err = real_runs(REAL_IDENTIFY)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert len(lines) == 1                                    # one JSON object
    obj = json.loads(lines[0])
    assert {"theta", "history", "status", "converged"} <= set(obj)
    assert set(obj["theta"]) == {"a", "b", "w"}
    for k, v in TRUTH.items():
        assert obj["theta"][k] == pytest.approx(v, abs=1e-8)  # noise-free paper example
    assert obj["converged"] is True and isinstance(obj["status"], str)
    assert obj["history"][0] == {"iteration": 0, "a": 0.1, "b": 0.4, "w": 0.0,
                                 "cost": obj["history"][0]["cost"]}
    for i, rec in enumerate(obj["history"]):
        assert set(rec) == {"iteration", "a", "b", "w", "cost"} and rec["iteration"] == i


def _identify_json(capsys, *argv):
    code, out, err = _run(["identify", "--json", *argv], capsys)
    assert code == 0, err
    return json.loads(out)


def test_identify_out_writes_the_history_csv(capsys, tmp_path):
    path = tmp_path / "history.csv"
    obj = _identify_json(capsys, "--out", path)
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "iteration,a,b,w,cost"
    frame = pd.read_csv(io.StringIO(text))
    assert len(frame) == len(obj["history"])
    np.testing.assert_allclose(frame["cost"], [r["cost"] for r in obj["history"]], rtol=1e-15)


def test_identify_from_a_data_file_equals_in_place(capsys, data_files):
    # data_files["good"] was simulated with σ² = 5e-6, seed 3 (and written with %.17g)
    in_place = _identify_json(capsys, "--sigma2", "5e-6", "--seed", "3")
    from_file = _identify_json(capsys, "--data", data_files["good"])
    for k in "abw":
        assert from_file["theta"][k] == pytest.approx(in_place["theta"][k], rel=1e-12, abs=1e-15)
    assert abs(from_file["theta"]["a"] - TRUTH["a"]) > 1e-6   # noisy: not the truth exactly
    assert from_file["status"] == in_place["status"]


def test_identify_reference_r(capsys, tmp_path):
    d = simulate(ExperimentSettings())
    path = tmp_path / "r.csv"
    pd.DataFrame({"r": d.r, "u": d.u, "y": d.y}).to_csv(path, index=False, float_format="%.17g")
    obj = _identify_json(capsys, "--data", path, "--reference", "r")
    for k, v in TRUTH.items():
        assert obj["theta"][k] == pytest.approx(v, abs=1e-8)


def test_identify_fix_w(capsys):
    obj = _identify_json(capsys, "--fix", "w")
    assert all(rec["w"] == 0.0 for rec in obj["history"]) and obj["theta"]["w"] == 0.0
    assert obj["theta"]["a"] != 0.1                            # a and b were identified


@pytest.mark.parametrize("gradient", ["exact", "paper"])
def test_identify_gradient_variants(capsys, gradient):
    obj = _identify_json(capsys, "--gradient", gradient)
    assert obj["converged"] is True
    for k, v in TRUTH.items():
        assert obj["theta"][k] == pytest.approx(v, abs=1e-8)


def test_identify_gradient_choice_changes_the_iterates(capsys):
    exact = _identify_json(capsys, "--gradient", "exact")
    paper = _identify_json(capsys, "--gradient", "paper")
    assert exact["history"][1] == paper["history"][1]          # ŵ = 0 at θ0: nothing stuck yet
    assert exact["history"][2] != paper["history"][2]          # then (6.11) drops the stuck terms


def test_identify_options_reach_gauss_newton(capsys):
    obj = _identify_json(capsys, "--iterations", "1", "--theta0", "0.15", "0.45", "0.05")
    assert obj["status"] == "max_iterations" and obj["converged"] is False
    assert len(obj["history"]) == 2 and obj["history"][0]["a"] == 0.15


_STATUS_LINE = re.compile(
    r"(?P<message>.+) after (?P<n_iter>\d+) iteration\(s\), (?P<nfev>\d+) predictor runs")
_COST_LINE = re.compile(r"V_N = (?P<cost>\S+) +\(Bezout residual of the factors (?P<residual>\S+)\)")


def _parse_report(text):
    """The text report -> (status line match, V_N line match, {param: row}); each row maps
    the table's header (param, estimate, std.err, true, error) to the printed numbers."""
    lines = text.splitlines()
    status, cost = _STATUS_LINE.fullmatch(lines[0]), _COST_LINE.fullmatch(lines[1])
    assert status and cost and lines[2] == "", lines[:3]
    header = lines[3].split()
    assert header in (["param", "estimate", "std.err", "low95", "high95", "true", "error"],
                      ["param", "estimate", "std.err", "bias", "low95", "high95", "true", "error"]), header
    table = {}
    for line in lines[4:]:
        if not line or line.startswith(("bias:", "intervals:")):
            break
        name, *numbers = line.split()
        table[name] = dict(zip(header[1:], map(float, numbers), strict=True))
    return status, cost, table


REPORT_CASES = {
    "noise-free": [],
    "noisy": ["--sigma2", "5e-6", "--seed", "3"],
    "iteration-limit": ["--iterations", "1"],
}


@pytest.mark.parametrize("argv", REPORT_CASES.values(), ids=REPORT_CASES.keys())
def test_identify_text_report(capsys, argv):
    # The report of a run is checked against the same run's JSON (full precision) at the
    # printed precision, and against the truth of the simulated plant.
    code, out, err = _run(["identify", *argv], capsys)
    assert code == 0 and err == ""
    obj = _identify_json(capsys, *argv)
    status, cost, table = _parse_report(out)
    assert status["message"] == obj["message"]
    assert (int(status["n_iter"]), int(status["nfev"])) == (obj["n_iter"], obj["nfev"])
    assert status["message"].startswith("converged: ") is obj["converged"]
    assert float(cost["cost"]) == pytest.approx(obj["cost"], rel=5e-6)        # %.6g
    # Bezout residual of the paper's factors (6.7): N_l U_l + D_l V_l =
    # (0.6 + z + 0.1)/(z + 0.7) = 1 exactly, so only rounding is left.
    assert 0.0 <= float(cost["residual"]) < 1e-12
    assert float(cost["residual"]) == pytest.approx(obj["bezout_residual"], rel=0.05)  # %.2g
    assert list(table) == list(TRUTH)
    for name, row in table.items():
        estimate = obj["theta"][name]
        assert row["estimate"] == pytest.approx(estimate, abs=5e-9)          # 8 decimals
        assert row["std.err"] == pytest.approx(obj["std_errors"][name], rel=0.05, abs=1e-300)
        if "bias" in row:  # the scheme's bias at this SNR, estimated by re-simulation, %.2g
            assert row["bias"] == pytest.approx(obj["bias"][name], rel=0.05, abs=1e-300)
        lo, hi = obj["intervals_95"][name]  # θ̂ − bias ± 1.96 σ̂, printed %.6g
        assert (row["low95"], row["high95"]) == (pytest.approx(lo, rel=1e-5, abs=1e-12),
                                                 pytest.approx(hi, rel=1e-5, abs=1e-12))
        assert row["true"] == TRUTH[name]                                    # %.6g of 0.2, 0.5, 0.1
        # error = estimate − true, printed %.3e (4 significant digits)
        assert row["error"] == pytest.approx(estimate - TRUTH[name], rel=5e-4, abs=1e-300)
    errors = np.array([row["error"] for row in table.values()])
    if not argv:
        # noise free: the minimum is the truth (β = β(θ0) exactly) and V_N is rounding
        assert status["message"].startswith("converged: ")
        assert float(cost["cost"]) < 1e-20
        for name, row in table.items():
            assert row["estimate"] == pytest.approx(TRUTH[name], abs=1e-6)
        assert np.all(np.abs(errors) < 1e-6)
    elif "--sigma2" in argv:
        # σ² = 5e-6: V_N is the noise floor, far above rounding, and the errors show
        assert float(cost["cost"]) > 1e-7 and np.all(np.abs(errors) > 1e-5)
    else:
        # one Gauss–Newton step from θ0 = (0.1, 0.4, 0) is not yet at the truth
        assert status["message"].startswith("iteration limit: ") and int(status["n_iter"]) == 1
        assert np.all(np.abs(errors) > 1e-3)


def test_help_cites_the_equations(capsys):
    code, out, _ = _run(["identify", "--help"], capsys)
    assert code == 0
    for text in ("--theta0", "(6.12)", "--gradient", "(6.11)", "--sigma2", "--fix", "--json"):
        assert text in out, text


def _independent_servo(n: int, seed: int, sigma2: float) -> pd.DataFrame:
    """Closed-loop data of an integrator with gear backlash, y = 0.5/(z − 1) ∘ backlash(0.1),
    under C = 0.8 with the reference split r1 = r2 = r/2 (u = r2 + C (r1 − y), Figure 1.1),
    written here sample by sample in plain Python — nothing of hansen_core's simulator — as
    another program would. The backlash starts centred
    (p = 0), the integrator at rest; y(t) = y(t−1) + 0.5 p(t−1) + v(t)."""
    rng = np.random.default_rng(seed)
    r = 0.1 * rng.standard_normal(n)
    v = np.sqrt(sigma2) * rng.standard_normal(n)
    w, b, k = 0.1, 0.5, 0.8
    u, y = np.zeros(n), np.zeros(n)
    p, x = 0.0, 0.0  # backlash output, integrator state (noise-free output)
    for t in range(n):
        y[t] = x + v[t]
        u[t] = r[t] / 2 + k * (r[t] / 2 - y[t])
        if u[t] - w / 2 > p:
            p = u[t] - w / 2
        elif u[t] + w / 2 < p:
            p = u[t] + w / 2
        x += b * p
    return pd.DataFrame({"t": np.arange(n), "r": r, "u": u, "y": y})


@pytest.mark.parametrize("sigma2", [0.0, 5e-6])
def test_an_unstable_plant_from_another_program_is_identified_and_says_so(tmp_path, capsys, sigma2):
    path = tmp_path / "servo.csv"
    _independent_servo(2000, 3, sigma2).to_csv(path, index=False, float_format="%.17g")
    code, out, err = _run(["identify", "--data", path, "--reference", "r", "--controller-num", "0.8",
                           "--nominal-num", "0.4", "--nominal-den", "1", "-1", "--json"], capsys)
    obj = json.loads(out)
    assert code == 0 and err == "" and obj["converged"], obj["message"]
    theta = np.array([obj["theta"][k] for k in "abw"])
    tol = 1e-8 if sigma2 == 0 else 5e-3
    assert np.abs(theta - [-1.0, 0.5, 0.1]).max() < tol, theta


# ---------------------------------------------------------------- study on a Dask cluster (issue 24)

STUDY_ARGV = ["study", "--runs", "6", "--sigma2", "5e-6", "5e-5", "--methods", "hansen-exact", "direct"]


def test_study_on_a_dask_cluster_prints_the_table_of_the_local_pool(capsys):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is a dev dependency")
    local = _run(STUDY_ARGV + ["--jobs", "1"], capsys)
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address="127.0.0.1:0") as cluster:
        on_cluster = _run(STUDY_ARGV + ["--scheduler", cluster.scheduler_address], capsys)
    assert local[0] == on_cluster[0] == 0, (local[2], on_cluster[2])
    assert on_cluster[1] == local[1] and len(local[1].splitlines()) == 1 + 2 * 2 * 3  # header + rows


def test_study_with_no_scheduler_at_the_address_exits_2_with_one_line(capsys, monkeypatch):
    pytest.importorskip("distributed", reason="dask[distributed] is a dev dependency")
    from hansen_core import cli
    monkeypatch.setattr(cli, "SCHEDULER_TIMEOUT_S", 1)
    with socket_free_port() as port:
        _assert_one_error_line(*_run(STUDY_ARGV + ["--scheduler", f"tcp://127.0.0.1:{port}"], capsys),
                               r"--scheduler.*no Dask scheduler answers at 'tcp://127\.0\.0\.1:\d+'")


def socket_free_port():
    """A context giving a port on 127.0.0.1 that nothing listens on (bound, not listening)."""
    import contextlib
    import socket

    @contextlib.contextmanager
    def held():
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            yield s.getsockname()[1]
    return held()
