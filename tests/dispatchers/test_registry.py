"""Tests for dispatchers.registry: versioned ids, resolving bare names, errors that help, kwargs,
and plugins registered through importlib.metadata entry points."""

from __future__ import annotations

import sys
import textwrap
import types
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from dispatchers import registry
from dispatchers.registry import (
    ENTRY_POINT_GROUP,
    INDUSTRIAL_RULES,
    UnknownDispatcherError,
    make,
    register,
    registered,
    resolve,
)
from dispatchers.rules import FirstComeFirstServe, NearestStationFirst


@pytest.fixture(autouse=True)
def clean_registry(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Each test sees the built-ins only (no installed plugins) and leaves no trace."""
    built_in = {k: v for k, v in registry._registry.items() if v.source == "fms-bench"}
    monkeypatch.setattr(registry, "_registry", built_in)
    monkeypatch.setattr(registry, "metadata", fake_entry_points())
    monkeypatch.setattr(registry, "_plugins_loaded", False)
    tunable = types.ModuleType("fms_test_tunable")
    tunable.Tunable = Tunable  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "fms_test_tunable", tunable)
    yield


def test_built_in_rules_are_registered() -> None:
    ids = {spec.id for spec in registered()}
    assert set(INDUSTRIAL_RULES) == {
        *("fcfs-v0", "hqf-v0", "nsf-v0", "mroqs-v0", "random-v0"),
        *("nv-v0", "sttf-reassign-v0", "mod-sttf-v0", "multi-attribute-v0"),
    }
    assert set(INDUSTRIAL_RULES) <= ids
    assert [spec.id for spec in registered()] == sorted(ids)
    nsf = resolve("nsf-v0")
    assert (nsf.name, nsf.version, nsf.family, nsf.source) == ("nsf", 0, "rule", "fms-bench")
    assert nsf.entry_point == "dispatchers.rules:NearestStationFirst"


def test_make_builds_a_fresh_rule_each_time() -> None:
    a, b = make("nsf"), make("nsf-v0")
    assert isinstance(a, NearestStationFirst) and isinstance(b, NearestStationFirst)
    assert a is not b
    assert isinstance(make("fcfs"), FirstComeFirstServe)


def test_bare_name_resolves_to_the_highest_version() -> None:
    register("nsf-v2", "dispatchers.rules:NearestStationFirst", summary="two")
    register("nsf-v10", "dispatchers.rules:NearestStationFirst", summary="ten")
    assert resolve("nsf").id == "nsf-v10"  # numeric, not string, order
    assert resolve("nsf-v2").summary == "two"
    assert resolve("nsf-v0").id == "nsf-v0"


def test_unknown_name_suggests_the_closest_and_lists_allowed() -> None:
    with pytest.raises(UnknownDispatcherError) as info:
        resolve("nfs")
    message = str(info.value)
    assert "unknown dispatcher 'nfs'" in message
    assert "did you mean 'nsf'?" in message
    allowed = sorted({spec.name for spec in registered()})
    assert {"fcfs", "hqf", "mroqs", "nsf", "random"} <= set(allowed)
    assert f"(allowed: {', '.join(allowed)})" in message
    assert isinstance(info.value, LookupError)


def test_unknown_version_suggests_the_registered_one() -> None:
    with pytest.raises(UnknownDispatcherError, match=r"did you mean 'nsf-v0'\?"):
        make("nsf-v1")


def test_nothing_close_gives_no_suggestion() -> None:
    with pytest.raises(UnknownDispatcherError) as info:
        resolve("zzzzzzzz")
    assert "did you mean" not in str(info.value)
    assert "allowed:" in str(info.value)


def test_registering_an_id_twice_fails() -> None:
    with pytest.raises(ValueError, match=r"'nsf-v0' is already registered \(by fms-bench\)"):
        register("nsf-v0", "dispatchers.rules:NearestStationFirst")


@pytest.mark.parametrize("bad", ["nsf", "NSF-v0", "nsf-v", "nsf-vx", "-v0", "nsf v0", "nsf-V1"])
def test_bad_id_format_fails(bad: str) -> None:
    with pytest.raises(ValueError, match="is not of the form <name>-v<version>"):
        register(bad, "dispatchers.rules:NearestStationFirst")
    assert bad not in registry._registry


def test_entry_point_must_name_module_and_attribute() -> None:
    with pytest.raises(ValueError, match="must be 'module:attribute'"):
        register("odd-v0", "dispatchers.rules.NearestStationFirst")


def test_unloadable_entry_point_fails_on_make_only() -> None:
    register("ghost-v0", "no_such_module_for_fms:Rule")  # registering imports nothing
    register("typo-v0", "dispatchers.rules:NearestStationFrist")
    register("notcallable-v0", "dispatchers.registry:ENTRY_POINT_GROUP")
    with pytest.raises(UnknownDispatcherError, match="cannot load entry point"):
        make("ghost")
    with pytest.raises(UnknownDispatcherError, match="NearestStationFrist"):
        make("typo")
    with pytest.raises(UnknownDispatcherError, match="is not callable"):
        make("notcallable")


class Tunable:
    """A dispatcher-shaped factory that records its settings."""

    def __init__(self, **settings: Any) -> None:
        self.settings = settings


def test_make_applies_kwargs_over_the_registered_ones() -> None:
    register("tunable-v0", "fms_test_tunable:Tunable", kwargs={"alpha": 0.2, "gamma": 0.99})
    assert make("tunable").settings == {"alpha": 0.2, "gamma": 0.99}  # type: ignore[attr-defined]
    made = make("tunable", gamma=0.9, epsilon=0.3)
    assert made.settings == {"alpha": 0.2, "gamma": 0.9, "epsilon": 0.3}  # type: ignore[attr-defined]
    # The registered defaults are read-only and unchanged.
    spec = resolve("tunable-v0")
    assert dict(spec.kwargs) == {"alpha": 0.2, "gamma": 0.99}
    with pytest.raises(TypeError):
        spec.kwargs["alpha"] = 1.0  # type: ignore[index]


# --------------------------------------------------------------------------- plugins


PLUGIN_SOURCE = textwrap.dedent(
    """
    from dispatchers.rules import FirstComeFirstServe

    class PluginRule(FirstComeFirstServe):
        def __init__(self, flavour="plain"):
            super().__init__()
            self.flavour = flavour
    """
)


def fake_entry_points(*entries: SimpleNamespace) -> Any:
    def entry_points(*, group: str) -> list[SimpleNamespace]:
        assert group == ENTRY_POINT_GROUP
        return list(entries)

    return SimpleNamespace(entry_points=entry_points)


def entry(name: str, value: str, dist: str | None) -> SimpleNamespace:
    return SimpleNamespace(
        name=name, value=value, dist=SimpleNamespace(name=dist) if dist else None
    )


@pytest.fixture
def plugin_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "fms_fake_plugin.py").write_text(PLUGIN_SOURCE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "fms_fake_plugin", raising=False)
    return "fms_fake_plugin"


def test_entry_point_registers_a_plugin(
    monkeypatch: pytest.MonkeyPatch, plugin_module: str
) -> None:
    points = fake_entry_points(
        entry("shiny-v0", f"{plugin_module}:PluginRule", "shiny-dispatchers"),
        entry("anon-v3", f"{plugin_module}:PluginRule", None),
    )
    monkeypatch.setattr(registry, "metadata", points)
    spec = resolve("shiny")
    assert spec.id == "shiny-v0"
    assert spec.family == "plugin"
    assert spec.source == "shiny-dispatchers"
    assert spec.summary == "plugin from shiny-dispatchers"
    assert resolve("anon").source == "unknown package"
    rule = make("shiny", flavour="spicy")
    assert type(rule).__name__ == "PluginRule"
    assert rule.flavour == "spicy"  # type: ignore[attr-defined]
    assert {"shiny-v0", "anon-v3"} <= {s.id for s in registered()}


def test_plugins_load_once(monkeypatch: pytest.MonkeyPatch, plugin_module: str) -> None:
    calls = []

    def entry_points(*, group: str) -> list[SimpleNamespace]:
        calls.append(group)
        return [entry("once-v0", f"{plugin_module}:PluginRule", "once")]

    monkeypatch.setattr(registry, "metadata", SimpleNamespace(entry_points=entry_points))
    registered()
    resolve("once")
    make("once")
    assert calls == [ENTRY_POINT_GROUP]


def test_a_plugin_cannot_shadow_a_built_in(
    monkeypatch: pytest.MonkeyPatch, plugin_module: str
) -> None:
    points = fake_entry_points(entry("nsf-v0", f"{plugin_module}:PluginRule", "evil"))
    monkeypatch.setattr(registry, "metadata", points)
    assert resolve("nsf-v0").source == "fms-bench"
    assert isinstance(make("nsf-v0"), NearestStationFirst)


def test_a_broken_plugin_breaks_nothing_else(
    monkeypatch: pytest.MonkeyPatch, plugin_module: str
) -> None:
    points = fake_entry_points(
        entry("Bad Name", f"{plugin_module}:PluginRule", "broken-dispatchers"),
        entry("no-colon-v0", "fms_fake_plugin.PluginRule", "broken-dispatchers"),
        entry("shiny-v0", f"{plugin_module}:PluginRule", "shiny-dispatchers"),
    )
    monkeypatch.setattr(registry, "metadata", points)
    with pytest.warns(RuntimeWarning) as caught:
        assert isinstance(make("nsf"), NearestStationFirst)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 2
    assert "ignoring dispatcher plugin 'Bad Name' from broken-dispatchers" in messages[0]
    assert "'no-colon-v0'" in messages[1] and "'module:attribute'" in messages[1]
    assert resolve("shiny").family == "plugin"
    ids = {spec.id for spec in registered()}
    assert "Bad Name" not in ids and "no-colon-v0" not in ids
