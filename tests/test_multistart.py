"""Multi-start Gauss–Newton (hansen_core/multistart.py): each distinct end point carries the
Gauss–Newton path of the run that represents it (the lowest run of its group), thinned to
PATH_POINTS, and the path goes into the JSON object."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hansen_core import (HansenError, IterationRecord, coprime_factors, gauss_newton, make_problem,
                         result_from_history)
from hansen_core import multistart
from hansen_core.multistart import PATH_POINTS, SAME_THETA, multi_start, start_points

#: The poor start of the local-minima lesson: 8 starts from it end at 6 distinct points
#: (the truth reached by 3, the others not identifiable or diverged), enough to tell paths apart.
POOR = (-0.5, 1.0, 0.3)
STARTS = 8


@pytest.fixture(scope="module")
def problem(paper_data):
    return make_problem(paper_data, "hansen-exact", factors=coprime_factors())


@pytest.fixture(scope="module")
def result(problem):
    return multi_start(problem, POOR, STARTS)


@pytest.fixture(scope="module")
def single_runs(problem):
    """The slow twin: every start run on its own (None where the model loop diverges)."""
    runs = []
    for point in start_points(problem, POOR, STARTS):
        try:
            runs.append((tuple(point.tolist()), gauss_newton(problem, point)))
        except HansenError:
            runs.append((tuple(point.tolist()), None))
    return runs


def _same(a, b) -> bool:
    ref = np.asarray(b, float)
    return bool(np.all(np.abs(np.asarray(a, float) - ref) <= SAME_THETA * np.maximum(np.abs(ref), 0.1)))


def test_each_minimum_has_the_path_of_the_lowest_run_to_it(result, single_runs):
    assert len(result.minima) > 2  # the case is worth testing: several distinct end points
    starts = {point: run for point, run in single_runs}
    for m in result.minima:
        assert 1 <= len(m.path) <= PATH_POINTS and m.path[-1] == m.theta
        own = starts[m.path[0]]  # the path starts at one of the start points ...
        assert [r.theta for r in own.history] == list(m.path)  # ... and is that run's history
        assert own.cost == m.cost
        group = [run for run in starts.values() if run is not None and _same(run.theta, m.theta)]
        assert len(group) == m.count and own.cost == min(run.cost for run in group)
        assert _same(starts[m.first_start].theta, m.theta)  # the first start of the same group
    best = [m for m in result.minima if m.theta == tuple(result.theta.tolist())]
    assert len(best) == 1 and list(best[0].path) == [r.theta for r in result.history]


@pytest.mark.parametrize("n", [1, 2, PATH_POINTS, PATH_POINTS + 1, 1000], ids=lambda n: f"{n} iterates")
def test_a_long_path_is_thinned_evenly_keeping_both_ends(n):
    history = [IterationRecord(i, (float(i), -float(i)), 1.0 / (i + 1), 1.0, 0) for i in range(n)]
    path = multistart._path(result_from_history(("a", "b"), history))
    assert len(path) == min(n, PATH_POINTS)
    assert path[0] == history[0].theta and path[-1] == history[-1].theta
    kept = [int(t[0]) for t in path]
    assert kept == sorted(set(kept))  # iterates of the run, in order, none twice
    assert np.all(np.diff(kept) <= max(1, math.ceil((n - 1) / (PATH_POINTS - 1))))  # evenly


def test_multi_start_applies_the_cap(problem, monkeypatch):
    monkeypatch.setattr(multistart, "PATH_POINTS", 3)
    capped = multi_start(problem, POOR, 4)
    assert any(len(m.path) == 3 for m in capped.minima)  # some run took more than 3 iterates
    for m in capped.minima:
        assert len(m.path) <= 3 and m.path[-1] == m.theta


def test_paths_go_into_the_json_object_and_survive_a_round_trip(result):
    obj = json.loads(json.dumps(result.to_json_dict(), allow_nan=False))
    names = list(result.param_names)
    assert len(obj["starts"]) == len(result.minima)
    for got, m in zip(obj["starts"], result.minima):
        assert all(list(point) == names for point in got["path"])
        assert [tuple(point[n] for n in names) for point in got["path"]] == list(m.path)
        assert got["path"][-1] == got["theta"]


def test_the_starts_that_finished_are_handed_out_and_make_a_stopped_result():
    """A caller that is cut short keeps what finished (issue 27): every start appends itself."""
    from hansen_core import ExperimentSettings, make_problem, multi_start, simulate
    from hansen_core.multistart import stopped_starts
    problem = make_problem(simulate(ExperimentSettings(n=400, sigma2=1e-6, seed=2)), "hansen-exact")
    finished: list = []
    whole = multi_start(problem, (0.1, 0.4, 0.0), 6, finished=finished, check=False, confirm=False)
    assert len(finished) == 6 and all(len(point) == 3 for point, _ in finished)
    cut = stopped_starts(finished[:3], 6)
    assert cut.status == "stopped" and not cut.success and not cut.intervals_trusted
    assert "after 3 of 6 starts had finished" in cut.message
    assert "best of the 3 of 6 starts that finished" in cut.message
    assert cut.cost >= whole.cost
    assert stopped_starts([((0.1, 0.4, 0.0), "diverged")], 6) is None
