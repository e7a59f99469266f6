"""The dashboard's settings: one frozen dataclass per group, shareable as URL query parameters.

Each group declares its fields once, with the paper's example (section 6) as defaults and
the name of its URL query parameter. From the declaration come

* ``to_query()``: the non-default values as strings (what a shared link holds);
* ``from_query(params, problems)``: a group from URL parameters; a bad value is reported
  in ``problems`` by its parameter name and replaced by the default;
* ``to_dict()``: every value under its parameter name (the settings exports).

A parameter vector — the plant's θ and θ[0] — is one field holding ``{key: value}`` by the
parameter's name (:func:`vector_setting`), driven by the model structure's ``param_names``,
so the dashboard has no cap on the order or on the nonlinearity's parameters. In URLs each
element is a parameter of its own, named by a prefix and the key: ``theta0_a``, ``theta0_a2``,
``theta0_w``; ``a``, ``a2``, ``b``, ``w`` for the plant — the form the dashboard's links always
had, so old links still open the same settings. As in those links, ``a1`` shares the key of
``a``, ``b1`` that of ``b`` and a saturation's ``c`` that of ``w`` (:func:`parameter_key`).
Each element is bound to a widget like a field, by its URL name (``theta0_a2``, ``a2``):
:meth:`_Spec.value`, :meth:`_Spec.with_value`, :meth:`_Spec.meta` take those names too.

The groups also build the core's objects (:class:`~hansen_core.ExperimentSettings`,
:class:`~hansen_core.CoprimeFactors`, :class:`~hansen_core.ModelStructure`, θ[0], the
Hansen or direct problem, :class:`~hansen_core.StudySettings`), so every page validates
the same way and a bad value becomes one :class:`~hansen_core.HansenError` naming it.

=================  ======================================================================
group              what it holds
=================  ======================================================================
ExperimentSpec     plant (6.1), noise H and σ², reference r, N, seed, controller C (6.4)
FactorSpec         nominal model P0 (6.5) or explicit factors (6.7); φ0 of P0
IdentSpec          model P(θ) (6.10), θ[0] (6.12), Gauss–Newton options, gradient, L (5.7)
StudySpec          Monte Carlo: noise levels, realizations K, estimators
CompareSpec        Compare methods: σ², pole ρ of the coloured noise, K
UploadSpec         Your data: the columns of the uploaded file
ViewSpec           display only: pause of the live chart (per session), projector mode
Settings           all groups together: the URL of the whole dashboard
=================  ======================================================================
"""

from __future__ import annotations

import contextlib
import json
import math
import re
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping, Sequence

from hansen_core import (MAX_SAMPLES, METHODS, MIN_SAMPLES, NONLINEARITIES, CoprimeFactors,
                         ExperimentSettings, HansenError, ModelStructure, Plant, StudySettings,
                         TransferFunction, coprime_factors, explicit_factors, make_problem,
                         sigma2_for_snr)
from hansen_core.controller import CONTROLLER_NONLINEARITIES, Controller, controller_nonlinearity
from hansen_core.nonlinear import NONLINEARITY, STATIC_NONLINEARITIES
from hansen_core.nonlinear import NONLINEARITY_LABEL as NONLINEARITY_LABEL

__all__ = ["COMPARE_PLANTS", "COMPARE_PLANT_LABEL", "ExperimentSpec", "FactorSpec", "IdentSpec", "StudySpec", "CompareSpec", "UploadSpec",
           "ViewSpec", "Settings", "parse_coefficients", "parse_levels", "spec_key",
           "NONLINEARITY_LABEL", "MAX_TEXT", "ORDERS", "ORDER_LABEL", "NOMINAL_NONLINEARITIES",
           "parameter_key", "vector_setting"]

#: Longest text a URL parameter may put into a text field.
MAX_TEXT = 200
#: The linear orders the dashboard offers (na = nb) and how they are named.
ORDERS = (1, 2, 3)
ORDER_LABEL = {1: "1st order", 2: "2nd order", 3: "3rd order"}
#: The choices of φ0 of a nominal model: none or a static nonlinearity of the registry.
NOMINAL_NONLINEARITIES = ("none",) + STATIC_NONLINEARITIES
#: The choices of φ_c of a controller: none first (a linear controller), then the static kinds.
CONTROLLER_NONLINEARITY_CHOICES = ("none",) + tuple(k for k in CONTROLLER_NONLINEARITIES if k != "none")
#: Keys that the old dashboard's fields shared: a1 with a, b1 with b, a saturation's c with w.
_SHARED_KEY = {"a1": "a", "b1": "b", "c": "w"}
#: The keys of parameter vectors: the linear part's, and the nonlinearities' (by the registry).
_LINEAR_KEY = re.compile(r"^[ab](?:[2-9]|10)?$")
#: Of each nonlinearity parameter's key: (its lowest lower bound, the first kind's example value).
_NL_KEYS: dict[str, tuple[float, float]] = {}
for _kind in NONLINEARITY.values():
    for _i, _p in enumerate(_kind.parameters):
        _low, _example = _NL_KEYS.get(_SHARED_KEY.get(_p, _p), (_kind.lower[_i], _kind.example[_i]))
        _NL_KEYS[_SHARED_KEY.get(_p, _p)] = (min(_low, _kind.lower[_i]), _example)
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


