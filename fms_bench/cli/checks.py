"""Checks of a parsed command line, made before any run starts.

Each refuses a mistake with a :class:`~fms_bench.cli.errors.UsageError` (one line, exit code
2) while nothing has been computed or written yet: scenarios that clash or do not fit their
layout, dispatchers and settings that do not fit, policy files that do not fit, a horizon a
testbed cannot count, an executor that is not installed, an output folder that holds other
results or cannot be written.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import testbeds
from dispatchers import UnknownDispatcherError, resolve
from dispatchers.registry import INDUSTRIAL_RULES, DispatcherSpec
from fms.layout import load_layout
from fms.plant import Plant
from fms.scenario import Scenario
from fms_bench.cli.errors import UsageError
from fms_bench.executors import DASK_MISSING, dask_available
from fms_bench.ownership import refuse_other_command
from fms_bench.protocol import check_fit
from fms_bench.runner import DispatcherRecipe, RunSpec
from fms_bench.settings import kwargs_for, load_config, parse_set, validate
from fms_bench.sweep import differs, holds_results
from learners.policy import PolicyError


def load_scenarios(sources: Sequence[str]) -> list[Scenario]:
    """The scenarios named or given as files, once each, every one checked against its
    layout; two different scenarios of one name are refused."""
    # Any testbed's scenario (testbeds.load_scenario reads the file's testbed key).
    scenarios = [testbeds.load_scenario(source) for source in sources]
    seen: dict[str, str] = {}
    for source, scenario in zip(sources, scenarios, strict=True):
        if scenario.name in seen and seen[scenario.name] != source:
            raise UsageError(
                f"scenarios {seen[scenario.name]!r} and {source!r} are both named "
                f"{scenario.name!r}; give one of them another name"
            )
        seen[scenario.name] = source
        # A bad layout file, or a scenario that does not fit it, fails now, not in every run.
        testbeds.of(scenario).check(scenario, source)
    return list({scenario.name: scenario for scenario in scenarios}.values())


def check_writable(directory: Path, what: str) -> None:
    """Refuse a folder that cannot be written, before anything is computed or replaced.

    Creates ``directory`` if needed and writes and removes a probe file in it; files already
    there are not touched.
    """
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"{what} {directory}: exists and is not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".fms-bench-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        raise UsageError(
            f"{what} {directory}: cannot write there ({error.strerror or error})"
        ) from None


def plugin_health(spec: DispatcherSpec) -> str:
    """``spec``'s summary, marked BROKEN with the reason if it is a plugin that cannot load."""
    if spec.family != "plugin":
        return spec.summary  # the built-ins are tested; importing them all would be slow
    try:
        spec.load()
    except UnknownDispatcherError as error:
        return f"BROKEN: {error}"
    return spec.summary


def check_one_seed_option(args: argparse.Namespace) -> None:
    """Refuse ``--seed`` and ``--seeds`` together."""
    if args.seeds is not None and args.seed:
        raise UsageError("give either --seed (repeatable) or --seeds N, not both")


def seeds_of(args: argparse.Namespace) -> list[int]:
    """The sweep's seeds: ``--seeds N`` as 1..N, or the ``--seed`` values (default 1)."""
    check_one_seed_option(args)
    if args.seeds is not None:
        return list(range(1, args.seeds + 1))
    return list(dict.fromkeys(args.seed or [1]))


def dispatcher_recipes(
    args: argparse.Namespace, scenarios: Sequence[Any] = (), *, trains: bool = False
) -> list[DispatcherRecipe]:
    """The sweep's dispatchers (default: the industrial rules) with their ``--config`` and
    ``--set`` settings, each checked against the policy options asked for and ``scenarios``."""
    ids = list(dict.fromkeys(resolve(name).id for name in (args.dispatcher or INDUSTRIAL_RULES)))
    configs = [load_config(path) for path in args.config]
    settings = [parse_set(text) for text in args.settings]
    for setting in settings:
        if setting.scope is not None and resolve(setting.scope).id not in ids:
            raise UsageError(
                f"--set {setting.text!r}: dispatcher {setting.scope!r} is not in this sweep "
                f"({', '.join(ids)})"
            )
    recipes = [DispatcherRecipe.resolve(d, kwargs_for(d, configs, settings)) for d in ids]
    hooks = [
        hook
        for hook, wanted in (
            ("save", args.save_policy),
            ("load", args.load_policy),
            ("eval", args.evaluation),
        )
        if wanted
    ]
    for recipe in recipes:
        validate(recipe, hooks, scenarios, trains=trains)
    return recipes


