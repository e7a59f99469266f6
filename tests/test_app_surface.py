"""The Identification page's cost surface and step mode (hansen_app/surface_view.py, its
figure in hansen_core/figures.py, hansen_app/live.py): the surface is drawn after a run with
its path (and, for several starts, the paths of the other starts), and "Next iteration" takes
one Gauss–Newton step per click up to the truth of the paper's example."""

from __future__ import annotations

import base64
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import live
from hansen_core import coprime_factors, cost_surface, figures, hat, make_problem, multi_start

APP = str(Path(__file__).resolve().parent.parent / "app.py")
STEPS = "_ident_result_steps"
TRUTH = np.array([0.2, 0.5, 0.1])


#: Each test starts with empty Streamlit caches (the fixture is in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _page(query: dict[str, str] | None = None) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=90)
    for k, v in (query or {}).items():
        at.query_params[k] = v
    at.run()
    at.switch_page("views/identification.py").run()
    at.slider(key="w_pause").set_value(0.0).run()
    return at


def _array(value) -> np.ndarray:
    """A plotly array from the figure JSON: a list, or plotly ≥ 6's {"dtype", "bdata"}."""
    if isinstance(value, dict):
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"])
    return np.array(value, dtype=float)


def _run_and_open_the_surface(at: AppTest) -> None:
    """Run, then open the result's "Cost surface" tab (only the open tab is drawn)."""
    at.button(key="run").click().run()
    at.session_state[live.tab_key("_ident_result")] = "Cost surface"
    at.run()


def _surface(at: AppTest) -> dict:
    figures = [json.loads(c.proto.spec) for c in at.get("plotly_chart")]
    found = [f for f in figures if f["data"] and f["data"][0]["type"] == "contour"]
    assert len(found) == 1, [f["data"][0]["type"] for f in figures if f["data"]]
    return found[0]


def _trace(fig: dict, name: str) -> dict:
    traces = [t for t in fig["data"] if t.get("name", "").startswith(name)]
    assert len(traces) == 1, [t.get("name") for t in fig["data"]]
    return traces[0]


def test_after_a_run_the_surface_shows_the_path_start_estimate_and_truth():
    at = _page()
    _run_and_open_the_surface(at)
    assert not at.exception
    result = at.session_state["_ident_result"].result
    assert any(h.value == "Cost surface" for h in at.subheader)
    fig = _surface(at)
    contour = fig["data"][0]
    assert len(_array(contour["x"])) == 41 and len(contour["z"]) == 41
    assert all(v is not None for row in contour["z"] for v in row)  # all feasible here: no blank
    path = _trace(fig, "Gauss–Newton path")
    # the default pair is (b̂, ŵ): the path is θ[i] projected on it
    np.testing.assert_allclose(_array(path["x"]), [r.theta[1] for r in result.history])
    np.testing.assert_allclose(_array(path["y"]), [r.theta[2] for r in result.history])
    np.testing.assert_allclose([_array(_trace(fig, "true θ")[k])[0] for k in "xy"], TRUTH[1:])
    np.testing.assert_allclose([_array(_trace(fig, "θ[0]")[k])[0] for k in "xy"], [0.4, 0.0])
    assert len(fig["layout"]["annotations"]) == 2  # the exact and the paper's Gauss–Newton step
    assert not any(t.get("name", "").startswith("step mode") for t in fig["data"])


def test_the_pair_and_the_grid_are_chosen_and_blank_points_are_named():
    at = _page()
    _run_and_open_the_surface(at)
    at.selectbox(key="surface_x").set_value("a").run()
    at.selectbox(key="surface_y").set_value("b").run()
    at.slider(key="surface_size").set_value(21).run()
    at.select_slider(key="surface_range").set_value(1.0).run()
    assert not at.exception
    fig = _surface(at)
    assert len(_array(fig["data"][0]["x"])) == 21
    assert f"({hat('a')}, {hat('b')})" in fig["layout"]["title"]["text"]
    # â, b̂ ± 1 around θ̂: |â + b̂| >= 1 puts the pole of C = 1 with b/(z + a) outside the unit circle
    blank = _trace(fig, "blank: outside the model set")
    assert "points" in blank["name"]
    assert any(v is None for row in fig["data"][0]["z"] for v in row)
    assert "Blank cells have no V_N" in " ".join(c.value for c in at.caption)


def test_step_mode_takes_one_iteration_per_click_and_reaches_the_truth():
    at = _page()
    assert at.button(key="step_reset").disabled
    for click in range(1, 20):
        at.button(key="step_next").click().run()
        assert not at.exception
        walked = at.session_state[STEPS]
        assert [r.iteration for r in walked.records] == list(range(click + 1))
        path = _trace(_surface(at), "step mode")
        assert len(_array(path["x"])) == click + 1
        if walked.result is not None:
            break
        assert any(f"Step {click}:" in i.value and f"step {click + 1}" in i.value for i in at.info)
    result = walked.result
    assert result.success and result.n_iter == click <= 8
    np.testing.assert_allclose(result.theta, TRUTH, atol=1e-8)
    assert any(s.value.startswith("Step mode ended: converged") for s in at.success)
    assert at.button(key="step_next").disabled
    # the same steps as a whole run, iteration by iteration
    at.button(key="run").click().run()
    run = at.session_state["_ident_result"].result
    np.testing.assert_allclose([r.theta for r in result.history], [r.theta for r in run.history],
                               atol=1e-12)
    at.button(key="step_reset").click().run()
    assert STEPS not in at.session_state and not at.button(key="step_next").disabled