def parse_levels(text: str) -> tuple[float, ...]:
    """Noise levels ``"5e-6, 5e-5"`` → ``(5e-06, 5e-05)``; the message names `levels`."""
    if not str(text).strip():
        raise HansenError("`levels` needs at least one value")
    return parse_coefficients(text, "levels")


def _tf(num: str, den: str, name: str, label: str) -> TransferFunction:
    return TransferFunction(parse_coefficients(num, f"{label} numerator"),
                            parse_coefficients(den, f"{label} denominator"), name)


def setting(default: Any, url: str, *, choices: Sequence[Any] | None = None, lo: float | None = None,
            hi: float | None = None, kind: type | None = None, shared: bool = True) -> Any:
    """A declared settings field: its default, URL parameter name and allowed values.

    ``kind`` is the value type when the default does not say it (a ``None`` default);
    ``choices`` applies to each item of a tuple field; ``shared=False`` keeps the field
    out of URLs (display options of one session).
    """
    return field(default=default, metadata={
        "url": url, "choices": None if choices is None else tuple(choices), "lo": lo, "hi": hi,
        "kind": kind or type(default), "shared": shared})


def parameter_key(name: str) -> str:
    """The key of the parameter ``name`` in a vector setting and its URL: the name, except
    that ``a1``, ``b1`` and ``c`` share the keys ``a``, ``b`` and ``w`` (as in the old links)."""
    return _SHARED_KEY.get(name, name)


def _is_key(key: str) -> bool:
    return bool(_LINEAR_KEY.match(key)) or key in _NL_KEYS


def vector_setting(prefix: str, defaults: Mapping[str, float] | None = None) -> Any:
    """A declared parameter vector: ``{key: value}`` by :func:`parameter_key` (stored as sorted
    pairs, so the settings stay hashable), each element the URL parameter ``prefix + key``.

    With ``defaults``, an element not given is its default there (else 0 for the linear part,
    the nonlinearity's ``example`` for its parameters) and one equal to it is dropped; without,
    an element not given is None (the model's default, resolved by the group's :meth:`value`).
    """
    return field(default=(), metadata={
        "url": prefix, "vector": True, "defaults": None if defaults is None else dict(defaults),
        "choices": None, "lo": None, "hi": None, "kind": float, "shared": True})


def _pairs(value: Any) -> tuple[tuple[str, float], ...]:
    """A vector setting's value as sorted ``(key, float)`` pairs (from a mapping or pairs)."""
    items = value.items() if isinstance(value, Mapping) else value
    return tuple(sorted((parameter_key(str(k)), float(v)) for k, v in items))


