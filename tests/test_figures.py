"""hansen_core.figures, the one figure source of the dashboard and the HTML report: the fast
convergence figure (Figure 6.1) against plotly's own validation, and the cost surface's
default pair, range rule and caption. That the report's figures are these functions' output
is tested in tests/test_report.py."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import plotly.io as pio
import pytest

from hansen_core import CostSurface, figures, hat
from hansen_core.figures import SurfaceScene

NAMES = ("a", "b", "w")
TRUTH = {"a": 0.2, "b": 0.5, "w": 0.1}


def _history(n: int) -> pd.DataFrame:
    it = np.arange(n)
    return pd.DataFrame({"iteration": it, "a": 0.1 + 0.1 * (1 - 0.5 ** it), "b": 0.4 + 0.1 * (1 - 0.5 ** it),
                         "w": 0.1 * (1 - 0.5 ** it), "cost": 1e-3 * 1e-4 ** it})


@pytest.mark.parametrize("n, truth, title",
                         [(1, None, None), (7, TRUTH, "Figure 6.1"), (25, {"w": 0.1}, None)])
def test_the_fast_figure_is_what_plotly_validates_it_to(n, truth, title):
    fig = figures.convergence(_history(n), NAMES, truth, title=title, iterations=30)
    checked = go.Figure(fig.to_dict())  # plotly's validation of every field: raises on a bad one
    assert pio.to_json(checked) == pio.to_json(fig)


def test_the_figure_holds_the_history_and_the_axes_follow_it():
    h = _history(7)
    fig = figures.convergence(h, NAMES, TRUTH)
    assert [t.name for t in fig.data] == [hat(n) for n in NAMES] + ["V_N"]
    for trace, col in zip(fig.data, ["a", "b", "w"]):
        np.testing.assert_array_equal(trace.x, h["iteration"])
        np.testing.assert_array_equal(trace.y, h[col])
    np.testing.assert_allclose(fig.data[3].y, h["cost"])
    assert fig.layout.yaxis2.type == "log"
    assert fig.layout.yaxis2.dtick == 4  # 24 decades of V_N: a tick every 4th power of ten, six ticks
    assert tuple(fig.layout.xaxis.range) == (-0.3, 6.3)
    assert [s.y0 for s in fig.layout.shapes] == [0.2, 0.5, 0.1]  # the truth lines
    long = figures.convergence(_history(25), NAMES, TRUTH, iterations=40)
    assert tuple(long.layout.xaxis.range) == (-0.3, 40.3) and long.layout.xaxis.dtick == 4


def test_drawing_leaves_the_shared_frame_as_plotly_built_it():
    frame = figures._convergence_frame(NAMES, tuple(TRUTH.items()), None)
    before = json.dumps(frame, sort_keys=True)
    assert all(list(t["x"]) == [] and list(t["y"]) == [] for t in frame["data"])
    first = figures.convergence(_history(5), NAMES, TRUTH)
    figures.convergence(_history(25), NAMES, TRUTH, iterations=40)  # another session's run
    assert json.dumps(frame, sort_keys=True) == before  # no run's numbers or axes in it
    assert len(first.data[0].x) == 5 and tuple(first.layout.xaxis.range) == (-0.3, 6.3)


def test_changing_one_figure_leaves_the_next_alone():
    first = figures.convergence(_history(5), NAMES, TRUTH)
    title_size = first.layout.annotations[0].font.size
    first.layout.annotations[0].font.size = 99
    first.data[0].line.width = 9
    first.layout.xaxis.title.text = "changed"
    second = figures.convergence(_history(5), NAMES, TRUTH)
    assert second.layout.annotations[0].font.size == title_size
    assert second.data[0].line.width == 2
    assert second.layout.xaxis.title.text == "iteration i"


# ------------------------------------------------------------------ the cost surface

START, ESTIMATE = np.array([0.1, 0.4, 0.0]), np.array([0.2, 0.5, 0.1])
SCENE = SurfaceScene(start=START, estimate=ESTIMATE,
                     path=np.array([START, [0.15, 0.45, 0.05], ESTIMATE]))
LOWER = (-np.inf, -np.inf, 0.0)  # ŵ >= 0
B_W = (1, 2)  # the indices of (b̂, ŵ)


def _grid(feasible: np.ndarray | None = None, n: int = 5) -> CostSurface:
    """A made-up V_N over (b, w), the other parameter held at θ̂."""
    x, y = np.linspace(0.4, 0.6, n), np.linspace(0.0, 0.2, n)
    feasible = np.ones((n, n), bool) if feasible is None else feasible
    cost = np.where(feasible, 1.0 + np.add.outer(y, x), np.inf)
    return CostSurface(("b", "w"), x, y, cost, feasible, np.zeros((n, n), bool), ESTIMATE, NAMES)


@pytest.mark.parametrize("names, fixed, pair", [
    (NAMES, (), ("b", "w")), (NAMES, ("w",), ("a", "b")), (("a", "b", "c"), (), ("b", "c")),
    (("a", "b"), (), ("a", "b")), (("a", "a2", "b", "b2", "w"), ("w",), ("a", "b")),
    (NAMES, ("a", "b"), ("b", "w"))],
    ids=["paper", "w-fixed", "saturation", "linear", "second-order", "one-free"])
def test_the_default_pair_is_the_gain_and_the_nonlinearity_among_the_free_parameters(names, fixed, pair):
    assert figures.default_pair(names, fixed) == pair


def test_fitting_the_path_covers_it_with_a_margin_and_never_below_the_lower_bound():
    # b̂ runs 0.4 … 0.5: 20 % of 0.1 is less than 0.02, so 0.02 either side; ŵ from 0 stays at 0
    np.testing.assert_allclose(figures.surface_ranges(SCENE, B_W, LOWER), [(0.38, 0.52), (0.0, 0.12)])


@pytest.mark.parametrize("field, value", [
    ("truth", np.array([0.2, 0.9, 0.1])), ("steps", np.array([START, [0.2, 0.9, 0.1]])),
    ("ends", (np.array([0.2, 0.9, 0.1]),)), ("end_starts", ((0.2, 0.9, 0.1),)),
    ("paths", (np.array([START, [0.2, 0.9, 0.1]]),)), ("directions", {"exact": np.array([0.0, 0.5, 0.0])})],
    ids=["truth", "step-mode", "end-points", "their-starts", "other-paths", "arrow-heads"])
def test_fitting_the_path_covers_everything_the_figure_draws(field, value):
    # one point at b̂ = 0.9 (an arrow's head: θ[0] + d = 0.4 + 0.5): b̂ spans 0.4 … 0.9, ± 20 % of 0.5
    (lo, hi), _ = figures.surface_ranges(dataclasses.replace(SCENE, **{field: value}), B_W, LOWER)
    assert (lo, hi) == pytest.approx((0.3, 1.0))


def test_fitting_the_path_shows_four_standard_errors_either_side_of_the_estimate():
    scene = dataclasses.replace(SCENE, std_errors=np.array([np.nan, 0.05, 0.001]))
    (b, w) = figures.surface_ranges(scene, B_W, LOWER)
    assert b == pytest.approx((0.3 - 0.08, 0.7 + 0.08))  # 0.5 ± 4·0.05, then 20 % of 0.4
    assert w == pytest.approx((0.0, 0.104 + 0.0208))
    a, _ = figures.surface_ranges(scene, (0, 1), LOWER)
    assert a == pytest.approx((0.08, 0.22))  # no standard error (NaN): the path alone


def test_a_half_width_is_around_the_point_the_others_are_held_at():
    np.testing.assert_allclose(figures.surface_ranges(SCENE, B_W, LOWER, span=0.05), [(0.45, 0.55), (0.05, 0.15)])
    at_truth = figures.surface_ranges(SCENE, B_W, LOWER, span=0.05, base=[0.2, 0.5, 0.02])
    np.testing.assert_allclose(at_truth, [(0.45, 0.55), (0.0, 0.07)])  # not below ŵ = 0


def test_the_caption_says_only_what_applies():
    plain = figures.surface_caption(_grid(), SCENE, held_at="θ̂")
    assert plain.startswith("V_N on a 5 × 5 grid, the other parameters at θ̂; θ[i] are projected")
    assert not any(w in plain for w in ("Thin lines", "The grid is", "Blank cells", "Arrows"))
    feasible = np.ones((5, 5), bool)
    feasible[0, :2] = False
    many = dataclasses.replace(SCENE, paths=(np.array([START]), np.array([ESTIMATE])))
    text = figures.surface_caption(_grid(feasible), many, held_at="the true θ", wanted=41, n_samples=10**6)
    assert "the other parameters at the true θ" in text
    assert "Thin lines: the Gauss–Newton path of the lowest start to each of the other 2 end point(s)." in text
    assert "The grid is 5 × 5, not 41 × 41: N = 1,000,000 samples per point." in text
    assert "Blank cells have no V_N" in text


@pytest.mark.parametrize("paper, said", [
    ([0.0, 0.1, 0.05], "here they coincide (at ŵ[0] = 0 the backlash never sticks"),
    ([0.0, 0.1, 0.0], "with the paper's (6.11).")], ids=["coincide", "part"])
def test_the_caption_says_whether_the_arrows_part(paper, said):
    scene = SCENE.with_directions({"exact": np.array([0.0, 0.1, 0.05]), "paper": np.array(paper)})
    text = figures.surface_caption(_grid(), scene, held_at="θ̂", nl_index=2)
    assert text.endswith(said + ("" if said.endswith(".") else "; start with ŵ[0] > 0 to see them part)."))


def test_the_surface_figure_leaves_blank_points_blank_and_counts_them():
    feasible = np.ones((5, 5), bool)
    feasible[0, :2] = False
    fig = figures.cost_surface_figure(_grid(feasible), SCENE).to_plotly_json()
    z = fig["data"][0]["z"]
    assert z[0][:2] == [None, None] and all(v is not None for row in z[1:] for v in row)
    assert [t["name"] for t in fig["data"] if t["name"].startswith("blank")] == [
        "blank: outside the model set (2 points)"]
    path = next(t for t in fig["data"] if t["name"] == "Gauss–Newton path θ[i]")
    assert path["x"] == [0.4, 0.45, 0.5] and path["y"] == [0.0, 0.05, 0.1]  # (b̂, ŵ) of each θ[i]


def test_standalone_changes_only_the_template():
    fig = figures.convergence(_history(5), NAMES, TRUTH)
    page = figures.standalone(fig)
    assert page.layout.template == pio.templates["plotly_white"]
    page.layout.template = fig.layout.template
    assert pio.to_json(page) == pio.to_json(fig)
