"""How the pages show what they know: transfer functions with common factors cancelled, the
Experiment page's checks, projector mode, and the size of a run before it starts.

Display only: the library computes with the factors as they are (their products keep a
common pole, which is harmless there); a reader is shown them with common factors cancelled.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np
import streamlit as st

from hansen_core import (ExperimentSettings, HansenError, ModelStructure, StabilityError, TransferFunction,
                         coprime_factors, gauss_newton, make_problem, simulate)
from hansen_core.lti import require_stabilizing

from . import figures, safe, state
from .checks import Check

__all__ = ["reduced", "loop_fails", "show_checks", "ROW_PX", "page_style", "projector_on", "projector_toggle", "inputs",
           "chart", "seconds_per_sample", "run_estimate", "study_size"]


def reduced(tf: TransferFunction, tol: float = 1e-6) -> TransferFunction:
    """``tf`` with the roots its numerator and denominator share cancelled (display only).

    A numerator root and a denominator root cancel when they are closer than
    ``tol · max(1, |root|)``; the gain is kept, e.g. ``(0.6z + 0.42)/(z² + 0.8z + 0.07)``
    → ``0.6/(z + 0.1)``.
    """
    num, den = np.asarray(tf.num, float), np.asarray(tf.den, float)
    zeros, poles = list(np.roots(num)), list(np.roots(den))
    kept_zeros = []
    for z in zeros:
        near = [i for i, p in enumerate(poles) if abs(p - z) <= tol * max(1.0, abs(z))]
        if near:
            poles.pop(min(near, key=lambda i: abs(poles[i] - z)))
        else:
            kept_zeros.append(z)
    if len(kept_zeros) == len(zeros):
        return tf
    new_num = num[0] * np.real(np.poly(kept_zeros)) if kept_zeros else num[:1]
    new_den = den[0] * np.real(np.poly(poles)) if poles else den[:1]
    return TransferFunction(tuple(new_num), tuple(new_den), tf.name)


def loop_fails(settings, poles, error: Exception | None) -> bool:
    """Whether ``error`` (why the current settings could not be prepared) says that C does
    not stabilize the plant or P0 — what the check "C stabilizes P0 and the plant" tests —
    rather than that some other input is invalid (an unstable H, letters in a coefficient)."""
    if not isinstance(error, StabilityError):
        return False
    if poles is not None and not poles.loop_stable:
        return True
    if settings.factors.mode != "computed":
        return False
    try:
        require_stabilizing(settings.experiment.controller(), settings.factors.nominal(), "P0")
    except StabilityError:
        return True
    except HansenError:
        return False
    return False


def show_checks(checks: Sequence[Check], error: Exception | None, loop_failed: bool) -> None:
    """The checks as metrics, three to a row.

    With invalid settings (``error``) the factors and data at hand are the last valid
    ones, so a check of them would describe other settings: each says "not checked" and
    why — except the stability check when ``loop_failed`` (then its "no" is the finding).
    """
    if error is not None:
        checks = [c if loop_failed and c.label.startswith("C stabilizes")
                  else Check(c.label, "not checked", None, f"not checked: {error}") for c in checks]
    per_row = 3  # four metrics side by side were cut at 1280 px (tests/browser/test_layout.py)
    cols = [c for i in range(0, len(checks), per_row) for c in st.columns(per_row)][:len(checks)]
    for col, check in zip(cols, checks):
        if check.passed is None:
            col.metric(check.label, check.value, help=safe.message(check.reason))
        else:
            col.metric(check.label, check.value, delta="pass" if check.passed else "fail",
                       delta_color="normal" if check.passed else "inverse", delta_arrow="off",
                       help=safe.message(check.reason))
    unchecked = [c for c in checks if c.value == "not checked"]
    if unchecked:
        st.caption(f"Not checked: {safe.message(error)}")


# ---------------------------------------------------------------- projector mode and sizes

#: Pixel height of one st.dataframe row (and of its header): a table's height that shows
#: every row and no blank one is ``ROW_PX * (rows + 1) + 3`` (the border).
ROW_PX = 35

#: Projector mode: larger text everywhere (the theme sizes text in rem), thicker lines.
PROJECTOR_CSS = """<style>
html { font-size: 125%; }
[data-testid="stMarkdownContainer"] p, [data-testid="stMarkdownContainer"] li,
[data-testid="stWidgetLabel"] p, [data-testid="stCaptionContainer"] { font-size: 1.1rem; }
[data-testid="stMetricValue"] { font-size: 2.4rem; }
/* a metric's value is Markdown: the paragraph rule above must not shrink it (22 px, against
   36 px in normal mode, before) */
[data-testid="stMetricValue"] [data-testid="stMarkdownContainer"] p { font-size: inherit; }
/* larger text must wrap where Streamlit would cut it with an ellipsis */
[data-testid="stMetricLabel"], [data-testid="stMetricLabel"] *, [data-testid="stMetricValue"],
[data-testid="stMetricValue"] *, button[data-testid^="stBaseButton"] div {
    white-space: normal !important; overflow: visible !important; text-overflow: clip !important; }