def _format(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return str(value)


def _bound(value: float) -> str:
    """A bound as people read it: ``1000000`` for an integer, ``0.99`` or ``1e-06`` for a float."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def _parse(meta: Mapping[str, Any], raw: Any) -> Any:
    """One URL value as the field's type; ValueError with the reason if it is not valid."""
    kind, choices = meta["kind"], meta["choices"]
    text = str(raw)
    if kind is bool:
        if text.strip().lower() not in ("0", "1", "true", "false"):
            raise ValueError("is not 0 or 1")
        return text.strip().lower() in ("1", "true")
    if kind is int:
        try:
            value: Any = int(text)
        except ValueError:
            raise ValueError("is not an integer") from None
    elif kind is float:
        try:
            value = float(text)
        except ValueError:
            raise ValueError("is not a number") from None
        if not math.isfinite(value):
            raise ValueError("is not a finite number")
    elif kind is tuple:
        value = tuple(p.strip() for p in text.split(",") if p.strip())
    else:
        value = text[:MAX_TEXT]
    items = value if kind is tuple else (value,)
    if choices is not None and any(v not in choices for v in items):
        raise ValueError(f"is not one of {', '.join(map(str, choices))}")
    if meta["lo"] is not None and value < meta["lo"]:
        raise ValueError(f"must be >= {_bound(meta['lo'])}")
    if meta["hi"] is not None and value > meta["hi"]:
        raise ValueError(f"must be <= {_bound(meta['hi'])}")
    return value


class _Spec:
    """What every settings group shares: its URL parameters and its plain dict.

    Names are those of the fields or, for a vector setting, of its elements (their URL
    parameter names, ``theta0_a2``); a group with vector settings has a ``structure()``,
    whose ``param_names`` say which elements it uses.
    """

    def __post_init__(self) -> None:
        for f in self._vectors():
            pairs = _pairs(getattr(self, f.name))
            bad = [k for k, _ in pairs if not _is_key(k)]
            if bad:
                raise HansenError(f"`{f.name}` has no parameter {bad[0]!r}")
            if f.metadata["defaults"] is not None:  # canonical: a default is not stored
                pairs = tuple((k, v) for k, v in pairs if v != self._default(f, k))
            object.__setattr__(self, f.name, pairs)

    @classmethod
    def _vectors(cls) -> list:
        return [f for f in fields(cls) if f.metadata.get("vector")]

    @classmethod
    def _element(cls, name: str):
        """``(vector field, key)`` of the element ``name``, or None for a plain field."""
        if name in cls.__dataclass_fields__:
            return None
        for f in cls._vectors():
            prefix = f.metadata["url"]
            if name.startswith(prefix) and _is_key(name[len(prefix):]):
                return f, name[len(prefix):]
        return None

    @staticmethod
    def _default(f, key: str) -> float | None:
        defaults = f.metadata["defaults"]
        if defaults is None:
            return None
        if key in defaults:
            return defaults[key]
        return _NL_KEYS[key][1] if key in _NL_KEYS else 0.0

    def _explicit(self, f) -> dict[str, float]:
        return dict(getattr(self, f.name))

    def element(self, f, key: str) -> float | None:
        """An element's value: as given, else its default (None: the model's)."""
        return self._explicit(f).get(key, self._default(f, key))

    def __getattr__(self, name: str) -> Any:
        # Elements read like fields (``spec.a2``, ``spec.theta0_w``), as in the old flat groups.
        found = type(self)._element(name) if not name.startswith("_") else None
        if found is None:
            raise AttributeError(f"{type(self).__name__!r} has no attribute {name!r}")
        return self.element(*found)

    @classmethod
    def url_name(cls, name: str) -> str:
        """The URL parameter (and widget) name of the field or element ``name``."""
        return name if cls._element(name) else cls.__dataclass_fields__[name].metadata["url"]

    @classmethod
    def meta(cls, name: str) -> Mapping[str, Any]:
        """The declaration of the field or element ``name`` (url, choices, lo, hi, kind, shared)."""
        found = cls._element(name)
        if found is None:
            return cls.__dataclass_fields__[name].metadata
        f, key = found
        lo = hi = None
        if key in _NL_KEYS and f.metadata["defaults"] is not None:  # a plant's: within the kinds' bounds
            lo, hi = _NL_KEYS[key][0], 5.0
        return {**f.metadata, "url": name, "vector": False, "lo": lo, "hi": hi}

    def value(self, name: str) -> Any:
        """The value a widget shows for the field or element ``name`` (a default resolved
        where the field leaves it open, e.g. θ[0] of :class:`IdentSpec`)."""
        found = type(self)._element(name)
        return getattr(self, name) if found is None else self.element(*found)

    def with_value(self, name: str, value: Any):
        """The group with the field or element ``name`` set to ``value``."""
        found = type(self)._element(name)
        if found is None:
            return replace(self, **{name: value})
        f, key = found
        return replace(self, **{f.name: {**self._explicit(f), key: value}})

    def _keys(self) -> list[str]:
        """The element keys the group's structure uses, in θ order."""
        return [parameter_key(n) for n in self.structure().param_names]

    def to_dict(self) -> dict[str, Any]:
        """Every shared field's value (as :meth:`value` resolves it) under its URL parameter
        name; of a vector, the elements the structure uses."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if not f.metadata["shared"]:
                continue
            if f.metadata.get("vector"):
                out.update({f.metadata["url"] + k: self.value(f.metadata["url"] + k) for k in self._keys()})
            else:
                out[f.metadata["url"]] = self.value(f.name)
        return out

    def to_query(self) -> dict[str, str]:
        """The shared fields that differ from the defaults, as URL parameter strings (of a
        vector, every element given)."""
        default = type(self)()
        out: dict[str, str] = {}
        for f in fields(self):
            if not f.metadata["shared"]:
                continue
            if f.metadata.get("vector"):
                out.update({f.metadata["url"] + k: _format(v) for k, v in getattr(self, f.name)})
            elif getattr(self, f.name) != getattr(default, f.name):
                out[f.metadata["url"]] = _format(getattr(self, f.name))
        return out

    @classmethod
    def from_query(cls, params: Mapping[str, Any], problems: list[str] | None = None):
        """The group from URL parameters (unknown ones ignored).

        A value that is not valid is replaced by the default; its message, naming the
        parameter, is appended to ``problems`` when a list is given.
        """
        values: dict[str, Any] = {}

        def parse(name: str, url: str, meta: Mapping[str, Any], default: Any) -> Any:
            raw = params[url]
            try:
                return _parse(meta, raw)
            except ValueError as why:
                if problems is not None:
                    shown = "the model's default" if default is None else _format(default)
                    problems.append(f"URL parameter `{url}`={str(raw)[:40]!r} {why}; using {shown}")
                raise

        for f in fields(cls):
            url = f.metadata["url"]
            if not f.metadata["shared"]:
                continue
            if f.metadata.get("vector"):
                vector = {}
                for name in params:
                    found = cls._element(str(name))
                    if found is not None and found[0] is f:
                        with contextlib.suppress(ValueError):
                            vector[found[1]] = parse(name, name, cls.meta(name), cls._default(f, found[1]))
                values[f.name] = vector
            elif url in params:
                with contextlib.suppress(ValueError):
                    values[f.name] = parse(f.name, url, f.metadata, f.default)
        return cls(**values)


@dataclass(frozen=True)
class ExperimentSpec(_Spec):
    """The simulated closed loop of Figure 1.1; defaults: the paper's section 6.

    Attributes
    ----------
    plant_order : int
        ``na = nb``: ``b/(z+a)`` (6.1), ``(b1 z + b2)/(z² + a1 z + a2)``, … (:data:`ORDERS`).
    plant_nl : str
        The plant's nonlinearity (:data:`hansen_core.NONLINEARITIES`), backlash (6.2)-(6.3) by default.
    plant_theta : {key: float}
        The plant's θ by parameter (:func:`parameter_key`; URL ``a``, ``a2``, ``b``, ``w``, …):
        the linear part, 0 where not given except a = 0.2, b = 0.5 (6.1), and the
        nonlinearity's parameters (``w``: backlash or dead-zone width, or saturation level,
        0.1; another kind's: its ``example``). Read one as ``spec.a2``.
    sigma2 : float
        Variance σ² of the white noise e (>= 0).
    h_num, h_den : str
        Noise filter H, coefficients in descending powers of z.
    r_std, r_pole : float
        Standard deviation of the reference r and the pole of its optional low-pass.
    n, seed : int
        Number of samples N and the seed of the random streams.
    c_num, c_den : str
        Controller C (6.4), its linear part ``C_lin`` when it has a nonlinearity.
    c_nl, c_nl_par : str, float
        A static nonlinearity φ_c on the control error, ``C = C_lin ∘ φ_c``
        (:mod:`hansen_core.controller`): none, saturation (level) or deadzone (width).
    """

    plant_order: int = setting(1, "plant_order", choices=ORDERS)
    plant_nl: str = setting("backlash", "plant_nl", choices=NONLINEARITIES)
    plant_theta: Mapping[str, float] = vector_setting("", {"a": 0.2, "b": 0.5, "w": 0.1})
    sigma2: float = setting(0.0, "sigma2", lo=0.0, hi=1.0)
    h_num: str = setting("1", "h_num")
    h_den: str = setting("1", "h_den")
    r_std: float = setting(0.1, "r_std", lo=1e-6, hi=100.0)
    r_pole: float = setting(0.0, "r_pole", lo=0.0, hi=0.99)
    n: int = setting(2000, "n", lo=MIN_SAMPLES, hi=MAX_SAMPLES)  # the library's bounds on N
    seed: int = setting(0, "seed", lo=0, hi=2**31 - 1)
    c_num: str = setting("1", "c_num")
    c_den: str = setting("1", "c_den")
    c_nl: str = setting("none", "c_nl", choices=CONTROLLER_NONLINEARITY_CHOICES)
    c_nl_par: float = setting(0.05, "c_nl_par", lo=0.0, hi=5.0)

    def structure(self) -> ModelStructure:
        return ModelStructure(self.plant_order, self.plant_order, self.plant_nl)

    @staticmethod
    def plant_field(name: str) -> str:
        """The element holding the plant's parameter ``name`` (``"a1"`` → ``"a"``, ``"c"`` → ``"w"``)."""
        return parameter_key(name)

    def plant(self) -> Plant:
        structure = self.structure()
        return Plant(structure, tuple(self.value(k) for k in self._keys()))

    def controller(self) -> TransferFunction:
        """C, or its linear part ``C_lin`` when it has a nonlinearity (:meth:`control_law`)."""
        return _tf(self.c_num, self.c_den, "C", "controller C")

    def controller_nonlinearity(self) -> tuple[str, Any] | None:
        """φ_c as ``(kind, parameter)``, validated (None for a linear controller)."""
        return controller_nonlinearity(self.c_nl, self.c_nl_par)

    def control_law(self) -> Controller:
        """The whole controller ``C_lin ∘ φ_c``."""
        return Controller(self.controller(), self.controller_nonlinearity())

    def noise(self) -> TransferFunction:
        return _tf(self.h_num, self.h_den, "H", "noise filter H")

    def settings(self) -> ExperimentSettings:
        """The core's settings of this experiment (validated there)."""
        return ExperimentSettings(plant=self.plant(), sigma2=self.sigma2, n=self.n, seed=self.seed,
                                  r_std=self.r_std, r_pole=self.r_pole, controller=self.controller(),
                                  noise=self.noise(), controller_nonlinearity=self.controller_nonlinearity())


@dataclass(frozen=True)
class FactorSpec(_Spec):
    """The coprime factors (6.5)-(6.7): computed from C and a nominal model P0, or given.

    Attributes
    ----------
    mode : {"computed", "explicit"}
        From C and P0 (URL ``factors=computed``) or the four factors N_l, D_l, U_l, V_l.
    p0_num, p0_den : str
        P0 = 0.6/(z + 0.1) by default (6.5).
    nl_num … vl_den : str
        The explicit factors, by default those of (6.7).
    p0_nl, p0_nl_par : str, float
        A known static nonlinearity φ0 of P0 (dead-zone width or saturation level).
    """

    mode: str = setting("computed", "factors", choices=("computed", "explicit"))
    p0_num: str = setting("0.6", "p0_num")
    p0_den: str = setting("1, 0.1", "p0_den")
    nl_num: str = setting("0.6", "nl_num")
    nl_den: str = setting("1, 0.7", "nl_den")
    dl_num: str = setting("1, 0.1", "dl_num")
    dl_den: str = setting("1, 0.7", "dl_den")
    ul_num: str = setting("1", "ul_num")
    ul_den: str = setting("1", "ul_den")
    vl_num: str = setting("1", "vl_num")
    vl_den: str = setting("1", "vl_den")
    p0_nl: str = setting("none", "p0_nl", choices=NOMINAL_NONLINEARITIES)
    p0_nl_par: float = setting(0.05, "p0_nl_par", lo=0.0, hi=5.0)

    def nominal(self) -> TransferFunction:
        return _tf(self.p0_num, self.p0_den, "P0", "nominal model P0")

    def factors(self, controller: TransferFunction | Controller) -> CoprimeFactors:
        """Computed from ``controller`` and P0, or the four factors given explicitly (then
        ``controller`` must match V_l⁻¹U_l); with φ0 of P0 when one is chosen, and with the
        controller's φ_c on U_l when ``controller`` is a nonlinear :class:`Controller`."""
        law = controller if isinstance(controller, Controller) else Controller(controller)
        controller = law.linear
        if self.mode == "explicit":
            f = explicit_factors(_tf(self.nl_num, self.nl_den, "N_l", "N_l"),
                                 _tf(self.dl_num, self.dl_den, "D_l", "D_l"),
                                 _tf(self.ul_num, self.ul_den, "U_l", "U_l"),
                                 _tf(self.vl_num, self.vl_den, "V_l", "V_l"))
            if not f.controller.same_response(controller):
                raise HansenError(f"the factors give C = V_l^-1 U_l = {f.controller}, but the loop's "
                                  f"controller is C = {controller}; the scheme needs the factors of "
                                  "the controller that ran the experiment")
        else:
            f = coprime_factors(controller, self.nominal())
        if self.p0_nl != "none":
            f = f.with_nominal_nonlinearity(self.p0_nl, self.p0_nl_par)
        if law.nonlinearity is not None:
            f = f.with_controller_nonlinearity(*law.nonlinearity)
        return f


@dataclass(frozen=True)
class IdentSpec(_Spec):
    """An identification run: the model P(θ), θ[0] and the Gauss–Newton options.

    Attributes
    ----------
    model_order, model_nl :
        The model's linear order (na = nb, :data:`ORDERS`) and nonlinearity (6.10).
    theta0_by_name : {key: float}
        θ[0] by parameter (:func:`parameter_key`: ``a`` and ``a1`` share a key, ``w`` and
        ``c`` another; URL ``theta0_a``, ``theta0_a2``, ``theta0_w``, …); a parameter not
        given takes the model's :meth:`~hansen_core.ModelStructure.default_theta0` (6.12).
        Read one as ``spec.theta0_a2`` (None: not given).
    step : float
        Step γ of (5.9), in (0, 1].
    iterations : int
        Most Gauss–Newton iterations.
    tol, ftol, gtol : float
        The Gauss–Newton stopping tests (:func:`hansen_core.gauss_newton`): the relative
        step, the relative decrease of V_N, the first-order optimality.
    starts : int
        Gauss–Newton runs from θ[0] and space-filling starts around it (1: θ[0] only).
    gradient : {"exact", "paper"}
        ψ by exact sensitivities or by the paper's (6.11).
    fix : tuple of str
        Parameters held at θ[0].
    l_num, l_den : str
        The data filter L of (5.7).
    """

    model_order: int = setting(1, "model_order", choices=ORDERS)
    model_nl: str = setting("backlash", "model_nl", choices=NONLINEARITIES)
    theta0_by_name: Mapping[str, float] = vector_setting("theta0_")
    step: float = setting(1.0, "step", lo=0.01, hi=1.0)
    iterations: int = setting(50, "iterations", lo=1, hi=1000)
    tol: float = setting(1e-9, "tol", lo=1e-15, hi=1.0)
    ftol: float = setting(1e-8, "ftol", lo=0.0, hi=1.0)
    gtol: float = setting(1e-8, "gtol", lo=0.0, hi=1.0)
    starts: int = setting(1, "starts", lo=1, hi=64)
    gradient: str = setting("exact", "gradient", choices=("exact", "paper"))
    fix: tuple[str, ...] = setting((), "fix", kind=tuple)
    l_num: str = setting("1", "l_num")
    l_den: str = setting("1", "l_den")

    def structure(self) -> ModelStructure:
        return ModelStructure(self.model_order, self.model_order, self.model_nl)

    @staticmethod
    def theta0_field(name: str) -> str:
        """The element holding θ[0] of the parameter ``name`` (``"a1"`` → ``"theta0_a"``)."""
        return "theta0_" + parameter_key(name)

    def theta0(self) -> tuple[float, ...]:
        """θ[0] in the order of the model's parameters (6.12)."""
        given = dict(self.theta0_by_name)
        return tuple(given.get(k, d) for k, d in zip(self._keys(), self.structure().default_theta0()))

    def value(self, name: str) -> Any:
        found = self._element(name)
        if found is not None and self.element(*found) is None:  # θ[0] not given: the model's
            for k, v in zip(self._keys(), self.structure().default_theta0()):
                if "theta0_" + k == name:
                    return v
            return 0.0
        return super().value(name)

    @property
    def method(self) -> str:
        """The estimator of this run (one of :data:`hansen_core.METHODS`)."""
        return "hansen-exact" if self.gradient == "exact" else "hansen-paper"

    def fixed(self) -> tuple[str, ...]:
        names = self.structure().param_names
        return tuple(n for n in self.fix if n in names)

    def data_filter(self) -> TransferFunction:
        return _tf(self.l_num, self.l_den, "L", "data filter L")

    def options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`hansen_core.gauss_newton`."""
        return {"iterations": self.iterations, "step": self.step, "tol": self.tol, "ftol": self.ftol,
                "gtol": self.gtol, "fixed": self.fixed()}

    def study_options(self) -> dict[str, Any]:
        """What a study (:class:`hansen_core.StudySettings`) takes from this run: the model,
        θ[0] and every Gauss–Newton option, the data filter L included."""
        return dict(theta0=self.theta0(), structure=self.structure(), iterations=self.iterations,
                    tol=self.tol, ftol=self.ftol, gtol=self.gtol, step=self.step, fixed=self.fixed(),
                    data_filter=self.data_filter())

    def problem(self, data, factors: CoprimeFactors):
        """The Hansen problem of this model, gradient and data filter for ``data``."""
        return make_problem(data, self.method, factors=factors, structure=self.structure(),
                            data_filter=self.data_filter())


@dataclass(frozen=True)
class StudySpec(_Spec):
    """A Monte Carlo study of the Monte Carlo page.

    Attributes
    ----------
    kind : {"sigma2", "snr"}
        Noise levels given as σ² or as an SNR in dB.
    sigma2_levels, snr_levels : str
        The levels of each kind, comma separated.
    runs : int
        Realizations K per level.
    methods : tuple of str
        Estimators, from :data:`hansen_core.METHODS`.
    linear_too : bool
        With a nonlinear controller, also run the same study with its linear part alone
        (φ_c removed) at the same levels: what the noise entering α (4.3) adds to the bias.
    """

    kind: str = setting("sigma2", "mc_kind", choices=("sigma2", "snr"))
    sigma2_levels: str = setting("5e-6, 5e-5, 5e-4", "mc_sigma2")
    snr_levels: str = setting("30, 20, 10", "mc_snr")
    runs: int = setting(20, "mc_runs", lo=2, hi=2000)
    methods: tuple[str, ...] = setting(("hansen-exact", "direct"), "mc_methods", choices=METHODS)
    linear_too: bool = setting(False, "mc_linear_too")

    @property
    def levels_field(self) -> str:
        """The field holding the levels of the current kind."""
        return "sigma2_levels" if self.kind == "sigma2" else "snr_levels"

    def levels(self) -> tuple[float, ...]:
        """The parsed levels of the current kind (σ² or dB)."""
        return parse_levels(getattr(self, self.levels_field))

    def study_settings(self, base: ExperimentSettings, factors: CoprimeFactors,
                       ident: IdentSpec) -> StudySettings:
        """The core's study of ``base`` with these levels, K and estimators; the model, θ[0]
        and Gauss–Newton options of ``ident`` (:meth:`IdentSpec.study_options`)."""
        values = self.levels()
        sigma2 = values if self.kind == "sigma2" else sigma2_for_snr(base, values)
        return StudySettings(base=base, sigma2=tuple(sigma2), runs=self.runs, methods=self.methods,
                             factors=factors, **ident.study_options())

    def linear_twin(self, base: ExperimentSettings, factors: CoprimeFactors,
                    ident: IdentSpec) -> StudySettings | None:
        """The same study with the controller's linear part alone (φ_c removed, U_l linear) at
        the same levels — the same SNRs when the levels are SNRs — or None when the controller
        is linear already or :attr:`linear_too` is off."""
        if not self.linear_too or base.controller_nonlinearity is None:
            return None
        return self.study_settings(replace(base, controller_nonlinearity=None),
                                   replace(factors, controller_nonlinearity=None), ident)


#: The plants the Compare page offers: the Experiment page's, or one of four prepared loops.
COMPARE_PLANTS = ("experiment", "linear", "backlash", "deadzone", "unstable")
COMPARE_PLANT_LABEL = {"experiment": "as on the Experiment page", "linear": "linear b/(z + a)",
                       "backlash": "backlash (the paper's)", "deadzone": "dead-zone",
                       "unstable": "unstable servo"}


@dataclass(frozen=True)
class CompareSpec(_Spec):
    """The Compare-methods page: the chosen estimators, with white and with coloured noise.

    Attributes
    ----------
    plant : str
        The loop (:data:`COMPARE_PLANTS`): the Experiment page's, or a prepared one — a linear
        plant 0.5/(z + 0.2), the paper's backlash plant, a dead-zone plant (the same linear part,
        width 0.1), all under C = 1 with the paper's P0, or the servo 0.5/(z − 1) ∘ backlash(0.1)
        under C = 0.8 with P0 = 0.4/(z − 1). A prepared loop is identified with a model of its own
        family from its default θ[0]; N, the seed and the reference stay the Experiment page's.
    kind : {"sigma2", "snr"}
        The noise level given as σ² (the same for both noise models) or as an SNR in dB (each
        noise model scaled to it).
    sigma2, snr : float
        Variance σ² of e, or the SNR in dB.
    rho : float
        Pole ρ of the coloured noise H = z/(z − ρ) (descending powers of z).
    runs : int
        Realizations K per noise model.
    methods : tuple of str
        The estimators compared (:data:`hansen_core.METHODS`).
    """

    sigma2: float = setting(5e-5, "cmp_sigma2", lo=0.0, hi=1.0)
    rho: float = setting(0.9, "cmp_rho", lo=0.0, hi=0.98)
    runs: int = setting(20, "cmp_runs", lo=2, hi=1000)
    plant: str = setting("experiment", "cmp_plant", choices=COMPARE_PLANTS)
    kind: str = setting("sigma2", "cmp_kind", choices=("sigma2", "snr"))
    snr: float = setting(20.0, "cmp_snr", lo=-20.0, hi=80.0)
    methods: tuple[str, ...] = setting(("hansen-exact", "direct"), "cmp_methods", choices=METHODS)

    def noise_models(self) -> dict[str, TransferFunction]:
        """``{"white": H = 1, "coloured": H = z/(z − ρ)}``."""
        return {"white": TransferFunction((1.0,), (1.0,), "H"),
                "coloured": TransferFunction((1.0, 0.0), (1.0, -self.rho), "H")}

    def loop(self, base: ExperimentSettings, factors: CoprimeFactors
             ) -> tuple[ExperimentSettings, CoprimeFactors, ModelStructure | None]:
        """The experiment, factors and model of the chosen plant: those given (the Experiment
        page's; model None: the Identification page's), or a prepared loop's with a model of its
        own family."""
        if self.plant == "experiment":
            return base, factors, None
        servo = self.plant == "unstable"
        plant = {"linear": Plant(ModelStructure(1, 1, "none"), (0.2, 0.5)),
                 "backlash": Plant(),
                 "deadzone": Plant.first_order(0.2, 0.5, 0.1, "deadzone"),
                 "unstable": Plant.first_order(-1.0, 0.5, 0.1)}[self.plant]
        controller = TransferFunction((0.8,) if servo else (1.0,), (1.0,), "C")
        nominal = TransferFunction((0.4,), (1.0, -1.0), "P0") if servo else TransferFunction((0.6,), (1.0, 0.1), "P0")
        loop = replace(base, plant=plant, controller=controller, controller_nonlinearity=None)
        return loop, coprime_factors(controller, nominal), plant.structure

    def study_settings(self, base: ExperimentSettings, factors: CoprimeFactors,
                       ident: IdentSpec) -> dict[str, StudySettings]:
        """One study per noise model, each with the chosen estimators, at the chosen level."""
        loop, factors, structure = self.loop(base, factors)
        options = ident.study_options()
        if structure is not None:  # a prepared loop: a model of its family from its default θ[0]
            options = {**options, "structure": structure, "theta0": None, "fixed": ()}
        out = {}
        for key, noise in self.noise_models().items():
            experiment = replace(loop, noise=noise)
            sigma2 = (self.sigma2,) if self.kind == "sigma2" else sigma2_for_snr(experiment, self.snr)
            out[key] = StudySettings(base=experiment, sigma2=tuple(sigma2), runs=self.runs, methods=self.methods,
                                     factors=factors, **options)
        return out


@dataclass(frozen=True)
class UploadSpec(_Spec):
    """The Your-data page: ``layout`` "r1r2" (columns r1, r2, u, y) or "r" (r, u, y)."""

    layout: str = setting("r1r2", "columns", choices=("r1r2", "r"))


@dataclass(frozen=True)
class ViewSpec(_Spec):
    """Display options.

    ``pause``: seconds between two iterations of the live chart (one session's, never put
    into a shared link). ``projector``: larger fonts and thicker lines, the inputs collapsed
    (URL ``projector=1``, so a link opens the dashboard ready for the back row).
    ``lesson``: the key of the lesson last loaded (URL ``lesson=servo``), so that a shared
    link opens the Overview on it; "" for none. A key no lesson has is ignored there.
    """

    pause: float = setting(0.15, "pause", lo=0.0, hi=1.0, shared=False)
    projector: bool = setting(False, "projector")
    lesson: str = setting("", "lesson")


@dataclass(frozen=True)
class Settings:
    """All settings groups of the dashboard; its URL is :meth:`to_query`."""

    experiment: ExperimentSpec = field(default_factory=ExperimentSpec)
    factors: FactorSpec = field(default_factory=FactorSpec)
    ident: IdentSpec = field(default_factory=IdentSpec)
    study: StudySpec = field(default_factory=StudySpec)
    compare: CompareSpec = field(default_factory=CompareSpec)
    upload: UploadSpec = field(default_factory=UploadSpec)
    view: ViewSpec = field(default_factory=ViewSpec)

    @classmethod
    def groups(cls) -> dict[str, type]:
        """Group name → its settings class."""
        return {f.name: f.default_factory for f in fields(cls)}

    def to_query(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for f in fields(self):
            out.update(getattr(self, f.name).to_query())
        return out

    @classmethod
    def from_query(cls, params: Mapping[str, Any], problems: list[str] | None = None) -> "Settings":
        return cls(**{name: spec.from_query(params, problems) for name, spec in cls.groups().items()})

    def coprime_factors(self) -> CoprimeFactors:
        """The factors of the experiment's controller (:meth:`FactorSpec.factors`)."""
        return self.factors.factors(self.experiment.control_law())

    def checked(self) -> tuple[ExperimentSettings, CoprimeFactors]:
        """:func:`checked` of this experiment and these factors."""
        return checked(self.experiment, self.factors)


