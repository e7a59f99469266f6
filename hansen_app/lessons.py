"""Lessons: prepared experiments a student loads in one click from the Overview page.

A :class:`Lesson` is a title, a short story of what to look at, the settings it loads
(a whole :class:`~hansen_app.settings.Settings`) and the page to go to next. It is data,
no streamlit: the Overview page draws the picker, and tests check each lesson's claim on
numbers. To add one, append a :class:`Lesson` to :data:`LESSONS`; its numbers are checked
in ``tests/test_lessons.py`` (which also says over which seeds they hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from .settings import CompareSpec, ExperimentSpec, FactorSpec, IdentSpec, Settings, StudySpec

__all__ = ["LESSONS", "Lesson", "lesson"]


@dataclass(frozen=True)
class Lesson:
    """One prepared experiment.

    Attributes
    ----------
    key : str
        Short identifier (the picker's value).
    title : str
        What the picker shows.
    story : str
        Markdown: what the lesson is about and what to look at, page by page.
    settings : Settings
        What loading the lesson puts into the session: experiment, factors, model,
        θ[0], study and comparison settings. The display options of the session stay.
    next_page, next_label : str
        The page to go to next (path relative to ``app.py``) and the link's text.
    """

    key: str
    title: str
    story: str
    settings: Settings = field(default_factory=Settings)
    next_page: str = "views/experiment.py"
    next_label: str = "Go to the Experiment page"

    def apply(self, current: Settings) -> Settings:
        """The lesson's settings, with the display options of ``current`` kept and the
        lesson named in them (the URL's ``lesson=``)."""
        return replace(self.settings, view=replace(current.view, lesson=self.key))


#: A position servo with gear backlash: u drives a motor whose angle integrates its speed,
#: y_t = y_{t−1} + b p_{t−1}, through a gear with play w, under proportional control C = 0.8.
#: The closed-loop pole is at z = −(a + bC) = 0.6; the nominal model is an integrator too.
SERVO = Lesson(
    key="servo",
    title="A position servo with gear backlash (an open-loop unstable plant)",
    story="""
A motor turns a load through a gear with play: the plant is an **integrator**
P = 0.5/(z − 1) ∘ backlash(0.1) — the angle is the sum of past speeds — under
**proportional control** C = 0.8. On its own the plant has a pole **on** the unit circle
(z = 1): it is not stable, and a model of it run open loop drifts without bound. The loop is
stable: its pole is at z = 1 − 0.5·0.8 = 0.6. The nominal model for the coprime factors is an
integrator as well, P0 = 0.4/(z − 1), so D_l = (z − 1)/(z − 0.68) has its zero on the circle
and stays stable.

* **Experiment**: the pole plot shows the plant's pole at z = 1 (×) and the loop's at 0.6 (○).
  While the backlash is stuck its output p is frozen and y keeps ramping at the same rate:
  the integrator at work.
* **Identification**: from θ[0] = [0.1, 0.4, 0] â crosses from a stable model to the
  integrator, â → −1; the Hansen scheme recovers a = −1, b = 0.5, w = 0.1 (σ² = 5·10⁻⁶,
  SNR ≈ 28 dB: close, not exact).
* **Monte Carlo**: the accuracy against σ²; the direct method is left out, and the page says
  why — its output-error predictor runs the model open loop.
""",
    settings=Settings(experiment=ExperimentSpec(plant_theta={"a": -1.0, "b": 0.5, "w": 0.1}, sigma2=5e-6, c_num="0.8"),
                      factors=FactorSpec(p0_num="0.4", p0_den="1, -1")),
    next_page="views/experiment.py",
    next_label="See the poles on the Experiment page",
)

#: The paper's example (section 6): its settings are the dashboard's defaults.
FIGURE_6_1 = Lesson(
    key="figure-6.1",
    title="The paper's example: Figure 6.1",
    story="""
The example of section 6: P = 0.5/(z + 0.2) ∘ backlash(0.1) under C = 1, the nominal model
P0 = 0.6/(z + 0.1) with its factors (6.7), N = 2000 samples, θ[0] = [0.1, 0.4, 0] (6.12).

* **Identification**: press Run and watch Figure 6.1 being drawn — ŵ solid, â dashed, b̂ dotted.
  Without noise the estimates reach the true values.
* Then set σ² = 5·10⁻⁶ on the **Experiment** page (the paper's SNR of about 24 dB) and run again:
  close, but not exact — *the accuracy decreases with σ² increasing*.
* **Monte Carlo** measures that statement for several σ².
""",
    settings=Settings(),
    next_page="views/identification.py",
    next_label="Run it on the Identification page",
)

#: The direct method under white and coloured noise (Compare methods): the defaults of the
#: page with K = 10 realizations per noise model.
COLOURED_NOISE = Lesson(
    key="coloured-noise",
    title="Coloured noise breaks the direct method (white noise does not)",
    story="""
Under feedback the plant input u depends on past noise. On the **Compare methods** page press
**Compare**: ten realizations with white noise and ten with coloured noise v = e/(1 − 0.9 z⁻¹)
(σ² = 5·10⁻⁵), each identified by the Hansen scheme and by the direct method. With **white**
noise both are nearly unbiased — the direct method even a little less biased, because its
output-error noise model is then the right one, so it is consistent. With **coloured** noise that
model is wrong: read the *largest |bias|* line under each table — the direct â is off by about
0.04, at least ten times the Hansen scheme's bias, which stays as small as with white noise.
""",
    settings=Settings(compare=CompareSpec(sigma2=5e-5, rho=0.9, runs=10)),
    next_page="views/compare.py",
    next_label="Compare the methods",
)

#: A linear model b/(z + a) of the paper's backlash plant, at the paper's noise level.
LINEAR_MODEL = Lesson(
    key="linear-model",
    title="A wrong model: a linear model of the backlash plant",
    story="""
The plant has a backlash, but this lesson fits a **linear** model b̂/(z + â) (nonlinearity
*none*) to the paper's data at σ² = 5·10⁻⁶. On the **Identification** page press **Run**:
Gauss–Newton converges, but the status is **not adequate** — a converged fit is not yet a right
model: ε still depends on the past of α. Open the **Validation** tab: the linear and cubic tests
leave their band, β is fitted to about 74 % and y, re-simulated, to about 66 %. Now choose the
nonlinearity *backlash* and run again: **converged**, V_N falls about 25-fold, every test stays
inside its band and the fits rise to about 95 % and 93 % — what the linear model left in ε was
the backlash.
""",
    settings=Settings(experiment=ExperimentSpec(sigma2=5e-6), ident=IdentSpec(model_nl="none")),
    next_page="views/identification.py",
    next_label="Fit the linear model on the Identification page",
)

#: Monte Carlo from a high to a very low SNR, the Hansen scheme and the direct method.
LOW_SNR = Lesson(
    key="low-snr",
    title="Low SNR: the Hansen scheme's own bias (section 4.2 b)",
    story="""
The scheme's conversion to an open-loop problem linearises R around its trajectory and assumes a
high SNR (section 4.2 b); the noise enters α as well (4.3). On the **Monte Carlo** page press
**Run study**: ten realizations at σ² = 5·10⁻⁶, 5·10⁻⁴ and 5·10⁻³ (SNR about 25, 6 and −2 dB),
by the Hansen scheme and by the direct method. At 25 dB the Hansen bias is about 10⁻³ or less,
inside the spread; at −2 dB b̂ and ŵ come out 0.05–0.08 too small — more than their std, so
more realizations would not remove it. The direct method, whose white-noise model is right
here, stays far less biased: its weakness is coloured noise (see that lesson).
""",
    settings=Settings(study=StudySpec(sigma2_levels="5e-6, 5e-4, 5e-3", runs=10,
                                      methods=("hansen-exact", "direct"))),
    next_page="views/monte_carlo.py",
    next_label="Run the study on the Monte Carlo page",
)

#: The paper's gradient (6.11) at the paper's noise level, seed 1: it stalls (with other seeds it
#: may reach the iteration limit; it converges with none of seeds 0–7), the exact one converges.
PAPER_GRADIENT = Lesson(
    key="paper-gradient",
    title="The paper's gradient (6.11) stalls where the exact one converges",
    story="""
The paper's gradient (6.11) sets the backlash derivative to zero while the backlash is stuck;
the exact sensitivities carry it through. On the **Identification** page the variant is the
*paper's (6.11)*, at σ² = 5·10⁻⁶: press **Run** and read the status — **stalled** after about
twenty iterations: near the minimum its Gauss–Newton step is not downhill, so the run creeps on
only by probing V_N next to θ (the steps of size 0 in step mode) until that stops paying. Choose
*exact sensitivities* and run again: **converged** in 6 iterations, about 10⁻⁴ from where the
paper's gradient stopped — the exact gradient can tell that it has arrived.
""",
    settings=Settings(experiment=ExperimentSpec(sigma2=5e-6, seed=1), ident=IdentSpec(gradient="paper")),
    next_page="views/identification.py",
    next_label="Run both gradients on the Identification page",
)

#: The paper's example without noise, from a θ[0] whose backlash is wider than the excitation.
LOCAL_MINIMA = Lesson(
    key="local-minima",
    title="A trap with local minima: one start is not enough",
    story="""
V_N of a backlash model is not one bowl. This lesson starts the paper's example (no noise) from
θ[0] = (−0.5, 1.0, 0.3): on the **Identification** page press **Run** — the status is **not
identifiable**: ŵ = 0.3 is wider than the excitation, so the model's backlash never moves and
V_N does not depend on θ there. Open *stopping tests and starts*, set **starts** to 16 and run
again: the best start ends at the truth (0.2, 0.5, 0.1), and the table of end points lists
where the other starts stopped.
""",
    settings=Settings(ident=IdentSpec(theta0_by_name={"a": -0.5, "b": 1.0, "w": 0.3})),
    next_page="views/identification.py",
    next_label="Fall into the trap on the Identification page",
)

#: The lessons in the order the picker shows them.
#: The paper's plant under an error limiter: C = 1 ∘ saturation(0.05), clipping the control error
#: on about a third of the samples; the Monte Carlo page runs the study twice (with C_lin = 1
#: alone too) at the same SNRs (issue 22).
NONLINEAR_CONTROLLER = Lesson(
    key="nonlinear-controller",
    title="A nonlinear controller: the noise enters twice",
    story="""
The paper's setting is a plant under *possibly nonlinear* feedback. This lesson limits the control
error: C = 1 ∘ saturation(0.05), so |r1 − y| is clipped at 0.05 on about a third of the samples and
U_l = U_lin ∘ φ_c is nonlinear. Then α = V_l u − U_l(−y) (first line of section 4.2) has to be
computed from the measured u and y: it carries the noise, which now enters in **two** places,
(4.3)–(4.4) — in β, as always, and in α, the input of the open-loop problem.

* **Experiment**: the α and β tab draws α beside the α a linear controller's factors would give
  (U_lin r1 + V_l r2, dashed); they part where the saturation clips.
* **Monte Carlo**: press **Run study** — 20 realizations at 24 and 14 dB, with the saturating
  controller and, at the same SNRs, with its linear part C_lin = 1 alone. Read the table under the
  boxes: at 14 dB b̂ comes out about 0.008 too small under the saturating controller, more than
  twice its bias under the linear one (about 0.003, the scheme's own low-SNR bias, section 4.2 b)
  and about twice its spread. The noise in α adds an errors-in-variables bias; without noise the
  scheme recovers the plant exactly under either controller (press Run on **Identification**).
""",
    settings=Settings(experiment=ExperimentSpec(c_nl="saturation", c_nl_par=0.05),
                      study=StudySpec(kind="snr", snr_levels="24, 14", runs=20, methods=("hansen-exact",),
                                      linear_too=True)),
    next_page="views/monte_carlo.py",
    next_label="Run the study on the Monte Carlo page",
)

#: Every classical closed-loop method beside the Hansen scheme on the paper's backlash plant at
#: 14 dB, white and coloured noise (issue 25).
CLOSED_LOOP_METHODS = Lesson(
    key="closed-loop-methods",
    title="Which closed-loop methods work on a nonlinear plant?",
    story="""
Every course on closed-loop identification teaches the same methods and their consistency for
**linear** loops (Forssell & Ljung 1999): the direct method is consistent when its noise model is
right, the indirect, two-stage and projection methods are consistent for any noise colour, because
they use the references, which the noise does not reach. This lesson puts all of them beside the
Hansen scheme on the paper's **backlash** plant, at 14 dB, with white and with coloured noise
v = e/(1 − 0.9 q⁻¹).

* **Compare methods**: press **Compare** (20 realizations per noise model, six methods). Read the
  table *Every method, side by side* and the consistency table under it.
* **Two-stage** and **projection** are biased with white noise as much as with coloured: â comes
  out about 0.05 too large, ten times and more any other method's bias. Their first stage is a
  *linear* FIR of u on the references, and with a backlash in the loop the noise-free u is not a
  linear function of r: û misses part of it, and P(θ) û is not P(θ) u.
* **The direct method** (output error) is fine with white noise and biased with coloured noise
  (â about 0.01 too large): under feedback u carries the past noise, which its noise model H = 1
  leaves in ε. **With a noise model** (direct PEM) it is unbiased again.
* The **indirect** method and the **Hansen scheme** stay close in both (here, with C = 1 and
  U_l = V_l = 1, they are one and the same fit: D_l + N_l = 1, so β − β(θ) = y − ŷ(θ)).

Then choose the *linear* plant and compare again: two-stage and projection are unbiased there,
as the textbook says.
""",
    settings=Settings(compare=CompareSpec(plant="backlash", kind="snr", snr=14.0, rho=0.9, runs=20,
                                          methods=("hansen-exact", "direct", "direct-pem", "indirect", "two-stage",
                                                   "projection"))),
    next_page="views/compare.py",
    next_label="Compare the methods",
)

LESSONS: dict[str, Lesson] = {x.key: x for x in (FIGURE_6_1, COLOURED_NOISE, LINEAR_MODEL, LOW_SNR,
                                                 PAPER_GRADIENT, LOCAL_MINIMA, SERVO, NONLINEAR_CONTROLLER,
                                                 CLOSED_LOOP_METHODS)}


def lesson(key: str) -> Lesson:
    """The lesson ``key``; a ``KeyError`` names the known ones."""
    try:
        return LESSONS[key]
    except KeyError:
        raise KeyError(f"no lesson {key!r}; known: {', '.join(LESSONS)}") from None
