"""Whether this work tree gives the results a commit gives, run for run and column for column.

    python scripts/same_results.py --against <commit>

Runs every built-in scenario of every testbed (the plant's, the taxi's, the trash task's)
with every registered dispatcher that runs on it (the rules and the learners, and any
plugin's), seed 1, for a short horizon (``--plant-horizon`` simulated seconds on the plant,
``--taxi-horizon`` and ``--trash-horizon`` steps on the others), twice: with this work tree
as it is (changes not yet committed included), and with a checkout of ``<commit>`` (a
``git worktree`` in a temporary folder, removed at the end). Each tree runs the same
``fms-bench run`` commands as ``python -m fms_bench.cli`` with that tree first on
``PYTHONPATH`` (checked before the runs: every package must import from it), one run at a
time, so the two trees never compete for the machine.

Then the two trees' ``results.csv`` files are compared row by row (scenario, dispatcher,
seed) and column by column, every column but the wall time (``wall_s``), as the text the
runner wrote: a value that differs in its last bit is a difference. Each run's
``summary.json`` (where the taxi's and the trash task's measures and every learner's table
counts are) and ``timeseries.csv`` are compared the same way, key by key, wall-time keys
(``wall_*``) aside. Prints "identical" (with the number of runs compared), or each differing
row with the columns that differ, and exits with 1; 2 if a tree could not run (a scenario or
dispatcher that the commit does not have, a failed run).

Which pairs run is decided here, from this tree's registry and testbeds: a dispatcher runs
on a scenario when its testbed builds a controller for it and, on the plant, the controller
accepts the plant (as ``fms-bench run`` checks before a sweep).

``--measure KEY`` names a summary key that measures how a run is held rather than what it
did (``table_bytes``, the learners' table memory, when the tables change representation):
its changes are counted and printed as such, and every other key is still compared.

Whole, at the default horizons, it takes a few minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
"""This work tree: the repository the script lives in."""

sys.path.insert(0, str(ROOT))

PACKAGES = ("fms", "testbeds", "dispatchers", "learners", "fms_bench", "reports")
"""Every package a run imports: each must come from the tree under test."""

WALL_TIME = ("wall_s",)
"""Columns of ``results.csv`` that measure the machine, not the run: never compared."""


def wall_time(name: str) -> bool:
    """Whether a column or key measures the machine (``wall_s``, ``wall_actions_per_s``)."""
    return name in WALL_TIME or name.startswith("wall_")


KEY = ("scenario", "dispatcher", "seed")
"""The columns that name a run."""


def runs_on(scenario: Any, spec: Any) -> bool:
    """Whether the registered dispatcher ``spec`` runs on the built-in ``scenario``."""
    import testbeds
    from fms.layout import load_layout
    from fms.plant import Plant
    from fms.scenario import Scenario

    testbed = testbeds.of(scenario)
    try:
        factory, defaults = testbed.controllers.entry(spec.id, (), registered_entry=spec.load)
    except testbeds.TestbedError:
        return False
    if isinstance(scenario, Scenario):
        # A plant dispatcher that cannot drive a plant says so in bind (fms-bench run's
        # check before a sweep); one that needs arguments no registration gives it (such
        # as policy-v0's policy or model) says so when it is built, and one that runs a
        # trained policy (needs_policy) is refused bare too.
        try:
            dispatcher = factory(**{**spec.kwargs, **defaults})
            if getattr(dispatcher, "needs_policy", False):
                return False  # a trained policy first: fms-bench run refuses it bare
            Plant(scenario, load_layout(scenario.layout), dispatcher, seed=0)
        except ValueError:
            return False
    return True


def plan(horizons: dict[str, float]) -> list[tuple[str, float, list[str], list[str]]]:
    """The ``fms-bench run`` commands to run in each tree: (testbed, horizon, scenarios,
    dispatcher ids), one per testbed and set of dispatchers that run on its scenarios."""
    import testbeds
    from dispatchers import registry

    specs = registry.registered()  # built-ins and plugins
    groups: dict[tuple[str, tuple[str, ...]], list[str]] = {}
    for testbed_name in testbeds.TESTBEDS:
        testbed = testbeds.get(testbed_name)
        for name in testbed.builtin_scenarios():
            scenario = testbed.load_scenario(name)
            ids = tuple(spec.id for spec in specs if runs_on(scenario, spec))
            if ids:
                groups.setdefault((testbed_name, ids), []).append(name)
    return [
        (testbed_name, horizons[testbed_name], names, list(ids))
        for (testbed_name, ids), names in groups.items()
    ]


def check_imports(tree: Path) -> None:
    """Fail unless every package imports from ``tree`` under ``environment(tree)``."""
    code = "; ".join(f"import {name}; print({name}.__file__)" for name in PACKAGES)
    found = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tree,
        env=environment(tree),
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    wrong = [path for path in found if not Path(path).resolve().is_relative_to(tree.resolve())]
    if len(found) != len(PACKAGES) or wrong:
        raise SystemExit(f"same_results: the packages do not import from {tree}: {found}")


def environment(tree: Path) -> dict[str, str]:
    """This process's environment with ``tree`` first on ``PYTHONPATH``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [os.environ.get("PYTHONPATH")])])
    return env