def checked(experiment: ExperimentSpec, factors: FactorSpec) -> tuple[ExperimentSettings, CoprimeFactors]:
    """The one check of an experiment and its factors, which every page and the sidebar use:
    the core's experiment settings (C must stabilise the plant), then the factors (C must
    stabilise P0, the Bezout identity). A mistake such as a controller that stabilises
    neither gets one message, the first of these to fail, wherever it is shown.

    Raises
    ------
    HansenError
        The first check that fails, naming the parameter.
    """
    return experiment.settings(), factors.factors(experiment.control_law())


def spec_key(*specs: _Spec) -> str:
    """A canonical JSON text of settings groups: a cache and comparison key, and an export."""
    out: dict[str, Any] = {}
    for s in specs:
        out.update(s.to_dict())
    return json.dumps(out, sort_keys=True)


def _check_unique_names() -> None:
    """Every URL parameter, a vector's elements included (a nonlinearity's parameter named
    like another setting would clash with it), belongs to one field."""
    keys = [p + str(k) for p in "ab" for k in ("", *range(2, 11))] + list(_NL_KEYS)
    seen: dict[str, str] = {}
    for group, spec in Settings.groups().items():
        for f in fields(spec):
            url = f.metadata["url"]
            for name in ([url + k for k in keys] if f.metadata.get("vector") else [url]):
                if name in seen:
                    raise RuntimeError(f"URL parameter {name!r} of {group} is also in {seen[name]}")
                seen[name] = group


_check_unique_names()
