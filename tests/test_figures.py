"""The dashboard's fast convergence figure (Figure 6.1) against plotly's own validation."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import plotly.io as pio
import pytest

from hansen_app import figures
from hansen_core import hat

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
    assert [t.name for t in fig.data] == [hat(n) for n in NAMES] + ["V<sub>N</sub>"]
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