h1 { font-size: 2.4rem !important; }
/* the header (3.75rem, of the larger rem) covers what starts above it */
[data-testid="stMainBlockContainer"] { padding-top: 3.9rem; }
</style>"""


#: Every page: less empty space above the title (Streamlit's default is 6rem), so that a
#: live run's chart is on a 1280×720 projector's screen.
PAGE_CSS = """<style>
[data-testid="stMainBlockContainer"] { padding-top: 3rem; }
/* Text contrast of at least 4.5 : 1 (WCAG 1.4.3; axe-core's color-contrast): Streamlit draws
   captions in the text colour at opacity 0.6 (3.9 : 1 on the light theme; 0.72 gives 5.2 : 1),
   and a slider's value in the primary red (3.9 : 1 on the dark theme). The theme follows the
   reader's system (.streamlit/config.toml), and so does the slider's rule. */
[data-testid="stCaptionContainer"] { opacity: 0.72; }
@media (prefers-color-scheme: dark) { [data-testid="stSliderThumbValue"] p { color: #ee7782; } }
</style>"""


def page_style() -> None:
    """The dashboard's page CSS (:data:`PAGE_CSS`); a ``<style>`` takes no room on the page."""
    st.html(PAGE_CSS)


def projector_on() -> bool:
    """Whether the session shows the dashboard in projector mode (URL ``projector=1``)."""
    return bool(state.group("view").projector)


def projector_toggle() -> None:
    """The sidebar's toggle of projector mode, bound to :class:`~hansen_app.settings.ViewSpec`,
    and the page's larger fonts when it is on (CSS through ``st.html``: a ``<style>`` only
    takes no room on the page)."""
    st.toggle("Projector mode", key=state.bind("view", "projector"), on_change=state.commit,
              args=("view", "projector"),
              help="Larger fonts and thicker lines for the back row; the inputs fold into an "
                   "expander. Kept in the URL.")
    if projector_on():
        st.html(PROJECTOR_CSS)


def inputs(title: str, fold: bool = False):
    """The container of a page's inputs: folded into an expander in projector mode or when
    ``fold`` (e.g. while a run is live), so the results fill the screen; a plain container
    otherwise."""
    if fold or projector_on():
        return st.expander(title, expanded=False, icon=":material/tune:")
    return st.container()


def chart(fig, container=None, **kwargs) -> None:
    """``st.plotly_chart`` of ``fig``, enlarged in projector mode (:func:`figures.projector`);
    the Streamlit theme (light or dark) gives the colours of the background and the text."""
    if projector_on():
        fig = figures.projector(fig)
    (container or st).plotly_chart(fig, theme="streamlit", **kwargs)


@st.cache_resource(show_spinner="Measuring this machine's speed…")
def seconds_per_sample() -> float:
    """Seconds per sample of one identification of a study (simulation and Gauss–Newton with
    its end-point checks, ``check=False`` as the studies run it), measured once per process
    on the paper's example with noise (σ² = 5·10⁻⁶) at N = 20 000 (one to two seconds): on
    noisy data a converged run is confirmed from several starts, which noise-free data,
    fitted exactly, skip — a noise-free measurement would promise a study far too short."""
    n = 20_000
    start = time.thread_time()  # CPU time: what the run costs, not how loaded the server is
    problem = make_problem(simulate(ExperimentSettings(n=n, sigma2=5e-6)), "hansen-exact",
                           factors=coprime_factors())
    gauss_newton(problem, ModelStructure(1, 1, "backlash").default_theta0(), check=False)
    return (time.thread_time() - start) / n


#: Samples × runs from which a run is announced with its estimated duration.
LONG_RUN_SAMPLES = 500_000


def run_estimate(n: int, runs: int = 1) -> float | None:
    """Estimated seconds of ``runs`` identifications of ``n`` samples on one core; None when
    the work is small (below :data:`LONG_RUN_SAMPLES`), so nothing is measured then."""
    if n * runs < LONG_RUN_SAMPLES:
        return None
    return n * runs * seconds_per_sample()


def study_size(settings, refused=(), plan=None) -> str:
    """What a Monte Carlo study of ``settings`` runs: "K realizations × L levels × M
    estimators = T identifications of N samples", and how long it takes
    (``plan``: :func:`hansen_app.studies.plan` of it, measured). The estimators ``refused``
    (they cannot identify this plant) are not run, so not counted."""
    study = settings.study
    try:
        levels = len(study.levels())
    except HansenError:
        return "Fix the noise levels first."
    methods, n = len([m for m in study.methods if m not in refused]), settings.experiment.n
    if not methods:
        return "None of the chosen estimators can identify this plant."
    twice = study.linear_too and settings.experiment.c_nl != "none"  # also with the linear C
    total = study.runs * levels * methods * (2 if twice else 1)
    text = (f"{study.runs} realizations × {levels} level{'s' * (levels != 1)} × {methods} "
            f"estimator{'s' * (methods != 1)}" + (" × 2 controllers" if twice else "")
            + f" = {total} identifications of N = {n} samples")
    return text + (plan.duration() if plan is not None else ".")
