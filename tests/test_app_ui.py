"""What the pages show (issue 14) under AppTest: honest checks on invalid input, one notation
for H, figures that open where the caption says, the study hints, projector mode."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import display, figures, startup
from hansen_app.settings import Settings, ViewSpec
from hansen_core import TransferFunction

ROOT = Path(__file__).resolve().parent.parent
APP = str(ROOT / "app.py")
MY_PAGES = ("overview", "experiment", "monte_carlo", "compare")


#: Each test starts with empty Streamlit caches (the fixture is in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _page(name: str, **query) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update(query)
    at.run()
    at.switch_page(f"views/{name}.py").run()
    assert not at.exception
    return at


def _metrics(at: AppTest) -> dict[str, str]:
    return {m.label: m.value for m in at.metric}


def _figures(at: AppTest) -> list[dict]:
    import json
    return [json.loads(el.proto.spec) for el in at.get("plotly_chart")]


# ---------------------------------------------------------------- wrong diagnosis on invalid input

@pytest.mark.parametrize("key, value, stable", [
    ("w_h_den", "1, -1.5", "not checked"),    # an unstable H: C still stabilizes the loop
    ("w_c_num", "abc", "not checked"),        # letters: nothing can be checked
    ("w_c_num", "3", "no"),                   # C = 3 does not stabilize P0: the check's finding
], ids=["unstable-H", "letters-in-C", "C-destabilizes-P0"])
def test_invalid_settings_are_not_diagnosed_as_an_unstable_loop(key, value, stable):
    at = _page("experiment")  # valid first: the page then keeps the last valid data on screen
    at.text_input(key=key).set_value(value).run()
    assert not at.exception
    metrics = _metrics(at)
    assert metrics["C stabilizes P0 and the plant"] == stable, metrics
    # the Bezout residual and the stuck fraction would describe the last valid settings
    assert metrics["Bezout residual  max|N_l U_l + D_l V_l − 1|"] == "not checked"
    assert any(c.value.startswith("Not checked: ") for c in at.caption)
    # and the exports are off: they would export the last valid data
    buttons = [b for b in at.get("download_button")]
    assert buttons and all(b.proto.disabled for b in buttons)
    assert any("Export is off" in c.value for c in at.caption)


def test_valid_settings_pass_and_export():
    at = _page("experiment")
    assert _metrics(at)["C stabilizes P0 and the plant"] == "yes"
    assert not any(b.proto.disabled for b in at.get("download_button"))


def test_p0_and_c_are_shown_with_common_factors_cancelled():
    at = _page("experiment")
    text = "\n".join(c.value for c in at.code)
    assert "P0 = D_l⁻¹ N_l = 0.6 / (z + 0.1)" in text and "C  = V_l⁻¹ U_l = 1" in text, text


@pytest.mark.parametrize("num, den, want", [
    ((0.6, 0.42), (1, 0.8, 0.07), "0.6 / (z + 0.1)"),           # (6.7)'s D_l⁻¹N_l
    ((1,), (1, -0.9), "1 / (z - 0.9)"),                          # nothing in common
    ((2, -1), (1, -0.5), "2"),                                   # a zero on a pole: the gain
    ((1, 0, 0.25), (1, 0.2, 0.0, 0.05), None),                  # complex roots, none shared
], ids=["paper", "coprime", "gain", "complex"])
def test_reduced_cancels_shared_roots_only(num, den, want):
    tf = TransferFunction(num, den, "G")
    out = display.reduced(tf)
    assert str(out) == (want or str(tf))
    z = np.array([0.3 + 0.4j, -1.7, 2.5j])  # same response away from the cancelled roots
    np.testing.assert_allclose(out(z), tf(z), rtol=1e-9)


# ---------------------------------------------------------------- one notation for H

def test_every_page_writes_h_in_descending_powers_of_z():
    for name in MY_PAGES:
        text = (ROOT / "views" / f"{name}.py").read_text(encoding="utf-8")
        assert "z⁻¹" not in text, name
    at = _page("compare")
    assert any("z/(z − ρ)" in s.label for s in at.slider)
    at = _page("experiment")
    help_text = at.text_input(key="w_h_den").help
    assert "H = z/(z − 0.9)" in help_text and "num 1, 0" in help_text and "1/(z − 0.9)" in help_text


# ---------------------------------------------------------------- figures

def test_alpha_beta_opens_on_the_first_300_samples():
    t = np.arange(2000.0)
    fig = figures.alpha_beta(t, np.sin(t), np.cos(t))
    assert list(fig.layout.xaxis.range) == [0.0, 300.0]


def test_backlash_plot_draws_markers_by_state_not_a_line_through_white_noise(rng):
    u = rng.standard_normal(600) * 0.1
    p = np.empty_like(u)
    w, last = 0.1, 0.0
    for i, x in enumerate(u):  # backlash (6.2)-(6.3)
        last = x - w / 2 if x - w / 2 > last else x + w / 2 if x + w / 2 < last else last
        p[i] = last
    fig = figures.nonlinearity_plot(u, p, w)
    points = [tr for tr in fig.data if tr.mode == "markers"]
    assert {tr.name.split(" (")[0] for tr in points} == {"moving up", "moving down", "stuck: p held"}
    up = next(tr for tr in points if tr.name.startswith("moving up"))
    np.testing.assert_allclose(np.asarray(up.y), np.asarray(up.x) - w / 2, atol=1e-12)  # on p = u − w/2


def test_small_values_get_e_notation_not_si_prefixes():
    """5e−6, not plotly's SI "5µ", nor 5×10⁻⁶ with its exponent at 70 % of the text size
    (under the 12 px every chart text keeps: tests/browser/test_layout.py)."""
    t = np.arange(400.0)
    fig = figures.prediction(t, t * 1e-6, t * 1e-6, t * 1e-7)
    assert fig.layout.yaxis2.exponentformat == "e"


def test_study_boxes_write_the_x_title_once_and_take_shared_ranges():
    import pandas as pd
    runs = pd.DataFrame({"method": ["direct"] * 4, "level": ["a"] * 4, "a": [0.1, 0.2, 0.3, 0.2],
                         "b": [0.5] * 4})
    ranges = figures.shared_ranges([runs, runs.assign(a=runs["a"] + 1)], {"a": 0.2, "b": 0.5}, ["a", "b"])
    assert ranges["a"][0] < 0.1 and ranges["a"][1] > 1.3
    fig = figures.study_boxes(runs, {"a": 0.2, "b": 0.5}, ["a", "b"], y_ranges=ranges)
    titles = [ax.title.text for ax in (fig.layout.xaxis, fig.layout.xaxis2) if ax.title.text]
    assert titles == ["noise level σ² and SNR"]
    assert tuple(fig.layout.yaxis.range) == pytest.approx(ranges["a"])


def test_compare_panels_share_their_y_axes():
    at = _page("compare", cmp_runs="2")
    at.button(key="cmp_run").click().run()
    assert not at.exception
    white, coloured = _figures(at)[-2:]
    for axis in ("yaxis", "yaxis2", "yaxis3"):
        assert white["layout"][axis]["range"] == coloured["layout"][axis]["range"], axis


def test_figures_set_no_background_or_text_colour_so_the_theme_can():
    t = np.arange(400.0)
    fig = figures.signals(t, t, t, t)
    assert fig.layout.paper_bgcolor is None and fig.layout.plot_bgcolor is None
    assert fig.layout.font.color is None
    config = tomllib.loads((ROOT / ".streamlit" / "config.toml").read_text())
    assert "theme" not in config or "base" not in config["theme"]  # the theme is not locked
    assert config["client"]["toolbarMode"] == "minimal"  # no Deploy, no second Stop


# ---------------------------------------------------------------- Monte Carlo

def test_monte_carlo_hint_counts_the_study_of_the_settings():
    at = _page("monte_carlo", mc_runs="5", mc_sigma2="1e-5, 1e-4", mc_methods="direct")
    info = " ".join(i.value for i in at.info)
    assert "5 realizations × 2 levels × 1 estimator = 10 identifications of N = 2000 samples" in info, info


def test_monte_carlo_hint_counts_only_the_estimators_it_runs():
    # the servo: an open-loop unstable plant, which the direct method cannot identify
    at = _page("monte_carlo", a="-1", c_num="0.8", p0_num="0.4", p0_den="1, -1", mc_runs="5",
               mc_sigma2="1e-5, 1e-4", mc_methods="hansen-exact,direct")
    info = " ".join(i.value for i in at.info)
    assert "is left out" in info
    assert "5 realizations × 2 levels × 1 estimator = 10 identifications" in info, info


@pytest.fixture
def scripts(monkeypatch):
    """The study scripts the pages offer (``Plan.script``'s texts, which the download buttons hold;
    AppTest does not expose a download's content), each read back as its STUDIES."""
    from hansen_app import studies
    from hansen_core.study import _rebuilt
    made, script = [], studies.Plan.script
    monkeypatch.setattr(studies.Plan, "script", lambda self: made.append(script(self)) or made[-1])

    def read() -> dict:
        source = made[-1]
        start = source.index("STUDIES = {") + len("STUDIES = ")
        return _rebuilt(source[start:source.index("\n}\n", start) + 2])
    return read


def test_a_study_too_long_for_the_server_is_offered_as_a_script_not_run(scripts):
    """Issue 24: the largest study the page allows (2000 × 3 levels × 3 estimators) is timed
    before it runs (one realization, in CPU time) and, beyond STUDY_LIMIT_S on the server's
    workers, not run: Run is disabled, the page says why and offers the very study as a script."""
    at = _page("monte_carlo", mc_runs="2000", mc_sigma2="5e-6, 5e-5, 5e-4",
               mc_methods="hansen-exact,hansen-paper,direct")
    warning = " ".join(w.value for w in at.warning)
    assert "Too long for this server" in warning and "python study.py --scheduler tcp://HOST:8786" in warning
    assert at.button(key="mc_run").disabled
    info = " ".join(i.value for i in at.info)
    assert "= 18000 identifications of N = 2000 samples: about" in info and "measured here" in info, info
    assert any("study.py" in b.proto.label for b in at.get("download_button"))
    scripted = scripts()
    assert list(scripted) == ["Monte Carlo"]
    study = scripted["Monte Carlo"]
    assert (study.runs, study.sigma2, study.methods) == (2000, (5e-6, 5e-5, 5e-4),
                                                          ("hansen-exact", "hansen-paper", "direct"))
    small = _page("monte_carlo", mc_runs="300", mc_sigma2="5e-6", mc_methods="hansen-exact")
    assert not small.button(key="mc_run").disabled  # 300 identifications: timed, and run
    assert not any("Too long" in w.value for w in small.warning)
    assert "about" in " ".join(i.value for i in small.info)


def test_a_comparison_too_long_for_the_server_is_offered_as_a_script_not_run(monkeypatch, scripts):
    from hansen_app import studies
    monkeypatch.setattr(studies, "STUDY_LIMIT_S", 1.0)  # the default comparison then is too long
    at = _page("compare", cmp_runs="100")
    assert any("Too long for this server" in w.value for w in at.warning)
    at.button(key="cmp_run").click().run()
    assert not at.exception and not at.get("plotly_chart")  # nothing was run
    assert set(scripts()) == {"white noise", "coloured noise"}


def test_monte_carlo_explains_why_the_direct_method_wins_with_white_noise():
    at = _page("monte_carlo", mc_runs="2", mc_sigma2="5e-5")
    at.button(key="mc_run").click().run()
    assert not at.exception
    assert any("Why the direct method can win here" in i.value for i in at.info)
    assert at.dataframe[0].proto.row_height == display.ROW_PX  # the height is ROW_PX per row: no blank rows


def test_a_long_run_is_announced_with_its_estimate():
    at = _page("experiment", n="1000000")
    warnings = " ".join(w.value for w in at.warning)
    assert "N = 1000000: one identification takes about" in warnings, warnings
    assert not any("takes about" in w.value for w in _page("experiment").warning)  # N = 2000: silent


# ---------------------------------------------------------------- projector mode

def test_projector_mode_is_in_the_url_and_enlarges_figures():
    assert Settings(view=ViewSpec(projector=True)).to_query() == {"projector": "1"}
    assert Settings.from_query({"projector": "1"}).view.projector is True
    problems: list[str] = []
    assert ViewSpec.from_query({"projector": "yes"}, problems) == ViewSpec()
    assert problems == ["URL parameter `projector`='yes' is not 0 or 1; using 0"]
    t = np.arange(400.0)
    fig = figures.signals(t, t, t, t)
    big = figures.projector(fig)
    assert big.layout.font.size == pytest.approx(12 * figures.PROJECTOR_SCALE)
    assert big.data[0].line.width == pytest.approx(fig.data[0].line.width * figures.PROJECTOR_SCALE)
    assert fig.layout.font.size is None  # the original is not changed


def test_projector_toggle_folds_the_inputs_and_enlarges_the_figures():
    # (the injected CSS is checked in the browser: tests/browser/test_layout.py)
    at = _page("experiment")
    assert not any(e.label == "Experiment settings" for e in at.expander)
    at = AppTest.from_file(APP, default_timeout=60).run()  # the sidebar's toggle (AppTest drops the
    next(t for t in at.get("toggle") if t.key == "w_projector").set_value(True).run()  # sidebar after a switch)
    assert at.session_state["_settings"].view.projector  # and so in the URL (to_query above)
    at.switch_page("views/experiment.py").run()
    assert not at.exception
    assert any(e.label == "Experiment settings" for e in at.expander)
    fonts = [f["layout"].get("font", {}).get("size") for f in _figures(at)]
    assert fonts and all(size == pytest.approx(12 * figures.PROJECTOR_SCALE) for size in fonts)


def test_the_sidebar_has_the_browser_load_charts_and_tables_once_it_is_idle(monkeypatch):
    """The sidebar's script imports Streamlit's own chart and table chunks, by the URLs its
    frontend uses, so that a first chart (Figure 6.1 on the Overview) or table need not wait
    for their JavaScript; a Streamlit without those files gets no script."""
    urls = [startup._chunk(name) for name in startup.PRELOADED_CHUNKS]
    assert [u.rsplit("/", 1)[1].split(".")[0] for u in urls] == ["PlotlyChart", "DataFrame", "DownloadButton",
                                                                  "Progress"]
    assert all(u.startswith("/static/js/") for u in urls)
    assert all((startup._STATIC_JS / u.rsplit("/", 1)[1]).is_file() for u in urls)
    at = AppTest.from_file(APP, default_timeout=60).run()
    scripts = [h for h in at.sidebar.get("html") if "<script>" in h.proto.body]
    assert len(scripts) == 1 and scripts[0].proto.unsafe_allow_javascript
    assert all(f'"{u}"' in scripts[0].proto.body for u in urls)
    monkeypatch.setattr(startup, "_STATIC_JS", ROOT / "no such directory")
    startup._chunk.cache_clear()
    try:
        at = AppTest.from_file(APP, default_timeout=60).run()
        assert not any("<script>" in h.proto.body for h in at.sidebar.get("html"))
    finally:
        startup._chunk.cache_clear()
