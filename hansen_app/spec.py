"""The dashboard's settings: one flat dict of plain values, shareable as URL query parameters.

A *spec* holds what a user can set (experiment, factors, identification). It is
turned into the core's objects here, so every page validates the same way and a
bad value becomes one :class:`~hansen_core.errors.HansenError` naming it.
"""

from __future__ import annotations

import json
import re
from typing import Any, Mapping

from hansen_core import (CoprimeFactors, ExperimentSettings, ModelStructure, Plant,
                         TransferFunction, coprime_factors, explicit_factors)
from hansen_core.errors import HansenError

__all__ = ["DEFAULTS", "EXPERIMENT_KEYS", "IDENT_KEYS", "FACTOR_KEYS", "parse_coefficients",
           "experiment_settings", "factors", "structure", "plant", "data_filter", "from_query",
           "to_query", "spec_json", "theta0", "fixed_names", "ident_options", "truth_for"]

DEFAULTS: dict[str, Any] = {
    # experiment (section 6)
    "a": 0.2, "b": 0.5, "w": 0.1, "sigma2": 0.0, "n": 2000, "seed": 0,
    "plant_nl": "backlash", "plant_order": 1, "a2": 0.0, "b2": 0.0,
    "r_std": 0.1, "r_pole": 0.0,
    "c_num": "1", "c_den": "1", "h_num": "1", "h_den": "1",
    # nominal model and factors (6.5)-(6.7)
    "p0_num": "0.6", "p0_den": "1, 0.1", "factors": "computed",
    "nl_num": "0.6", "nl_den": "1, 0.7", "dl_num": "1, 0.1", "dl_den": "1, 0.7",
    "ul_num": "1", "ul_den": "1", "vl_num": "1", "vl_den": "1",
    "p0_nl": "none", "p0_nl_par": 0.05,
    # identification (5.7)-(5.10), (6.12)
    "theta0_a": 0.1, "theta0_b": 0.4, "theta0_w": 0.0, "step": 1.0, "iterations": 50,
    "tol": 1e-9, "gradient": "exact", "fix": "",
    "model_nl": "backlash", "model_order": 1, "theta0_a2": 0.0, "theta0_b2": 0.0,
    "l_num": "1", "l_den": "1",
    # display only
    "pause": 0.15,
}

#: Display settings kept per session but not put into shared links.
SESSION_ONLY = frozenset({"pause"})

#: What the simulated data and the factors depend on.
EXPERIMENT_KEYS = ("a", "b", "w", "sigma2", "n", "seed", "r_std", "r_pole", "c_num", "c_den",
                   "h_num", "h_den", "p0_num", "p0_den", "factors", "nl_num", "nl_den", "dl_num",
                   "dl_den", "ul_num", "ul_den", "vl_num", "vl_den", "plant_nl", "plant_order",
                   "a2", "b2", "p0_nl", "p0_nl_par")
#: What an identification run depends on besides the data.
IDENT_KEYS = ("theta0_a", "theta0_b", "theta0_w", "step", "iterations", "tol", "gradient", "fix",
              "model_nl", "model_order", "theta0_a2", "theta0_b2", "l_num", "l_den")
#: Keys shared with a user's own data (everything but the simulation itself).
FACTOR_KEYS = ("c_num", "c_den", "p0_num", "p0_den", "factors", "nl_num", "nl_den", "dl_num",
               "dl_den", "ul_num", "ul_den", "vl_num", "vl_den", "p0_nl", "p0_nl_par")
NONLINEARITY_LABEL = {"backlash": "backlash", "deadzone": "dead-zone", "saturation": "saturation",
                      "none": "none (linear)"}

_LABELS = {"c": "controller C", "h": "noise filter H", "p0": "nominal model P0",
           "nl": "N_l", "dl": "D_l", "ul": "U_l", "vl": "V_l", "l": "data filter L"}

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def parse_coefficients(text: str, label: str) -> tuple[float, ...]:
    """``"1, 0.1"`` or ``"1 0.1"`` → ``(1.0, 0.1)``; never evaluates the text."""
    parts = [p for p in re.split(r"[,\s;]+", str(text).strip()) if p]
    if not parts:
        raise HansenError(f"`{label}` needs at least one coefficient (descending powers of z)")
    bad = [p for p in parts if not _NUMBER.match(p)]
    if bad:
        raise HansenError(f"`{label}` must be numbers separated by commas, got {bad[0]!r}")
    return tuple(float(p) for p in parts)


def tf(spec: Mapping[str, Any], prefix: str, name: str) -> TransferFunction:
    label = _LABELS[prefix]
    num = parse_coefficients(spec[f"{prefix}_num"], f"{label} numerator")
    den = parse_coefficients(spec[f"{prefix}_den"], f"{label} denominator")
    return TransferFunction(num, den, name)


def structure(spec: Mapping[str, Any], prefix: str = "model") -> ModelStructure:
    """The model family (``prefix="model"``) or the true plant's (``prefix="plant"``)."""
    order = int(spec[f"{prefix}_order"])
    return ModelStructure(order, order, spec[f"{prefix}_nl"])


