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


# ---------------------------------------------------------------- contrast (issue 23 item 4)

#: The page backgrounds the figures are drawn on: Streamlit's light and dark themes (the
#: dashboard's figures take theme="streamlit", which sets no other background).
BACKGROUNDS = {"light": "#ffffff", "dark": "#0e1117"}
MIN_MARK_CONTRAST = 3.0   # WCAG 2.1, 1.4.11: graphical objects a reader must see
MIN_TEXT_CONTRAST = 4.5   # WCAG 2.1, 1.4.3: text


def _rgb(color: str) -> tuple[np.ndarray, float]:
    """An "#rgb", "#rrggbb" or "rgba(r, g, b, a)" colour as RGB in [0, 1] and its alpha."""
    color = color.strip()
    if color.startswith("#"):
        h = color[1:]
        h = "".join(c * 2 for c in h) if len(h) == 3 else h
        return np.array([int(h[i:i + 2], 16) for i in (0, 2, 4)]) / 255.0, 1.0
    parts = [float(x) for x in color[color.index("(") + 1:-1].split(",")]
    return np.array(parts[:3]) / 255.0, parts[3] if len(parts) > 3 else 1.0


def _luminance(rgb: np.ndarray) -> float:
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return float(lin @ [0.2126, 0.7152, 0.0722])