def run_tree(
    tree: Path, commands: Sequence[tuple[str, float, list[str], list[str]]], out: Path
) -> list[Path]:
    """Run ``commands`` with ``tree``'s code into ``out``; the results files, in order."""
    check_imports(tree)
    results = []
    for n, (testbed_name, horizon, scenarios, ids) in enumerate(commands):
        directory = out / f"{n:02d}-{testbed_name}"
        argv = [sys.executable, "-m", "fms_bench.cli", "run", "--seed", "1"]
        argv += ["--horizon", f"{horizon:g}", "--workers", "1", "--quiet", "--no-report"]
        argv += ["--out", str(directory)]
        for name in scenarios:
            argv += ["--scenario", name]
        for dispatcher_id in ids:
            argv += ["--dispatcher", dispatcher_id]
        done = subprocess.run(argv, cwd=tree, env=environment(tree), capture_output=True, text=True)
        if done.returncode != 0:
            print(f"same_results: {tree}: {' '.join(argv[3:])} failed:", file=sys.stderr)
            print(done.stderr.strip()[-3000:], file=sys.stderr)
            raise SystemExit(2)
        results.append(directory / "results.csv")
    return results


def read(path: Path) -> tuple[list[str], dict[tuple[str, ...], dict[str, str]]]:
    """A results file's columns and its rows by run."""
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        rows = {tuple(row[name] for name in KEY): row for row in reader}
        return list(reader.fieldnames or []), rows


RENAMED: set[tuple[str, str, str]] = set()
"""``(key, old, new)``: value changes the change under test makes on purpose (``--renamed``),
counted in ``RENAMES_SEEN`` and not reported as differences."""
RENAMES_SEEN: dict[tuple[str, str, str], int] = {}


MEASURES: set[str] = set()
"""Keys, at any depth of a summary, that measure how a run is held rather than what it did
(``--measure``: ``table_bytes`` when the tables change representation); their changes are
counted in ``MEASURES_SEEN`` and not reported as differences."""
MEASURES_SEEN: dict[str, int] = {}


def _without_measures(value: Any) -> Any:
    """``value`` with the ``MEASURES`` keys of every dict in it left out, counted."""
    if isinstance(value, dict):
        return {k: _without_measures(v) for k, v in value.items() if k not in MEASURES}
    if isinstance(value, list):
        return [_without_measures(v) for v in value]
    return value


def _count_measures(old: Any, new: Any) -> None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in MEASURES & old.keys() & new.keys():
            if old[key] != new[key]:
                MEASURES_SEEN[key] = MEASURES_SEEN.get(key, 0) + 1
        for key in old.keys() & new.keys():
            _count_measures(old[key], new[key])