def _by_order(spec: Mapping[str, Any], st: ModelStructure, a: str, a2: str, b: str, b2: str,
              w: str) -> tuple[float, ...]:
    lin = (spec[a], spec[b]) if st.na == 1 else (spec[a], spec[a2], spec[b], spec[b2])
    return lin + ((spec[w],) if st.nl_index is not None else ())


def plant(spec: Mapping[str, Any]) -> Plant:
    st = structure(spec, "plant")
    return Plant(st, _by_order(spec, st, "a", "a2", "b", "b2", "w"))


def experiment_settings(spec: Mapping[str, Any]) -> ExperimentSettings:
    return ExperimentSettings(
        plant=plant(spec), sigma2=spec["sigma2"],
        n=spec["n"], seed=spec["seed"], r_std=spec["r_std"], r_pole=spec["r_pole"],
        controller=tf(spec, "c", "C"), noise=tf(spec, "h", "H"))


def factors(spec: Mapping[str, Any]) -> CoprimeFactors:
    """Computed from C and P0, or the four factors given explicitly (then C must match);
    with the nominal model's static nonlinearity when one is chosen."""
    if spec["factors"] == "explicit":
        f = explicit_factors(tf(spec, "nl", "N_l"), tf(spec, "dl", "D_l"), tf(spec, "ul", "U_l"),
                             tf(spec, "vl", "V_l"))
        C = tf(spec, "c", "C")
        if not f.controller.same_response(C):
            raise HansenError(f"the factors give C = V_l^-1 U_l = {f.controller}, but the loop's "
                              f"controller is C = {C}; the scheme needs the factors of the "
                              "controller that ran the experiment")
    else:
        f = coprime_factors(tf(spec, "c", "C"), tf(spec, "p0", "P0"))
    if spec["p0_nl"] != "none":
        f = f.with_nominal_nonlinearity(spec["p0_nl"], spec["p0_nl_par"])
    return f


def data_filter(spec: Mapping[str, Any]) -> TransferFunction:
    return tf(spec, "l", "L")


def theta0(spec: Mapping[str, Any]) -> tuple[float, ...]:
    """θ[0] in the order of the model's parameters (6.12)."""
    return _by_order(spec, structure(spec), "theta0_a", "theta0_a2", "theta0_b", "theta0_b2",
                     "theta0_w")


def fixed_names(spec: Mapping[str, Any]) -> tuple[str, ...]:
    names = structure(spec).param_names
    return tuple(n for n in str(spec["fix"]).split(",") if n in names)


def ident_options(spec: Mapping[str, Any]) -> dict[str, Any]:
    return {"iterations": spec["iterations"], "step": spec["step"], "tol": spec["tol"],
            "fixed": fixed_names(spec)}


def truth_for(spec: Mapping[str, Any]) -> dict[str, float]:
    """True values of the model's parameters that the simulated plant shares with it."""
    pl, st = plant(spec), structure(spec)
    if pl.structure.na != st.na:
        return {}
    return {k: v for k, v in pl.as_dict().items() if k in st.param_names}


def from_query(params: Mapping[str, str]) -> tuple[dict[str, Any], list[str]]:
    """A spec from URL parameters (unknown keys ignored); returns it and a list of problems."""
    spec = dict(DEFAULTS)
    problems = []
    for key, default in DEFAULTS.items():
        if key not in params or key in SESSION_ONLY:
            continue
        raw = params[key]
        try:
            if isinstance(default, bool):
                value: Any = raw in ("1", "true", "True")
            elif isinstance(default, int):
                value = int(raw)
            elif isinstance(default, float):
                value = float(raw)
                if value != value or value in (float("inf"), float("-inf")):
                    raise ValueError
            else:
                value = str(raw)[:200]
        except ValueError:
            problems.append(f"URL parameter `{key}`={raw!r} is not valid; using {default!r}")
            continue
        spec[key] = value
    if spec["gradient"] not in ("exact", "paper"):
        problems.append("URL parameter `gradient` must be exact or paper; using exact")
        spec["gradient"] = "exact"
    if spec["factors"] not in ("computed", "explicit"):
        spec["factors"] = "computed"
    for key, options in (("plant_nl", NONLINEARITY_LABEL), ("model_nl", NONLINEARITY_LABEL),
                         ("p0_nl", ("none", "deadzone", "saturation")),
                         ("plant_order", (1, 2)), ("model_order", (1, 2))):
        if spec[key] not in options:
            problems.append(f"URL parameter `{key}`={spec[key]!r} is not one of {', '.join(map(str, options))}")
            spec[key] = DEFAULTS[key]
    return spec, problems


def to_query(spec: Mapping[str, Any]) -> dict[str, str]:
    """The parameters that differ from the defaults, as strings."""
    return {k: (repr(v) if isinstance(v, float) else str(v)) for k, v in spec.items()
            if k in DEFAULTS and k not in SESSION_ONLY and v != DEFAULTS[k]}


def spec_json(spec: Mapping[str, Any], keys=None) -> str:
    """A canonical JSON text of (part of) a spec: the cache key and the settings export."""
    keys = keys or tuple(DEFAULTS)
    return json.dumps({k: spec[k] for k in keys}, sort_keys=True)
