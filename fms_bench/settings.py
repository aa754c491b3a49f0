"""Dispatcher settings from the command line: ``--set KEY=VALUE`` and ``--config FILE.toml``.

Both become keyword arguments of ``dispatchers.make(id, **kwargs)``. A ``--set`` value is a
TOML value (``--set alpha=0.1``, ``--set epsilon.start=0.2 --set 'epsilon.kind="paper"'``; dotted
keys make nested tables) and applies to every dispatcher of the sweep, or with a ``NAME:`` prefix
(``--set coop-hrl:alpha=0.1``) to one. A config file has one table per dispatcher, named by
its bare name or its versioned id (``[coop-hrl]``, ``[coop-hrl-v0]``), whose keys become the
kwargs. Precedence, lowest first: the name's table, the id's table, global ``--set``, scoped
``--set``. Files are read, and settings merged (tables key by key at every depth, other
values replaced), by the scenario-file loader ``fms.loader``, whose wording the errors share.
Every mistake raises :class:`SettingsError` with one line naming the file or option and the
key.
"""

from __future__ import annotations

import inspect
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import testbeds
from dispatchers import UnknownDispatcherError, resolve
from fms.loader import FileError, merge, read_toml, unknown_key
from fms_bench.runner import POLICY_HOOKS, DispatcherRecipe

__all__ = [
    "ConfigFile",
    "Setting",
    "SettingsError",
    "kwargs_for",
    "load_config",
    "merge",
    "parse_set",
    "validate",
]


class SettingsError(FileError):
    """A dispatcher setting the user gave is malformed or not accepted."""


@dataclass(frozen=True)
class Setting:
    """One ``--set``: the kwargs it makes, and the dispatcher it is scoped to, if any."""

    text: str
    kwargs: Mapping[str, Any]
    scope: str | None = None


def parse_set(text: str) -> Setting:
    """Parse one ``--set [NAME:]KEY=VALUE``."""
    key, sep, value = text.partition("=")
    usage = "expected [DISPATCHER:]KEY=VALUE, e.g. --set alpha=0.1"
    if not sep or not key.strip() or not value.strip():
        raise SettingsError(f"--set {text!r}: {usage}")
    if "\n" in text:
        raise SettingsError(f"--set {text!r}: one setting per --set, on one line")
    scope = None
    if ":" in key:
        scope, _, key = key.partition(":")
        scope = scope.strip()
        if not scope:
            raise SettingsError(f"--set {text!r}: {usage}")
    try:
        kwargs = tomllib.loads(f"{key.strip()} = {value.strip()}")
    except tomllib.TOMLDecodeError as error:
        raise SettingsError(
            f"--set {text!r}: {value.strip()!r} is not a TOML value ({error}); strings need "
            f"quotes, e.g. --set '{key.strip()}=\"text\"'"
        ) from None
    if scope is not None:
        try:
            resolve(scope)
        except UnknownDispatcherError as error:
            raise SettingsError(f"--set {text!r}: {error}") from None
    return Setting(text=text, kwargs=kwargs, scope=scope)


@dataclass(frozen=True)
class ConfigFile:
    """A ``--config`` file: dispatcher name or id -> its kwargs."""

    path: Path
    tables: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)


def load_config(path: Path) -> ConfigFile:
    """Read and check a ``--config`` file."""
    data = read_toml(path, str(path), error=SettingsError)
    for key, value in data.items():
        if not isinstance(value, dict):
            raise SettingsError(
                f"{path}: key {key!r} is outside a table; put settings in a table named by "
                f"the dispatcher, e.g. [nsf] or [nsf-v0]"
            )
        try:
            resolve(key)
        except UnknownDispatcherError as error:
            raise SettingsError(f"{path}: table [{key}] names no dispatcher: {error}") from None
    return ConfigFile(path=path, tables=data)


