"""The scenario-file loader: how every TOML file of settings the project reads is read.

The plant's scenarios (``fms.scenario``), the taxi's and the trash task's scenarios (through
``testbeds.scenario_files``) and the dispatcher settings of ``--config`` files and ``--set``
options (``fms_bench.settings``) are all read with this module's functions, so they share one
set of rules:

- **TOML reading** (:func:`read_toml`): UTF-8 TOML, one error naming the file.
- **Typed values** (:func:`coerce`): a value is checked against the declared type of its
  field: integers are accepted where numbers are expected (and stored as ``float``), booleans
  never where numbers or integers are, arrays become tuples, a table becomes its dataclass.
- **Unknown keys** (:func:`unknown_key`, :func:`check_keys`) are refused by their dotted name,
  with the closest allowed key suggested (``difflib``) and the allowed ones listed.
- **extends** (:class:`ScenarioFiles`): a file may extend a built-in scenario, by name, or
  another file, by a path relative to the file (anything that ends with ``.toml`` or holds a
  path separator is a path); chains are followed up to :data:`MAX_EXTENDS_DEPTH` files and a
  cycle is refused.
- **One merge rule** (:func:`merge`), for ``extends`` and for settings given in several places:
  tables merge key by key, at every depth; every other value (a number, a string, an array,
  an array of tables) replaces the base's value whole.
- **One wording per error**, every message one line that starts with the file (or option)::

      <file>: no such file
      <file>: cannot read: <reason>
      <file>: not valid TOML: <reason>
      <file>: <dotted key>: unknown key; did you mean '<closest>'? allowed: <names>
      <file>: <dotted key> must be <type> (got <type> <value>)
      <file>: extends: unknown built-in scenario '<name>'; did you mean ...? built-ins: ...
      <file>: extends cycle: <file> -> <file> -> <file>
      <file>: testbed = 'fms': the testbed is now called 'plant' (write testbed = "plant")

Errors are :class:`FileError` instances, or of the subclass a caller passes as ``error``
(``fms.scenario.ScenarioError``, ``fms_bench.settings.SettingsError``).
"""

from __future__ import annotations

import dataclasses
import difflib
import numbers
import os
import tomllib
import typing
from collections.abc import Iterable, Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from user_errors import UserError

__all__ = [
    "EXTENDS",
    "MAX_EXTENDS_DEPTH",
    "RENAMED_TESTBEDS",
    "FileError",
    "Hooks",
    "ScenarioFiles",
    "check_keys",
    "check_testbed",
    "coerce",
    "describe",
    "looks_like_path",
    "merge",
    "read_toml",
    "renamed_testbed",
    "type_name",
    "unknown_key",
]

EXTENDS = "extends"
"""The key by which a scenario file names the scenario it builds on."""

MAX_EXTENDS_DEPTH = 16
"""How many files an ``extends`` chain may hold before it is refused."""

RENAMED_TESTBEDS = {"fms": "plant", "agv": "plant"}
"""Old testbed names -> the name the testbed has now; a file that still says one is refused."""


class FileError(UserError):
    """A file (or option) of settings that cannot be read or breaks a rule.

    The message names the source (file path, ``<dict>``, ``--config FILE``) when there is one,
    then the dotted key, then the rule, e.g. ``paper.toml: arrivals.part_mix must sum to 1``.

    Attributes:
        message: the message without the source prefix.
        key: the dotted key at fault (``"agvs.count"``), or None when no single key is.
        source: where the settings came from, or None.
    """

    def __init__(self, message: str, *, key: str | None = None, source: str | None = None):
        self.message = message
        self.key = key
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)

    def with_source(self, source: str) -> typing.Self:
        """This error with ``source`` as its source, unless it already names one."""
        if self.source is not None:
            return self
        return type(self)(self.message, key=self.key, source=source)


# --------------------------------------------------------------------------- reading TOML


def read_toml(
    resource: Traversable | Path, label: str, *, error: type[FileError] = FileError
) -> dict[str, Any]:
    """The TOML document ``resource`` holds; ``error`` naming ``label`` if there is none."""
    try:
        raw = resource.read_bytes()
    except FileNotFoundError:
        raise error("no such file", source=label) from None
    except OSError as err:
        raise error(f"cannot read: {err.strerror or err}", source=label) from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise error(f"not valid TOML: not UTF-8 ({err})", source=label) from None
    except tomllib.TOMLDecodeError as err:
        raise error(f"not valid TOML: {err}", source=label) from None


# --------------------------------------------------------------------------- typed values


def describe(value: object) -> str:
    """A value as messages show it: its type and its repr (``int 4``)."""
    return f"{type(value).__name__} {value!r}"


def type_name(tp: object) -> str:
    """A declared type as messages name it (``an integer``, ``an array of numbers``)."""
    if tp is bool:
        return "a boolean (true or false)"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if typing.get_origin(tp) is tuple:
        item = typing.get_args(tp)[0]
        return {float: "an array of numbers", str: "an array of strings"}.get(item, "an array")
    return "a table"


