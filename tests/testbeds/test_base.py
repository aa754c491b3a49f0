"""The testbed base: a testbed declares its controllers, and the registry's ids map through it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest

import testbeds
from dispatchers import registered
from fms_bench.runner import DispatcherRecipe
from fms_bench.settings import SettingsError, validate
from learners.agv_dispatchers import HierarchicalLearner
from testbeds.base import Controller, Controllers, TestbedError
from testbeds.taxi.learners import TaxiHRL
from testbeds.trash.learners import TrashHRL

HRL = "testbeds.taxi.learners:TaxiHRL"


@dataclass
class _Stub:
    """A testbed as far as the runner's controller lookup reads one."""

    controllers: Controllers
    name: str = "stub"


def _never() -> Any:
    raise AssertionError("the registry's entry point was loaded for a declared id")


def test_one_id_names_each_testbeds_own_controller() -> None:
    recipe = DispatcherRecipe.resolve("coop-hrl")
    built = {
        name: recipe.build(testbeds.load_scenario(scenario))
        for name, scenario in (("plant", "paper"), ("taxi", "taxi-rate10"), ("trash", "trash"))
    }
    assert isinstance(built["plant"], HierarchicalLearner) and built["plant"].mode == "coop"
    assert isinstance(built["taxi"], TaxiHRL) and built["taxi"].mode == "coop"
    assert isinstance(built["trash"], TrashHRL) and built["trash"].mode == "coop"


def test_every_declared_id_is_registered() -> None:
    known = {spec.id for spec in registered()}
    for name in testbeds.TESTBEDS:
        testbeds.get(name).controllers.check(known)
    assert set(testbeds.get("taxi").controllers.declared) == {
        "single-hrl-v0",
        "selfish-hrl-v0",
        "coop-hrl-v0",
        "com-coop-hrl-v0",
        "flat-q-v0",
        "nearest-passenger-v0",
    }


def test_a_declared_id_never_loads_the_registrys_entry_point() -> None:
    controllers = testbeds.get("taxi").controllers
    factory, fixed = controllers.entry("coop-hrl-v0", registered_entry=_never)
    assert factory is TaxiHRL and fixed == {"mode": "coop"}
    built = controllers.build("selfish-hrl-v0", {"gamma": 0.9}, defaults={"mode": "coop"})
    assert built.mode == "selfish" and built.settings.gamma == 0.9


def test_an_id_declared_twice_is_refused_by_name() -> None:
    with pytest.raises(TestbedError) as error:
        Controllers(
            "stub",
            "the stub",
            (Controller("coop-hrl-v0", HRL), Controller("coop-hrl-v0", "elsewhere:Other")),
            method="act",
        )
    assert str(error.value) == (
        f"the stub declares dispatcher 'coop-hrl-v0' twice ({HRL} and elsewhere:Other): "
        "one id, one controller"
    )


def test_an_id_the_registry_does_not_know_is_refused_before_any_build() -> None:
    stub = _Stub(Controllers("stub", "the stub", (Controller("coop-hrl-v9", HRL),), method="act"))
    with pytest.raises(TestbedError) as error:
        DispatcherRecipe.resolve("coop-hrl").entry(stub)  # type: ignore[arg-type]
    assert str(error.value).startswith(
        "the stub declares controllers for dispatcher ids the registry does not know: "
        "'coop-hrl-v9' (registered: "
    )


def test_an_undeclared_id_is_refused_with_the_declared_ones() -> None:
    controllers = testbeds.get("trash").controllers
    with pytest.raises(TestbedError) as error:
        controllers.entry("coop-hrl-nav-v0", registered_entry=_never)
    assert str(error.value) == (
        "dispatcher 'coop-hrl-nav-v0' does not run on the trash task (allowed: "
        "com-coop-hrl-v0, coop-hrl-v0, flat-q-v0, nearest-can-v0, selfish-hrl-v0, single-hrl-v0)"
    )


def test_a_setting_cannot_change_what_a_declared_id_means() -> None:
    with pytest.raises(TestbedError) as error:
        testbeds.get("taxi").controllers.build("coop-hrl-v0", {"mode": "selfish"})
    assert str(error.value) == (
        "dispatcher 'coop-hrl-v0' on the taxi has mode = 'coop' by its declaration: "
        "not a setting there"
    )
    recipe = DispatcherRecipe.resolve("coop-hrl", {"mode": "selfish"})
    with pytest.raises(SettingsError, match="has mode = 'coop' by its declaration"):
        validate(recipe, scenarios=[testbeds.load_scenario("taxi-rate10")])
    validate(recipe, scenarios=[testbeds.load_scenario("paper")])  # a setting on the plant


def test_the_plant_runs_registered_entry_points_but_not_another_testbeds() -> None:
    controllers = testbeds.get("plant").controllers
    assert controllers.declared == {}
    with pytest.raises(TestbedError) as error:
        DispatcherRecipe.resolve("nearest-passenger").entry(testbeds.get("plant"))
    assert str(error.value) == (
        "dispatcher 'nearest-passenger-v0' does not run on the plant (testbed 'plant'); it is a "
        "controller of testbed 'taxi'"
    )
    with pytest.raises(
        TestbedError, match=r"on the plant \(testbed 'plant'\): it has no decide\(\)"
    ):
        controllers.build("odd-v0", registered_entry=lambda: object)
