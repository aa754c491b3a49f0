"""Which files a command may replace: the ones fms-bench wrote, as a record says.

A command writes only files it owns. Every output folder of a command that writes results or
reports (``run``, ``train``, ``evaluate``, ``suite``, ``reproduce``, ``report``) holds a record,
``fms-bench.json``: the command that made the folder (``made_by``) and the paths fms-bench
writes in it (``files``; a path ending in ``/`` claims a folder and everything under it). The
record is written before the runs start, naming what is about to be written, so a command
interrupted half-way still owns its files when it resumes.

A path is owned when the record of a folder above it claims it, or, for folders written before
records existed, when it lies in a run directory whose ``provenance.json`` says fms-bench wrote
it (a ``results.csv`` beside such run directories too). Anything else that a command would
replace (a copy of a committed report or leaderboard, a file of the user's at a
``--save-policy`` or ``animate --out`` path) is refused before any run, in one line naming the
file and ``--overwrite``, the option that allows it. A folder made by another command is
refused whatever the options: two commands' runs in one folder would read as one sweep.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fms.files import write_atomic
from user_errors import UserError

__all__ = [
    "OVERWRITE",
    "RECORD",
    "OwnershipError",
    "Record",
    "claim",
    "made_by",
    "owns",
    "read_record",
    "refuse_other_command",
    "refuse_unowned",
    "relative",
]

RECORD = "fms-bench.json"
"""The record of an output folder: which command made it and which paths fms-bench wrote."""

OVERWRITE = "--overwrite"
"""The option that lets every command replace files fms-bench did not write."""

TOOL = "fms-bench"

COMMANDS = ("run", "train", "evaluate", "suite", "reproduce", "report")
"""The commands whose output folders carry a record."""

# Where a folder's run directories lie, nearest first: a sweep's own runs, a suite's stage
# folders, a reproduction's run folders. The first one found names the command that made it.
_PROVENANCE_GLOBS = (
    "*/*/seed-*/provenance.json",
    "*/*/*/seed-*/provenance.json",
    "*/*/*/*/seed-*/provenance.json",
)


class OwnershipError(UserError):
    """A command would replace a file fms-bench did not write, or write into another
    command's folder."""


@dataclass(frozen=True)
class Record:
    """An output folder's record.

    Attributes:
        made_by: the command that made the folder; None for a folder that only holds a
            report written by ``fms-bench report``.
        files: paths relative to the folder that fms-bench writes there, sorted; a path
            ending in ``/`` claims a folder and everything under it.
    """

    made_by: str | None
    files: tuple[str, ...]
    _set: frozenset[str] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_set", frozenset(self.files))  # a lookup per checked file

    def claims(self, relative: str) -> bool:
        """Whether ``relative`` (a path under the record's folder, ``/``-separated) is
        claimed, by itself or by a folder above it."""
        files = self._set
        parts = relative.split("/")
        return relative in files or any(
            "/".join(parts[:depth]) + "/" in files for depth in range(1, len(parts))
        )


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def read_record(folder: Path) -> Record | None:
    """The record of ``folder``; None if it has none, or its ``fms-bench.json`` is not one."""
    data = _read_json(folder / RECORD)
    if not isinstance(data, dict) or data.get("written_by") != TOOL:
        return None
    files = data.get("files")
    made = data.get("made_by")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return Record(made_by=made if isinstance(made, str) else None, files=tuple(files))


def _absolute(path: Path) -> Path:
    # Normalised without resolving symbolic links: a record names paths as they are written.
    return Path(os.path.normpath(path.absolute()))


def _by_fms_bench(run_directory: Path) -> bool:
    """Whether a run directory's ``provenance.json`` says fms-bench wrote it."""
    data = _read_json(run_directory / "provenance.json")
    return isinstance(data, dict) and data.get("package") == TOOL


def _holds_our_runs(folder: Path) -> bool:
    return any(_by_fms_bench(path.parent) for path in folder.glob(_PROVENANCE_GLOBS[0]))


def owns(path: Path, records: dict[Path, Record | None] | None = None) -> bool:
    """Whether fms-bench wrote ``path``, as a record or a run's provenance says.

    ``records`` caches the records read, folder by folder, across the paths of one check.
    """
    records = {} if records is None else records
    path = _absolute(path)
    if path.name == RECORD and path.is_file():
        return read_record(path.parent) is not None
    for folder in path.parents:
        if folder not in records:
            records[folder] = read_record(folder)
        record = records[folder]
        if record is not None and record.claims(path.relative_to(folder).as_posix()):
            return True
    # Folders written before records existed: a run's own directory, and the results.csv
    # rebuilt from such run directories.
    if _by_fms_bench(path.parent):
        return True
    return path.name == "results.csv" and _holds_our_runs(path.parent)


def made_by(folder: Path) -> str | None:
    """The command that made ``folder``: its record's, else its runs' command line."""
    record = read_record(folder)
    if record is not None and record.made_by is not None:
        return record.made_by
    for pattern in _PROVENANCE_GLOBS:
        for path in sorted(folder.glob(pattern)):
            data = _read_json(path)
            if not isinstance(data, dict) or data.get("package") != TOOL:
                continue
            line = data.get("command_line")
            # Runs started from Python record that process's argv: they name no command.
            if (
                isinstance(line, list)
                and len(line) > 1
                and Path(str(line[0])).name == TOOL
                and line[1] in COMMANDS
            ):
                return str(line[1])
            return None
    return None


def refuse_other_command(folder: Path, command: str, option: str = "--out") -> None:
    """Refuse a folder that another command made, whatever the options."""
    maker = made_by(folder)
    if maker is not None and maker != command:
        raise OwnershipError(
            f"{option} {folder} was made by fms-bench {maker}; {command} writes only into "
            f"a folder of its own (--resume completes one): choose another {option}"
        )


def _existing_files(path: Path) -> list[Path]:
    """The files a write at ``path`` would replace: the file, or every file under a folder."""
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if not p.is_dir())
    return [path] if path.exists() or path.is_symlink() else []


def refuse_unowned(paths: Iterable[Path], *, overwrite: bool, instead: str = "") -> None:
    """Refuse to replace a file fms-bench did not write, unless ``overwrite``.

    Args:
        paths: what the command is about to write; a folder stands for every file under it.
        overwrite: ``--overwrite`` was given.
        instead: what else the user can do, appended to the line (``, or choose another
            --out``).
    """
    if overwrite:
        return
    foreign: list[Path] = []
    records: dict[Path, Record | None] = {}
    for path in dict.fromkeys(paths):
        foreign += [file for file in _existing_files(path) if not owns(file, records)]
    if foreign:
        more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
        raise OwnershipError(
            f"{foreign[0]}{more} exists and fms-bench did not write it; "
            f"add {OVERWRITE} to replace it{instead}"
        )


def claim(folder: Path, command: str | None, paths: Sequence[str]) -> None:
    """Record in ``folder``'s record that fms-bench writes ``paths`` there (relative,
    ``/``-separated, a folder ending in ``/``); ``command`` made the folder, unless the
    record already names its maker."""
    record = read_record(folder)
    files = sorted({*(record.files if record else ()), *paths})
    maker = record.made_by if record is not None and record.made_by is not None else command
    data: dict[str, Any] = {"written_by": TOOL, "made_by": maker, "files": files}
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / RECORD, json.dumps(data, indent=2) + "\n")


def relative(path: Path, folder: Path) -> str | None:
    """``path`` relative to ``folder``, ``/``-separated; None if it is not under it."""
    try:
        return _absolute(path).relative_to(_absolute(folder)).as_posix()
    except ValueError:
        return None
