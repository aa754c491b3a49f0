"""The plant's scenario files: loading a built-in or a TOML file, and writing one back.

A file may set any subset of keys; missing ones take their defaults, or the values of the
scenario it ``extends``::

    extends = "paper"          # optional: a built-in name, or a path relative to this file
    testbed = "plant"          # optional: the plant is the default testbed
    name = "paper-2agv"
    description = "The paper's plant with two AGVs."

    [agvs]
    count = 2
    start = ["x100y60", "x100y70"]

Files are read by the scenario-file loader (``fms.loader``: TOML, unknown keys refused by
name with the closest suggested, ``extends``, one merge rule: tables key by key at every
depth, other values replace). What the plant adds (:class:`_PlantHooks`): a relative
``layout`` path resolves against its file's folder; an ``agvs.start`` belongs to the layout it
was written for; and an error about a value the user did not write says which file it came
from.

The built-in scenarios live in ``fms/data/scenarios/*.toml``; :func:`builtin_scenarios` lists
them, :func:`suite_scenarios` those of the benchmark suite, and :func:`load_scenario` loads one
by name or any scenario file by path.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import tomli_w

from fms.loader import (
    EXTENDS,
    Hooks,
    ScenarioFiles,
    check_keys,
    check_testbed,
    describe,
    field_names,
    looks_like_path,
    merge,
    unknown_key,
)
from fms.scenario.config import SECTIONS, Scenario, ScenarioError

FILES = ScenarioFiles("fms.data", "scenarios", error=ScenarioError)
"""The plant's scenario files; the built-ins are ``fms/data/scenarios/*.toml``."""