def kwargs_for(
    dispatcher_id: str, configs: Sequence[ConfigFile], settings: Sequence[Setting]
) -> dict[str, Any]:
    """The kwargs of one dispatcher, merged from the config files and ``--set`` options."""
    name = dispatcher_id.rsplit("-v", 1)[0]
    kwargs: dict[str, Any] = {}
    for config in configs:
        for table in (name, dispatcher_id):
            if table in config.tables:
                kwargs = merge(kwargs, config.tables[table])
    for setting in settings:
        if setting.scope is None:
            kwargs = merge(kwargs, setting.kwargs)
    for setting in settings:
        if setting.scope is not None and resolve(setting.scope).id == dispatcher_id:
            kwargs = merge(kwargs, setting.kwargs)
    return kwargs


def _accepted(factory: Any) -> list[str] | None:
    """The keyword arguments ``factory`` accepts; None if it takes any (``**kwargs``)."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    names = []
    for parameter in signature.parameters.values():
        if parameter.kind is inspect.Parameter.VAR_KEYWORD:
            return None
        if parameter.kind in (
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
            inspect.Parameter.KEYWORD_ONLY,
        ):
            names.append(parameter.name)
    return names


def validate(
    recipe: DispatcherRecipe,
    hooks: Iterable[str] = (),
    scenarios: Iterable[Any] = (),
    *,
    trains: bool = False,
) -> None:
    """Build the dispatcher once, before a sweep, so a bad setting fails before any run.

    Args:
        recipe: the dispatcher and its kwargs.
        hooks: keys of ``POLICY_HOOKS`` the sweep will call (``"save"``, ``"load"``,
            ``"eval"``); each must be a method of the dispatcher.
        scenarios: the sweep's scenarios: the dispatcher is checked on each of their
            testbeds (the controller an id names differs by testbed); none: the plant.
        trains: the sweep trains its learners before it runs them (the suite), so one that
            runs only a trained policy (``needs_policy``) is not refused for want of one.

    Raises:
        SettingsError: a kwarg the dispatcher does not take or rejects, or a hook it lacks.
        UnknownDispatcherError: its entry point cannot be loaded.
    """
    hooks = tuple(hooks)
    by_testbed = {testbeds.of(scenario).name: testbeds.of(scenario) for scenario in scenarios}
    for testbed in by_testbed.values() or [testbeds.get(testbeds.DEFAULT)]:
        try:
            factory, defaults = recipe.entry(testbed)
        except testbeds.TestbedError as error:
            raise SettingsError(str(error)) from None
        _validate_factory(recipe, hooks, factory, {**recipe.defaults, **defaults}, trains)


def _validate_factory(
    recipe: DispatcherRecipe,
    hooks: Iterable[str],
    factory: Any,
    defaults: dict[str, Any],
    trains: bool,
) -> None:
    accepted = _accepted(factory)
    if accepted is not None:
        for key in recipe.kwargs:
            if key not in accepted:
                error = unknown_key(key, key, accepted, error=SettingsError)
                raise error.with_source(f"dispatcher {recipe.id}")
    instance: Any = None
    try:
        instance = factory(**{**defaults, **recipe.kwargs})
    except (TypeError, ValueError) as error:
        shown = ", ".join(f"{k}={v!r}" for k, v in recipe.kwargs.items()) or "no settings"
        raise SettingsError(
            f"dispatcher {recipe.id} rejected its settings ({shown}): {error}"
        ) from None
    except Exception:
        instance = None  # a broken dispatcher: each run records its failure
    target = instance if instance is not None else factory
    for hook in hooks:
        method = POLICY_HOOKS[hook]
        if not callable(getattr(target, method, None)):
            what = {"save": "to save", "load": "to load", "eval": "to evaluate"}[hook]
            raise SettingsError(
                f"dispatcher {recipe.id} has no policy {what} (it has no {method}() method)"
            )
    if getattr(target, "needs_policy", False) and not trains and not {"save", "load"} & set(hooks):
        raise SettingsError(
            f"dispatcher {recipe.id} runs a trained policy: train one (fms-bench train "
            f"--dispatcher {recipe.id}) or load one (--load-policy FILE)"
        )