def check_fits(scenarios: Sequence[Scenario], recipes: Sequence[DispatcherRecipe]) -> None:
    """Refuse, before any run, a dispatcher that refuses a scenario when bound to its plant.

    A dispatcher says it cannot drive a plant by raising ValueError in ``bind`` (a plugin
    that cannot drive zone control, say); binding costs no
    simulation, so every pair is tried once here and the refusal becomes one line, exit 2.
    """
    for scenario in scenarios:
        if not isinstance(scenario, Scenario):
            continue  # another testbed's scenario: its testbed checks its controllers
        layout = load_layout(scenario.layout)
        for recipe in recipes:
            try:
                dispatcher: Any = recipe.factory()(**{**recipe.defaults, **recipe.kwargs})
                Plant(scenario, layout, dispatcher, seed=0)
            except ValueError as error:
                raise UsageError(
                    f"--dispatcher {recipe.id} cannot run scenario {scenario.name!r}: {error}"
                ) from None
            except Exception:  # a broken plugin: its runs record the error, as without this check
                continue


def check_policy(
    recipe: DispatcherRecipe,
    path: Path,
    scenario: Scenario,
    checked: set[tuple[str, Path]],
    *,
    allow_other_scenario: bool,
    label: str = "--load-policy: ",
) -> None:
    """Check a policy file before the sweep, so a mismatched or corrupt one stops it with
    exit 2: what it was trained on (``fms_bench.protocol.check_fit``), then the dispatcher's
    own ``load_policy``, once per file. ``label`` starts the error's line."""
    try:
        check_fit(
            path,
            dispatcher=recipe.id,
            scenario=scenario,
            allow_other_scenario=allow_other_scenario,
        )
    except PolicyError as error:
        raise UsageError(f"{label}{error}") from None
    if (recipe.id, path) in checked:
        return
    checked.add((recipe.id, path))
    # The controller this id builds on the scenario's own testbed (the taxi's learner for
    # a taxi policy), with the run's settings: it reads the policy as the run will.
    dispatcher: Any = recipe.build(scenario)
    try:
        dispatcher.load_policy(path)
    except ValueError as error:  # the learners' PolicyError is a ValueError
        raise UsageError(f"{label}{error}") from None


def refuse_changed_runs(specs: Sequence[RunSpec], out: Path) -> None:
    """``--resume`` completes a sweep; it never replaces a finished run of other settings."""
    changed = [(spec, reason) for spec in specs if (reason := differs(spec, out)) is not None]
    if changed:
        spec, reason = changed[0]
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise UsageError(
            f"--resume: {spec.directory(out)} holds a finished run of other settings: "
            f"{reason}{more}; resume with the sweep's own settings, or choose another --out"
        )


def warn_warmup(scenario: Scenario, horizon_s: float) -> None:
    """One line when the warm-up covers the whole run, so throughput is counted from 0 s."""
    warmup = getattr(scenario.metrics, "warmup_s", None)
    if warmup is not None and warmup >= horizon_s:
        print(
            f"fms-bench: warning: scenario {scenario.name!r}: metrics.warmup_s = {warmup:g} s is "
            f"not shorter than --horizon {horizon_s:g} s, so throughput is measured from 0 s "
            "(summary.json says warmup_s = 0)",
            file=sys.stderr,
        )


def check_executor(args: argparse.Namespace) -> None:
    """Refuse ``--scheduler`` without Dask, and Dask when it is not installed."""
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler ADDRESS needs --executor dask")
    if args.executor == "dask" and not dask_available():
        raise UsageError(DASK_MISSING)


def check_baseline(args: argparse.Namespace, ids: Sequence[str]) -> None:
    """Refuse a ``--baseline`` that is not among the sweep's dispatcher ids."""
    if args.baseline is not None:
        baseline = resolve(args.baseline).id
        if baseline not in ids:
            raise UsageError(
                f"--baseline {args.baseline!r} is not in this sweep ({', '.join(ids)})"
            )


def output_dir(args: argparse.Namespace, default: Path | None = None) -> Path:
    """``--out`` (else ``default``, else ``runs/<timestamp>``), refused if it is a file, a
    folder another command made, or already holds results and ``--resume`` is not given."""
    out: Path = args.out or default or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    refuse_other_command(out, args.command)
    if not args.resume and holds_results(out):
        raise UsageError(
            f"--out {out} already holds results; add --resume to complete that sweep "
            "(finished runs are kept), or choose another --out"
        )
    return out


DEFAULT_HORIZON = 20_000.0
"""``--horizon`` when the command line gives none and the testbed names no default."""


def horizon_of(args: argparse.Namespace, scenario: Any) -> float:
    """``--horizon``, or the scenario's testbed's ``default_horizon`` if it has one (the
    trash task's episodes need more steps than a plant needs seconds), else 20,000."""
    if args.horizon is not None:
        return float(args.horizon)
    return float(getattr(testbeds.of(scenario), "default_horizon", DEFAULT_HORIZON))


def check_horizon_unit(scenario: Any, horizon: float) -> None:
    """A testbed that counts steps refuses a fractional horizon before any run."""
    testbed = testbeds.of(scenario)
    if testbed.horizon_unit == "steps" and horizon != int(horizon):
        raise UsageError(
            f"--horizon {horizon:g}: scenario {scenario.name!r} counts whole steps "
            f"(testbed {testbed.name!r})"
        )