TESTBED = "testbed"
"""The key naming a file's testbed; a plant file may leave it out or say ``"plant"``."""


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios (``fms/data/scenarios/*.toml``), sorted."""
    return FILES.builtin()


def suite_scenarios() -> list[str]:
    """Names of the built-in scenarios that belong to the benchmark suite (``suite = true``),
    sorted."""
    return [name for name in builtin_scenarios() if load_scenario(name).suite]


def _check_keys(data: Mapping[Any, Any], *, allow_extends: bool) -> None:
    """Reject keys that are not scenario fields, at the top level and inside each table."""
    top = [*field_names(Scenario), TESTBED, *([EXTENDS] if allow_extends else [])]
    for name, value in data.items():
        check_keys({name: value}, top, error=ScenarioError)
        if name in SECTIONS and isinstance(value, Mapping):
            check_keys(value, field_names(SECTIONS[name]), prefix=f"{name}.", error=ScenarioError)
    if TESTBED in data:
        check_testbed(data[TESTBED], error=ScenarioError)
        if data[TESTBED] != Scenario.testbed:
            raise ScenarioError(
                f"testbed must be {Scenario.testbed!r} here (got {data[TESTBED]!r})", key=TESTBED
            )


_TRACKED = ("layout", "agvs.start", "agvs.count")
"""Keys whose origin (the file that set them) errors report when the user did not write them."""

_DEFAULT_LAYOUT = "paper"
"""The layout of the built-in defaults (``Scenario().layout``), whose starts they are."""


class _PlantHooks(Hooks):
    """The plant's part of reading a file (see the module docstring).

    Args:
        origins: filled with the source that last set each of ``_TRACKED`` keys, so an error
            can say where a value the user never wrote came from; None: not tracked.
    """

    def __init__(self, origins: dict[str, str] | None = None) -> None:
        self.origins = origins

    def prepare(
        self, data: Mapping[str, Any], *, source: str, base_dir: Path | None, from_file: bool
    ) -> dict[str, Any]:
        """Check the keys; a relative ``layout`` path of a file becomes absolute."""
        try:
            _check_keys(data, allow_extends=True)
        except ScenarioError as err:
            raise err.with_source(source) from None
        own = dict(data)
        own.pop(TESTBED, None)
        layout = own.get("layout")
        if from_file and isinstance(layout, str) and looks_like_path(layout) and base_dir:
            own["layout"] = str((base_dir / layout).resolve())
        return own

    def combine(
        self, base: Mapping[str, Any], own: Mapping[str, Any], *, source: str
    ) -> dict[str, Any]:
        """``own`` over ``base``; ``agvs.start = []`` if ``own`` changes the layout only.

        Start nodes name nodes of the layout they were written for: when ``own`` names
        another layout than its base (the built-in defaults' ``"paper"`` without ``extends``)
        and sets no ``agvs.start`` of its own, the AGVs start at the new layout's default
        places. Values of the wrong type are left alone, for ``_build`` to report.
        """
        self._note_origins(own, source)
        merged = merge(base, own)
        own_agvs = own.get("agvs", {})
        merged_agvs = merged.get("agvs", {})
        if (
            "layout" not in own
            or own["layout"] == base.get("layout", _DEFAULT_LAYOUT)
            or not isinstance(own_agvs, Mapping)
            or "start" in own_agvs
            or not isinstance(merged_agvs, Mapping)
        ):
            return merged
        merged["agvs"] = {**merged_agvs, "start": []}
        return merged

    def _note_origins(self, own: Mapping[str, Any], source: str) -> None:
        if self.origins is None:
            return
        for dotted in _TRACKED:
            head, _, tail = dotted.partition(".")
            table = own.get(head)
            if (not tail and head in own) or (
                tail and isinstance(table, Mapping) and tail in table
            ):
                self.origins[dotted] = source


def _inherited(err: ScenarioError, source: str, origins: Mapping[str, str] | None) -> ScenarioError:
    """``err`` saying where its key's value came from, when ``source`` did not write it."""
    if origins is None or err.key not in _TRACKED or origins.get(err.key) == source:
        return err
    origin = origins.get(err.key)
    came = f"from {origin}" if origin else "from the built-in defaults (the paper's plant)"
    return ScenarioError(
        f"{err.message}; {err.key} is not set in this scenario: its value comes {came}",
        key=err.key,
        source=err.source,
    )


def _build(
    data: Mapping[str, Any], *, source: str, origins: Mapping[str, str] | None = None
) -> Scenario:
    """Build a validated Scenario from merged data without ``extends``."""
    try:
        _check_keys(data, allow_extends=False)
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            if name in SECTIONS:
                if not isinstance(value, Mapping):
                    raise ScenarioError(
                        f"{name} must be a table (got {describe(value)})", key=str(name)
                    )
                value = SECTIONS[name](**value)
            kwargs[name] = value
        return Scenario(**kwargs)
    except ScenarioError as err:
        raise _inherited(err, source, origins).with_source(source) from None


def load_scenario(source: str | os.PathLike[str]) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file by path.

    A string is taken as a path if it names an existing file, ends with ``.toml`` or contains
    a path separator; otherwise it must be a built-in name (see :func:`builtin_scenarios`).

    Args:
        source: a built-in scenario name such as ``"paper"``, or a path to a ``.toml`` file.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: if the name is unknown (the closest built-in is suggested), the file is
            missing or is not valid TOML, or any key or value breaks a rule.
    """
    located = FILES.locate(source)
    if isinstance(located, str):
        raw = FILES.read_builtin(located, hooks=_PlantHooks())
        return _build(raw, source=FILES.label(located))
    origins: dict[str, str] = {}
    raw = FILES.read_file(located, hooks=_PlantHooks(origins))
    return _build(raw, source=os.fspath(located), origins=origins)


def scenario_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> Scenario:
    """Build a scenario from TOML-shaped data (top-level keys, one mapping per table).

    The rules are those of a scenario file: missing keys take defaults, ``extends`` may name a
    built-in scenario (or a path, relative to the working directory), unknown keys and wrong
    types are rejected.

    Args:
        data: the scenario's keys and tables, e.g. ``{"agvs": {"count": 2, ...}}``.
        source: how error messages name where ``data`` came from.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: if any key or value breaks a rule.
    """
    if not isinstance(data, Mapping):
        raise ScenarioError(f"a scenario must be a table (got {describe(data)})", source=source)
    origins: dict[str, str] = {}
    merged = FILES.expand(
        data, source=source, base_dir=Path.cwd(), from_file=False, hooks=_PlantHooks(origins)
    )
    return _build(merged, source=source, origins=origins)


def _config_to_dict(config: object) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):  # type: ignore[arg-type]
        value = getattr(config, f.name)
        if isinstance(value, tuple):
            value = [_config_to_dict(v) if dataclasses.is_dataclass(v) else v for v in value]
        out[f.name] = value
    return out


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The scenario as TOML-shaped plain data, every key written out.

    Tuples become lists and an unbounded warehouse is ``math.inf``;
    ``scenario_from_dict(scenario_to_dict(s)) == s``.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(s):
        value = getattr(s, f.name)
        out[f.name] = _config_to_dict(value) if f.name in SECTIONS else value
    return out


def scenario_to_toml(s: Scenario) -> str:
    """The scenario as a complete TOML document; loading it gives back an equal scenario.

    A relative ``layout`` path is written as it is, so it resolves against the folder the TOML
    is saved in.
    """
    header = f"# fms-bench scenario {s.name!r}: every key written out by fms.scenario.\n\n"
    return header + tomli_w.dumps(scenario_to_dict(s))


def replace_in(s: Scenario, **dotted: Any) -> Scenario:
    """A copy of ``s`` with settings replaced by dotted key, validated as a whole.

    Example: ``replace_in(s, **{"agvs.count": 1, "agvs.start": ("x100y60",)})``. A top-level
    table name (``agvs=...``) takes a config object, which replaces the table, or a mapping,
    which is merged over it key by key. Table names are applied before dotted keys.

    Args:
        s: the scenario to start from.
        **dotted: new values by dotted key (``"name"``, ``"machines.input_capacity"``, ...).

    Returns:
        The new, validated scenario.

    Raises:
        ScenarioError: on an unknown key (the closest allowed key is suggested) or a value that
            breaks a rule.
    """
    source = "replace_in"
    data = scenario_to_dict(s)
    top = field_names(Scenario)
    ordered: Iterable[tuple[str, Any]] = sorted(dotted.items(), key=lambda kv: "." in kv[0])
    for key, value in ordered:
        head, dot, tail = key.partition(".")
        if head not in top:
            raise unknown_key(head, head, top, error=ScenarioError).with_source(source)
        if not dot:
            if head in SECTIONS:
                cls = SECTIONS[head]
                if isinstance(value, cls):
                    value = _config_to_dict(value)
                elif isinstance(value, Mapping):
                    value = {**data[head], **value}
                else:
                    raise ScenarioError(
                        f"{head} must be a {cls.__name__} or a mapping (got {describe(value)})",
                        key=head,
                        source=source,
                    )
            data[head] = value
            continue
        if head not in SECTIONS:
            raise ScenarioError(
                f"{key}: {head} is not a table; allowed tables: {', '.join(SECTIONS)}",
                key=key,
                source=source,
            )
        allowed = field_names(SECTIONS[head])
        if tail not in allowed:
            raise unknown_key(key, tail, allowed, error=ScenarioError).with_source(source)
        data[head] = {**data[head], tail: value}
    return _build(data, source=source)
