"""The cost surface on the Identification page: V_N (5.7) over two chosen parameters as
log-scale contours, with the Gauss–Newton path of the run, the step-mode path, θ[0], θ̂, the
truth, the Gauss–Newton paths and end points of the other starts and the exact and paper
Gauss–Newton directions.

The figure, its overlays, its range rule and its caption are :mod:`hansen_core.figures`
(:func:`~hansen_core.figures.cost_surface_figure`, :func:`~hansen_core.figures.surface_scene`,
:func:`~hansen_core.figures.surface_ranges`, :func:`~hansen_core.figures.surface_caption`),
which the HTML report draws its cost surface with too. Here are the widgets
(:func:`controls`), the grid computed by :func:`hansen_core.cost_surface` through
``st.cache_data``, and :func:`section`, which joins them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import streamlit as st

from hansen_core import CostSurface, IdentificationResult, cost_surface, hat
from hansen_core.figures import (cost_surface_figure, default_pair, gradient_arrows, surface_caption,
                                 surface_ranges, surface_scene)

from . import display

#: Grid points per axis the page offers (the library takes 2 to 401).
GRID_MIN, GRID_MAX, GRID_DEFAULT = 11, 61, 41
#: Samples × grid points a grid may take: about 1 s of predictor runs (measured with
#: benchmarks/surface.py: 16 ns per sample and point at N = 2000, 55 ns at N = 10⁵); a larger
#: N gets a coarser grid, and the caption says so.
SAMPLE_BUDGET = 2e7
#: Ranges of the axes: "path" covers θ[0], the paths, θ̂ and the truth; a number is the
#: half-width around the point the other parameters are held at.
RANGES = ("path", 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


@dataclass(frozen=True)
class SurfaceControls:
    """What the reader chose: the pair ``(x, y)``, the grid points per axis ``wanted``, the
    range ``span`` (one of :data:`RANGES`), and where the other parameters are held: ``on`` is
    "estimate" or "truth", ``held_at`` its label."""

    x: str
    y: str
    wanted: int
    span: float | str
    on: str
    held_at: str


@st.cache_data(max_entries=24, show_spinner="Computing V_N on the grid …")
def _surface(_problem, problem_key: str, theta: tuple[float, ...], pair: tuple[str, str], size: int,
             bounds: tuple[tuple[float, float], tuple[float, float]] | None) -> CostSurface:
    """The grid of :func:`hansen_core.cost_surface`; ``problem_key`` identifies ``_problem``
    (the experiment and the model), which is not hashed."""
    return cost_surface(_problem, theta, pair, size=size, bounds=dict(zip(pair, bounds)) if bounds else None)


@st.cache_data(max_entries=24, show_spinner=False)
def _directions(_problem, problem_key: str, theta: tuple[float, ...],
                fixed: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    return gradient_arrows(_problem, theta, fixed)


def grid_size(wanted: int, n_samples: int) -> int:
    """The grid size for ``n_samples``: ``wanted``, or less within :data:`SAMPLE_BUDGET`
    (at least 5 points per axis)."""
    fits = int(math.sqrt(SAMPLE_BUDGET / max(n_samples, 1)))
    return max(5, min(wanted, fits))


def _selectbox(label: str, key: str, options: Sequence[str], default: str, **kwargs) -> str:
    if st.session_state.get(key) not in options:  # a new model structure: start from the default
        st.session_state[key] = default
    return st.selectbox(label, list(options), key=key, format_func=hat, **kwargs)


def controls(names: Sequence[str], default: tuple[str, str], *, estimate_label: str,
             has_truth: bool, stacked: bool = False) -> SurfaceControls:
    """The row of widgets over the surface (``stacked``: one under the other, for a narrow
    column): the pair (``default`` at first), the grid, the range and the point the other
    parameters are held at (θ̂, called ``estimate_label``, or the truth when there is one)."""
    c0 = c1 = c2 = c3 = c4 = st.container()
    if not stacked:
        c0, c1, c2, c3, c4 = st.columns([1, 1, 1.3, 1.3, 1.3], gap="small")
    with c0:
        x = _selectbox("x axis", "surface_x", names, default[0])
    with c1:
        rest = [n for n in names if n != x]
        y = _selectbox("y axis", "surface_y", rest, default[1] if default[1] != x else rest[0])
    with c2:
        wanted = st.slider("grid points per axis", GRID_MIN, GRID_MAX, GRID_DEFAULT, step=2, key="surface_size",
                           help="each point is one run of the compiled predictor (5.3)-(5.4)")
    with c3:
        span = st.select_slider("range", RANGES, value="path", key="surface_range",
                                format_func=lambda r: "fit the path" if r == "path" else f"± {r:g}",
                                help="fit the path: θ[0], the path, θ̂ ± 4 standard errors and the truth "
                                     "with a margin; ± h: the point the others are held at ± h")
    with c4:
        bases = {"estimate": estimate_label, "truth": "the true θ"}
        if not has_truth:
            bases.pop("truth")
        on = st.radio("other parameters at", tuple(bases), format_func=bases.get, key="surface_base",
                      horizontal=True)
    return SurfaceControls(x, y, wanted, span, on, bases[on])


#: The surface's height (px) beside step mode's status, so that "Next iteration" and the
#: surface it moves on are on a 1280×720 screen together (also in projector mode, which
#: enlarges it by a quarter).
BESIDE_HEIGHT = 400


def section(problem, problem_key: str, *, result: IdentificationResult | None = None,
            steps: Sequence = (), truth: Mapping[str, float] | None = None,
            fixed: Sequence[str] = (), beside=None) -> CostSurface | None:
    """The "Cost surface" section: pair, grid, range and the figure for ``problem``.

    ``result`` is the run drawn (:func:`hansen_core.figures.surface_scene`), ``steps`` the
    iteration records of step mode; the grid is centred on θ̂ (the last step without a run)
    or on the truth, as chosen. With ``beside`` (a narrow column next to the figure's, as in
    step mode) the figure is drawn :data:`BESIDE_HEIGHT` high where the section is, and its
    widgets, folded, and its caption in ``beside``.
    """
    if beside is None:
        st.subheader("Cost surface")
    structure = problem.structure
    names = structure.param_names
    scene = surface_scene(names, result=result, steps=steps, truth=truth)
    if scene is None:
        return None
    with (beside.expander("Cost surface: axes, grid and range", icon=":material/tune:")
          if beside is not None else st.container()):
        chosen = controls(names, default_pair(names, fixed), has_truth=scene.truth is not None,
                          estimate_label="θ̂" if result is not None else "the last step",
                          stacked=beside is not None)
    scene = scene.with_directions(_directions(problem, problem_key, tuple(map(float, scene.start)), tuple(fixed)))
    base = scene.estimate if chosen.on == "estimate" else scene.truth
    pair = (chosen.x, chosen.y)
    bounds = surface_ranges(scene, (names.index(chosen.x), names.index(chosen.y)), structure.lower_bounds(),
                            span=chosen.span, base=base)
    surface = _surface(problem, problem_key, tuple(map(float, base)), pair, grid_size(chosen.wanted, problem.data.n),
                       bounds)
    figure = (cost_surface_figure(surface, scene) if beside is None
              else cost_surface_figure(surface, scene, height=BESIDE_HEIGHT))
    display.chart(figure, key="fig_surface")
    (beside or st).caption(surface_caption(surface, scene, held_at=chosen.held_at, wanted=chosen.wanted,
                               n_samples=problem.data.n, nl_index=structure.nl_index))
    return surface
