"""Run directories: where each run's files go, written atomically, with provenance."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import fms
from fms.files import write_atomic as write_atomic  # the run files' writer, shared with reports

RESULT_COLUMNS = (
    "scenario",
    "dispatcher",
    "seed",
    "status",
    "horizon_s",
    "warmup_s",
    "score_name",
    "score",
    "throughput_per_min",
    "bound_per_min",
    "share_of_bound",
    "throughput_credited_per_min",
    "throughput_mix_per_min",
    "served_share_min",
    "served_share_by_type",
    "underserved_types",
    "flow_time_little_s",
    "flow_time_bound_s",
    "assemblies_delivered",
    "parts_arrived",
    "primitive_actions",
    "flow_time_mean_s",
    "wip_mean",
    "agv_utilisation",
    "wall_s",
    "error",
    "transfer",
    "headline",
    "headline_value",
)
"""Columns of ``results.csv``: one row per run (``served_share_by_type``: each part type's
share of its own arrivals delivered in the measured window, space-separated, type 1 first;
``underserved_types``: the types served below half the overall share, space-separated;
``transfer``: the run loaded a policy trained
on another scenario, see ``fms_bench.protocol``; ``headline``: the name of the measure that
the run's testbed leads with, ``headline_value`` its value, so a table of any testbed's runs
needs no knowledge of which testbed they ran on)."""


def run_dir(root: Path, scenario: str, dispatcher: str, seed: int) -> Path:
    """``root/<scenario>/<dispatcher>/seed-<seed>``."""
    return root / scenario / dispatcher / f"seed-{seed}"


def _json_default(value: object) -> object:
    if hasattr(value, "item"):
        return value.item()  # numpy scalars
    if hasattr(value, "isoformat"):
        return value.isoformat()  # TOML dates and times in dispatcher kwargs
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    return value


def to_json(data: Mapping[str, Any]) -> str:
    """Pretty, strict JSON (non-finite floats become null)."""
    return json.dumps(_finite(dict(data)), indent=2, default=_json_default) + "\n"


def normalise_json(data: Any) -> Any:
    """``data`` as it reads back from ``to_json``: for comparing settings with a summary."""
    return json.loads(json.dumps(_finite(data), default=_json_default))


def to_csv(columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """CSV text with a header row."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(rows)
    return buffer.getvalue()


def package_version() -> str:
    """The installed distribution's version, else the source tree's."""
    try:
        return metadata.version("fms-bench")
    except metadata.PackageNotFoundError:
        return fms.__version__


def git_commit() -> str | None:
    """The commit of the source tree the package was imported from, if it is a git checkout."""
    source = Path(fms.__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(source), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{commit}-dirty" if dirty else commit


_git_commit = git_commit


def provenance(
    *,
    wall_s: float,
    started_utc: str,
    command_line: Sequence[str] | None = None,
    commit: str | None = None,
) -> dict[str, Any]:
    """What produced a run: versions, commit, interpreter, command line, timing.

    Args:
        wall_s: the run's wall time.
        started_utc: when it started, ISO 8601.
        command_line: the command that started it (default: this process's ``sys.argv``; a
            worker process passes its parent's).
        commit: the source tree's git commit (default: looked up now).
    """
    versions: dict[str, str | None] = {}
    for name in ("simpy", "numpy"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "package": "fms-bench",
        "version": package_version(),
        "git_commit": _git_commit() if commit is None else commit,
        "python": sys.version.split()[0],
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "dependencies": versions,
        "command_line": list(sys.argv if command_line is None else command_line),
        "started_utc": started_utc,
        "wall_s": wall_s,
    }
