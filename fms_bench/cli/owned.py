"""What each command is about to write, checked against what fms-bench owns, and claimed.

The rule itself is :mod:`fms_bench.ownership`; this module knows which paths a sweep, its
report, a suite's leaderboard and a reproduction write, so that every command checks them all
before any run and records them in its output folder's record before writing any of them.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Sequence
from pathlib import Path

from fms.files import write_atomic
from fms.trace import TRACE_FILE
from fms_bench.ownership import RECORD, claim, refuse_unowned, relative
from fms_bench.runner import RunSpec
from fms_bench.sweep import RESULTS

RUN_FILES = (
    "summary.json",
    "error.json",
    "timeseries.csv",
    "provenance.json",
    "scenario.toml",
    TRACE_FILE,
)
"""The files a run writes into its run directory (and its policy, if it saves one)."""

REPORT_FILES = ("report.html", "report.md", "figures/")
"""What the report writes into its folder; ``figures/`` and everything under it."""


class Writes:
    """The paths one command writes under its output folder, to check and then claim.

    Args:
        root: the command's output folder, where its record goes.
        made_by: the command, if it makes ``root`` a folder of its own (``run``, ``suite``,
            ...); None for ``report``, which writes into any folder.
    """

    def __init__(self, root: Path, made_by: str | None) -> None:
        self.root = root
        self.made_by = made_by
        self.checked: list[Path] = [root / RECORD]
        self.policies: list[Path] = []
        self.claimed: list[str] = []
        self._before: str | None = None

    def add(self, paths: Iterable[str]) -> None:
        """Files (or folders, ending in ``/``) the command writes, relative to ``root``."""
        for path in paths:
            self.checked.append(self.root / path.rstrip("/"))
            self.claimed.append(path)

    def sweep(
        self,
        folder: Path,
        specs: Sequence[RunSpec],
        todo: Sequence[RunSpec],
        *,
        report: bool,
    ) -> None:
        """A sweep into ``folder`` (``root`` or a folder under it): its ``results.csv``, the
        files of the runs ``todo`` of ``specs`` and their policies, and its report."""
        prefix = relative(folder, self.root)
        assert prefix is not None, "a sweep writes under its command's folder"
        base = "" if prefix == "." else f"{prefix}/"
        self.add([f"{base}{RESULTS}", *(f"{base}{name}" for name in REPORT_FILES if report)])
        for spec in specs:
            directory = relative(spec.directory(folder), self.root)
            self.claimed.append(f"{directory}/")
        for spec in todo:
            self.checked += [spec.directory(folder) / name for name in RUN_FILES]
            if spec.save_policy is not None:
                self.policies.append(spec.save_policy)
                inside = relative(spec.save_policy, self.root)
                if inside is not None:
                    self.claimed.append(inside)

    def claim(self) -> None:
        """Record every path in the folder's record (once :meth:`check` has passed, before
        any of them is written)."""
        record = self.root / RECORD
        self._before = record.read_text(encoding="utf-8") if record.is_file() else None
        claim(self.root, self.made_by, self.claimed)

    def release(self) -> None:
        """Put the record back as it was before :meth:`claim`: the command was refused after
        all (a report's baseline that names no dispatcher), and leaves nothing changed."""
        record = self.root / RECORD
        if self._before is None:
            record.unlink(missing_ok=True)
        else:
            write_atomic(record, self._before)

    def check(self, args: argparse.Namespace, option: str = "--out") -> None:
        """Refuse a path about to be replaced that fms-bench did not write."""
        refuse_unowned(
            self.checked, overwrite=args.overwrite, instead=f", or choose another {option}"
        )
        refuse_unowned(
            self.policies, overwrite=args.overwrite, instead=", or name another --save-policy"
        )