def contrast(color: str, background: str, opacity: float = 1.0) -> float:
    """The WCAG contrast ratio of ``color`` (drawn with ``opacity``, blended over the
    background as the browser blends it) against ``background``."""
    fg, alpha = _rgb(color)
    bg, _ = _rgb(background)
    seen = alpha * opacity * fg + (1 - alpha * opacity) * bg
    hi, lo = sorted((_luminance(seen), _luminance(bg)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


def test_contrast_is_the_wcag_ratio():
    assert contrast("#000000", "#ffffff") == pytest.approx(21.0)
    assert contrast("#777777", "#ffffff") == pytest.approx(4.48, abs=0.01)
    assert contrast("#ffffff", "#ffffff") == pytest.approx(1.0)
    assert contrast("#000000", "#ffffff", opacity=0.0) == pytest.approx(1.0)  # invisible is no contrast


def _marks(fig: go.Figure):
    """(what, colour, opacity) of every mark a reader must see: each trace's line and
    markers (a marker's outline where its symbol is an outline, as "x-thin" and "…-open"
    are), the figure's shapes (truth lines), and the colour of any annotation text."""
    for trace in fig.data:
        name = f"trace {trace.name!r}"
        opacity = trace.opacity if trace.opacity is not None else 1.0
        line = getattr(trace, "line", None)
        mode = getattr(trace, "mode", None) or ""
        drawn_as_line = "lines" in mode or (not mode and trace.type == "scatter")  # plotly's default: lines
        if line is not None and line.color is not None and (drawn_as_line or trace.type == "box"):
            yield f"{name} line", line.color, opacity
        marker = getattr(trace, "marker", None)
        if marker is None or ("markers" not in mode and trace.type not in ("bar", "box")):
            continue
        symbol = str(marker.symbol or "") if "symbol" in marker else ""
        m_opacity = opacity * (marker.opacity if "opacity" in marker and isinstance(marker.opacity, float) else 1.0)
        outline = symbol.endswith("-open") or symbol.endswith("-thin")
        color = (marker.line.color if outline else marker.color) if "line" in marker or not outline else None
        if outline and color is None:
            yield f"{name} marker outline", "(theme default)", m_opacity
            continue
        for c in (color if isinstance(color, (list, tuple)) else [color]):
            if isinstance(c, str):
                yield f"{name} marker", c, m_opacity
    for shape in fig.layout.shapes:
        if shape.line is not None and shape.line.color is not None:
            yield "shape line", shape.line.color, shape.opacity if shape.opacity is not None else 1.0
    for ann in fig.layout.annotations:
        if ann.font is not None and ann.font.color is not None:
            yield f"annotation {ann.text!r} text", ann.font.color, 1.0


def _lesson_figures():
    """The figures the lessons point at, built from small data: Figure 6.1, the signals and
    α, β of the Experiment page, the pole map (the servo lesson's plant pole), the backlash
    plot, β against β(θ̂) and ε, the validation, and the Monte Carlo / Compare box plots.
    Not the cost surface: its marks are drawn on its own colour scale, not on the theme."""
    from hansen_core import ExperimentSettings, coprime_factors, make_problem, simulate, validate
    from hansen_core import gauss_newton, ModelStructure

    t = np.arange(50)
    s = np.sin(t / 5)
    runs = pd.DataFrame({"level": ["5e-06, 34 dB"] * 6 + ["5e-04, 14 dB"] * 6,
                         "method": (["hansen-exact"] * 2 + ["hansen-paper"] * 2 + ["direct"] * 2) * 2,
                         **{n: TRUTH[n] + 0.01 * np.arange(12) for n in NAMES}})
    data = simulate(ExperimentSettings(n=600, sigma2=5e-5))
    problem = make_problem(data, "hansen-exact", factors=coprime_factors())
    result = gauss_newton(problem, ModelStructure(1, 1, "backlash").default_theta0())
    yield "convergence", figures.convergence(_history(7), NAMES, TRUTH)
    yield "convergence, stacked", figures.convergence(_history(7), NAMES, TRUTH, stacked=True)
    seven = ("a1", "a2", "a3", "b1", "b2", "b3", "w")  # a 3rd-order model: every colour of the palette
    wide = pd.DataFrame({"iteration": [0, 1], **{n: [0.1, 0.2] for n in seven}, "cost": [1.0, 0.1]})
    yield "convergence, 3rd order", figures.convergence(wide, seven, {n: 0.2 for n in seven})
    yield "signals", figures.signals(t, s, s, s, s)
    yield "alpha_beta", figures.alpha_beta(t, s, s)
    yield "fitted_map", figures.fitted_map(t, s, s, ("x", "y"), ("x", "y"))
    yield "nonlinearity", figures.nonlinearity_plot(np.sin(np.arange(300) / 7), np.sin(np.arange(300) / 7), 0.1)
    yield "prediction", figures.prediction(t, s, s, s)
    yield "pole map", figures.pole_map(np.array([-0.2]), np.array([0.3 + 0.2j, 0.3 - 0.2j]))
    yield "study boxes", figures.study_boxes(runs, TRUTH, NAMES)
    yield "validation", figures.validation_figure(validate(problem, result), data.y)


@pytest.mark.parametrize("theme", BACKGROUNDS)
def test_every_mark_a_lesson_points_at_stands_out_from_the_theme(theme):
    """At least 3 : 1 against the page (text 4.5 : 1) in the light and in the dark theme; a
    marker outline must have its own colour (the theme's default line was 1.86 : 1 in dark)."""
    background = BACKGROUNDS[theme]
    low = []
    for name, fig in _lesson_figures():
        for what, color, opacity in _marks(fig):
            if color == "(theme default)":
                low.append(f"{name}: {what} has no colour of its own")
                continue
            least = MIN_TEXT_CONTRAST if what.endswith("text") else MIN_MARK_CONTRAST
            ratio = contrast(color, background, opacity)
            if ratio < least:
                low.append(f"{name}: {what} {color} (opacity {opacity:g}) {ratio:.2f} : 1")
    assert not low, f"on the {theme} theme ({background}):\n" + "\n".join(sorted(set(low)))


def test_the_contrast_check_finds_a_faint_mark():
    """Its planted defect: plotly's orange dotted trace on white, a truth line at 0.35
    opacity on the dark theme, and an outline symbol without a colour."""
    fig = go.Figure([go.Scatter(x=[0, 1], y=[0, 1], mode="lines", line=dict(color="#ff7f0e")),
                     go.Scatter(x=[0], y=[0], mode="markers", marker=dict(symbol="x-thin", color="#d62728"))])
    fig.add_hline(y=0.5, line=dict(color="#2ca02c"), opacity=0.35)
    marks = list(_marks(fig))
    assert contrast(marks[0][1], BACKGROUNDS["light"]) < MIN_MARK_CONTRAST
    assert ("trace None marker outline", "(theme default)", 1.0) in marks
    shape = [m for m in marks if m[0] == "shape line"][0]
    assert contrast(shape[1], BACKGROUNDS["dark"], shape[2]) < MIN_MARK_CONTRAST


# --- min–max decimation of time plots (issue 23, item 5) -----------------------------------

def _covers(x: np.ndarray, idx: np.ndarray, head: int, columns: int) -> bool:
    """Whether the drawn samples ``idx`` hold every sample of the head and the smallest and
    largest finite value of every column of the rest: the rule :func:`drawn_samples` states."""
    x = np.asarray(x, float)
    drawn = set(idx.tolist())
    if not set(range(min(head, x.size))) <= drawn:
        return False
    if x.size <= head:
        return True
    width = -(-(x.size - head) // columns)
    for start in range(head, x.size, width):
        col = x[start:start + width]
        ok = col[np.isfinite(col)]
        if ok.size and not ({ok.min(), ok.max()} <= set(x[[i for i in idx if start <= i < start + width]])):
            return False
    return True


@pytest.mark.parametrize("n", [1, 300, 4000, 4001, 5003, 123_457])
def test_a_time_plot_draws_every_extreme_within_its_budget(n):
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.standard_normal(n))
    x[rng.integers(n)] += 100.0  # a spike anywhere: never averaged away
    idx = figures.drawn_samples(x)
    assert idx.size <= figures.MAX_POINTS and np.all(np.diff(idx) > 0) and idx[0] == 0
    assert _covers(x, idx, figures.MAX_POINTS // 4, (figures.MAX_POINTS - figures.MAX_POINTS // 4) // 2)
    assert x[idx].max() == x.max() and x[idx].min() == x.min()
    if n <= figures.MAX_POINTS:
        assert idx.tolist() == list(range(n))


def test_the_coverage_check_rejects_the_first_samples_only():
    """The figures drew the first MAX_POINTS samples before: the check finds that it misses."""
    x = np.zeros(20_000)
    x[15_000] = 1.0
    first = np.arange(figures.MAX_POINTS)
    assert not _covers(x, first, 1000, 1500)
    assert _covers(x, figures.drawn_samples(x), 1000, 1500)


def test_non_finite_samples_are_never_an_extreme():
    x = np.random.default_rng(1).standard_normal(50_000)
    x[10_000:10_400] = np.nan
    x[20_000] = np.inf
    x[-5:] = np.nan
    idx = figures.drawn_samples(x)
    inner = idx[(idx < 10_000) | (idx >= 10_400 + 40)]  # columns with a finite sample
    assert np.isfinite(x[inner[:-1]]).all()  # the all-NaN last column may stand as a gap
    assert not np.isinf(x[idx]).any()


def test_the_figures_of_a_long_record_span_it_within_the_budget():
    n = 1_000_000
    rng = np.random.default_rng(2)
    t = np.arange(n, dtype=float)
    sig = rng.standard_normal(n)
    sig[n - 10] = 40.0
    for fig in (figures.signals(t, sig, sig, sig, sig), figures.alpha_beta(t, sig, sig, alpha_linear=sig),
                figures.prediction(t, sig, sig, sig)):
        for tr in fig.data:
            assert len(tr.x) <= figures.MAX_POINTS
            assert tr.x[-1] >= n - 700 and max(tr.y) == 40.0  # the end of the record, its peak
        assert list(fig.layout.xaxis.range) == [0.0, float(figures.SHOWN_SAMPLES)]


def test_the_caption_states_the_rule_only_where_it_applies():
    assert figures.time_note(200) == "show all 200 samples"
    assert "double-click to see all 3000" in figures.time_note(3000) and "largest" not in figures.time_note(3000)
    note = figures.time_note(1_000_000)
    assert "each run of 666 samples" in note and "exports keep every sample" in note


@pytest.mark.parametrize(("cost", "labels"), [
    ([3.41e-3, 3.38e-3, 3.37e-3, 3.369e-3], ["3.37e−3", "3.39e−3", "3.41e−3"]),  # the trap lesson's
    ([1e-3, 6e-4, 4e-4, 3.5e-4], ["3.5e−4", "5.92e−4", "1e−3"]),
    ([2e-5] * 4, ["2e−5"]),
])
def test_a_criterion_within_a_decade_gets_its_labelled_ticks(cost, labels):
    """Issue 23: with V_N over less than 1.5 decades the panel had no tick label ("D2" labels
    only 1, 2, 5 × 10^k; none fell in 3.37e-3…3.41e-3) or a bare "5"."""
    history = pd.DataFrame({"iteration": range(len(cost)), "a": 0.1, "cost": cost})
    for stacked in (False, True):
        axis = figures.convergence(history, ("a",), {}, stacked=stacked).layout.yaxis2
        assert axis.dtick is None and list(axis.ticktext) == labels
        assert min(cost) <= min(axis.tickvals) and max(axis.tickvals) <= max(cost)


def test_a_criterion_over_decades_keeps_a_tick_every_few_decades():
    history = pd.DataFrame({"iteration": range(4), "a": 0.1, "cost": [1e-2, 1e-4, 1e-9, 1e-12]})
    axis = figures.convergence(history, ("a",), {}, stacked=True).layout.yaxis2
    assert axis.dtick == 4 and axis.tickvals is None