def field_names(cls: type) -> list[str]:
    """The field names of the dataclass ``cls``, in order."""
    return [f.name for f in dataclasses.fields(cls)]


def coerce(value: object, tp: object, key: str, *, error: type[FileError] = FileError) -> object:
    """Check ``value`` against the declared type ``tp``; return it in canonical form.

    Canonical forms: numbers where floats are expected become ``float``; integral numbers where
    ints are expected become ``int``; lists become tuples; a table where a dataclass is
    expected becomes that dataclass (its keys checked by name). Booleans are never numbers.
    """
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
    elif tp is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    elif typing.get_origin(tp) is tuple:
        if isinstance(value, list | tuple):
            item = typing.get_args(tp)[0]
            return tuple(coerce(v, item, f"{key}[{i}]", error=error) for i, v in enumerate(value))
    elif isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if isinstance(value, Mapping):
            check_keys(value, field_names(tp), prefix=f"{key}.", error=error)
            try:
                return tp(**value)
            except TypeError as err:  # a required key is missing
                raise error(f"{key}: {err}", key=key) from None
    elif isinstance(tp, type):
        if isinstance(value, tp):
            return value
    else:  # pragma: no cover - a field type this module does not know
        raise TypeError(f"{key}: unsupported field type {tp!r}")
    raise error(f"{key} must be {type_name(tp)} (got {describe(value)})", key=key)


# --------------------------------------------------------------------------- unknown keys


def unknown_key(
    key: str, name: str, allowed: Iterable[str], *, error: type[FileError] = FileError
) -> FileError:
    """The error for the key ``name`` (dotted: ``key``) that is none of ``allowed``."""
    allowed = list(allowed)
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    names = ", ".join(allowed) or "none"
    return error(f"{key}: unknown key{hint} allowed: {names}", key=key)


def check_keys(
    table: Mapping[Any, Any],
    allowed: Iterable[str],
    *,
    prefix: str = "",
    error: type[FileError] = FileError,
) -> None:
    """Refuse the first key of ``table`` that is none of ``allowed`` (dotted: ``prefix``)."""
    allowed = list(allowed)
    for name in table:
        if name not in allowed:
            raise unknown_key(f"{prefix}{name}", str(name), allowed, error=error)


def renamed_testbed(value: object, *, key: str = "testbed") -> str | None:
    """The message refusing an old testbed name, or None if ``value`` is not one."""
    if not isinstance(value, str) or value not in RENAMED_TESTBEDS:
        return None
    new = RENAMED_TESTBEDS[value]
    return f'{key} = {value!r}: the testbed is now called {new!r} (write {key} = "{new}")'


def check_testbed(
    value: object, *, key: str = "testbed", error: type[FileError] = FileError
) -> None:
    """Refuse an old testbed name (``"fms"``, ``"agv"``) with the one line naming the new."""
    message = renamed_testbed(value, key=key)
    if message is not None:
        raise error(message, key=key)


# --------------------------------------------------------------------------- merging


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: tables merge key by key at every depth, values replace.

    The one merge rule of every file the loader reads (``extends``, dispatcher settings from
    several files and options); arrays, arrays of tables included, replace whole.
    """
    merged = dict(base)
    for key, value in over.items():
        old = merged.get(key)
        if isinstance(old, Mapping) and isinstance(value, Mapping):
            merged[key] = merge(old, value)
        else:
            merged[key] = value
    return merged


# --------------------------------------------------------------------------- files and extends


def looks_like_path(text: str) -> bool:
    """Whether a scenario source or an ``extends`` value is a path, not a built-in name."""
    return text.endswith(".toml") or "/" in text or os.sep in text


class Hooks:
    """What a testbed adds to the reading of its files; the default adds nothing.

    :meth:`ScenarioFiles.expand` calls :meth:`prepare` on each file's own table before its
    ``extends`` is followed, and :meth:`combine` to put the file's table over its base's
    (``{}`` for a file that extends nothing).
    """

    def prepare(
        self, data: Mapping[str, Any], *, source: str, base_dir: Path | None, from_file: bool
    ) -> dict[str, Any]:
        """The file's own table, checked and completed (a copy; ``extends`` still in it)."""
        return dict(data)

    def combine(
        self, base: Mapping[str, Any], own: Mapping[str, Any], *, source: str
    ) -> dict[str, Any]:
        """The file's table over its base's: :func:`merge`."""
        return merge(base, own)