def differing(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """``name: old -> new`` for every key, wall time, declared renames and measures aside,
    whose values differ."""
    lines = []
    if MEASURES:
        _count_measures(old, new)
        old, new = _without_measures(old), _without_measures(new)
    for name in dict.fromkeys([*old, *new]):
        if wall_time(name) or old.get(name) == new.get(name):
            continue
        rename = (name, str(old.get(name)), str(new.get(name)))
        if rename in RENAMED:
            RENAMES_SEEN[rename] = RENAMES_SEEN.get(rename, 0) + 1
            continue
        lines.append(f"{name}: {old.get(name)!r} -> {new.get(name)!r}")
    return lines


def compare_run(old: Path, new: Path) -> list[str]:
    """The differences between two runs' folders: summary.json, then timeseries.csv."""
    lines = []
    summaries = [
        json.loads((path / "summary.json").read_text(encoding="utf-8")) for path in (old, new)
    ]
    lines += [f"summary.json {line}" for line in differing(*summaries)]
    tables = []
    for path in (old, new):
        with (path / "timeseries.csv").open(newline="", encoding="utf-8") as handle:
            tables.append(list(csv.DictReader(handle)))
    if len(tables[0]) != len(tables[1]):
        lines.append(f"timeseries.csv: {len(tables[0])} rows -> {len(tables[1])}")
    for n, (a, b) in enumerate(zip(*tables, strict=False)):
        lines += [f"timeseries.csv row {n} {line}" for line in differing(a, b)]
    return lines


def run_folder(results: Path, run: tuple[str, ...]) -> Path:
    """The folder of ``run`` (scenario, dispatcher, seed) beside its ``results.csv``."""
    scenario, dispatcher, seed = run
    return results.parent / scenario / dispatcher / f"seed-{seed}"


def compare(old: Path, new: Path) -> tuple[int, list[str]]:
    """The number of runs in ``new`` and a line per difference between the two sweeps."""
    old_columns, old_rows = read(old)
    new_columns, new_rows = read(new)
    lines = []
    if old_columns != new_columns:
        lines.append(f"{new.parent.name}: columns differ: {old_columns} != {new_columns}")
    for run in sorted(old_rows.keys() - new_rows.keys()):
        lines.append(f"{' '.join(run)}: only in the old results")
    for run in sorted(new_rows.keys() - old_rows.keys()):
        lines.append(f"{' '.join(run)}: only in the new results")
    for run in sorted(old_rows.keys() & new_rows.keys()):
        changed = differing(old_rows[run], new_rows[run])
        changed += compare_run(run_folder(old, run), run_folder(new, run))
        if changed:
            lines.append(f"{' '.join(run)}: " + "; ".join(changed))
    return len(new_rows), lines


def main(argv: Sequence[str] | None = None) -> int:
    """Run both trees and print the comparison; the exit status."""
    parser = argparse.ArgumentParser(
        prog="python scripts/same_results.py", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--against", required=True, metavar="COMMIT", help="the commit to compare with"
    )
    parser.add_argument("--plant-horizon", type=float, default=2000.0, metavar="SECONDS")
    parser.add_argument("--taxi-horizon", type=int, default=5000, metavar="STEPS")
    parser.add_argument("--trash-horizon", type=int, default=20000, metavar="STEPS")
    parser.add_argument("--keep", action="store_true", help="keep the run folders (printed)")
    parser.add_argument(
        "--renamed",
        action="append",
        default=[],
        metavar="KEY=OLD:NEW",
        help="a value the change renames on purpose (e.g. testbed=fms:plant); counted, "
        "not reported as a difference",
    )
    parser.add_argument(
        "--measure",
        action="append",
        default=[],
        metavar="KEY",
        help="a summary key, at any depth, that measures how the run is held, not what it did "
        "(e.g. table_bytes when the tables change representation); its changes are counted, "
        "not reported as differences",
    )
    args = parser.parse_args(argv)
    MEASURES.update(args.measure)
    for text in args.renamed:
        key, _, values = text.partition("=")
        old_value, _, new_value = values.partition(":")
        if not (key and old_value and new_value):
            parser.error(f"--renamed takes KEY=OLD:NEW (got {text!r})")
        RENAMED.add((key, old_value, new_value))
    horizons = {"plant": args.plant_horizon, "taxi": args.taxi_horizon, "trash": args.trash_horizon}
    commands = plan(horizons)
    for testbed_name, horizon, scenarios, ids in commands:
        pairs = f"{len(scenarios)} scenario(s) x {len(ids)} dispatcher(s)"
        print(f"{testbed_name}, horizon {horizon:g}: {pairs}")
    work = Path(tempfile.mkdtemp(prefix="same-results-"))
    old_tree = work / "tree"
    try:
        subprocess.run(
            [
                "git",
                "-C",
                str(ROOT),
                "worktree",
                "add",
                "--detach",
                "--quiet",
                str(old_tree),
                args.against,
            ],
            check=True,
        )
        start = time.perf_counter()
        new_results = run_tree(ROOT, commands, work / "new")
        print(f"this tree: {time.perf_counter() - start:.0f} s")
        start = time.perf_counter()
        old_results = run_tree(old_tree, commands, work / "old")
        print(f"{args.against}: {time.perf_counter() - start:.0f} s")
        runs = 0
        differences = []
        for old, new in zip(old_results, new_results, strict=True):
            count, lines = compare(old, new)
            runs += count
            differences += lines
    finally:
        if old_tree.exists():
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old_tree)],
                check=False,
            )
        if args.keep:
            print(f"runs kept in {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    for (key, old_value, new_value), count in sorted(RENAMES_SEEN.items()):
        print(f"renamed on purpose: {key} {old_value!r} -> {new_value!r} in {count} file(s)")
    for key, count in sorted(MEASURES_SEEN.items()):
        print(f"measure changed, not compared: {key} in {count} file(s)")
    if differences:
        print(f"{len(differences)} difference(s) in {runs} runs against {args.against}:")
        for line in differences:
            print("  " + line)
        return 1
    print(
        f"identical: {runs} runs against {args.against} (results.csv, summary.json and "
        "timeseries.csv, wall time aside)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
