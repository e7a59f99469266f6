"""Tests of hansen_app.settings' parameter vectors: θ[0] and the plant's θ by parameter name,
driven by the model structure, with the URL form of the old flat fields still read."""

from __future__ import annotations

import pytest

from hansen_app.settings import (NOMINAL_NONLINEARITIES, NONLINEARITY_LABEL, ORDERS, ExperimentSpec,
                                 FactorSpec, IdentSpec, Settings, spec_key)
from hansen_core import HansenError, ModelStructure
from hansen_core.nonlinear import KINDS, STATIC_NONLINEARITIES


def test_old_links_still_open_the_same_settings():
    # The URL keys of the old flat fields theta0_a … theta0_w and a, a2, b, b2, w.
    old = {"model_order": "2", "theta0_a": "0.15", "theta0_a2": "0.05", "theta0_b": "0.3",
           "theta0_b2": "0.1", "theta0_w": "0.02", "plant_order": "2", "a": "0.3", "a2": "0.1",
           "b": "0.7", "b2": "0.2", "w": "0.05"}
    problems: list[str] = []
    s = Settings.from_query(old, problems)
    assert problems == []
    assert s.ident.theta0() == (0.15, 0.05, 0.3, 0.1, 0.02)  # a1 ← theta0_a, b1 ← theta0_b
    assert s.experiment.plant().theta == (0.3, 0.1, 0.7, 0.2, 0.05)
    assert (s.experiment.a, s.experiment.a2, s.ident.theta0_a, s.ident.theta0_b2) == (0.3, 0.1, 0.15, 0.1)
    assert s.to_query() == old  # and they are written the same way
    # a saturation's c takes theta0_w / w, as the old single field held it
    sat = Settings.from_query({"model_nl": "saturation", "theta0_w": "2.0", "plant_nl": "saturation",
                               "w": "0.3"})
    assert sat.ident.theta0() == (0.1, 0.4, 2.0) and sat.experiment.plant().as_dict()["c"] == 0.3


@pytest.mark.parametrize("order", ORDERS)
def test_theta0_and_the_plant_follow_the_structure_of_any_order(order):
    ident = IdentSpec(model_order=order)
    names = ModelStructure(order, order).param_names
    assert ident.theta0() == ModelStructure(order, order).default_theta0()
    assert IdentSpec.theta0_field(names[0]) == "theta0_a"
    last = IdentSpec.theta0_field(names[order - 1])  # the last pole
    changed = ident.with_value(last, -0.3)
    assert changed.theta0()[order - 1] == -0.3 and changed.value(last) == -0.3
    assert Settings.from_query(Settings(ident=changed).to_query()).ident == changed
    plant = ExperimentSpec(plant_order=order).with_value(ExperimentSpec.plant_field(names[order - 1]), 0.05)
    assert plant.plant().structure == ModelStructure(order, order)
    assert plant.plant().theta[order - 1] == 0.05
    assert Settings.from_query(Settings(experiment=plant).to_query()).experiment == plant


def test_a_third_order_link_round_trips():
    s = Settings(experiment=ExperimentSpec(plant_order=3, plant_theta={"a": 0.1, "a3": -0.05, "b3": 0.2}),
                 ident=IdentSpec(model_order=3, model_nl="deadzone", theta0_by_name={"a3": 0.02, "w": 0.1}))
    query = s.to_query()
    assert {"a3": "-0.05", "b3": "0.2", "theta0_a3": "0.02", "theta0_w": "0.1"}.items() <= query.items()
    assert Settings.from_query(query) == s
    assert s.experiment.plant().theta == (0.1, 0.0, -0.05, 0.5, 0.0, 0.2, 0.1)
    assert s.ident.theta0() == (0.1, 0.1, 0.02, 0.4, 0.4, 0.4, 0.1)
    assert list(s.ident.to_dict())[2:9] == [f"theta0_{k}" for k in ("a", "a2", "a3", "b", "b2", "b3", "w")]


def test_vectors_are_canonical_and_hashable():
    # A value equal to the plant's default is not stored, so equal settings compare equal
    # and give one cache key; pairs come sorted whatever the order given.
    assert ExperimentSpec(plant_theta={"a": 0.2, "w": 0.1}) == ExperimentSpec()
    one = IdentSpec(theta0_by_name={"w": 0.1, "a": 0.3})
    assert one == IdentSpec(theta0_by_name=(("a", 0.3), ("w", 0.1))) and hash(one) == hash(
        IdentSpec(theta0_by_name={"a": 0.3, "w": 0.1}))
    assert spec_key(one) == spec_key(IdentSpec(theta0_by_name={"a1": 0.3, "c": 0.1}))  # shared keys
    assert IdentSpec().theta0_a is None and IdentSpec().value("theta0_a") == 0.1  # not given: the model's


def test_bad_elements_in_a_link_are_reported_by_name():
    problems: list[str] = []
    s = Settings.from_query({"theta0_a": "inf", "w": "-1", "a2": "x", "theta0_q": "1"}, problems)
    assert s == Settings()
    assert sorted(problems) == ["URL parameter `a2`='x' is not a number; using 0.0",
                                "URL parameter `theta0_a`='inf' is not a finite number; "
                                "using the model's default",
                                "URL parameter `w`='-1' must be >= 0; using 0.1"]
    with pytest.raises(HansenError, match=r"`theta0_by_name` has no parameter 'q'"):
        IdentSpec(theta0_by_name={"q": 1.0})
    with pytest.raises(AttributeError, match="no attribute 'theta0_q'"):
        IdentSpec().theta0_q  # noqa: B018


def test_element_declarations_bind_widgets_like_fields():
    assert ExperimentSpec.url_name("a2") == "a2" and IdentSpec.url_name("theta0_w") == "theta0_w"
    assert ExperimentSpec.url_name("plant_order") == "plant_order"
    assert (ExperimentSpec.meta("w")["lo"], ExperimentSpec.meta("w")["hi"]) == (0.0, 5.0)
    assert ExperimentSpec.meta("a3")["kind"] is float and IdentSpec.meta("theta0_b2")["lo"] is None


def test_every_nonlinearity_of_the_registry_is_a_dashboard_choice():
    names = tuple(k.name for k in KINDS)
    assert IdentSpec.meta("model_nl")["choices"] == names == ExperimentSpec.meta("plant_nl")["choices"]
    assert tuple(NONLINEARITY_LABEL) == names
    assert FactorSpec.meta("p0_nl")["choices"] == NOMINAL_NONLINEARITIES == ("none",) + STATIC_NONLINEARITIES
    for k in KINDS:  # and each model of it has a θ[0] and a plant of the settings
        assert len(IdentSpec(model_nl=k.name).theta0()) == 2 + len(k.parameters)
        assert ExperimentSpec(plant_nl=k.name).plant().structure.kind is k