def test_changing_theta0_restarts_step_mode():
    at = _page()
    at.button(key="step_next").click().run()
    assert len(at.session_state[STEPS].records) == 2
    at.number_input(key="w_theta0_w").set_value(0.05).run()
    assert STEPS not in at.session_state
    assert any("step mode starts again" in i.value for i in at.info)


def test_several_starts_draw_their_end_points():
    at = _page({"starts": "4"})
    _run_and_open_the_surface(at)
    assert not at.exception
    result = at.session_state["_ident_result"].result
    ends = _trace(_surface(at), "end points of the starts")
    assert len(_array(ends["x"])) == len(result.minima) >= 1


POOR = {"theta0_a": "-0.5", "theta0_b": "1.0", "theta0_w": "0.3"}  # 8 starts: 6 end points


def _other_paths(fig) -> list:
    return [t for t in fig["data"] if t.get("name") == figures.OTHER_PATHS]


def test_the_figure_draws_the_other_paths_thin_under_the_run_with_one_legend_entry(paper_data):
    problem = make_problem(paper_data, "hansen-exact", factors=coprime_factors())
    result = multi_start(problem, (-0.5, 1.0, 0.3), 8)
    paths = [m.path for m in result.minima]
    grid = cost_surface(problem, result.theta, ("b", "w"), size=5)
    scene = figures.SurfaceScene(start=result.history[0].theta, estimate=result.theta,
                                 path=np.array([r.theta for r in result.history]),
                                 ends=tuple(m.theta for m in result.minima), paths=tuple(np.array(p) for p in paths))
    fig = figures.cost_surface_figure(grid, scene).to_plotly_json()
    drawn = _other_paths(fig)
    assert len(drawn) == len(paths) > 2
    for trace, path in zip(drawn, paths):  # (b̂, ŵ): θ_1 and θ_2 of every iterate
        np.testing.assert_array_equal(_array(trace["x"]), [t[1] for t in path])
        np.testing.assert_array_equal(_array(trace["y"]), [t[2] for t in path])
        assert trace["mode"] == "lines" and trace["line"]["width"] < 2
        assert trace["legendgroup"] == figures.OTHER_PATHS
    assert [t.get("showlegend", True) for t in drawn] == [True] + [False] * (len(drawn) - 1)
    names = [t.get("name") for t in fig["data"]]
    under = [k for k, n in enumerate(names) if n == figures.OTHER_PATHS]
    assert max(under) < names.index("Gauss–Newton path θ[i]")  # drawn first: under the run's path
    assert not any("straight" in (n or "") for n in names)  # no end_starts given: no stand-in lines


def test_several_starts_draw_the_path_of_each_other_end_point_inside_the_range():
    at = _page({**POOR, "starts": "8"})
    _run_and_open_the_surface(at)
    assert not at.exception
    result = at.session_state["_ident_result"].result
    others = [m for m in result.minima if m.theta != tuple(result.theta.tolist())]
    assert len(others) == len(result.minima) - 1 >= 2
    fig = _surface(at)
    drawn = _other_paths(fig)
    assert len(drawn) == len(others)
    contour = fig["data"][0]
    x, y = _array(contour["x"]), _array(contour["y"])
    for trace, m in zip(drawn, others):
        np.testing.assert_allclose(_array(trace["x"]), [t[1] for t in m.path])
        np.testing.assert_allclose(_array(trace["y"]), [t[2] for t in m.path])
        assert x[0] <= _array(trace["x"]).min() and _array(trace["x"]).max() <= x[-1]  # "fit the path"
        assert y[0] <= _array(trace["y"]).min() and _array(trace["y"]).max() <= y[-1]
    assert not any("straight" in t.get("name", "") for t in fig["data"])
    assert any("Thin lines" in c.value for c in at.caption)
    # a path that strays far from everything else still fits: its start moved to (b̂, ŵ) = (3, 0.9)
    saved = at.session_state["_ident_result"]
    m = others[-1]
    strayed = dataclasses.replace(m, path=((m.theta[0], 3.0, 0.9),) + m.path)
    minima = tuple(strayed if k is m else k for k in result.minima)
    at.session_state["_ident_result"] = dataclasses.replace(saved, result=dataclasses.replace(result, minima=minima))
    at.run()
    contour = _surface(at)["data"][0]
    assert _array(contour["x"])[-1] >= 3.0 and _array(contour["y"])[-1] >= 0.9