class ScenarioFiles:
    """One testbed's scenario files: its built-ins and the reading of files with ``extends``.

    Args:
        package: the package that holds the built-in scenarios.
        folder: the folder of ``package`` they are in (``data/*.toml``: ``"data"``).
        error: the error class raised (``ScenarioError``).
    """

    def __init__(self, package: str, folder: str, *, error: type[FileError] = FileError):
        self.package = package
        self.folder = folder
        self.error = error

    def _data(self) -> Traversable:
        return resources.files(self.package).joinpath(self.folder)

    def builtin(self) -> list[str]:
        """The built-in scenarios, by name, sorted."""
        return sorted(
            entry.name.removesuffix(".toml")
            for entry in self._data().iterdir()
            if entry.name.endswith(".toml") and entry.is_file()
        )

    def resource(self, name: str) -> Traversable:
        """The file of the built-in scenario ``name``."""
        return self._data().joinpath(f"{name}.toml")

    def label(self, name: str) -> str:
        """How messages name the built-in scenario ``name``: its file."""
        return str(self.resource(name))

    def unknown(self, name: str, *, key: str | None = None) -> FileError:
        """The error for a built-in name that names none, with the closest suggested."""
        names = self.builtin()
        close = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ";"
        where = f"{key}: " if key else ""
        return self.error(
            f"{where}unknown built-in scenario {name!r}{hint} built-ins: {', '.join(names)} "
            "(or give a path to a .toml file)",
            key=key,
        )

    def locate(self, source: str | os.PathLike[str]) -> str | Path:
        """A scenario source as a built-in name (``str``) or a path.

        A string is a path if it names an existing file, ends with ``.toml`` or holds a path
        separator; otherwise it must be a built-in name.
        """
        if isinstance(source, str) and not (looks_like_path(source) or Path(source).is_file()):
            if source not in self.builtin():
                raise self.unknown(source)
            return source
        return Path(source)

    def read_builtin(
        self, name: str, *, chain: tuple[str, ...] = (), hooks: Hooks | None = None
    ) -> dict[str, Any]:
        """The built-in scenario ``name``'s table, ``extends`` resolved."""
        resource = self.resource(name)
        label = str(resource)
        if label in chain:
            raise self._cycle(chain, label)
        base_dir = Path(label).parent if isinstance(resource, Path) else None
        data = read_toml(resource, label, error=self.error)
        return self.expand(data, source=label, base_dir=base_dir, chain=chain, hooks=hooks)

    def read_file(
        self, path: Path, *, chain: tuple[str, ...] = (), hooks: Hooks | None = None
    ) -> dict[str, Any]:
        """The scenario file ``path``'s table, ``extends`` resolved."""
        label = os.fspath(path)
        if label in chain or path.resolve() in {Path(c).resolve() for c in chain}:
            raise self._cycle(chain, label)
        data = read_toml(path, label, error=self.error)
        return self.expand(
            data, source=label, base_dir=path.resolve().parent, chain=chain, hooks=hooks
        )

    def read(self, source: str | os.PathLike[str], *, hooks: Hooks | None = None) -> dict[str, Any]:
        """The table of a built-in name or a file (see :meth:`locate`), ``extends`` resolved."""
        located = self.locate(source)
        if isinstance(located, str):
            return self.read_builtin(located, hooks=hooks)
        return self.read_file(located, hooks=hooks)

    def source_label(self, source: str | os.PathLike[str]) -> str:
        """How messages name ``source``: a built-in's file, or the path as given."""
        located = self.locate(source)
        return self.label(located) if isinstance(located, str) else os.fspath(located)

    def expand(
        self,
        data: Mapping[str, Any],
        *,
        source: str,
        base_dir: Path | None,
        chain: tuple[str, ...] = (),
        from_file: bool = True,
        hooks: Hooks | None = None,
    ) -> dict[str, Any]:
        """``data`` with its ``extends`` chain resolved: one plain table, merged.

        Args:
            data: one scenario's own table.
            source: where ``data`` came from, for messages and cycle detection.
            base_dir: the folder a relative ``extends`` path resolves against; None if none.
            chain: the sources already being expanded (the files that extend this one).
            from_file: whether ``data`` was read from a file (passed to ``hooks.prepare``).
            hooks: what the testbed adds (:class:`Hooks`).
        """
        hooks = hooks or Hooks()
        own = hooks.prepare(data, source=source, base_dir=base_dir, from_file=from_file)
        if EXTENDS not in own:
            return hooks.combine({}, own, source=source)
        target = own.pop(EXTENDS)
        if not isinstance(target, str):
            raise self.error(
                f"extends must be a built-in scenario name or a path (got {describe(target)})",
                key=EXTENDS,
                source=source,
            )
        if len(chain) >= MAX_EXTENDS_DEPTH:
            raise self.error(
                f"extends chain is too deep: {' -> '.join((*chain, source))}",
                key=EXTENDS,
                source=source,
            )
        inner = (*chain, source)
        if looks_like_path(target):
            path = Path(target)
            if not path.is_absolute():
                if base_dir is None:
                    raise self.error(
                        f"extends: relative path {target!r} has no folder to resolve against; "
                        "use an absolute path",
                        key=EXTENDS,
                        source=source,
                    )
                path = base_dir / path
            base = self.read_file(path, chain=inner, hooks=hooks)
        else:
            if target not in self.builtin():
                raise self.unknown(target, key=EXTENDS).with_source(source)
            base = self.read_builtin(target, chain=inner, hooks=hooks)
        return hooks.combine(base, own, source=source)

    def _cycle(self, chain: tuple[str, ...], label: str) -> FileError:
        return self.error(
            f"extends cycle: {' -> '.join((*chain, label))}",
            key=EXTENDS,
            source=chain[-1] if chain else None,
        )
